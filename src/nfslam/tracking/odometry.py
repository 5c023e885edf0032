"""The tracking step of the SLAM loop: a motion prediction, the field tracker, and a check of the result.

Keeps the estimated trajectory so far (the prediction needs the last two poses and their times) and how
well each frame's scan fitted the map, so the pipeline only asks "where is this scan?". A scan whose
tracked pose fits the map worse than the recent ones did is searched for (tracking/search.py) and tracked
again from the best pose found; one that still does not fit is flagged, never returned silently.
"""

from __future__ import annotations

import dataclasses
import statistics

import numpy as np
import torch

from nfslam.geometry.deskew import sweep_motion
from nfslam.geometry.transforms import motion_size, se3_exp, se3_log
from nfslam.geometry.voxel import voxel_downsample
from nfslam.stageclock import StageClock
from nfslam.tracking.options import TrackingOptions
from nfslam.tracking.search import motion_hypotheses, search_pose
from nfslam.tracking.tracker import DEGENERATE, SignedDistanceField, Tracker, TrackResult


def constant_velocity(
    poses: list[np.ndarray],
    origin: np.ndarray,
    times: list[float] | None = None,
    time: float | None = None,
    roll_pitch_rate: float = 1.0,
) -> np.ndarray:
    """Next pose if the last relative motion repeats; the origin before any pose, the last pose after one.

    With the frames' `times` and the next scan's `time`, the motion is scaled to the time since the last
    scan (a dropped scan doubles the step the prediction takes, as a log that skips frames needs);
    `roll_pitch_rate` is the fraction of the last roll and pitch rates that is repeated."""
    if not poses:
        return origin.copy()
    if len(poses) == 1:
        return poses[-1].copy()
    return poses[-1] @ _velocity(poses, times, time, roll_pitch_rate)


def _velocity(
    poses: list[np.ndarray], times: list[float] | None, time: float | None, roll_pitch_rate: float = 1.0
) -> np.ndarray:
    """The last frame-to-frame motion (4×4), scaled to the interval before `time` where times are known,
    its roll and pitch rates (about the sensor's x and y axes) scaled by `roll_pitch_rate`."""
    delta = np.linalg.inv(poses[-2]) @ poses[-1]
    ratio = _time_ratio(times, time)
    if ratio == 1.0 and roll_pitch_rate == 1.0:
        return delta
    xi = se3_log(torch.as_tensor(delta))
    xi[3:5] *= roll_pitch_rate
    return se3_exp(xi * ratio).numpy()


def _time_ratio(times: list[float] | None, time: float | None) -> float:
    """(time − t[-1]) / (t[-1] − t[-2]), or 1 where the times are unknown or not increasing."""
    if time is None or not times or len(times) < 2:
        return 1.0
    last, before = times[-1], times[-2]
    if not (np.isfinite([time, last, before]).all() and last > before and time > last):
        return 1.0
    return float((time - last) / (last - before))


def _metres_and_radians(steps: list[float]) -> list[float]:
    """Search steps as configured (x, y in metres, then angles in degrees) in metres and radians."""
    return [float(v) for v in steps[:2]] + [float(np.radians(v)) for v in steps[2:]]


RECOVERING = "recovering"  # the flag of a frame after a flagged one that does not yet fit as the recent ones did


def _untrusted(result: TrackResult, jumped: bool) -> bool:
    """Whether the next frame's prediction starts from a pose nothing vouches for: a fall-back to the
    prediction, a poor-fit pose the search `jumped` to (out of the basin the tracker reached from the
    prediction), or a frame still recovering. A poor fit where the tracker from the prediction ended is
    not: there the motion and the tracker agree and the scene fits worse (a street that opens up: on the
    motion bench's 3 m-per-frame drive the fit rose 1.6x over ten frames at 2 cm of error), and the
    frames after it were flagged for nothing."""
    if result.flags in ("", DEGENERATE):
        return False
    return result.flags != "poor-fit" or jumped


class FieldOdometry:
    """Poses of consecutive scans from a field that the mapper trains with them as they come."""

    recovering = False  # the last accepted frame's pose was untrusted (`_untrusted`): the next must fit well
    jumped = False  # the last estimate's pose is the search's, out of the tracker's basin from the prediction

    def __init__(self, field: SignedDistanceField, options: TrackingOptions, origin: np.ndarray | None = None):
        self.options = options
        self.tracker = Tracker(field, options)
        self.origin = np.eye(4) if origin is None else np.asarray(origin, dtype=np.float64)
        self.poses: list[np.ndarray] = []
        self.times: list[float] = []
        self.fits: list[float] = []  # fit cost of each tracked frame's scan at its pose
        self.device = field.device
        self.stage_ms: dict[str, float] = {}  # the last `estimate`'s milliseconds per stage

    def tracking_points(self, points: np.ndarray, index: int) -> torch.Tensor:
        """The scan down-sampled for tracking, at most `max_points` of it (a subset fixed by the frame index,
        so a resumed run picks the same points)."""
        pts = torch.as_tensor(points, dtype=torch.float32, device=self.device)
        pts = voxel_downsample(pts, self.options.voxel_size, self.options.voxel_point)
        if pts.shape[0] > self.options.max_points:
            g = torch.Generator().manual_seed(self.options.seed * 1_000_003 + index)
            keep = torch.randperm(pts.shape[0], generator=g)[: self.options.max_points].to(pts.device)
            pts = pts[keep]
        return pts

    def reference_fit(self) -> float | None:
        """Median fit cost of the last `fit_window` tracked frames (None before two): what a scan that is
        where the tracker put it looks like in this map, here."""
        recent = self.fits[-self.options.fit_window :]
        return statistics.median(recent) if len(recent) >= 2 else None

    def estimate(
        self, points: np.ndarray, index: int, time: float | None = None
    ) -> tuple[np.ndarray, TrackResult | None]:
        """The pose of the next scan (and the tracker's report; None for the first scan, which is the origin)."""
        self.tracker.clock = StageClock(self.device)
        estimate = self._estimate(points, index, time)
        self.stage_ms = dict(self.tracker.clock.ms)
        return estimate

    def _estimate(self, points: np.ndarray, index: int, time: float | None) -> tuple[np.ndarray, TrackResult | None]:
        prediction = constant_velocity(self.poses, self.origin, self.times, time, self.options.roll_pitch_rate)
        self.jumped = False
        if not self.poses:
            return prediction, None
        o = self.options
        pts = self.tracking_points(points, index)
        self.tracker.clock.lap("downsample")
        result = self._tracked(pts, torch.as_tensor(prediction))
        reference = self.reference_fit()
        no_motion_yet = len(self.poses) == 1
        # while the map is young its fits are poor at the true pose as well, so a failure does not stand
        # out: search every frame until `young_frames` frames have been trusted
        young = len(self.fits) < o.young_frames
        poor = self._worse(result.fit, reference, o.search_ratio)
        if o.search and (no_motion_yet or young or poor or result.flags):
            velocity = None if no_motion_yet else _velocity(self.poses, self.times, time, o.roll_pitch_rate)
            alternative = self._searched(pts, velocity, index, result.pose)
            if not alternative.flags and (result.flags or alternative.fit < result.fit):
                self.jumped = self._apart(alternative.pose, result.pose)
                result = alternative
        return self._checked(result)

    def refine(
        self, points: np.ndarray, index: int, start: np.ndarray, previous: TrackResult
    ) -> tuple[np.ndarray, TrackResult]:
        """Track the scan again from `start` (the pose `previous` reached): after the scan was deskewed
        anew with the motion that pose implies. The new result stands unless the tracker failed on it."""
        self.tracker.clock = StageClock(self.device)
        result = self._tracked(self.tracking_points(points, index), torch.as_tensor(start))
        for stage, ms in self.tracker.clock.ms.items():
            self.stage_ms[f"refine_{stage}"] = self.stage_ms.get(f"refine_{stage}", 0.0) + ms
        if result.flags:
            return previous.pose.cpu().numpy().astype(np.float64), previous
        return self._checked(dataclasses.replace(result, searched=previous.searched))

    def _checked(self, result: TrackResult) -> tuple[np.ndarray, TrackResult]:
        """The pose of `result`, flagged "poor-fit" when it converged but fits the map worse than the
        recent frames by the factor `lost_ratio`; right after a flagged frame, "recovering" already when it
        fits worse by `recover_ratio` (the motion it was predicted from is not to be trusted)."""
        o = self.options
        if not result.flags:
            reference = self.reference_fit()
            if self._worse(result.fit, reference, o.lost_ratio):
                result = dataclasses.replace(result, flags="poor-fit")
            elif self.recovering and self._worse(result.fit, reference, o.recover_ratio):
                result = dataclasses.replace(result, flags=RECOVERING)
        return result.pose.cpu().numpy().astype(np.float64), result

    def _apart(self, a: torch.Tensor, b: torch.Tensor) -> bool:
        """Whether poses `a` and `b` differ by more than the pose search's finest steps (`search_min_steps`,
        its resolution: closer than that, they are one minimum)."""
        steps = _metres_and_radians(self.options.search_min_steps)
        moved, angle = motion_size(b, a)
        return moved > min(steps[:2]) or angle > min(steps[2:])

    def _worse(self, fit: float, reference: float | None, ratio: float) -> bool:
        """`fit` is worse than the reference by the factor `ratio` and by the margin `fit_margin`."""
        if reference is None:
            return False
        return fit > reference * ratio and fit > reference + self.options.fit_margin

    def _tracked(self, pts: torch.Tensor, start: torch.Tensor, searched: bool = False) -> TrackResult:
        """The tracker's result from `start`, with the scan's fit cost at the pose it returns."""
        result = self.tracker.track(pts, start)
        return dataclasses.replace(result, searched=searched)

    def _searched(
        self, pts: torch.Tensor, velocity: np.ndarray | None, index: int, tracked: torch.Tensor
    ) -> TrackResult:
        """Track again from the best pose the search finds around the last pose; the pose the tracker
        reached from the prediction (`tracked`) is one of the hypotheses (it is often right in all but
        one direction)."""
        o = self.options
        subset = pts
        if pts.shape[0] > o.search_points:
            g = torch.Generator().manual_seed(o.seed * 1_000_003 + index + 1)
            subset = pts[torch.randperm(pts.shape[0], generator=g)[: o.search_points].to(pts.device)]
        last = torch.as_tensor(self.poses[-1])
        v = None if velocity is None else torch.as_tensor(velocity)
        hypotheses = motion_hypotheses(last, v, o.search_scales, o.search_forward, o.search_yaws)
        hypotheses = torch.cat((hypotheses, tracked.to(hypotheses)[None]))
        steps = _metres_and_radians(o.search_steps)
        min_steps = _metres_and_radians(o.search_min_steps)
        found = search_pose(
            lambda poses: self.tracker.fit_costs(subset, poses, o.search_levels, self.tracker.stage_scale(0)),
            hypotheses,
            steps,
            min_steps,
            o.search_rounds,
        )
        self.tracker.clock.lap("search")
        return self._tracked(pts, found.pose, searched=True)

    def sweep_motion(self, period: float) -> np.ndarray | None:
        """The motion over one sensor sweep between the last two poses (None before two): before a scan is
        tracked, the motion the prediction assumes; after, the motion the tracker found."""
        if len(self.poses) < 2:
            return None
        return sweep_motion(self.poses[-2], self.poses[-1], self.times[-1] - self.times[-2], period)

    def sweep_motion_to(self, pose: np.ndarray, time: float | None, period: float) -> np.ndarray | None:
        """The motion over one sweep from the last accepted pose to `pose` (a scan tracked at `time`, not
        yet accepted); None before any pose."""
        if not self.poses:
            return None
        interval = float("nan") if time is None else float(time) - self.times[-1]
        return sweep_motion(self.poses[-1], pose, interval, period)

    def accept(self, pose: np.ndarray, time: float | None = None, result: TrackResult | None = None) -> None:
        """Append the frame's pose (and its time); its fit joins the reference unless tracking failed
        outright. A poor fit joins too: the median shrugs off a few, and where the scene itself fits worse
        for longer (a street that opens up) the reference follows it instead of flagging every frame."""
        self.poses.append(np.asarray(pose, dtype=np.float64))
        self.times.append(float("nan") if time is None else float(time))
        self.recovering = result is not None and _untrusted(result, self.jumped)
        if result is not None and result.flags in ("", "poor-fit", RECOVERING) and np.isfinite(result.fit):
            self.fits.append(result.fit)
