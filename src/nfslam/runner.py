"""One run of the pipeline into a run directory: the frame loop (`nfslam.frameloop`) with checkpoints,
resume and the final mesh. Shared by `nfslam run` and `nfslam compare`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from nfslam.checkpoint import CHECKPOINT, load_checkpoint, save_checkpoint
from nfslam.datasets import Sequence
from nfslam.frameloop import run_frames
from nfslam.pipeline import FrameResult, Pipeline
from nfslam.results import RunWriter
from nfslam.runconfig import RunConfig, config_dict

# The most of a run's wall time that checkpoints may take: after each one the next waits (beyond
# `checkpoint_every` frames) until the run has spent 1/CHECKPOINT_SHARE times its write time since, so a
# long run whose map, and with it each checkpoint, grows keeps the cost at a few per cent instead of
# rewriting gigabytes every 50 frames; a resume then redoes at most that much more.
CHECKPOINT_SHARE = 0.03


@dataclass
class RunOutcome:
    run_dir: Path
    pipeline: Pipeline
    frames_done: int = 0
    resumed_at: int | None = None
    wall_s: float = 0.0
    step_ms: list[float] = field(default_factory=list)
    flagged: int = 0
    checkpoint_ms: float = 0.0  # writing checkpoints, all of them
    checkpoints: int = 0  # how many were written
    checkpoint_bytes: int = 0  # the size of the last one
    loops: int = 0  # loop constraints accepted
    anchors: int = 0  # anchor constraints accepted (`nfslam.loops.anchor`)
    mesh_path: Path | None = None
    labels_path: Path | None = None  # mesh_labels.npy (semantics on)
    triangles: int = 0


def run_pipeline(
    config: RunConfig,
    sequence: Sequence,
    run_dir: Path,
    frames: tuple[int, int],
    method: str,
    poses: np.ndarray | None = None,
    tag: str | None = None,
    overwrite: bool = False,
    resume: bool = False,
    checkpoint_every: int = 50,
    mesh: bool = False,
    mesh_resolution: float | None = None,
    mesh_levels: int | None = None,
    color_by_level: bool = False,
    on_frame: Callable[[FrameResult], None] | None = None,
) -> RunOutcome:
    """Process `frames` of `sequence` through the frame loop (`frameloop.run_frames`), appending each
    frame to the run directory as it finishes.

    Every `checkpoint_every` frames, or later where the last checkpoint's write time would exceed
    CHECKPOINT_SHARE of the time since (`CheckpointClock`), the pipeline's state is saved atomically;
    `resume=True` continues from the last checkpoint (the run directory's later lines are dropped and
    redone), so the result equals an uninterrupted run. Ctrl-C or SIGTERM close the directory as
    `interrupted` (the checkpoint stays for `--resume`), an exception as `failed`; both re-raise.
    """
    start, stop = frames
    run_dir = Path(run_dir)
    pipeline = Pipeline(config, sequence, poses)
    first = pipeline.restore(load_checkpoint(run_dir / CHECKPOINT)) if resume else start
    keep = first - start if resume else None
    writer = RunWriter(run_dir, sequence, method, config_dict(config), frames, tag, overwrite, resume_frames=keep)
    if not resume:
        # Files beside the run's own (results.RUN_FILES) that an overwritten semantic run may have left.
        for stale in ("mesh_labels.npy", "gt_scans.ply"):
            (run_dir / stale).unlink(missing_ok=True)
    outcome = RunOutcome(run_dir=run_dir, pipeline=pipeline, resumed_at=first if resume else None)
    clock = CheckpointClock(checkpoint_every, CHECKPOINT_SHARE, first)

    def after_frame(result: FrameResult) -> None:
        outcome.frames_done += 1
        outcome.step_ms.append(result.track_ms + result.map_ms + result.loop_ms)
        outcome.flagged += result.flags not in ("", "given_pose")
        if on_frame is not None:
            on_frame(result)
        done = result.index + 1
        if done < stop and clock.due(done):
            t = time.perf_counter()
            save_checkpoint(run_dir / CHECKPOINT, pipeline.checkpoint_state(done))
            write_s = time.perf_counter() - t
            clock.written(done, write_s)
            outcome.checkpoint_ms += write_s * 1000.0
            outcome.checkpoints += 1
            outcome.checkpoint_bytes = (run_dir / CHECKPOINT).stat().st_size

    def finish() -> None:
        if pipeline.loops is not None:
            _write_loops(outcome, writer, start)
        if mesh:
            _write_mesh(outcome, writer, mesh_resolution, mesh_levels, color_by_level)

    t0 = time.perf_counter()
    run_frames(writer, range(first, stop), pipeline.step, after_frame, finish)
    (run_dir / CHECKPOINT).unlink(missing_ok=True)  # a finished run needs no resume point
    outcome.wall_s = time.perf_counter() - t0
    return outcome


class CheckpointClock:
    """When the next checkpoint is due: `every` frames after the last, and not before the run has spent
    `1 / share` (> 0) times the last write's duration since it (0 frames: never)."""

    def __init__(self, every: int, share: float, first: int) -> None:
        self.every, self.share = every, share
        self.last_frame, self.last_time, self.wait_s = first, time.perf_counter(), 0.0

    def due(self, done: int) -> bool:
        if self.every <= 0 or done - self.last_frame < self.every:
            return False
        return time.perf_counter() - self.last_time >= self.wait_s

    def written(self, done: int, write_s: float) -> None:
        self.last_frame, self.last_time = done, time.perf_counter()
        self.wait_s = write_s / self.share


def _write_loops(outcome: RunOutcome, writer: RunWriter, start: int) -> None:
    """The corrected poses as the run's (the odometry's kept beside), loops.csv and anchors.csv, in frame numbers."""
    from nfslam.loops.replay import anchor_rows, loop_rows
    from nfslam.results import write_anchors, write_loops

    closer = outcome.pipeline.loops
    writer.replace_poses(closer.poses())
    write_loops(writer.run_dir, loop_rows(closer, start))
    if outcome.pipeline.anchors is not None:
        write_anchors(writer.run_dir, anchor_rows(closer, start))
    outcome.loops = sum(loop.kind == "loop" for loop in closer.loops)
    outcome.anchors = len(closer.loops) - outcome.loops


def _write_mesh(
    outcome: RunOutcome, writer: RunWriter, resolution: float | None, levels: int | None, color_by_level: bool
) -> None:
    """The run's mesh.ply and, with semantics on, its per-vertex classes (mesh_labels.npy) beside it."""
    from nfslam.mesh import MESH_LABELS, label_mesh

    pipeline = outcome.pipeline
    m = pipeline.mesh(resolution, levels, color_by_level)
    outcome.triangles = len(m.triangles)
    labels = label_mesh(pipeline.field, m) if pipeline.field.has_semantics else None
    closer = pipeline.loops
    if closer is not None and closer.loops and closer.options.mesh_follows:
        from nfslam.loops.meshfollow import follow_corrections

        mapped = pipeline.mapper.mapped_frames  # the training clock counts mapped frames only
        m = follow_corrections(m, pipeline.field, np.stack(closer.odometry)[mapped], closer.poses()[mapped])
    outcome.mesh_path = writer.write_mesh(m)
    # A stale file from an earlier semantic run must not stay beside a mesh without classes.
    labels_path = outcome.run_dir / MESH_LABELS
    if labels is None:
        labels_path.unlink(missing_ok=True)
    else:
        np.save(labels_path, labels)
        outcome.labels_path = labels_path


def run_slam(
    sequence: Sequence,
    run_dir: Path,
    frames: tuple[int, int] | None = None,
    on_frame: Callable[[int], None] | None = None,
    overwrite: bool = False,
    config: RunConfig | None = None,
) -> Path:
    """`nfslam compare`'s entry: SLAM with `config` (default: the dataset's default preset), no mesh."""
    from nfslam.runconfig import load_run_config

    cfg = config or load_run_config(default_preset(sequence))
    span = frames or (0, len(sequence))
    run_pipeline(
        cfg, sequence, run_dir, span, "nfslam", overwrite=overwrite,
        on_frame=None if on_frame is None else (lambda r: on_frame(r.index)),
    )  # fmt: skip
    return Path(run_dir)


def default_preset(sequence: Sequence) -> str:
    """The preset a dataset runs with unless told otherwise: street scale for KITTI and for the simulator's
    sequences (streets seen by the same 64-beam sensor, in KITTI's layout), finer for the rest.

    Why `kitti` for simulated streets too: it is the preset the tracking benchmarks cover. On the simulated
    town, `synthetic` (0.1 m) lost its height by 16-25 cm at frames where its coarse 0.4 m level pulled the
    scan down (ATE 0.50 m over 564 scans, 23 frames flagged), where `kitti` held (0 flagged)."""
    if sequence.dataset == "kitti":
        return "kitti"
    if sequence.dataset == "maicity":
        return "maicity"
    return "synthetic"
