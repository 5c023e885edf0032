"""A recorded trajectory to drive instead of the street-grid route: a KITTI or TUM pose file.

The file's poses are the sensor's poses exactly (KITTI's camera-frame rows are taken to the LiDAR with
`T_lidar = Tr⁻¹ · T_cam · Tr`; TUM rows are taken as the sensor's already). Between poses (the columns of a
motion-distorted sweep) the pose is interpolated on the segment around the query time — rotation along the
geodesic, translation linearly — and extrapolated the same way past the file's ends.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from nfslam.datasets.calibration import lidar_to_pose_frame
from nfslam.datasets.posefile import read_poses
from nfslam.errors import InputError
from nfslam.simulate.config import SimConfig
from nfslam.simulate.writer import velodyne_to_camera


@dataclass(frozen=True)
class PoseTrack:
    """The whole file's sensor poses (T_world_lidar) and times, plus what the manifest records of it."""

    path: Path
    md5: str
    fmt: str  # "kitti" or "tum"
    poses: np.ndarray  # N×4×4
    times: np.ndarray  # N, seconds, strictly increasing
    period: float  # sweep duration (s): the frame period
    tr: np.ndarray  # Tr written to calib.txt (velodyne → the pose file's frame)
    calib_md5: str | None

    def __len__(self) -> int:
        return len(self.poses)

    @property
    def length(self) -> float:
        """Path length of the sensor over the whole file (m)."""
        return float(np.linalg.norm(np.diff(self.poses[:, :3, 3], axis=0), axis=1).sum())

    def cut(self, cfg: SimConfig) -> np.ndarray:
        """Indices of the poses the configuration drives: `first_frame` on, `frames` of them (or all)."""
        first, total = cfg.first_frame, len(self)
        n = total - first if cfg.frames is None else cfg.frames
        if n < 1 or first + n > total:
            raise InputError(self.path, f"has {total} poses; frames {first}:{first + max(n, 0)} lie outside it")
        return np.arange(first, first + n)

    def interpolate(self, t: np.ndarray) -> np.ndarray:
        """(N, 4, 4) poses at times `t`; exactly the file's pose at its own time."""
        t = np.atleast_1d(np.asarray(t, float))
        i = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self) - 2)
        w = (t - self.times[i]) / (self.times[i + 1] - self.times[i])
        a, b = self.poses[i], self.poses[i + 1]
        delta = Rotation.from_matrix(np.swapaxes(a[:, :3, :3], 1, 2) @ b[:, :3, :3]).as_rotvec()
        out = np.tile(np.eye(4), (len(t), 1, 1))
        out[:, :3, :3] = a[:, :3, :3] @ Rotation.from_rotvec(w[:, None] * delta).as_matrix()
        out[:, :3, 3] = a[:, :3, 3] + w[:, None] * (b[:, :3, 3] - a[:, :3, 3])
        return out

    def frame_index(self, t: np.ndarray) -> np.ndarray:
        """Fractional index into the file at times `t` (for interpolating per-frame draws)."""
        return np.interp(np.asarray(t, float), self.times, np.arange(len(self), dtype=float))

    def ground_points(self, sensor_height_m: float) -> np.ndarray:
        """(N, 3) where the road is under each pose: `sensor_height_m` below it along the pose's up axis."""
        return self.poses[:, :3, 3] - sensor_height_m * self.poses[:, :3, 2]


def _md5(path: Path) -> str:
    return hashlib.md5(path.read_bytes()).hexdigest()


def _check_rigid(path: Path, poses: np.ndarray) -> None:
    if len(poses) < 2:
        raise InputError(path, f"holds {len(poses)} pose(s): at least 2 are needed to drive along")
    rot = poses[:, :3, :3]
    err = np.abs(rot @ np.swapaxes(rot, 1, 2) - np.eye(3)).max(axis=(1, 2))
    bad = np.flatnonzero((err > 1e-3) | (np.linalg.det(rot) < 0.0))
    if len(bad):
        raise InputError(path, f"pose {bad[0]} is not a rigid transform (its rotation is not orthonormal)")


def load_track(cfg: SimConfig) -> PoseTrack:
    """Read and check `cfg.trajectory` (and `cfg.calib`); every problem is an `InputError` naming the file."""
    assert cfg.trajectory is not None
    path = Path(cfg.trajectory)
    poses, stamps = read_poses(path)
    _check_rigid(path, poses)
    if stamps is None:
        calib = None if cfg.calib is None else Path(cfg.calib)
        tr = velodyne_to_camera() if calib is None else lidar_to_pose_frame(calib)
        lidar = np.linalg.inv(tr)[None] @ poses @ tr[None]
        period = 1.0 / cfg.frame_rate_hz
        times = period * np.arange(len(poses))
        calib_md5 = None if calib is None else _md5(calib)
        fmt = "kitti"
    else:
        if cfg.calib is not None:
            problem = "a calibration applies to KITTI camera-frame files; TUM poses are taken as the sensor's"
            raise InputError(Path(cfg.calib), problem)
        steps = np.diff(stamps)
        if not np.all(steps > 0.0):
            k = int(np.flatnonzero(steps <= 0.0)[0])
            raise InputError(path, f"timestamps are not strictly increasing (row {k + 2})")
        lidar, times, period = poses, stamps, float(np.median(steps))
        tr, calib_md5, fmt = velodyne_to_camera(), None, "tum"
    travel = float(np.linalg.norm(np.diff(lidar[:, :2, 3], axis=0), axis=1).sum())
    if travel < 1.0:
        raise InputError(path, f"moves {travel:.2f} m over the ground: too little to build a street along (needs 1 m)")
    return PoseTrack(path, _md5(path), fmt, lidar, times, period, tr, calib_md5)
