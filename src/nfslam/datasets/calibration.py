"""KITTI-style `calib.txt` files: `KEY: v1 v2 ...` lines, `Tr` mapping the LiDAR to the pose file's frame."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from nfslam.errors import InputError


def read_calib(path: Path) -> dict[str, np.ndarray]:
    try:
        text = path.read_text()
    except OSError as exc:
        raise InputError(path, f"cannot read calibration: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise InputError(path, "calibration is not a text file") from None
    calib: dict[str, np.ndarray] = {}
    for n, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        key, sep, values = line.partition(":")
        if not sep:
            raise InputError(path, f"line {n} is not 'KEY: values'")
        if key.strip() == "calib_time":
            continue
        try:
            calib[key.strip()] = np.array([float(v) for v in values.split()], dtype=np.float64)
        except ValueError:
            raise InputError(path, f"line {n} ('{key.strip()}') holds a value that is not a number") from None
    return calib


def lidar_to_pose_frame(path: Path, key: str = "Tr") -> np.ndarray:
    """The 4×4 `Tr` of a calib file (velodyne → left camera for KITTI)."""
    calib = read_calib(path)
    if key not in calib:
        raise InputError(path, f"has no '{key}' entry")
    if calib[key].size != 12:
        raise InputError(path, f"'{key}' has {calib[key].size} values, expected 12 (a 3×4 matrix)")
    T = np.eye(4)
    T[:3, :4] = calib[key].reshape(3, 4)
    if not np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-3):
        raise InputError(path, f"'{key}' is not a rigid transform (its rotation is not orthonormal)")
    return T
