"""Reading single scans (.bin, .ply, .pcd) with the checks that turn broken files into clear errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from nfslam.errors import InputError

SCAN_SUFFIXES = (".bin", ".ply", ".pcd")


def read_scan(path: Path) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Points (N×3 float32), intensity (N,) or None, per-point time (N,) or None."""
    suffix = path.suffix.lower()
    if suffix == ".bin":
        points, intensity, times = _read_bin(path), None, None
        points, intensity = points[:, :3], points[:, 3]
    elif suffix in (".ply", ".pcd"):
        points, intensity, times = _read_open3d(path)
    else:
        raise InputError(path, f"unsupported scan format '{suffix}' (use .bin, .ply or .pcd)")
    check_points(points, path)
    return np.ascontiguousarray(points, dtype=np.float32), intensity, times


def _read_bin(path: Path) -> np.ndarray:
    try:
        size = path.stat().st_size
        raw = np.fromfile(path, dtype=np.float32)
    except OSError as exc:
        raise InputError(path, f"cannot read scan: {exc.strerror or exc}") from None
    if size % 16:
        raise InputError(path, f"size {size} bytes is not a multiple of 16 (x, y, z, intensity float32)")
    return raw.reshape(-1, 4)


def _read_open3d(path: Path) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    import open3d as o3d

    if not path.is_file():
        raise InputError(path, "scan file does not exist")
    # The tensor API keeps extra vertex attributes (intensity, time) that the legacy reader drops.
    cloud = o3d.t.io.read_point_cloud(str(path))
    if "positions" not in cloud.point:
        raise InputError(path, "no points could be read (empty or not a point cloud)")
    points = cloud.point.positions.numpy().astype(np.float32)
    intensity = _attribute(cloud, ("intensity", "intensities", "reflectance", "remission"))
    times = _attribute(cloud, ("time", "t", "timestamp"))
    if times is not None:
        times = times.astype(np.float64)
        span = times.max() - times.min() if len(times) else 0.0
        times = (times - times.min()) / span if span > 0 else np.zeros_like(times)
    return points, intensity, times


def _attribute(cloud, names: tuple[str, ...]) -> np.ndarray | None:
    for name in names:
        if name in cloud.point:
            return cloud.point[name].numpy().reshape(-1).astype(np.float32)
    return None


def check_points(points: np.ndarray, path: Path) -> None:
    if len(points) == 0:
        raise InputError(path, "scan is empty (0 points)")
    finite = np.isfinite(points).all(axis=1)
    if not finite.all():
        raise InputError(path, f"{int((~finite).sum())} of {len(points)} points are NaN or infinite")


def read_labels(path: Path) -> np.ndarray:
    """SemanticKITTI labels: uint32 per point, semantic id in the low 16 bits, instance in the high 16."""
    try:
        size = path.stat().st_size
    except OSError:
        raise InputError(path, "label file does not exist") from None
    if size % 4:
        raise InputError(path, f"size {size} bytes is not a multiple of 4 (uint32 labels)")
    return np.fromfile(path, dtype=np.uint32)


def semantic_id(labels: np.ndarray) -> np.ndarray:
    return (labels & 0xFFFF).astype(np.uint16)


def instance_id(labels: np.ndarray) -> np.ndarray:
    return (labels >> 16).astype(np.uint16)
