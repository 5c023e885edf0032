"""`nfslam run` as a library call: what the user asked for (`RunRequest`), resolved into what the runner
needs (`PreparedRun`) with every check done before any work starts, so that a bad option or a conflict
with an existing run directory costs nothing and changes nothing; then the run itself.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from nfslam.datasets import Sequence
from nfslam.datasets.selection import LoaderOptions, open_with, select_frames
from nfslam.errors import InputError

if TYPE_CHECKING:
    from nfslam.pipeline import FrameResult
    from nfslam.runconfig import RunConfig
    from nfslam.runner import RunOutcome

METHOD_SLAM = "nfslam"
METHOD_MAP = "nfslam-map"  # mapping with given poses: the paper's "ground-truth poses" row


@dataclass(frozen=True)
class RunRequest:
    """A run as `nfslam run` takes it; None where an option was not given."""

    dataset: str = "kitti"
    root: Path | None = None
    seq: str | None = None
    poses: str | None = None  # "gt" or a pose file: map with known poses instead of SLAM
    config: str | None = None  # a preset name or YAML file; None: the dataset's default preset
    frames: str | None = None  # a:b or a:b:step
    output: Path = Path("results")
    tag: str | None = None
    overwrite: bool = False
    resume: bool = False
    checkpoint_every: int = 50
    mesh: bool = False
    mesh_resolution: float | None = None
    mesh_levels: int | None = None
    color_by_level: bool = False
    overrides: dict[str, Any] = field(default_factory=dict)  # nested config keys, as the options set them
    loader: LoaderOptions = field(default_factory=LoaderOptions)


@dataclass
class PreparedRun:
    """A checked run, ready to go: `run` starts the work."""

    request: RunRequest  # as run: with the demo's data, preset and mesh where it is the demo
    config: RunConfig
    sequence: Sequence  # the selected sequence (a strided view for a:b:step)
    span: tuple[int, int]
    known: np.ndarray | None  # given poses of the selected frames, or None for SLAM
    method: str
    run_dir: Path
    resumed: int  # frames of the span a resumed run has done already (0 for a new run)
    demo: bool

    def run(self, on_frame: Callable[[FrameResult], None] | None = None) -> RunOutcome:
        """Process the frames into the run directory (`runner.run_pipeline`), `on_frame` after each."""
        from nfslam.runner import run_pipeline

        r = self.request
        return run_pipeline(
            self.config, self.sequence, self.run_dir, self.span, self.method, poses=self.known, tag=r.tag,
            overwrite=r.overwrite, resume=r.resume, checkpoint_every=r.checkpoint_every, mesh=r.mesh,
            mesh_resolution=r.mesh_resolution, mesh_levels=r.mesh_levels, color_by_level=r.color_by_level,
            on_frame=on_frame,
        )  # fmt: skip


def prepare_run(request: RunRequest, announce: Callable[[str], None] | None = None) -> PreparedRun:
    """Resolve and check `request`: InputError for anything that would stop the run. With no data named
    at all it becomes the demo (`nfslam.demo`; `announce` hears when its data is first made)."""
    from nfslam.demo import DEMO_PRESET, demo_data, is_demo
    from nfslam.pipeline import check_semantic_input, given_poses, resolve_device
    from nfslam.results import check_run_dir, run_dir_name

    demo = is_demo(request.dataset, request.root, request.seq)
    r = _as_demo(request, demo_data(announce), DEMO_PRESET) if demo else request
    if r.mesh_resolution is not None and r.mesh_resolution <= 0:
        raise InputError(None, f"--mesh-resolution must be > 0, not {r.mesh_resolution}")
    config, sequence = _config_and_sequence(r)
    resolve_device(config.device)  # a bad --device fails here, before the progress bar starts
    check_semantic_input(config, sequence)
    if r.mesh_levels is not None and not 1 <= r.mesh_levels <= config.field.levels:
        raise InputError(None, f"--mesh-levels must be in 1..{config.field.levels}, not {r.mesh_levels}")
    selected, span = select_frames(sequence, r.frames)
    # --poses gives one pose per scan of the whole sequence; a strided view takes its scans' rows.
    known = None if r.poses is None else given_poses(sequence, r.poses)[np.asarray(selected.rows)]
    method = METHOD_SLAM if known is None else METHOD_MAP
    run_dir = r.output / run_dir_name(selected, method, r.tag)
    check_run_dir(run_dir, r.overwrite, r.resume)  # before the pipeline: a conflict costs nothing
    resumed = resume_point(run_dir) - span[0] if r.resume else 0
    return PreparedRun(r, config, selected, span, known, method, run_dir, resumed, demo)


def _as_demo(request: RunRequest, root: Path, preset: str) -> RunRequest:
    """The demo's request: its data, its preset unless one was given, a mesh, and a fresh run directory
    each time unless it is resumed."""
    return dataclasses.replace(
        request,
        root=root,
        config=request.config or preset,
        mesh=True,
        overwrite=request.overwrite or not request.resume,
    )


def _config_and_sequence(request: RunRequest) -> tuple[RunConfig, Sequence]:
    """The run's config and its sequence. A given preset's `dataset` section (with the options' overrides)
    chooses the loader options; without one the sequence chooses the preset (`runner.default_preset`)."""
    from nfslam.runconfig import load_run_config
    from nfslam.runner import default_preset

    r = request
    if r.config is None:
        sequence = open_with(r.dataset, r.root, r.seq, r.loader)
        return load_run_config(default_preset(sequence), r.overrides), sequence
    config = load_run_config(r.config, r.overrides)
    ds = config.dataset
    loader = dataclasses.replace(r.loader, pose_source=ds.pose_source, vertical_correction=ds.vertical_correction)
    return config, open_with(r.dataset, r.root, r.seq, loader)


def resume_point(run_dir: Path) -> int:
    """The frame a resumed run continues from; an unreadable checkpoint fails here, before any work."""
    from nfslam.checkpoint import CHECKPOINT, load_checkpoint

    return int(load_checkpoint(run_dir / CHECKPOINT)["next_frame"])
