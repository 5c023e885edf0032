"""The one shape every dataset takes: a `Sequence` of `Frame`s with optional ground truth.

Loaders convert everything to the LiDAR frame once, here in the dataset layer, so that nothing
downstream (tracking, mapping, evaluation) ever needs to know about camera frames or file formats.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from nfslam.errors import InputError


@dataclass
class Frame:
    """One LiDAR scan in its own sensor frame."""

    index: int
    points: np.ndarray  # (N, 3) float32, LiDAR frame
    time: float  # frame timestamp in seconds
    intensity: np.ndarray | None = None  # (N,) float32
    timestamps: np.ndarray | None = None  # (N,) float64 per-point sweep time normalised to [0, 1]
    labels: np.ndarray | None = None  # (N,) uint32 SemanticKITTI raw labels (semantic id in low 16 bits)
    path: Path | None = None


@dataclass
class Sequence:
    """A sequence of scans; subclasses implement `_read(i)` and fill the fields in `__init__`.

    `gt_poses` are `T_world_lidar` with the first frame at identity. `T_gt_lidar` maps the LiDAR frame
    to the frame of the ground-truth pose file (KITTI's left camera: `Tr`), and `gt_origin` is the first
    ground-truth pose in the LiDAR frame before re-basing; together they let writers produce pose files
    in the same frame as the dataset's own ground truth, which is what `evo_ape kitti` expects.

    `strided(start, stop, step)` gives a `StridedSequence` view of every step-th scan; a view's
    `gt_poses` are the parent's rows, not re-based (its first frame need not be at identity).
    """

    dataset: str
    root: Path
    sequence: str
    scan_files: list[Path]
    times: np.ndarray
    gt_poses: np.ndarray | None = None
    gt_pose_file: Path | None = None
    T_gt_lidar: np.ndarray = field(default_factory=lambda: np.eye(4))
    gt_origin: np.ndarray = field(default_factory=lambda: np.eye(4))
    gt_map: Path | None = None
    label_files: list[Path] | None = None
    options: dict = field(default_factory=dict)

    @property
    def name(self) -> str:
        return f"{self.dataset}-{self.sequence}" if self.sequence else self.dataset

    def __len__(self) -> int:
        return len(self.scan_files)

    def __getitem__(self, i: int) -> Frame:
        if not -len(self) <= i < len(self):
            raise IndexError(f"frame {i} out of range for {len(self)} frames")
        i = i % len(self)
        frame = self._read(i)
        frame.path = self.scan_files[i]
        return frame

    def __iter__(self):
        for i in range(len(self)):
            yield self[i]

    def _read(self, i: int) -> Frame:  # pragma: no cover - abstract
        raise NotImplementedError

    @property
    def has_labels(self) -> bool:
        return bool(self.label_files)

    @property
    def rows(self) -> range:
        """The scan numbers (rows of the ground-truth file) of this sequence's frames, in order."""
        return range(len(self))

    def strided(self, start: int, stop: int, step: int) -> StridedSequence:
        """A view of scans `start, start+step, ...` (below `stop`), indexed 0..n-1 as consecutive scans."""
        return StridedSequence(self, range(start, stop, step))

    def path_length(self) -> float | None:
        """Ground-truth path length in metres (sum of consecutive position steps)."""
        if self.gt_poses is None:
            return None
        steps = np.diff(self.gt_poses[:, :3, 3], axis=0)
        return float(np.linalg.norm(steps, axis=1).sum())

    def to_gt_file_frame(self, poses: np.ndarray) -> np.ndarray:
        """Map `T_world_lidar` poses into the frame the dataset's ground-truth file uses."""
        T = self.T_gt_lidar @ self.gt_origin
        return T @ poses @ np.linalg.inv(self.T_gt_lidar)

    def from_gt_file_frame(self, poses: np.ndarray) -> np.ndarray:
        """Inverse of `to_gt_file_frame`: poses from the ground-truth file's frame to `T_world_lidar`."""
        T = np.linalg.inv(self.T_gt_lidar @ self.gt_origin)
        return T @ poses @ self.T_gt_lidar


class StridedSequence(Sequence):
    """Every step-th scan of a parent sequence, seen as consecutive scans: real data with fast motion.

    The view is indexed 0..n-1 like any sequence (the frame loop and `RunWriter` stay contiguous), while
    what identifies a scan is the parent's: `Frame.index`, `Frame.path` and `Frame.time` are the original
    scan's, so time differences show the real gaps. `gt_poses` are the parent's rows and `T_gt_lidar` /
    `gt_origin` the parent's, so poses written through `to_gt_file_frame` compare with the parent's
    ground-truth file row for row (`rows` says which). `options["frames"]` (`"a:b:step"`, normalised so
    that `b` is one past the last scan) is what `open_sequence(..., frames=...)` re-opens the view from,
    and the name (`kitti-00-every3`) keeps its run directories apart from contiguous runs'.
    """

    def __init__(self, parent: Sequence, rows: range) -> None:
        if isinstance(parent, StridedSequence):  # a view of a view is a view of the first parent
            parent, rows = parent.parent, parent.rows[rows.start : rows.stop : rows.step]
        if len(rows) == 0 or rows.step <= 0 or rows.start < 0 or rows[-1] >= len(parent):
            raise ValueError(f"{rows} selects no scan range of the sequence's {len(parent)}")
        picked = list(rows)
        super().__init__(
            dataset=parent.dataset,
            root=parent.root,
            sequence=parent.sequence,
            scan_files=[parent.scan_files[i] for i in picked],
            times=np.asarray(parent.times)[picked],
            gt_poses=None if parent.gt_poses is None else np.asarray(parent.gt_poses)[picked],
            gt_pose_file=parent.gt_pose_file,
            T_gt_lidar=parent.T_gt_lidar,
            gt_origin=parent.gt_origin,
            gt_map=parent.gt_map,
            label_files=None if parent.label_files is None else [parent.label_files[i] for i in picked],
            options={**parent.options, FRAMES_OPTION: range_text(rows)},
        )
        self.parent = parent
        self._rows = range(rows.start, rows[-1] + 1, rows.step)

    @property
    def name(self) -> str:
        return f"{self.parent.name}-every{self._rows.step}"

    @property
    def rows(self) -> range:
        return self._rows

    def _read(self, i: int) -> Frame:
        return self.parent[self._rows[i]]


FRAMES_OPTION = "frames"  # the option a strided view reports and `open_sequence` takes


def frame_range(text: str | None, n: int) -> range:
    """`a:b` or `a:b:step` (Python slice semantics, negative counts from the end) → the scans it selects
    in `n`; ValueError saying what is wrong, for the caller to name the option it came from."""
    if text is None or text.strip() in ("", ":", "::"):
        return range(n)
    texts = text.split(":")
    if len(texts) not in (2, 3):
        raise ValueError("is not a range a:b[:step] of frame numbers")
    if len(texts) == 3 and texts[2].strip() and _positive_int(texts[2]) is None:
        raise ValueError(f"has step '{texts[2].strip()}': the step must be a positive integer")
    try:
        parts = [int(p) if p.strip() else None for p in texts]
    except ValueError:
        raise ValueError("is not a range a:b[:step] of frame numbers") from None
    rows = range(*slice(*parts).indices(n))
    if len(rows) == 0:
        raise ValueError(f"selects no frame of the sequence's {n}")
    return rows


def _positive_int(text: str) -> int | None:
    try:
        value = int(text)
    except ValueError:
        return None
    return value if value > 0 else None


def range_text(rows: range) -> str:
    """`a:b:step` with `b` one past the last scan, so equal selections always read the same."""
    return f"{rows.start}:{rows[-1] + 1}:{rows.step}"


def span_text(rows: range) -> str:
    """`a:b` for contiguous scans, `a:b:step` for a strided view's, for messages and summaries."""
    text = f"{rows.start}:{rows[-1] + 1}"
    return text if rows.step == 1 else f"{text}:{rows.step}"


def recorded_rows(text: str) -> range:
    """The scans of a `range_text` string as a run.yaml records it (no sequence length needed)."""
    start, stop, step = (int(p) for p in text.split(":"))
    return range(start, stop, step)


def rebase(poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Poses relative to the first one, and the first one itself."""
    origin = poses[0].copy()
    return np.linalg.inv(origin) @ poses, origin


def lidar_poses_from_file_frame(poses: np.ndarray, T_gt_lidar: np.ndarray) -> np.ndarray:
    """`T_lidar = Tr⁻¹ · T_cam · Tr`: ground truth from the pose file's sensor frame to the LiDAR frame."""
    return np.linalg.inv(T_gt_lidar) @ poses @ T_gt_lidar


def check_pose_count(poses: np.ndarray, n_scans: int, pose_file: Path) -> None:
    if len(poses) != n_scans:
        raise InputError(pose_file, f"has {len(poses)} poses but the sequence has {n_scans} scans")


def check_labels(labels: np.ndarray, n_points: int, label_file: Path) -> None:
    if len(labels) != n_points:
        raise InputError(label_file, f"has {len(labels)} labels but the scan has {n_points} points")
