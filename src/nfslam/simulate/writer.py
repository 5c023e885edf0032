"""Writers for the KITTI odometry layout (plus SemanticKITTI labels and MaiCity-style ground truth).

Everything here is byte-deterministic (fixed number formats, hand-written PLY headers, no timestamps), so
two runs with the same configuration can be compared with `cmp`, and all of it is written into a staging
folder that `staged_output` renames into place only once complete.
"""

from __future__ import annotations

import contextlib
import os
import shutil
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from nfslam.errors import InputError
from nfslam.simulate.lidar import Scan

# KITTI-like camera projections (odometry sequence 00's values).
KITTI_P: dict[str, tuple[float, ...]] = {
    "P0": (718.856, 0.0, 607.1928, 0.0, 0.0, 718.856, 185.2157, 0.0, 0.0, 0.0, 1.0, 0.0),
    "P1": (718.856, 0.0, 607.1928, -386.1448, 0.0, 718.856, 185.2157, 0.0, 0.0, 0.0, 1.0, 0.0),
    "P2": (718.856, 0.0, 607.1928, 45.38225, 0.0, 718.856, 185.2157, -0.1130887, 0.0, 0.0, 1.0, 0.003779761),
    "P3": (718.856, 0.0, 607.1928, -337.2877, 0.0, 718.856, 185.2157, 2.369057, 0.0, 0.0, 1.0, 0.004915215),
}


def velodyne_to_camera() -> np.ndarray:
    """KITTI-like Tr (velodyne → left camera). The rotation is an exact axis permutation and the
    translation is dyadic, so every reader — float32 ones included — recovers it bit-exactly and the
    camera-frame round trip of the poses loses nothing."""
    tr = np.eye(4)
    tr[:3, :3] = [[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]]
    tr[:3, 3] = [-0.01171875, -0.0546875, -0.29296875]
    return tr


def _row(values: np.ndarray) -> str:
    return " ".join(f"{v:.12e}" for v in np.asarray(values, float).ravel())


def write_calib(path: Path, tr: np.ndarray) -> None:
    lines = [f"{k}: {_row(np.array(v))}" for k, v in KITTI_P.items()]
    lines.append(f"Tr: {_row(tr[:3, :4])}")
    path.write_text("\n".join(lines) + "\n")


def write_times(path: Path, times: np.ndarray) -> None:
    path.write_text("".join(f"{t:e}\n" for t in times))


def write_poses(path: Path, lidar_poses: np.ndarray, tr: np.ndarray) -> None:
    """KITTI ground truth: camera-frame poses relative to the first frame, `Tr @ T_l_i @ inv(Tr)`."""
    rel = np.linalg.inv(lidar_poses[0])[None] @ lidar_poses
    rel[0] = np.eye(4)  # exactly, not inv(P0) @ P0's rounding noise
    cam = tr[None] @ rel @ np.linalg.inv(tr)[None]
    path.write_text("".join(_row(p[:3, :4]) + "\n" for p in cam))


def write_scan(seq_dir: Path, index: int, scan: Scan, with_times: bool) -> int:
    """velodyne/, labels/ and (optionally) point_times/ files for one scan; returns the number written."""
    name = f"{index:06d}"
    np.concatenate([scan.points, scan.intensity[:, None]], 1).astype("<f4").tofile(seq_dir / "velodyne" / f"{name}.bin")
    scan.labels.astype("<u4").tofile(seq_dir / "labels" / f"{name}.label")
    if with_times:
        scan.times.astype("<f4").tofile(seq_dir / "point_times" / f"{name}.bin")
        return 3
    return 2


def write_ply_mesh(path: Path, vertices: np.ndarray, triangles: np.ndarray) -> None:
    """Binary little-endian PLY with float32 vertices and int32 faces (what Open3D and most tools read)."""
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment nfslam simulated ground truth\n"
        f"element vertex {len(vertices)}\nproperty float x\nproperty float y\nproperty float z\n"
        f"element face {len(triangles)}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    face = np.zeros(len(triangles), dtype=[("n", "u1"), ("v", "<i4", (3,))])
    face["n"] = 3
    face["v"] = triangles
    with open(path, "wb") as fh:
        fh.write(header.encode("ascii"))
        fh.write(np.ascontiguousarray(vertices, dtype="<f4").tobytes())
        fh.write(face.tobytes())


def write_ply_cloud(path: Path, points: np.ndarray, normals: np.ndarray) -> None:
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment nfslam simulated ground truth\n"
        f"element vertex {len(points)}\nproperty float x\nproperty float y\nproperty float z\n"
        "property float nx\nproperty float ny\nproperty float nz\nend_header\n"
    )
    with open(path, "wb") as fh:
        fh.write(header.encode("ascii"))
        fh.write(np.concatenate([points, normals], 1).astype("<f4").tobytes())


def check_output(out: Path, force: bool) -> None:
    """Refuse to replace anything that holds data unless forced (an empty folder is fair game)."""
    out = Path(out)
    if (out.exists() or out.is_symlink()) and not force and (not out.is_dir() or any(out.iterdir())):
        raise InputError(out, "already exists and is not empty (pass --force to overwrite it)")


@contextlib.contextmanager
def staged_output(out: Path, force: bool) -> Iterator[Path]:
    """Yield a fresh staging folder next to `out`; on success swap it into place, on failure delete it.

    Staging next to `out` (same filesystem) makes the final step a rename, so a reader never sees a half
    written sequence, and an interrupted run leaves any previous `out` untouched.
    """
    out = Path(out)
    check_output(out, force)
    out.parent.mkdir(parents=True, exist_ok=True)
    stage = out.parent / f".{out.name}.partial-{os.getpid()}"
    old = out.parent / f".{out.name}.old-{os.getpid()}"
    for leftover in (stage, old):
        _remove(leftover)
    stage.mkdir()
    try:
        yield stage
    except BaseException:
        _remove(stage)
        raise
    if out.exists() or out.is_symlink():
        os.replace(out, old)
    os.replace(stage, out)
    _remove(old)


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    elif path.exists() or path.is_symlink():
        path.unlink()
