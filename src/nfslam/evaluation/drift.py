"""KITTI odometry drift: the devkit's segment errors, which evo does not provide.

This follows `evaluate_odometry.cpp` of the KITTI odometry devkit exactly, so figures compare with the
KITTI leaderboard and with KISS-ICP's `sequence_error`:

- distances are accumulated along the ground-truth positions;
- a segment starts at every 10th frame; for each length L in 100, 200, ..., 800 m it ends at the first
  frame whose accumulated distance exceeds the start's by more than L (segments that do not fit are
  skipped);
- the segment error is the relative pose error `E = inv(inv(est_i) est_j) · inv(gt_i) gt_j` (the same
  translation norm and rotation angle as `inv(inv(gt_i) gt_j) · inv(est_i) est_j`, its inverse);
  translation error `|t(E)| / L`, rotation error `angle(E) / L`;
- the sequence figures average over all segments of all lengths (not per length first).

Reported as translational error in % and rotational error in deg/100 m, as papers print them.
Vectorised over segments of one length: no Python loop over frames.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

KITTI_LENGTHS: tuple[float, ...] = (100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0)
KITTI_STEP = 10


@dataclass
class DriftResult:
    """Average KITTI drift over all evaluated segments, plus the per-length means for plots."""

    t_err_percent: float
    r_err_deg_per_100m: float
    segments: int
    per_length: dict[float, dict[str, float]] = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {
            "t_err_percent": self.t_err_percent,
            "r_err_deg_per_100m": self.r_err_deg_per_100m,
            "segments": self.segments,
            "per_length": {str(int(k)) if float(k).is_integer() else str(k): v for k, v in self.per_length.items()},
        }


def trajectory_distances(poses: np.ndarray) -> np.ndarray:
    """Accumulated distance along the positions, starting at 0 (the devkit's `trajectoryDistances`)."""
    steps = np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(steps)])


def _rotation_angle(R: np.ndarray) -> np.ndarray:
    """Angle of each rotation in (M, 3, 3), in radians, clamped as the devkit does."""
    cos = 0.5 * (np.trace(R, axis1=1, axis2=2) - 1.0)
    return np.arccos(np.clip(cos, -1.0, 1.0))


def segment_errors(
    gt: np.ndarray,
    est: np.ndarray,
    lengths: tuple[float, ...] = KITTI_LENGTHS,
    step: int = KITTI_STEP,
) -> dict[float, tuple[np.ndarray, np.ndarray]]:
    """Per length: (translation errors / L, rotation errors / L in rad/m) of every segment that fits."""
    gt = np.asarray(gt, dtype=np.float64)
    est = np.asarray(est, dtype=np.float64)
    if gt.shape != est.shape or gt.ndim != 3 or gt.shape[1:] != (4, 4):
        raise ValueError(f"need two (N, 4, 4) pose arrays of equal length, got {gt.shape} and {est.shape}")
    n = len(gt)
    dist = trajectory_distances(gt)
    first = np.arange(0, n, step)
    gt_inv = np.linalg.inv(gt[first])
    est_inv = np.linalg.inv(est[first])
    out: dict[float, tuple[np.ndarray, np.ndarray]] = {}
    for length in lengths:
        # First frame whose distance exceeds dist[first] + L; dist is non-decreasing, so searchsorted.
        last = np.searchsorted(dist, dist[first] + length, side="right")
        ok = last < n
        if not ok.any():
            out[length] = (np.empty(0), np.empty(0))
            continue
        i, j = np.nonzero(ok)[0], last[ok]
        delta_gt = gt_inv[i] @ gt[j]
        delta_est = est_inv[i] @ est[j]
        error = np.linalg.inv(delta_est) @ delta_gt
        t_err = np.linalg.norm(error[:, :3, 3], axis=1)
        r_err = _rotation_angle(error[:, :3, :3])
        out[length] = (t_err / length, r_err / length)
    return out


def kitti_drift(
    gt: np.ndarray,
    est: np.ndarray,
    lengths: tuple[float, ...] = KITTI_LENGTHS,
    step: int = KITTI_STEP,
) -> DriftResult | None:
    """The KITTI drift of `est` against `gt` ((N, 4, 4) each, index-aligned), or None if no segment fits.

    Invariant to a rigid transform applied to the whole estimate, so it needs no alignment.
    """
    errors = segment_errors(gt, est, lengths, step)
    t_all = np.concatenate([t for t, _ in errors.values()])
    r_all = np.concatenate([r for _, r in errors.values()])
    if len(t_all) == 0:
        return None
    per_length = {
        length: {
            "t_err_percent": float(np.mean(t) * 100.0),
            "r_err_deg_per_100m": float(np.degrees(np.mean(r)) * 100.0),
            "segments": int(len(t)),
        }
        for length, (t, r) in errors.items()
        if len(t)
    }
    return DriftResult(
        t_err_percent=float(np.mean(t_all) * 100.0),
        r_err_deg_per_100m=float(np.degrees(np.mean(r_all)) * 100.0),
        segments=int(len(t_all)),
        per_length=per_length,
    )
