"""`nfslam run`: SLAM (or mapping with given poses) on a sequence, writing a run directory."""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from nfslam.cli import app
from nfslam.cli.console import console, err_console
from nfslam.cli.options import (
    CalibOpt,
    ConfigOpt,
    DatasetOpt,
    FramesOpt,
    GtPosesOpt,
    PoseSourceOpt,
    RootOpt,
    SeqOpt,
    VerticalCorrectionOpt,
    frames_label,
    open_from_cli,
    select_frames,
)
from nfslam.errors import InputError

METHOD_SLAM = "nfslam"
METHOD_MAP = "nfslam-map"  # mapping with given poses: the paper's "ground-truth poses" row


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
    poses: Annotated[
        str | None,
        typer.Option(
            "--poses",
            help="Map with known poses: 'gt' (the dataset's ground truth) or a KITTI/TUM pose file in the "
            "frame of the dataset's ground-truth file (as a run's poses_kitti.txt), one pose per scan.",
        ),
    ] = None,
    config: ConfigOpt = None,
    frames: FramesOpt = None,
    output: Annotated[Path, typer.Option("--output", "-o", help="Folder the run directory is created in.")] = Path(
        "results"
    ),
    tag: Annotated[str | None, typer.Option("--tag", help="Suffix of the run directory name.")] = None,
    overwrite: Annotated[bool, typer.Option("--overwrite", help="Replace an existing run directory.")] = False,
    resume: Annotated[
        bool, typer.Option("--resume", help="Continue a killed or interrupted run from its last checkpoint.")
    ] = False,
    checkpoint_every: Annotated[
        int, typer.Option("--checkpoint-every", help="Frames between checkpoints (0: none).")
    ] = 50,
    device: Annotated[str | None, typer.Option("--device", help="cpu or cuda. Overrides config key device.")] = None,
    mesh: Annotated[bool, typer.Option("--mesh/--no-mesh", help="Write mesh.ply after the last frame.")] = False,
    mesh_resolution: Annotated[
        float | None,
        typer.Option("--mesh-resolution", help="Marching-cubes cell size (m). Default: field.resolution."),
    ] = None,
    mesh_levels: Annotated[
        int | None,
        typer.Option("--mesh-levels", help="Mesh only the N coarsest levels' prediction (default: all)."),
    ] = None,
    color_by_level: Annotated[
        bool,
        typer.Option("--color-by-level", help="Colour the mesh by what the finer levels add to the coarsest."),
    ] = False,
    resolution: Annotated[
        float | None, typer.Option("--resolution", help="Finest level edge (m). Overrides config key field.resolution.")
    ] = None,
    levels: Annotated[
        int | None, typer.Option("--levels", help="Learnable levels. Overrides config key field.levels.")
    ] = None,
    iters: Annotated[
        int | None, typer.Option("--iters", help="Mapping iterations per frame. Overrides config key mapping.iters.")
    ] = None,
    batch_size: Annotated[
        int | None,
        typer.Option("--batch-size", help="Samples per iteration. Overrides config key mapping.batch_size."),
    ] = None,
    voxel_size: Annotated[
        float | None,
        typer.Option("--voxel-size", help="Scan down-sampling (m). Overrides config key mapping.voxel_size."),
    ] = None,
    loss: Annotated[str | None, typer.Option("--loss", help="mse or bce. Overrides config key mapping.loss.")] = None,
    replay: Annotated[
        bool | None,
        typer.Option(
            "--replay/--no-replay", help="Replay near the sensor. Overrides config key mapping.replay.enabled."
        ),
    ] = None,
    min_range: Annotated[
        float | None, typer.Option("--min-range", help="Metres. Overrides config key preprocess.min_range.")
    ] = None,
    max_range: Annotated[
        float | None, typer.Option("--max-range", help="Metres. Overrides config key preprocess.max_range.")
    ] = None,
    semantics: Annotated[
        bool | None,
        typer.Option(
            "--semantics/--no-semantics",
            help="Learn SemanticKITTI classes with the geometry (needs labels/*.label); the mesh is coloured "
            "by class and mesh_labels.npy written. Overrides config key semantics.enabled.",
        ),
    ] = None,
    semantic_encoding: Annotated[
        str | None,
        typer.Option("--semantic-encoding", help="onehot or embedding. Overrides config key semantics.encoding."),
    ] = None,
    pose_source: PoseSourceOpt = None,
    vertical_correction: VerticalCorrectionOpt = None,
    gt_poses: GtPosesOpt = None,
    calib: CalibOpt = None,
) -> None:
    """SLAM in a neural field (or mapping with --poses gt|FILE); writes a run directory.

    With no dataset given (no --root and no $NFSLAM_KITTI_ROOT), runs the built-in demo: the simulator's
    tiny preset (made once, in a cache folder), SLAM with the tiny preset, a mesh, and their evaluation.
    """
    from nfslam.pipeline import FrameResult, check_semantic_input, given_poses, resolve_device
    from nfslam.results import check_run_dir, run_dir_name
    from nfslam.runconfig import load_run_config
    from nfslam.runner import default_preset, run_pipeline

    demo = root is None and seq is None and dataset == "kitti" and not os.environ.get("NFSLAM_KITTI_ROOT")
    if demo:
        root = _demo_data()
        config = config or "tiny"
        mesh = True
        overwrite = overwrite or not resume

    overrides = _overrides(
        device=device,
        field__resolution=resolution,
        field__levels=levels,
        mapping__iters=iters,
        mapping__batch_size=batch_size,
        mapping__voxel_size=voxel_size,
        mapping__loss=loss,
        mapping__replay__enabled=replay,
        preprocess__min_range=min_range,
        preprocess__max_range=max_range,
        dataset__pose_source=pose_source,
        dataset__vertical_correction=vertical_correction,
        semantics__enabled=semantics,
        semantics__encoding=semantic_encoding,
    )
    if mesh_resolution is not None and mesh_resolution <= 0:
        raise InputError(None, f"--mesh-resolution must be > 0, not {mesh_resolution}")
    ds_options = load_run_config(config, overrides).dataset if config else None
    sequence = open_from_cli(
        dataset,
        root,
        seq,
        pose_source if ds_options is None else ds_options.pose_source,
        vertical_correction if ds_options is None else ds_options.vertical_correction,
        gt_poses,
        calib,
    )
    cfg = load_run_config(config or default_preset(sequence), overrides)
    resolve_device(cfg.device)  # a bad --device fails here, before the progress bar starts
    check_semantic_input(cfg, sequence)
    if mesh_levels is not None and not 1 <= mesh_levels <= cfg.field.levels:
        raise InputError(None, f"--mesh-levels must be in 1..{cfg.field.levels}, not {mesh_levels}")
    selected, (start, stop) = select_frames(sequence, frames)
    # --poses gives one pose per scan of the whole sequence; a strided view takes its scans' rows.
    known = None if poses is None else given_poses(sequence, poses)[np.asarray(selected.rows)]
    sequence = selected
    method = METHOD_SLAM if known is None else METHOD_MAP
    run_dir = output / run_dir_name(sequence, method, tag)
    check_run_dir(run_dir, overwrite, resume)  # before the progress bar and the pipeline: a conflict costs nothing
    resumed = _resume_point(run_dir) - start if resume else 0
    gt = sequence.gt_poses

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
        task = progress.add_task(
            "slam" if known is None else "mapping", total=stop - start, frame=start, fps=0.0, ate=""
        )

        def record(result: FrameResult) -> None:
            if gt is not None:
                errors.append(float(np.linalg.norm(result.pose[:3, 3] - gt[result.index][:3, 3])))
            elapsed = time.perf_counter() - t_start
            done = progress.tasks[0].completed + 1
            ate = f"ATE {np.sqrt(np.mean(np.square(errors))):.3f} m (no alignment)" if errors else ""
            progress.update(task, advance=1, frame=result.index, fps=done / max(elapsed, 1e-9), ate=ate)

        progress.update(task, completed=resumed)
        outcome = run_pipeline(
            cfg, sequence, run_dir, (start, stop), method, poses=known, tag=tag, overwrite=overwrite,
            resume=resume, checkpoint_every=checkpoint_every, mesh=mesh, mesh_resolution=mesh_resolution,
            mesh_levels=mesh_levels, color_by_level=color_by_level, on_frame=record,
        )  # fmt: skip

    pipeline = outcome.pipeline
    table = Table(title=f"{sequence.name}  {method}", show_header=False)
    table.add_column("key", style="bold")
    table.add_column("value")
    table.add_row("run directory", str(run_dir))
    table.add_row(
        "frames",
        f"{outcome.frames_done} ({frames_label(sequence, (start, stop))})"
        + (f", resumed at {outcome.resumed_at}" if resume else ""),
    )
    if outcome.step_ms:
        mean = sum(outcome.step_ms) / len(outcome.step_ms)
        table.add_row("time per frame", f"{mean:.0f} ms ({1000.0 / mean:.2f} fps), track + map")
    if known is None:
        table.add_row("tracking fall-backs", f"{outcome.flagged} frames (flagged in timings.csv)")
    table.add_row("wall time", f"{outcome.wall_s:.1f} s")
    voxels = pipeline.field.num_voxels()
    table.add_row("voxels per level", " / ".join(f"{v:,}" for v in voxels) + " (coarse → fine)")
    memory = (pipeline.field.memory_bytes() + pipeline.mapper.memory_bytes()) / 2**20
    table.add_row("map memory", f"{memory:.1f} MiB")
    if outcome.mesh_path:
        table.add_row("mesh", f"{outcome.mesh_path} ({outcome.triangles:,} triangles)")
    if pipeline.field.has_semantics:
        sem = pipeline.field.semantic_memory_bytes() / 2**20
        table.add_row("semantic memory", f"{sem:.1f} MiB of the map (features, MLPs)")
        if outcome.labels_path:
            table.add_row("mesh classes", f"{outcome.labels_path} (evaluate: nfslam eval-mesh RUN --semantics)")
    console.print(table)
    if demo:
        _demo_summary(run_dir)


def _resume_point(run_dir: Path) -> int:
    """The frame a resumed run continues from; an unreadable checkpoint fails here, before any work."""
    from nfslam.checkpoint import CHECKPOINT, load_checkpoint

    return int(load_checkpoint(run_dir / CHECKPOINT)["next_frame"])


DEMO_CACHE = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "nfslam"


def _demo_data() -> Path:
    """The simulator's tiny preset, written once into the cache folder."""
    from nfslam.simulate import PRESETS, simulate

    out = DEMO_CACHE / "sim-tiny"
    if not (out / "simulation.yaml").is_file():
        err_console.print(f"simulating the tiny preset into {out} (once) ...", highlight=False)
        simulate(out, PRESETS["tiny"], force=True)
    return out


def _demo_summary(run_dir: Path) -> None:
    """ATE and mesh quality of the demo run, through the evaluation harness (also into metrics.json)."""
    from nfslam.evaluation.ate import evaluate_pair, pair_from_run
    from nfslam.evaluation.mesh_metrics import MeshEvalOptions, evaluate_mesh
    from nfslam.results import MESH, Run, write_metrics

    run = Run.load(run_dir)
    ate = evaluate_pair(pair_from_run(run))
    write_metrics(run_dir, "ate", ate.as_dict())
    table = Table(title="nfslam on the simulated tiny sequence", show_header=False)
    table.add_column("metric", style="bold")
    table.add_column("value", justify="right")
    table.add_row("frames", str(ate.frames))
    table.add_row(
        "ATE (SE(3)-aligned)", f"{ate.ate['rmse']:.3f} m ({ate.ate_percent:.2f} % of {ate.path_length:.1f} m)"
    )
    if (run_dir / MESH).is_file() and run.sequence().gt_map is not None:
        try:
            mesh = evaluate_mesh(run_dir / MESH, run.sequence().gt_map, MeshEvalOptions(sample_density=2500.0))
        except InputError as exc:  # e.g. a mesh that lies off the ground truth after a tracking failure
            table.add_row("mesh", f"not evaluated: {exc.problem}")
        else:
            write_metrics(run_dir, "mesh", mesh.as_dict())
            acc, comp = mesh.accuracy * 100, mesh.completeness * 100
            table.add_row("mesh accuracy / completeness", f"{acc:.1f} / {comp:.1f} cm")
            table.add_row("mesh Chamfer-L1", f"{mesh.chamfer_l1 * 100:.1f} cm")
            table.add_row("mesh F-score @ 10 cm", f"{mesh.fscore:.1f} %")
    table.add_row("fps (track + map)", f"{run.fps():.2f}" if run.fps() else "–")
    console.print(table)
