"""Baseline odometries (KISS-ICP, GenZ-ICP, Open3D point-to-plane ICP) behind one interface, and their runner.

The runner writes the same run directory as `nfslam run`, so every evaluator and `nfslam compare`
treats ours and theirs alike.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from nfslam.baselines.genz import GenzIcpOdometry
from nfslam.baselines.icp import PointToPlaneIcp
from nfslam.baselines.kiss import KissIcpOdometry
from nfslam.baselines.odometry import Odometry
from nfslam.baselines.settings import BaselineSettings, load_baseline_settings
from nfslam.datasets import Sequence
from nfslam.errors import InputError
from nfslam.frameloop import FrameRecord, run_frames
from nfslam.results import RunWriter

BASELINES = ("kiss-icp", "icp", "genz-icp")

__all__ = [
    "BASELINES",
    "BaselineSettings",
    "Odometry",
    "load_baseline_settings",
    "make_odometry",
    "odometry_step",
    "run_baseline",
]


def make_odometry(name: str, settings: BaselineSettings) -> Odometry:
    """The baseline called `name` with its part of `settings`; an InputError for an unknown name."""
    if name == "kiss-icp":
        return KissIcpOdometry(settings.kiss_icp)
    if name == "icp":
        return PointToPlaneIcp(settings.icp)
    if name == "genz-icp":
        return GenzIcpOdometry(settings.genz_icp)
    raise InputError(None, f"unknown baseline '{name}' (use one of {', '.join(BASELINES)})")


def run_baseline(
    name: str,
    sequence: Sequence,
    run_dir: Path,
    settings: BaselineSettings,
    frames: tuple[int, int] | None = None,
    overwrite: bool = False,
    on_frame: Callable[[int], None] | None = None,
) -> Path:
    """Run one baseline over `frames` of `sequence` into `run_dir` through the frame loop that nfslam's
    runs take (`frameloop.run_frames`: the same statuses); returns the run directory.

    The trajectory starts at the ground-truth pose of the first frame when there is one, so runs on a
    frame range live in the same world as the dataset's ground truth (alignment-free evaluations work).
    """
    start, stop = frames or (0, len(sequence))
    odometry = make_odometry(name, settings)
    config = {"baseline": name, "settings": settings.of(name)}
    origin = sequence.gt_poses[start] if sequence.gt_poses is not None else np.eye(4)
    step = odometry_step(odometry, sequence, origin)
    writer = RunWriter(run_dir, sequence, name, config, frames=(start, stop), overwrite=overwrite)
    run_frames(writer, range(start, stop), step, None if on_frame is None else lambda r: on_frame(r.index))
    return Path(run_dir)


def odometry_step(odometry: Odometry, sequence: Sequence, origin: np.ndarray) -> Callable[[int], FrameRecord]:
    """The frame loop's step for an odometry: register scan `i` and place its pose at `origin` (the first
    frame's pose in the run's world); the time recorded is the registration's, as nfslam's tracking."""

    def step(i: int) -> FrameRecord:
        frame = sequence[i]
        t0 = time.perf_counter()
        pose = odometry.register(frame.points, frame.timestamps)
        track_ms = (time.perf_counter() - t0) * 1000.0
        return FrameRecord(i, origin @ pose, track_ms=track_ms, points=len(frame.points))

    return step
