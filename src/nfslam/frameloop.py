"""The frame loop that every method writes a run directory through: nfslam (`runner.run_pipeline`), the
baselines (`baselines.run_baseline`) and the benchmarks that record runs.

A method gives only its per-frame step; the loop records each frame as it finishes and ends the run
directory with the one status vocabulary of run.yaml (`results.ending_status`): `complete`,
`interrupted` (Ctrl-C or SIGTERM) or `failed` (any other exception). Written once, so that nfslam and
the baselines cannot disagree on how a crash or a kill is recorded.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING, TypeVar

import numpy as np

from nfslam.interrupts import sigterm_as_interrupt

if TYPE_CHECKING:
    from nfslam.results import RunWriter


@dataclass
class FrameRecord:
    """One processed frame as the run directory records it: a line of the pose files and of timings.csv."""

    index: int
    pose: np.ndarray  # 4×4 T_world_lidar, nfslam's LiDAR world
    track_ms: float = 0.0
    map_ms: float = 0.0
    points: int = 0  # points the method used
    flags: str = ""  # e.g. "given_pose", or why a tracked pose cannot be trusted
    map_mib: float = 0.0  # the map's memory after this frame (0 for methods without a map)
    loop_ms: float = 0.0  # loop search, verification and pose-graph optimisation
    loop_graph_ms: float = 0.0  # of which the pose-graph optimisation


Record = TypeVar("Record", bound=FrameRecord)


def run_frames(
    writer: RunWriter,
    frames: Iterable[int],
    step: Callable[[int], Record],
    on_frame: Callable[[Record], None] | None = None,
    finish: Callable[[], None] | None = None,
) -> int:
    """Run `step` on each of `frames` in order, record its result in `writer`, then hand it to `on_frame`
    (progress, checkpoints); after the last frame `finish` (e.g. the mesh) runs while the run is still
    open, so that its failure fails the run. Returns the number of frames done.

    `writer` is closed however the loop ends, with the status that ending gives; SIGTERM raises as Ctrl-C
    does here too (`interrupts.sigterm_as_interrupt`), for callers other than the CLI, which already does."""
    done = 0
    with sigterm_as_interrupt(), writer:
        for index in frames:
            record = step(index)
            writer.add_frame(
                record.index, record.pose, record.track_ms, record.map_ms, record.points, record.flags, record.map_mib,
                record.loop_ms, record.loop_graph_ms,
            )  # fmt: skip
            done += 1
            if on_frame is not None:
                on_frame(record)
        if finish is not None:
            finish()
    return done
