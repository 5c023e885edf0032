"""Semantic mapping (issue 7) end to end on real files: labels through the loader, the semantic head
beside an unchanged geometry, and the IoU of class-labelled meshes on the simulator and on real KITTI.

Nothing is mocked: scans, labels and ground truth are read from disk, runs go through the CLI.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import open3d as o3d
import torch
import yaml

from nfslam.datasets import open_sequence
from nfslam.datasets.scanfile import instance_id, semantic_id
from nfslam.field import NeuralField
from nfslam.mapping import Mapper
from nfslam.runconfig import MappingOptions, SemanticOptions
from nfslam.semantics import NUM_CLASSES, class_colors, class_names, to_train_ids
from nfslam.semantics.training import voxel_mode_labels
from tests.conftest import run_cli

BOUNDS = yaml.safe_load((Path(__file__).resolve().parents[1] / "eval" / "regression.yaml").read_text())["semantics"]


def _kitti_copy(src: Path, dst: Path, frames: int, labels: bool) -> Path:
    """A KITTI-layout copy of the first `frames` scans of kitti00_tiny (with or without labels/)."""
    seq_src, seq = src / "sequences" / "00", dst / "sequences" / "00"
    (seq / "velodyne").mkdir(parents=True)
    shutil.copy(seq_src / "calib.txt", seq / "calib.txt")
    lines = (seq_src / "poses.txt").read_text().splitlines()[:frames]
    (seq / "poses.txt").write_text("\n".join(lines) + "\n")
    (seq / "times.txt").write_text("".join(ln + "\n" for ln in (seq_src / "times.txt").read_text().split()[:frames]))
    (dst / "poses").mkdir()
    lines = (src / "poses" / "00.txt").read_text().splitlines()[:frames]
    (dst / "poses" / "00.txt").write_text("\n".join(lines) + "\n")
    for i in range(frames):
        shutil.copy(seq_src / "velodyne" / f"{i:06d}.bin", seq / "velodyne" / f"{i:06d}.bin")
    if labels:
        (seq / "labels").mkdir()
        for i in range(frames):
            shutil.copy(seq_src / "labels" / f"{i:06d}.label", seq / "labels" / f"{i:06d}.label")
    return dst


def test_labels_round_trip_through_the_loader(kitti_tiny: Path, tmp_path: Path) -> None:
    """Labels written as semantic | instance << 16 come back bit-exact, split correctly, and map to the
    training classes of the SemanticKITTI table (moving car → car, unknown id → unlabeled)."""
    root = _kitti_copy(kitti_tiny, tmp_path / "k", 1, labels=False)
    n = len(np.fromfile(root / "sequences/00/velodyne/000000.bin", dtype=np.float32)) // 4
    rng = np.random.default_rng(0)
    sem = rng.choice(np.array([0, 10, 40, 50, 70, 252, 999], dtype=np.uint32), n)
    inst = rng.integers(0, 1 << 16, n, dtype=np.uint32)
    (root / "sequences/00/labels").mkdir()
    (sem | inst << 16).astype("<u4").tofile(root / "sequences/00/labels/000000.label")
    frame = open_sequence("kitti", root, "00")[0]
    assert frame.labels is not None and frame.labels.dtype == np.uint32
    np.testing.assert_array_equal(semantic_id(frame.labels), sem)
    np.testing.assert_array_equal(instance_id(frame.labels), inst)
    names = class_names()
    train = to_train_ids(frame.labels)  # the instance bits must not change the class
    for raw, name in ((10, "car"), (40, "road"), (50, "building"), (70, "vegetation"), (252, "car")):
        assert {names[c] for c in np.unique(train[sem == raw])} == {name}
    assert set(np.unique(train[(sem == 0) | (sem == 999)])) == {0}


def test_voxel_mode_labels_majority_and_unlabeled_last() -> None:
    pts = torch.tensor([[0.01, 0, 0], [0.02, 0, 0], [0.03, 0, 0], [0.04, 0, 0], [1.01, 0, 0], [1.02, 0, 0]])
    labels = torch.tensor([9, 1, 1, 0, 0, 0])
    np.testing.assert_array_equal(voxel_mode_labels(pts, labels, 0.5).numpy(), [1, 0])
    labels = torch.tensor([0, 0, 0, 13, 0, 0])  # one labelled point beats three unlabeled ones
    np.testing.assert_array_equal(voxel_mode_labels(pts, labels, 0.5).numpy(), [13, 0])


def test_semantic_head_leaves_geometry_bit_identical(kitti_tiny: Path) -> None:
    """The same scans mapped with and without semantics: identical geometric features, MLPs and SDF;
    the semantic head meanwhile learns the scan's classes (most mapped points classified right)."""
    seq = open_sequence("kitti", kitti_tiny, "00")
    options = MappingOptions(iters=20, batch_size=2048, max_samples=30_000, voxel_size=0.4, target_voxel_size=0.2)
    options.reg_weights = [0.01]
    options.replay.enabled = False
    sem = SemanticOptions(enabled=True, loss="ce")
    fields = []
    for semantics in (None, sem):
        field = NeuralField(0.4, levels=2, **(semantics.field_kwargs() if semantics else {}))
        mapper = Mapper(field, options, semantics=semantics)
        for i in range(2):
            frame = seq[i]
            r = np.linalg.norm(frame.points, axis=1)
            keep = (r > 2) & (r < 30)
            mapper.update(frame.points[keep], seq.gt_poses[i], to_train_ids(frame.labels)[keep])
        fields.append(field)
    plain, labelled = fields
    for a, b in zip(plain.features, labelled.features, strict=True):
        assert torch.equal(a, b)
    for (ka, a), (kb, b) in zip(
        plain.decoders.state_dict().items(), labelled.decoders.state_dict().items(), strict=True
    ):
        assert ka == kb and torch.equal(a, b)
    frame = seq[1]
    pts = torch.from_numpy(frame.points[::50].astype(np.float64) @ seq.gt_poses[1][:3, :3].T + seq.gt_poses[1][:3, 3])
    assert torch.equal(plain.sdf(pts.float())[0], labelled.sdf(pts.float())[0])
    truth = torch.from_numpy(to_train_ids(frame.labels)[::50])
    inside = labelled.contains(pts.float()) & (truth > 0)
    accuracy = (labelled.classify(pts.float())[inside] == truth[inside]).float().mean().item()
    print(f"\nsemantic head after 2 frames: {accuracy:.1%} of {int(inside.sum())} mapped points right")
    assert accuracy > 0.8, f"semantic head classifies only {accuracy:.0%} of the mapped points right"
    assert labelled.semantic_memory_bytes() > 0 and plain.semantic_memory_bytes() == 0


def _semantic_run(root: Path, out: Path, frames: str, *extra: str) -> Path:
    proc = run_cli("run", "--root", root, "--seq", "00", "--poses", "gt", "--frames", frames, "--semantics",
                   "--mesh", "-o", out, "--tag", "sem", *extra)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    (run_dir,) = [p for p in out.iterdir() if p.is_dir()]
    return run_dir


def _check_labelled_mesh(run_dir: Path) -> np.ndarray:
    """mesh.ply is coloured by the classes in mesh_labels.npy (SemanticKITTI colours); returns them."""
    mesh = o3d.io.read_triangle_mesh(str(run_dir / "mesh.ply"))
    labels = np.load(run_dir / "mesh_labels.npy")
    assert len(labels) == len(mesh.vertices) > 1000
    assert labels.min() >= 1 and labels.max() < NUM_CLASSES
    np.testing.assert_allclose(np.asarray(mesh.vertex_colors), class_colors()[labels], atol=1 / 255)
    return labels


def test_sim_tiny_semantic_mesh_iou_over_bound(sim_tiny: Path, tmp_path: Path) -> None:
    bound = BOUNDS["sim_tiny"]
    run_dir = _semantic_run(sim_tiny, tmp_path, bound["frames"], "--config", "tiny")
    labels = _check_labelled_mesh(run_dir)
    names = class_names()
    assert {"road", "building", "car"} <= {names[c] for c in np.unique(labels)}
    proc = run_cli("eval-mesh", run_dir, "--semantics", "--sample-density", "200")
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "Semantic IoU" in proc.stdout and "mean IoU" in proc.stdout
    result = json.loads((run_dir / "metrics.json").read_text())
    sem, mesh = result["semantics"], result["mesh"]
    assert sem["gt_source"].endswith("gt_cloud.label")  # the simulator's exact labelled ground truth
    assert {"road", "building"} <= set(sem["iou"])
    print(f"\nsim tiny {bound['frames']}: mean IoU {sem['mean_iou']:.1f} %, per class {sem['iou']}")
    assert sem["mean_iou"] > bound["mean_iou_min"], f"mean IoU {sem['mean_iou']:.1f} % under the bound"
    assert mesh["chamfer_l1"] < 1.0  # the geometric metrics are reported alongside


def test_kitti_tiny_semantic_run_reports_iou(kitti_tiny: Path, tmp_path: Path) -> None:
    bound = BOUNDS["kitti_tiny"]
    run_dir = _semantic_run(kitti_tiny, tmp_path / "runs", bound["frames"], "--dataset", "kitti")
    _check_labelled_mesh(run_dir)
    proc = run_cli("eval-mesh", run_dir, "--semantics", "--sample-density", "100")
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads((run_dir / "metrics.json").read_text())
    sem = result["semantics"]
    assert "labelled scans" in sem["gt_source"] and (run_dir / "gt_scans.ply").is_file()
    assert {"road", "building", "vegetation", "car"} <= set(sem["iou"])
    assert sem["coverage"] > 50.0
    print(f"\nkitti tiny {bound['frames']}: mean IoU {sem['mean_iou']:.1f} %, per class {sem['iou']}")
    assert sem["mean_iou"] > bound["mean_iou_min"], f"mean IoU {sem['mean_iou']:.1f} % under the bound"
    assert np.isfinite(result["mesh"]["accuracy"])


def test_semantics_without_labels_is_one_line_exit_2(kitti_tiny: Path, tmp_path: Path) -> None:
    root = _kitti_copy(kitti_tiny, tmp_path / "nolabels", 2, labels=False)
    proc = run_cli("run", "--root", root, "--seq", "00", "--poses", "gt", "--semantics", "-o", tmp_path / "r")
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "has no labels" in lines[0] and str(root) in lines[0], proc.stderr
