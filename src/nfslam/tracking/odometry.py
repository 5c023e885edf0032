"""The tracking step of the SLAM loop: constant-velocity prediction, then the field tracker.

Keeps the estimated trajectory so far (the prediction needs the last two poses) and what each frame's
tracking reported, so the pipeline only asks "where is this scan?".
"""

from __future__ import annotations

import numpy as np
import torch

from nfslam.geometry.voxel import voxel_downsample
from nfslam.tracking.options import TrackingOptions
from nfslam.tracking.tracker import SignedDistanceField, Tracker, TrackResult


def constant_velocity(poses: list[np.ndarray], origin: np.ndarray) -> np.ndarray:
    """Next pose if the last relative motion repeats; the origin before any pose, the last pose after one."""
    if not poses:
        return origin.copy()
    if len(poses) == 1:
        return poses[-1].copy()
    delta = np.linalg.inv(poses[-2]) @ poses[-1]
    return poses[-1] @ delta


def _translation(dx: float) -> np.ndarray:
    T = np.eye(4)
    T[0, 3] = dx
    return T


class FieldOdometry:
    """Poses of consecutive scans from a field that the mapper trains with them as they come."""

    def __init__(self, field: SignedDistanceField, options: TrackingOptions, origin: np.ndarray | None = None):
        self.options = options
        self.tracker = Tracker(field, options)
        self.origin = np.eye(4) if origin is None else np.asarray(origin, dtype=np.float64)
        self.poses: list[np.ndarray] = []
        self.device = getattr(field, "device", torch.device("cpu"))

    def tracking_points(self, points: np.ndarray, index: int) -> torch.Tensor:
        """The scan down-sampled for tracking, at most `max_points` of it (a subset fixed by the frame index,
        so a resumed run picks the same points)."""
        pts = torch.as_tensor(points, dtype=torch.float32, device=self.device)
        pts = voxel_downsample(pts, self.options.voxel_size)
        if pts.shape[0] > self.options.max_points:
            g = torch.Generator().manual_seed(self.options.seed * 1_000_003 + index)
            keep = torch.randperm(pts.shape[0], generator=g)[: self.options.max_points].to(pts.device)
            pts = pts[keep]
        return pts

    def estimate(self, points: np.ndarray, index: int) -> tuple[np.ndarray, TrackResult | None]:
        """The pose of the next scan (and the tracker's report; None for the first scan, which is the origin)."""
        prediction = constant_velocity(self.poses, self.origin)
        if not self.poses:
            return prediction, None
        pts = self.tracking_points(points, index)
        guesses = [prediction]
        if len(self.poses) == 1:
            # No velocity yet: a vehicle may already be moving at speed, farther than the field's truncation
            # band reaches. Start also from a few forward/backward offsets (sensor x axis) and keep the best.
            guesses += [prediction @ _translation(dx) for dx in self.options.first_frame_offsets]
            guesses = self._most_promising(pts, guesses, self.options.first_frame_tracked)
        results = [self.tracker.track(pts, torch.as_tensor(g)) for g in guesses]
        best = min(results, key=lambda r: (bool(r.flags), r.residual / max(r.valid_ratio, 1e-6)))
        return best.pose.cpu().numpy().astype(np.float64), best

    def _most_promising(self, pts: torch.Tensor, guesses: list[np.ndarray], keep: int) -> list[np.ndarray]:
        """The `keep` guesses whose starting residual per valid point is lowest (one field evaluation each).

        The start does not pick the winner alone (the right guess ends with the most points in the map,
        not always the lowest start), but on KITTI 00, the simulated tiny and town sequences the winner of
        all five was among the best two at the start; tracking two instead of five saves 0.4–0.8 s once.
        """
        if keep <= 0 or keep >= len(guesses):
            return guesses
        score = []
        for g in guesses:
            residual, valid = self.tracker.robust_mean(
                pts, torch.as_tensor(g, device=pts.device), self.tracker.levels_all
            )
            score.append(residual / max(valid, 1e-6))
        order = sorted(range(len(guesses)), key=lambda i: score[i])
        return [guesses[i] for i in sorted(order[:keep])]

    def accept(self, pose: np.ndarray) -> None:
        self.poses.append(np.asarray(pose, dtype=np.float64))
