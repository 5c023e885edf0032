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
    GtPosesOpt,
    MarkdownOpt,
    PoseSourceOpt,
    RerunOpt,
    RootOpt,
    VerticalCorrectionOpt,
    table_style,
)
from nfslam.comparison import METHODS, comparison_table, run_or_reuse
from nfslam.datasets.selection import LoaderOptions, open_with, select_frames
from nfslam.errors import InputError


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
) -> None:
    """Run KISS-ICP, ICP, GenZ-ICP (and nfslam) on sequences and compare their ATE in one table (the paper's Table I).

    An existing nfslam run is reused only if it was made with the preset asked for now (`--config`, or the
    dataset's default), so that the table never shows one preset's figures under another's name."""
    from nfslam.evaluation.tables import render

    style = table_style(markdown, csv)
    methods = _methods(baselines)
    loader = LoaderOptions(pose_source, vertical_correction, gt_poses, calib)
    opened = [open_with(dataset, root, s, loader) for s in _sequence_ids(seq)]
    selections = [select_frames(sequence, frames) for sequence in opened]  # a:b:step: strided views
    with _progress() as start:
        compared = run_or_reuse(selections, methods, output, rerun, baseline_config, config, start)
    rows, columns = comparison_table(compared, methods, [sequence for sequence, _ in selections])
    render(rows, columns, style, console, title="ATE after SE(3) alignment")
    if compared.ran:
        err_console.print(f"ran: {', '.join(compared.ran)}")
    if compared.reused:
        err_console.print(f"reused existing runs (--rerun to redo): {', '.join(compared.reused)}")
    for label, why in compared.failed.items():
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
