"""Routes for the loop-closure tests, written as TUM files for `nfslam simulate --trajectory`: a lap that
returns to its start, a U-turn onto a parallel street (near the way out, but never the same place), and
a U-turn around one block of a grid (with `--repeat-period` equal to its side, the way back sees the very
façades of the way out, one block over)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation


def _resampled(xy: np.ndarray, step: float) -> np.ndarray:
    """Points every `step` metres along the polyline `xy`."""
    seg = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    at = np.arange(0.0, s[-1], step)
    return np.stack([np.interp(at, s, xy[:, 0]), np.interp(at, s, xy[:, 1])], axis=1)


def lap_xy(length: float = 40.0, width: float = 24.0, radius: float = 8.0, extra: float = 30.0) -> np.ndarray:
    """A rounded rectangle driven anticlockwise from the middle of its bottom side, then `extra` metres
    on along the way it began: dense polyline."""
    a = np.linspace(0, np.pi / 2, 30)
    hx, hy = length / 2 - radius, width / 2 - radius
    corners = [(hx, -hy, -np.pi / 2), (hx, hy, 0.0), (-hx, hy, np.pi / 2), (-hx, -hy, np.pi)]
    pts = [np.array([[0.0, -width / 2]])]
    for cx, cy, a0 in corners:
        pts.append(np.stack([cx + radius * np.cos(a0 + a), cy + radius * np.sin(a0 + a)], axis=1))
    pts.append(np.array([[0.0, -width / 2], [extra, -width / 2]]))
    return np.concatenate(pts)


def u_turn_xy(leg: float = 120.0, gap: float = 32.0) -> np.ndarray:
    """Out along +x for `leg` metres, a half circle, back along -x `gap` metres to the side."""
    a = np.linspace(-np.pi / 2, np.pi / 2, 60)
    turn = np.stack([leg + gap / 2 * np.cos(a), gap / 2 + gap / 2 * np.sin(a)], axis=1)
    return np.concatenate([[[0.0, 0.0]], turn, [[0.0, gap]]])


def block_u_turn_xy(leg: float = 120.0, block: float = 40.0, radius: float = 8.0) -> np.ndarray:
    """Out along +x for `leg` metres, left up a cross street for `block` metres, left again and back along
    -x: two rounded right-angle corners, the way back `block` metres beside the way out."""
    a = np.linspace(0.0, np.pi / 2, 20)
    first = np.stack([leg - radius + radius * np.sin(a), radius - radius * np.cos(a)], axis=1)
    second = np.stack([leg - radius + radius * np.cos(a), block - radius + radius * np.sin(a)], axis=1)
    return np.concatenate([[[0.0, 0.0]], first, second, [[0.0, block]]])


def write_route(path: Path, xy: np.ndarray, step: float = 1.0, period: float = 0.1) -> Path:
    """A TUM file (sensor poses, z up, 1.73 m above the ground's zero) along `xy` every `step` metres,
    heading along the route."""
    p = _resampled(np.asarray(xy, dtype=np.float64), step)
    heading = np.arctan2(*np.gradient(p, axis=0)[:, ::-1].T)
    q = Rotation.from_euler("z", heading[:, None]).as_quat()  # x y z w
    rows = np.column_stack([period * np.arange(len(p)), p, np.full(len(p), 1.73), q])
    np.savetxt(path, rows, fmt="%.6f")
    return path


def drifting(gt: np.ndarray, yaw_per_frame_deg: float, scale: float) -> np.ndarray:
    """Odometry that turns `yaw_per_frame_deg` too much and moves `scale` times too far each frame."""
    rel = np.linalg.inv(gt[:-1]) @ gt[1:]
    bias = np.eye(4)
    bias[:3, :3] = Rotation.from_euler("z", yaw_per_frame_deg, degrees=True).as_matrix()
    out = [gt[0]]
    for r in rel:
        step = r.copy()
        step[:3, 3] *= scale
        out.append(out[-1] @ step @ bias)
    return np.stack(out)
