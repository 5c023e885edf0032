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
