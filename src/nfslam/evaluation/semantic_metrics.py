"""Semantic map quality: per-class and mean IoU of a class-labelled mesh against labelled ground truth.

Protocol:

1. predicted points are the mesh's vertices with the classes the run stored beside it (`mesh_labels.npy`,
   the semantic head's prediction at each vertex);
2. ground-truth points with SemanticKITTI labels, mapped to the 19 training classes (0 = unlabeled is
   ignored): the simulator's exact labelled cloud (`gt_cloud.ply` + `gt_cloud.label`, labels of the
   triangles the points were drawn on) when the dataset has one, otherwise the run's labelled scans
   aggregated with the ground-truth poses over the run's frames (range-cropped as the run cropped them)
   and voxel-down-sampled (`gt_voxel`, most frequent class per voxel), so dense near-range returns do not
   outweigh the rest;
3. nearest-neighbour transfer: every ground-truth point takes the class of its nearest predicted vertex
   (Open3D's KD-tree); points with no vertex within `max_distance` lie in unmapped space and are left out
   (their share is reported as `coverage`; completeness is the geometric metrics' business);
4. IoU_c = TP / (TP + FP + FN) over the transferred points, for each class with ground-truth points;
   the mean IoU averages those classes (a small scene holds few of the 19).

Frames: as for the geometric metrics, the mesh and the ground truth must be in the run's LiDAR world.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from nfslam.datasets.base import span_text
from nfslam.errors import InputError
from nfslam.semantics import NUM_CLASSES, class_names, to_train_ids

GT_CLOUD, GT_CLOUD_LABELS = "gt_cloud.ply", "gt_cloud.label"


@dataclass
class SemanticEvalOptions:
    max_distance: float = 0.5  # m; ground-truth points farther from every mesh vertex are unmapped
    gt_voxel: float = 0.1  # m; down-sampling of aggregated scans (not of the simulator's cloud)

    def check(self) -> None:
        if self.max_distance <= 0 or self.gt_voxel < 0:
            raise InputError(None, "semantic max distance must be > 0 and the ground-truth voxel >= 0")


@dataclass
class LabelledPoints:
    points: np.ndarray  # (N, 3) float64
    classes: np.ndarray  # (N,) int64 training classes 1..19
    source: str  # where they came from, for the table and metrics.json


@dataclass
class SemanticResult:
    """Per-class IoU (%) and counts; `as_dict` is metrics.json's "semantics" entry."""

    iou: dict[str, float]  # class name → IoU %, classes with ground-truth points only
    gt_points: dict[str, int]  # class name → transferred ground-truth points
    mean_iou: float
    accuracy: float  # % of transferred ground-truth points whose class is right
    coverage: float  # % of ground-truth points within max_distance of the mesh
    evaluated: int
    total: int
    gt_source: str
    options: SemanticEvalOptions
    notes: list[str] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        out = {k: getattr(self, k) for k in ("iou", "gt_points", "mean_iou", "accuracy", "coverage")}
        out.update(evaluated=self.evaluated, total=self.total, gt_source=self.gt_source)
        out["units"] = {"iou/mean_iou/accuracy/coverage": "%"}
        out["options"] = asdict(self.options)
        out["notes"] = list(self.notes)
        return out


def read_labelled_mesh(mesh_file: Path, labels_file: Path) -> LabelledPoints:
    """Vertices of `mesh_file` with the per-vertex classes in `labels_file` (same order)."""
    import open3d as o3d

    if not labels_file.is_file():
        raise InputError(labels_file, "no per-vertex classes: run nfslam run with --semantics --mesh")
    mesh = o3d.io.read_triangle_mesh(str(mesh_file))
    verts = np.asarray(mesh.vertices)
    try:
        labels = np.load(labels_file).astype(np.int64)
    except (OSError, ValueError) as exc:
        raise InputError(labels_file, f"cannot read: {str(exc).splitlines()[0]}") from None
    if labels.ndim != 1 or len(labels) != len(verts):
        raise InputError(labels_file, f"holds {labels.size} classes but {mesh_file.name} has {len(verts)} vertices")
    if len(verts) == 0:
        raise InputError(mesh_file, "mesh has no vertices")
    return LabelledPoints(verts, labels, str(mesh_file))


def simulator_ground_truth(seq_dir: Path) -> LabelledPoints | None:
    """The simulator's labelled ground-truth cloud, or None when the folder has none."""
    import open3d as o3d

    from nfslam.datasets.scanfile import read_labels

    cloud_file, label_file = seq_dir / GT_CLOUD, seq_dir / GT_CLOUD_LABELS
    if not (cloud_file.is_file() and label_file.is_file()):
        return None
    points = np.asarray(o3d.io.read_point_cloud(str(cloud_file)).points)
    raw = read_labels(label_file)
    if len(raw) != len(points):
        raise InputError(label_file, f"has {len(raw)} labels but {cloud_file.name} has {len(points)} points")
    classes = to_train_ids(raw)
    keep = classes > 0
    return LabelledPoints(points[keep], classes[keep], str(label_file))


def aggregated_ground_truth(
    sequence: Any, frames: range, min_range: float, max_range: float, voxel: float
) -> LabelledPoints:
    """The labelled scans of `frames`, moved to the world with the ground-truth poses (the sequence's
    LiDAR world), range-cropped and voxel-down-sampled with the most frequent class per voxel."""
    import torch

    from nfslam.geometry import range_mask, voxel_downsample
    from nfslam.semantics.training import voxel_mode_labels

    if not sequence.has_labels:
        raise InputError(Path(sequence.root), f"sequence {sequence.name} has no labels (labels/*.label)")
    if sequence.gt_poses is None:
        raise InputError(Path(sequence.root), f"sequence {sequence.name} has no ground-truth poses to place labels")
    clouds, classes = [], []
    for i in frames:  # one array operation per scan
        frame = sequence[i]
        keep = range_mask(frame.points, min_range, max_range)
        pose = np.asarray(sequence.gt_poses[i], dtype=np.float64)
        clouds.append(frame.points[keep].astype(np.float64) @ pose[:3, :3].T + pose[:3, 3])
        classes.append(to_train_ids(frame.labels)[keep])
    points = torch.from_numpy(np.concatenate(clouds))
    labels = torch.from_numpy(np.concatenate(classes))
    if voxel > 0:
        labels = voxel_mode_labels(points, labels, voxel)
        points = voxel_downsample(points, voxel)
    pts, cls = points.numpy(), labels.numpy().astype(np.int64)
    keep = cls > 0
    scans = span_text(sequence.rows[frames.start : frames.stop])  # a strided view's: the parent's scans
    source = f"{len(frames)} labelled scans ({scans}) with ground-truth poses, {voxel} m voxels"
    return LabelledPoints(pts[keep], cls[keep], source)


def run_ground_truth(run: Any, options: SemanticEvalOptions) -> LabelledPoints:
    """Labelled ground truth for a run directory (`nfslam.results.Run`): the simulator's cloud if the
    dataset has one, else its scans over the run's frames."""
    sequence = run.sequence()
    if sequence.gt_map is not None:
        sim = simulator_ground_truth(Path(sequence.gt_map).parent)
        if sim is not None:
            return sim
    start, stop = run.frames
    stop = min(stop, start + len(run.poses))
    pre = (run.info.get("config") or {}).get("preprocess") or {}
    return aggregated_ground_truth(
        sequence,
        range(start, stop),
        float(pre.get("min_range", 0.0)),
        float(pre.get("max_range", 1e9)),
        options.gt_voxel,
    )


def semantic_iou(
    pred: LabelledPoints, gt: LabelledPoints, options: SemanticEvalOptions | None = None
) -> SemanticResult:
    """Steps 3–4 of the protocol on loaded points."""
    from nfslam.geometry.nearest import nearest_neighbours

    o = options or SemanticEvalOptions()
    if len(gt.points) == 0:
        raise InputError(Path(gt.source), "ground truth holds no labelled point")
    idx, dist = nearest_neighbours(pred.points, gt.points)
    near = dist <= o.max_distance
    truth, guess = gt.classes[near], pred.classes[idx[near]]
    confusion = np.bincount(truth * NUM_CLASSES + guess, minlength=NUM_CLASSES**2).reshape(NUM_CLASSES, NUM_CLASSES)
    tp = np.diag(confusion).astype(np.float64)
    fn = confusion.sum(axis=1) - tp
    fp = confusion.sum(axis=0) - tp
    names = class_names()
    present = [c for c in range(1, NUM_CLASSES) if confusion[c].sum() > 0]
    iou = {names[c]: float(100.0 * tp[c] / (tp[c] + fp[c] + fn[c])) for c in present}
    counts = {names[c]: int(confusion[c].sum()) for c in present}
    notes = []
    if not present:
        notes.append(f"no ground-truth point lies within {o.max_distance} m of the mesh")
    return SemanticResult(
        iou=iou,
        gt_points=counts,
        mean_iou=float(np.mean(list(iou.values()))) if iou else float("nan"),
        accuracy=float(100.0 * tp.sum() / max(int(near.sum()), 1)),
        coverage=float(100.0 * near.mean()),
        evaluated=int(near.sum()),
        total=len(gt.points),
        gt_source=gt.source,
        options=o,
        notes=notes,
    )


def semantic_rows(result: SemanticResult) -> list[dict[str, Any]]:
    """Table rows: one per class with ground truth, then the mean."""
    rows = [{"class": c, "gt_points": result.gt_points[c], "iou": v} for c, v in result.iou.items()]
    rows.append({"class": "mean", "gt_points": result.evaluated, "iou": result.mean_iou})
    return rows
