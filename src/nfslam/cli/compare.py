"""`nfslam compare`: run each method that has no run yet, evaluate all, print one Table-I-style table.

What it computes (which runs to make or reuse, their evaluation, the table) is in `nfslam.comparison`.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from pathlib import Path

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from nfslam.cli import app
from nfslam.cli.console import console, err_console
from nfslam.cli.options import (
    BaselineConfigOpt,
    BaselinesOpt,
    CalibOpt,
    CompareOutputOpt,
    CompareSeqOpt,
    ConfigOpt,
    CsvOpt,
    DatasetOpt,
    FramesOpt,
    GtMapOpt,
    GtPosesOpt,
    MappingOpt,
    MarkdownOpt,
    PoseSourceOpt,
    RerunOpt,
    RootOpt,
    SampleDensityOpt,
    SchedulerOpt,
    VerticalCorrectionOpt,
    WorkersOpt,
    table_style,
)
from nfslam.comparison import METHODS, Selection, comparison_table, run_or_reuse
from nfslam.datasets.selection import LoaderOptions, frames_label, open_with, select_frames
from nfslam.errors import InputError
from nfslam.evaluation.mesh_metrics import MeshEvalOptions
from nfslam.mapping_table import MappingRequest, check_mapping_input, mapping_runs, mapping_table
from nfslam.sweep import Cluster, run_on_dask, sweep_tasks


@app.command("compare")
def compare(
    dataset: DatasetOpt = "kitti",
    root: RootOpt = None,
    seq: CompareSeqOpt = None,
    baselines: BaselinesOpt = "kiss-icp,icp",
    output: CompareOutputOpt = Path("results"),
    frames: FramesOpt = None,
    rerun: RerunOpt = False,
    baseline_config: BaselineConfigOpt = None,
    config: ConfigOpt = None,
    markdown: MarkdownOpt = False,
    csv: CsvOpt = False,
    pose_source: PoseSourceOpt = None,
    vertical_correction: VerticalCorrectionOpt = None,
    gt_poses: GtPosesOpt = None,
    calib: CalibOpt = None,
    mapping: MappingOpt = False,
    gt_map: GtMapOpt = None,
    sample_density: SampleDensityOpt = 10_000.0,
    workers: WorkersOpt = 0,
    scheduler: SchedulerOpt = None,
) -> None:
    """Run KISS-ICP, ICP, GenZ-ICP (and nfslam) on sequences and compare their ATE in one table (the paper's Table I);
    with --mapping, the mapping table (Table II) on one sequence.

    An existing nfslam run is reused only if it was made with the preset asked for now (`--config`, or the
    dataset's default), so that the table never shows one preset's figures under another's name."""
    from nfslam.evaluation.tables import render

    style = table_style(markdown, csv)
    loader = LoaderOptions(pose_source, vertical_correction, gt_poses, calib)
    opened = [open_with(dataset, root, s, loader) for s in _sequence_ids(seq)]
    selections = [select_frames(sequence, frames) for sequence in opened]  # a:b:step: strided views
    cluster = _cluster(workers, scheduler)
    if mapping:
        if cluster.enabled:
            raise InputError(None, "--mapping runs its four rows in this process: leave out --workers/--scheduler")
        request = MappingRequest(output, rerun, baseline_config, config)
        _compare_mapping(selections, request, MeshEvalOptions(sample_density=sample_density), gt_map, style)
        return
    methods = _methods(baselines)
    if cluster.enabled:
        tasks = sweep_tasks(selections, methods, output, rerun, baseline_config, config)
        with _progress() as start:
            compared = run_on_dask(tasks, cluster, _sweep_progress(start, len(tasks)))
    else:
        with _progress() as start:
            compared = run_or_reuse(selections, methods, output, rerun, baseline_config, config, start)
    rows, columns = comparison_table(compared, methods, [sequence for sequence, _ in selections])
    render(rows, columns, style, console, title="ATE after SE(3) alignment")
    _report(compared.ran, compared.reused, compared.failed)


def _compare_mapping(
    selections: list[Selection], request: MappingRequest, options: MeshEvalOptions, gt_map: Path | None, style: str
) -> None:
    """--mapping: the four rows' runs on the one selected sequence (made or reused), their meshes evaluated,
    printed as the paper's Table II; every input is checked before the first run starts."""
    from nfslam.evaluation.tables import render

    if len(selections) != 1:
        raise InputError(None, f"--mapping compares on one sequence, {len(selections)} were given (--seq)")
    sequence, span = selections[0]
    check_mapping_input(sequence, gt_map)
    options.check()
    with _progress() as start:
        made = mapping_runs((sequence, span), request, start)
    rows, columns = mapping_table(made, sequence, options, gt_map, note=_note)
    render(rows, columns, style, console, title=f"Mapping quality on {sequence.name} ({frames_label(sequence, span)})")
    _report(made.ran, made.reused, made.failed)


def _cluster(workers: int, scheduler: str | None) -> Cluster:
    """--workers / --scheduler as where the runs go; both at once is an input error."""
    if workers and scheduler:
        raise InputError(None, "--workers starts a local cluster and --scheduler uses an existing one: give one")
    return Cluster(workers=workers, scheduler=scheduler)


def _sweep_progress(start: Callable[[str, int], Callable[[int], None]], total: int) -> Callable[[str, str], None]:
    """One bar for the whole sweep, advanced as each task finishes; a failed task is named as it fails."""
    advance = start(f"{total} runs on Dask", total)

    def done(label: str, outcome: str) -> None:
        if outcome == "failed":
            err_console.print(f"[yellow]failed[/] {label}")
        advance(0)

    return done


def _note(text: str) -> None:
    err_console.print(f"[dim]note:[/] {text}", highlight=False, soft_wrap=True)


def _report(ran: list[str], reused: list[str], failed: dict[str, str]) -> None:
    """What was run, what was reused and what could not run, on stderr."""
    if ran:
        err_console.print(f"ran: {', '.join(ran)}")
    if reused:
        err_console.print(f"reused existing runs (--rerun to redo): {', '.join(reused)}")
    for label, why in failed.items():
        err_console.print(f"[yellow]could not run[/] {label}: {why}")


@contextlib.contextmanager
def _progress() -> Iterator[Callable[[str, int], Callable[[int], None]]]:
    """A progress bar on stderr with one task per run; yields what starts a task and returns its advance."""
    with Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeRemainingColumn(),
        console=err_console,
        transient=False,
    ) as progress:

        def start(label: str, total: int) -> Callable[[int], None]:
            task = progress.add_task(label, total=total)
            return lambda _index: progress.advance(task)

        yield start


def _methods(text: str) -> list[str]:
    """--baselines as a list of known methods; an InputError for an unknown one or for none at all."""
    methods = [m.strip() for m in text.split(",") if m.strip()]
    if not methods:
        raise InputError(None, f"--baselines '{text}' names no method (use {', '.join(METHODS)})")
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        raise InputError(None, f"unknown method '{unknown[0]}' (use {', '.join(METHODS)})")
    return methods


def _sequence_ids(text: str | None) -> list[str | None]:
    """--seq as a list; not given, the loader's default sequence ([None]: the folder loader has no ids, its
    root is the sequence). Given but naming none (`--seq ""`) is an error, not an empty comparison."""
    if text is None:
        return [None]
    ids = [s.strip() for s in text.split(",") if s.strip()]
    if not ids:
        raise InputError(None, f"--seq '{text}' names no sequence (give ids such as 00,05, or leave it out)")
    return ids
