"""`nfslam run --poses gt|FILE` end to end on the simulator's `tiny` sequence, as a user runs it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from nfslam.errors import InputError
from nfslam.runconfig import load_run_config
from tests.conftest import run_cli

FRAMES = 8
# The tiny preset (finest level 0.2 m, 20 iterations) against the simulator's ground-truth mesh of these 8
# frames, measured on this machine: accuracy 0.051-0.067 m, Chamfer-L1 0.09-0.10 m (completeness is
# limited by the 30 m range crop); bounds set with margin.
CHAMFER_BOUND = 0.15
ACCURACY_BOUND = 0.10


@pytest.fixture(scope="module")
def sim(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("sim") / "tiny"
    done = run_cli("simulate", out, "--preset", "tiny", "--frames", FRAMES)
    assert done.returncode == 0, done.stderr
    return out


@pytest.fixture(scope="module")
def run_dir(sim: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    results = tmp_path_factory.mktemp("results")
    done = run_cli(
        "run", "--dataset", "kitti", "--root", sim, "--seq", "00", "--poses", "gt", "--config", "tiny",
        "--mesh", "--output", results,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "mapping" in done.stderr  # the progress bar goes to stderr
    runs = list(results.iterdir())
    assert len(runs) == 1 and runs[0].name == "sim-tiny-00-nfslam-map"
    return runs[0]


def test_run_writes_a_complete_run_directory(run_dir: Path) -> None:
    from nfslam.results import Run

    run = Run.load(run_dir)
    assert run.info["status"] == "complete" and run.method == "nfslam-map"
    assert run.info["config"]["field"]["resolution"] > 0 and run.info["config"]["device"] == "cpu"
    assert len(run.poses) == FRAMES and len(run.timings["map_ms"]) == FRAMES
    assert (run.timings["map_ms"] > 0).all() and set(run.timings["flags"]) == {"given_pose"}
    assert (run_dir / "mesh.ply").is_file()


def test_mesh_matches_the_ground_truth(run_dir: Path, sim: Path) -> None:
    from nfslam.evaluation.mesh_metrics import MeshEvalOptions, evaluate_mesh

    result = evaluate_mesh(
        run_dir / "mesh.ply", sim / "sequences" / "00" / "gt_mesh.ply", MeshEvalOptions(sample_points=300_000)
    )
    print(f"tiny: acc {result.accuracy:.4f} comp {result.completeness:.4f} C-L1 {result.chamfer_l1:.4f}")
    assert result.chamfer_l1 < CHAMFER_BOUND, result.chamfer_l1
    assert result.accuracy < ACCURACY_BOUND, result.accuracy


def test_poses_from_a_file_round_trip(run_dir: Path, sim: Path, tmp_path: Path) -> None:
    done = run_cli(
        "run", "--root", sim, "--poses", run_dir / "poses_kitti.txt", "--config", "tiny", "--frames", "0:3",
        "--no-mesh", "--output", tmp_path, "--tag", "file",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    again = np.loadtxt(tmp_path / "sim-tiny-00-nfslam-map-file" / "poses_kitti.txt")
    assert np.allclose(again, np.loadtxt(run_dir / "poses_kitti.txt")[:3], atol=1e-6)
    info = yaml.safe_load((tmp_path / "sim-tiny-00-nfslam-map-file" / "run.yaml").read_text())
    assert info["frames"] == [0, 3] and not (tmp_path / "sim-tiny-00-nfslam-map-file" / "mesh.ply").exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--poses", "missing.txt"), "pose file does not exist"),
        (("--poses", "gt", "--frames", "5:2"), "selects no frame"),
        (("--poses", "gt", "--config", "nosuchpreset"), "no preset named"),
        (("--poses", "gt", "--device", "tpu"), "device"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(sim: Path, tmp_path: Path, args: tuple, message: str) -> None:
    done = run_cli("run", "--root", sim, "--output", tmp_path, *args, cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    assert message in done.stderr and "Traceback" not in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1
    assert not any(tmp_path.glob("sim-*"))  # nothing half-written


def test_a_negative_mesh_growth_is_refused_naming_the_config(sim: Path, tmp_path: Path) -> None:
    bad = tmp_path / "grow.yaml"
    bad.write_text("base: tiny\nmesh: {grow: -1}\n")
    done = run_cli("run", "--root", sim, "--poses", "gt", "--config", bad, "--output", tmp_path, cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    assert "grow.yaml" in done.stderr and "mesh.grow must be >= 0" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1 and not any(tmp_path.glob("sim-*"))


@pytest.mark.parametrize(
    ("mesh", "message"),
    [
        ({"grow_along": "sphere"}, "mesh.grow_along must be 'cube' or 'surface', not 'sphere'"),
        ({"plane_angle": 120.0}, "mesh.plane_angle within 0..90 degrees"),
        ({"plane_tolerance": -0.1}, "mesh.plane_tolerance must be >= 0"),
    ],
)
def test_bad_mesh_growth_options_are_refused(mesh: dict, message: str) -> None:
    with pytest.raises(InputError, match=message):
        load_run_config("synthetic-map", {"mesh": mesh})


def test_pose_file_with_the_wrong_count_is_refused(sim: Path, tmp_path: Path) -> None:
    bad = tmp_path / "short.txt"
    np.savetxt(bad, np.tile(np.eye(4)[:3].reshape(1, 12), (FRAMES - 1, 1)))
    done = run_cli("run", "--root", sim, "--poses", bad, "--output", tmp_path)
    assert done.returncode == 2
    assert f"has {FRAMES - 1} poses but the sequence has {FRAMES} scans" in done.stderr
