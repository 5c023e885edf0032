"""Loop closure after the fact: any method's finished run directory (nfslam's, KISS-ICP's, ...) replayed
through the loop closer, its poses replaced by the corrected ones (the odometry's kept beside)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from nfslam.config import from_dict
from nfslam.geometry.crop import range_mask
from nfslam.loops.closer import LoopCloser
from nfslam.loops.options import LoopOptions
from nfslam.results import POSES_ODOMETRY_KITTI, Run, read_anchors, write_corrected_poses, write_loops


@dataclass
class ReplaySummary:
    run_dir: Path
    frames: int
    checks: int
    loops: int
    loop_ms: float  # per frame, mean
    closer: LoopCloser  # its loops and checks, for a benchmark to measure


def loop_rows(closer: LoopCloser, first: int) -> list[tuple]:
    """loops.csv's rows (results.LOOP_COLUMNS) of the closer's checks, with frame numbers from `first`;
    an accepted loop's weight is the pose graph's last verdict on it, a refused one's is empty."""
    weights = iter(closer.weights.tolist())
    return [
        (first + c.node, first + c.place, f"{c.distance:.3f}", f"{c.fitness:.4f}", f"{c.rmse:.4f}",
         f"{c.correction:.3f}", int(c.accepted), f"{next(weights):g}" if c.accepted else "", c.kind)
        for c in closer.checks
    ]  # fmt: skip


def anchor_rows(closer: LoopCloser, first: int) -> list[tuple]:
    """anchors.csv's rows (results.ANCHOR_COLUMNS) of the closer's anchors, with frame numbers from `first`."""
    relatives = iter(loop.relative for loop in closer.loops if loop.kind == "anchor")
    rows = []
    for c in closer.checks:
        if c.kind != "anchor":
            continue
        pose = [repr(float(v)) for v in next(relatives)[:3].reshape(-1)] if c.accepted else [""] * 12
        rows.append((first + c.node, first + c.place, repr(c.fitness), repr(c.rmse), int(c.accepted), *pose))
    return rows


def _range(run: Run) -> tuple[float, float]:
    """The range crop of the scans the loop closer takes: an nfslam run's `preprocess` section, else
    `PreprocessOptions`' defaults (a baseline's config keeps its own crop under its settings, and the
    loop closer crops every method's scans alike)."""
    from nfslam.runconfig import PreprocessOptions

    defaults = PreprocessOptions()
    pre = (run.info.get("config") or {}).get("preprocess") or {}
    return float(pre.get("min_range", defaults.min_range)), float(pre.get("max_range", defaults.max_range))


def close_run_loops(
    run_dir: Path, options: LoopOptions | None = None, progress: Callable[[int, int], None] | None = None
) -> ReplaySummary:
    """Replay `run_dir`'s odometry poses (its `poses_odometry_kitti.txt` where loops were closed before,
    else its poses) with the scans of its sequence through a `LoopCloser` with `options` (default: the
    run config's `loop_closure` section, else the defaults), and write the corrected poses and loops.csv."""
    from nfslam.datasets.posefile import read_poses

    run = Run.load(run_dir)
    odometry_file = run.run_dir / POSES_ODOMETRY_KITTI
    file_poses = read_poses(odometry_file, "kitti")[0] if odometry_file.is_file() else run.poses
    sequence = run.sequence()
    odometry = sequence.from_gt_file_frame(np.asarray(file_poses))
    if options is None:
        section = (run.info.get("config") or {}).get("loop_closure") or {}
        options = from_dict(LoopOptions, section, run.run_dir / "run.yaml", "loop_closure.")
    low, high = _range(run)
    closer = LoopCloser(options)
    first = run.frames[0]
    # The run's anchors were measured in its field, which a replay does not have: they are replayed as
    # measured, at their frames, after the frame's loop search as in the run.
    anchors: dict[int, list[dict]] = {}
    for a in read_anchors(run.run_dir):
        anchors.setdefault(a["node"] - first, []).append(a)
    total = 0.0
    for k, pose in enumerate(odometry):
        points = sequence[first + k].points
        closer.add(pose, points[range_mask(points, low, high)])
        for a in anchors.get(k, []):
            closer.add_anchor(a["place"] - first, a["relative"], a["rmse"], a["fitness"])
        total += sum(closer.stage_ms.values())
        if progress is not None:
            progress(k + 1, len(odometry))
    write_corrected_poses(run.run_dir, sequence, first, closer.poses())
    write_loops(run.run_dir, loop_rows(closer, first))
    n = len(odometry)
    return ReplaySummary(run.run_dir, n, len(closer.checks), len(closer.loops), total / max(n, 1), closer)
