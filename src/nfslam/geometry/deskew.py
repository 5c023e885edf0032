"""Motion compensation of a spinning LiDAR's sweep: every point moved into the sensor frame of one sweep time.

A spinning sensor fires its columns over the sweep (0.1 s at 10 Hz) while the vehicle moves, so a scan
taken while turning at 6° per frame is smeared by that much: the points of its last column are seen from a
pose 6° away from those of its first. With the sweep's motion `V` (the relative pose over one sweep, in the
sensor frame) and constant velocity within the sweep, a point fired at normalised time `s` was seen from
`T(s_ref) · V^(s − s_ref)`, so `V^(s − s_ref) · p` is that point in the frame at `s_ref`.
"""

from __future__ import annotations

import numpy as np
import torch

from nfslam.geometry.transforms import scale_motion, se3_exp, se3_log


def deskew(points: np.ndarray, times: np.ndarray, motion: np.ndarray, reference: float) -> np.ndarray:
    """(N, 3) float32 `points` fired at sweep times `times` (N,) in [0, 1], expressed in the sensor frame
    at sweep time `reference`, for the sweep motion `motion` (4×4); one batched exponential per point."""
    xi = se3_log(torch.as_tensor(motion, dtype=torch.float64))
    s = torch.as_tensor(np.asarray(times, dtype=np.float64) - reference)
    T = se3_exp(s[:, None] * xi[None])  # (N, 4, 4)
    p = torch.as_tensor(points, dtype=torch.float64)
    moved = (T[:, :3, :3] @ p[:, :, None])[:, :, 0] + T[:, :3, 3]
    return np.ascontiguousarray(moved.numpy(), dtype=np.float32)


def sweep_motion(before: np.ndarray, after: np.ndarray, interval: float, period: float) -> np.ndarray:
    """The motion over one sweep of `period` seconds, from two poses `interval` seconds apart (constant
    velocity between them; the relative motion itself where the interval is unknown)."""
    delta = np.linalg.inv(before) @ after
    if not (np.isfinite(interval) and interval > 0) or abs(interval - period) < 1e-9:
        return delta
    return scale_motion(torch.as_tensor(delta, dtype=torch.float64), period / interval).numpy()
