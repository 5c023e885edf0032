"""`nfslam compare --mapping` (the paper's Table II): the TSDF baseline's depth images and mesh, the table's
rows, and the command end to end on the simulator's tiny sequence, as a user runs it."""

from __future__ import annotations

import copy
import dataclasses
import shutil
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import run_cli
from tests.test_compare import parse_markdown_table

LABELS = ["nfslam", "nfslam (GT)", "TSDF (GT)", "TSDF (KISS-ICP)"]
QUALITY = ["Acc [cm]", "Comp [cm]", "C-L1 [cm]", "C-L2 [cm]", "F [%]"]


def box_scan(half: np.ndarray, beams: int = 64, columns: int = 512) -> np.ndarray:
    """A noiseless 64-beam scan (elevations +2° to -24.9°, as the simulator's) from the centre of a closed box
    with half extents `half`."""
    elevation = np.deg2rad(np.linspace(2.0, -24.9, beams))
    azimuth = np.linspace(-np.pi, np.pi, columns, endpoint=False)
    e, a = np.meshgrid(elevation, azimuth, indexing="ij")
    rays = np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], axis=-1).reshape(-1, 3)
    with np.errstate(divide="ignore"):
        t = np.min(np.abs(half / rays), axis=1)  # the nearest wall along each ray
    return rays * t[:, None]


def test_depth_images_interpolate_the_scan_between_beams() -> None:
    from nfslam.baselines.settings import TsdfSettings
    from nfslam.baselines.tsdf import TsdfFusion, face_rays

    half = np.array([6.0, 4.0, 2.0])
    fusion = TsdfFusion(TsdfSettings())
    depth = fusion.depth_images(box_scan(half))
    height, width = depth.shape[1:]
    directions = face_rays(fusion.rotations, fusion.intrinsic, (height, width))[..., 3:]
    elevation = np.rad2deg(np.arcsin(directions[..., 2] / np.linalg.norm(directions, axis=-1)))
    # every pixel between the beams' elevations has a depth, interpolated between beams 0.43° apart, with
    # 0.2° pixels; none outside them (measured: all inside, none outside)
    inside, outside = (elevation < 1.8) & (elevation > -24.7), (elevation > 2.2) | (elevation < -25.1)
    assert (depth[inside] > 0).mean() > 0.999 and not (depth[outside] > 0).any()
    # back-projected, each pixel lies on a wall (the rays' camera z is 1: hit = direction × depth); off it
    # only where a triangle spans two walls at the box's edges (measured: median 0, 99th percentile 5 mm,
    # largest 2.5 cm)
    hits = directions[depth > 0] * depth[depth > 0][:, None]
    off = np.min(np.abs(np.abs(hits) - half), axis=1)
    assert np.median(off) < 1e-4 and np.percentile(off, 99) < 0.01 and off.max() < 0.05, np.percentile(off, [50, 99])


@pytest.fixture(scope="module")
def tsdf_run(sim_tiny: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """TSDF fusion of the tiny sequence's first 8 scans at their ground-truth poses."""
    from nfslam.baselines import load_baseline_settings
    from nfslam.baselines.tsdf import run_tsdf
    from nfslam.datasets import open_sequence

    sequence = open_sequence("kitti", sim_tiny, "00")
    run_dir = tmp_path_factory.mktemp("tsdf") / "sim-tiny-00-tsdf-gt"
    settings = load_baseline_settings().tsdf
    return run_tsdf(sequence, run_dir, settings, sequence.gt_poses[:8], (0, 8), {"name": "gt"})


def test_tsdf_at_ground_truth_poses_is_a_run_with_a_close_mesh(tsdf_run: Path, sim_tiny: Path) -> None:
    from nfslam.evaluation.mesh_metrics import MeshEvalOptions, evaluate_mesh
    from nfslam.results import Run

    run = Run.load(tsdf_run)
    assert run.info["status"] == "complete" and run.method == "tsdf" and run.info["tag"] == "gt"
    assert run.info["config"]["settings"]["voxel_size"] == 0.1 and run.info["config"]["poses"] == {"name": "gt"}
    assert len(run.poses) == 8 and (run.timings["map_ms"] > 0).all() and (run.timings["map_mib"] > 0).all()
    gt = sim_tiny / "sequences" / "00" / "gt_mesh.ply"
    result = evaluate_mesh(tsdf_run / "mesh.ply", gt, MeshEvalOptions(sample_points=300_000))
    print(f"TSDF (GT): acc {result.accuracy:.4f} comp {result.completeness:.4f} C-L1 {result.chamfer_l1:.4f}", end=" ")
    print(f"P {result.precision:.1f} ignored {result.ignored_percent:.1f} %")
    # Measured against the whole 40-scan route's ground truth (completeness is mostly what 8 scans cannot see),
    # with 300,000 ground-truth samples (8 cm apart, which adds to every distance): accuracy 0.063 m,
    # completeness 0.80 m, Chamfer-L1 0.431 m, precision 86.5 %, 5.8 % of the mesh ignored; bounds with margin.
    assert result.chamfer_l1 < 0.5 and result.accuracy < 0.08 and result.precision > 80, result.as_dict()


def test_a_run_is_reused_only_with_its_poses_and_settings(tsdf_run: Path, sim_tiny: Path) -> None:
    from nfslam.baselines.settings import TsdfSettings
    from nfslam.datasets import open_sequence
    from nfslam.mapping_table import has_mesh_run
    from nfslam.results import Run, to_plain

    sequence = open_sequence("kitti", sim_tiny, "00")
    config = Run.load(tsdf_run).info["config"]
    assert has_mesh_run(tsdf_run, sequence, (0, 8), config, gt=True)
    assert not has_mesh_run(tsdf_run, sequence, (0, 7), config, gt=True)  # other frames
    coarser = {**config, "settings": to_plain(dataclasses.replace(TsdfSettings(), voxel_size=0.2))}
    assert not has_mesh_run(tsdf_run, sequence, (0, 8), coarser, gt=True)
    shifted = copy.copy(sequence)
    shifted.gt_poses = np.array(sequence.gt_poses)
    shifted.gt_poses[:, :3, 3] += 0.1
    assert not has_mesh_run(tsdf_run, shifted, (0, 8), config, gt=True)  # made with other poses than these


def test_compare_mapping_prints_the_four_rows(sim_tiny: Path, tmp_path: Path) -> None:
    from nfslam.datasets import open_sequence
    from nfslam.mapping_table import MappingRequest, mapping_runs

    out = tmp_path / "results"
    args = ["compare", "--mapping", "--root", sim_tiny, "--frames", "0:4", "-c", "tiny", "-o", out]
    result = run_cli(*args, "--sample-density", "200", "--markdown")
    assert result.returncode == 0, result.stderr
    rows = {r["Method"]: r for r in parse_markdown_table(result.stdout)}
    assert list(rows) == LABELS, result.stdout
    value = lambda text: float(text.strip("*"))  # noqa: E731
    for column in [*QUALITY, "time [s]", "memory [MiB]"]:
        assert all(value(r[column]) > 0 for r in rows.values()), column
        assert any(r[column].startswith("**") for r in rows.values()), f"no best value in bold: {column}"
    c_l1 = {m: value(r["C-L1 [cm]"]) for m, r in rows.items()}
    print(c_l1)
    # 4 scans against the 40-scan route's ground truth at 200 samples per m² (completeness is mostly what
    # 4 scans cannot see); measured C-L1 (cm): nfslam 44.2, nfslam (GT) 42.4, TSDF (GT) 54.9, TSDF (KISS-ICP) 56.2
    assert all(v < 70 for v in c_l1.values()), c_l1
    assert rows[min(c_l1, key=c_l1.get)]["C-L1 [cm]"].startswith("**")
    for name in ("nfslam", "nfslam-map", "tsdf-gt", "tsdf-kiss-icp", "kiss-icp"):
        assert (out / f"sim-tiny-00-{name}" / "run.yaml").is_file(), name
    assert all((out / f"sim-tiny-00-{n}" / "metrics.json").is_file() for n in ("nfslam", "tsdf-gt"))
    assert "mesh extraction not counted" in result.stderr

    # a second table reuses every run (the same call in-process, without printing)
    sequence = open_sequence("kitti", sim_tiny, "00")
    again = mapping_runs((sequence, (0, 4)), MappingRequest(out, config="tiny"))
    assert not again.ran and len(again.reused) == 5 and list(again.runs) == LABELS, again


def test_compare_mapping_without_a_reference_map_leaves_quality_empty(kitti_tiny: Path, tmp_path: Path) -> None:
    from nfslam.baselines.settings import TsdfSettings
    from nfslam.baselines.tsdf import run_tsdf
    from nfslam.datasets import open_sequence
    from nfslam.evaluation.mesh_metrics import MeshEvalOptions
    from nfslam.evaluation.tables import to_markdown
    from nfslam.mapping_table import MappingRuns, mapping_table

    sequence = open_sequence("kitti", kitti_tiny, "00", pose_source="semantickitti")
    run_dir = run_tsdf(sequence, tmp_path / "tsdf", TsdfSettings(), sequence.gt_poses[:2], (0, 2), {"name": "gt"})
    notes: list[str] = []
    runs = MappingRuns(runs={"TSDF (GT)": run_dir})
    rows, columns = mapping_table(runs, sequence, MeshEvalOptions(), note=notes.append)
    assert [r["method"] for r in rows] == LABELS
    tsdf = rows[2]
    assert all(tsdf[k] is None for k in ("acc_cm", "comp_cm", "cl1_cm", "cl2_cm", "fscore_percent"))
    assert tsdf["time_s"] > 0 and tsdf["memory_mib"] > 0
    assert any("kitti-00 has no ground-truth map" in n and "--gt-map" in n for n in notes), notes
    table = parse_markdown_table(to_markdown(rows, columns))
    assert table[2]["C-L1 [cm]"] == "–" and table[0]["time [s]"] == "–"


def test_compare_mapping_bad_input_is_one_line(sim_tiny: Path, tmp_path: Path) -> None:
    drive = tmp_path / "drive"  # scans without a pose file: no ground truth to map with
    drive.mkdir()
    for scan in sorted((sim_tiny / "sequences" / "00" / "velodyne").glob("*.bin"))[:2]:
        shutil.copy(scan, drive / scan.name)
    out = tmp_path / "results"
    cases = [
        (("--dataset", "folder", "--root", drive), f"{drive}: --mapping: sequence folder-drive has no ground-truth"),
        (("--root", sim_tiny, "--seq", "00,00"), "--mapping compares on one sequence, 2 were given"),
        (("--root", sim_tiny, "--gt-map", tmp_path / "none.ply"), "none.ply: --gt-map: not a file"),
    ]
    for options, problem in cases:
        result = run_cli("compare", "--mapping", *options, "-o", out)
        assert result.returncode == 2, result.stderr
        assert len(result.stderr.strip().splitlines()) == 1 and problem in result.stderr, result.stderr
    assert not out.exists()


def test_shipped_tsdf_settings_are_the_defaults() -> None:
    """configs/baselines.yaml's tsdf section and `TsdfSettings` agree, so a missing file changes nothing."""
    from nfslam.baselines import load_baseline_settings
    from nfslam.baselines.settings import TsdfSettings

    assert load_baseline_settings().tsdf == TsdfSettings()
