"""`nfslam run`: SLAM (or mapping with given poses) on a sequence, writing a run directory.

The command parses its options into a `runrequest.RunRequest`, prepares and runs it, and prints; what a
run computes (configs, checks, the demo's data and evaluation) is in `nfslam.runrequest` and `nfslam.demo`.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from nfslam.cli import app
from nfslam.cli.console import console, err_console
from nfslam.cli.options import (
    BatchSizeOpt,
    CalibOpt,
    CheckpointEveryOpt,
    ColorByLevelOpt,
    ConfigOpt,
    DatasetOpt,
    DeviceOpt,
    FramesOpt,
    GtPosesOpt,
    ItersOpt,
    LevelsOpt,
    LoopClosureOpt,
    LossOpt,
    MaxRangeOpt,
    MeshLevelsOpt,
    MeshOpt,
    MeshResolutionOpt,
    MinRangeOpt,
    OverwriteOpt,
    PosesOpt,
    PoseSourceOpt,
    ReplayOpt,
    ResolutionOpt,
    ResumeOpt,
    RootOpt,
    RunOutputOpt,
    SemanticEncodingOpt,
    SemanticsOpt,
    SeqOpt,
    TagOpt,
    VerticalCorrectionOpt,
    VoxelSizeOpt,
)
from nfslam.datasets.selection import LoaderOptions, frames_label
from nfslam.demo import DemoFigures, evaluate_demo
from nfslam.runrequest import PreparedRun, RunRequest, prepare_run

if TYPE_CHECKING:
    from nfslam.pipeline import FrameResult
    from nfslam.runner import RunOutcome


def _overrides(**keys: Any) -> dict[str, Any]:
    """Nested override dict from dotted config keys whose CLI value was given."""
    out: dict[str, Any] = {}
    for dotted, value in keys.items():
        if value is None:
            continue
        node = out
        *parents, leaf = dotted.split("__")
        for p in parents:
            node = node.setdefault(p, {})
        node[leaf] = value
    return out


@app.command("run")
def run(
    dataset: DatasetOpt = "kitti",
    root: RootOpt = None,
    seq: SeqOpt = None,
    poses: PosesOpt = None,
    config: ConfigOpt = None,
    frames: FramesOpt = None,
    output: RunOutputOpt = Path("results"),
    tag: TagOpt = None,
    overwrite: OverwriteOpt = False,
    resume: ResumeOpt = False,
    checkpoint_every: CheckpointEveryOpt = 50,
    device: DeviceOpt = None,
    mesh: MeshOpt = False,
    mesh_resolution: MeshResolutionOpt = None,
    mesh_levels: MeshLevelsOpt = None,
    color_by_level: ColorByLevelOpt = False,
    resolution: ResolutionOpt = None,
    levels: LevelsOpt = None,
    iters: ItersOpt = None,
    batch_size: BatchSizeOpt = None,
    voxel_size: VoxelSizeOpt = None,
    loss: LossOpt = None,
    replay: ReplayOpt = None,
    min_range: MinRangeOpt = None,
    max_range: MaxRangeOpt = None,
    semantics: SemanticsOpt = None,
    loop_closure: LoopClosureOpt = None,
    semantic_encoding: SemanticEncodingOpt = None,
    pose_source: PoseSourceOpt = None,
    vertical_correction: VerticalCorrectionOpt = None,
    gt_poses: GtPosesOpt = None,
    calib: CalibOpt = None,
) -> None:
    """SLAM in a neural field (or mapping with --poses gt|FILE); writes a run directory.

    With no dataset given (no --root and no $NFSLAM_KITTI_ROOT), runs the built-in demo: the simulator's
    tiny preset (made once, in a cache folder), SLAM with the tiny preset, a mesh, and their evaluation.
    """
    overrides = _overrides(
        device=device, field__resolution=resolution, field__levels=levels, mapping__iters=iters,
        mapping__batch_size=batch_size, mapping__voxel_size=voxel_size, mapping__loss=loss,
        mapping__replay__enabled=replay, preprocess__min_range=min_range, preprocess__max_range=max_range,
        dataset__pose_source=pose_source, dataset__vertical_correction=vertical_correction,
        semantics__enabled=semantics, semantics__encoding=semantic_encoding, loop_closure__enabled=loop_closure,
    )  # fmt: skip
    request = RunRequest(
        dataset=dataset, root=root, seq=seq, poses=poses, config=config, frames=frames, output=output, tag=tag,
        overwrite=overwrite, resume=resume, checkpoint_every=checkpoint_every, mesh=mesh,
        mesh_resolution=mesh_resolution, mesh_levels=mesh_levels, color_by_level=color_by_level,
        overrides=overrides, loader=LoaderOptions(pose_source, vertical_correction, gt_poses, calib),
    )  # fmt: skip
    prepared = prepare_run(request, announce=lambda text: err_console.print(text, highlight=False))
    with _progress(prepared) as on_frame:
        outcome = prepared.run(on_frame)
    console.print(_summary(prepared, outcome))
    if prepared.demo:
        console.print(_demo_table(evaluate_demo(prepared.run_dir)))


@contextlib.contextmanager
def _progress(prepared: PreparedRun) -> Iterator[Callable[[FrameResult], None]]:
    """A progress bar on stderr for the run's frames, with fps and the running ATE against the ground truth
    (no alignment); yields the per-frame callback that advances it."""
    start, stop = prepared.span
    gt = prepared.sequence.gt_poses
    progress = Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("frame {task.fields[frame]}"),
        TextColumn("{task.fields[fps]:.2f} fps"),
        TextColumn("{task.fields[ate]}"),
        TimeElapsedColumn(),
        console=err_console,
        transient=False,
    )
    t_start = time.perf_counter()
    errors: list[float] = []
    with progress:
        what = "slam" if prepared.known is None else "mapping"
        task = progress.add_task(what, total=stop - start, frame=start, fps=0.0, ate="")

        def record(result: FrameResult) -> None:
            if gt is not None:
                errors.append(float(np.linalg.norm(result.pose[:3, 3] - gt[result.index][:3, 3])))
            elapsed = time.perf_counter() - t_start
            done = progress.tasks[0].completed + 1
            ate = f"ATE {np.sqrt(np.mean(np.square(errors))):.3f} m (no alignment)" if errors else ""
            progress.update(task, advance=1, frame=result.index, fps=done / max(elapsed, 1e-9), ate=ate)

        progress.update(task, completed=prepared.resumed)
        yield record


def _summary(prepared: PreparedRun, outcome: RunOutcome) -> Table:
    """The run's summary: where it went, frames, speed, fall-backs, the map's size, the mesh."""
    sequence, pipeline, field = prepared.sequence, outcome.pipeline, outcome.pipeline.field
    table = Table(title=f"{sequence.name}  {prepared.method}", show_header=False)
    table.add_column("key", style="bold")
    table.add_column("value")
    table.add_row("run directory", str(prepared.run_dir))
    resumed = f", resumed at {outcome.resumed_at}" if prepared.request.resume else ""
    table.add_row("frames", f"{outcome.frames_done} ({frames_label(sequence, prepared.span)}){resumed}")
    if outcome.step_ms:
        mean = sum(outcome.step_ms) / len(outcome.step_ms)
        table.add_row("time per frame", f"{mean:.0f} ms ({1000.0 / mean:.2f} fps), track + map + loops")
    if prepared.known is None:
        table.add_row("tracking fall-backs", f"{outcome.flagged} frames (flagged in timings.csv)")
    if pipeline.loops is not None:
        checks = sum(c.kind == "loop" for c in pipeline.loops.checks)
        anchors = f", {outcome.anchors} anchors" if outcome.anchors else ""
        table.add_row(
            "loop closures", f"{outcome.loops} accepted of {checks} candidates registered{anchors} (loops.csv)"
        )
    table.add_row("wall time", f"{outcome.wall_s:.1f} s")
    table.add_row("voxels per level", " / ".join(f"{v:,}" for v in field.num_voxels()) + " (coarse → fine)")
    table.add_row("map memory", f"{pipeline.map_memory_mib():.1f} MiB")
    if outcome.mesh_path:
        table.add_row("mesh", f"{outcome.mesh_path} ({outcome.triangles:,} triangles)")
    if field.has_semantics:
        table.add_row("semantic memory", f"{field.semantic_memory_bytes() / 2**20:.1f} MiB of the map (features, MLPs)")
        if outcome.labels_path:
            table.add_row("mesh classes", f"{outcome.labels_path} (evaluate: nfslam eval-mesh RUN --semantics)")
    return table


def _demo_table(figures: DemoFigures) -> Table:
    """The demo's figures: ATE, mesh quality (or why the mesh was not evaluated), fps."""
    ate, mesh = figures.ate, figures.mesh
    table = Table(title="nfslam on the simulated tiny sequence", show_header=False)
    table.add_column("metric", style="bold")
    table.add_column("value", justify="right")
    table.add_row("frames", str(ate.frames))
    table.add_row(
        "ATE (SE(3)-aligned)", f"{ate.ate['rmse']:.3f} m ({ate.ate_percent:.2f} % of {ate.path_length:.1f} m)"
    )
    if figures.mesh_problem is not None:
        table.add_row("mesh", f"not evaluated: {figures.mesh_problem}")
    elif mesh is not None:
        table.add_row("mesh accuracy / completeness", f"{mesh.accuracy * 100:.1f} / {mesh.completeness * 100:.1f} cm")
        table.add_row("mesh Chamfer-L1", f"{mesh.chamfer_l1 * 100:.1f} cm")
        table.add_row("mesh F-score @ 10 cm", f"{mesh.fscore:.1f} %")
    table.add_row("fps (track + map)", f"{figures.fps:.2f}" if figures.fps else "–")
    return table
