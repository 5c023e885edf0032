"""Pose files in KITTI (3×4 rows) and TUM (t x y z qx qy qz qw) format, read and written through evo.

evo's `file_interface` is the reference reader of both formats; wrapping it here keeps the one-line error
contract (file + problem) and hands the rest of nfslam plain (N, 4, 4) float64 arrays.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from nfslam.errors import InputError

FORMATS = ("auto", "kitti", "tum")


def detect_format(path: Path) -> str:
    """'kitti' for 12 numbers per row, 'tum' for 8, by the first data row."""
    try:
        with open(path) as f:
            for line in f:
                if line.strip() and not line.startswith("#"):
                    n = len(line.split())
                    if n == 12:
                        return "kitti"
                    if n == 8:
                        return "tum"
                    raise InputError(path, f"rows have {n} values: neither KITTI (12) nor TUM (8) format")
    except OSError as exc:
        raise InputError(path, f"cannot read pose file: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise InputError(path, "pose file is not a text file") from None
    raise InputError(path, "pose file is empty")


def read_poses(path: Path, fmt: str = "auto") -> tuple[np.ndarray, np.ndarray | None]:
    """(N, 4, 4) poses and their timestamps (TUM) or None (KITTI)."""
    from evo.tools import file_interface

    path = Path(path)
    if not path.is_file():
        raise InputError(path, "pose file does not exist")
    if fmt not in FORMATS:
        raise InputError(path, f"unknown pose format '{fmt}' (use one of {', '.join(FORMATS)})")
    detected = detect_format(path)
    if fmt != "auto" and fmt != detected:
        raise InputError(path, f"expected {fmt.upper()} format but the rows look like {detected.upper()}")
    try:
        if detected == "kitti":
            traj = file_interface.read_kitti_poses_file(str(path))
            stamps = None
        else:
            traj = file_interface.read_tum_trajectory_file(str(path))
            stamps = np.asarray(traj.timestamps, dtype=np.float64)
    except (file_interface.FileInterfaceException, ValueError) as exc:
        raise InputError(path, str(exc).splitlines()[0]) from None
    poses = np.asarray(traj.poses_se3, dtype=np.float64)
    if not np.isfinite(poses).all():
        raise InputError(path, "holds NaN or infinite values")
    return poses, stamps


def write_kitti(path: Path, poses: np.ndarray) -> None:
    from evo.core.trajectory import PosePath3D
    from evo.tools import file_interface

    file_interface.write_kitti_poses_file(str(path), PosePath3D(poses_se3=list(poses)))


def write_tum(path: Path, stamps: np.ndarray, poses: np.ndarray) -> None:
    from evo.core.trajectory import PoseTrajectory3D
    from evo.tools import file_interface

    traj = PoseTrajectory3D(poses_se3=list(poses), timestamps=np.asarray(stamps, dtype=np.float64))
    file_interface.write_tum_trajectory_file(str(path), traj)
