"""`nfslam compare`: run each method that has no run yet, evaluate all, print one Table-I-style table."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from nfslam.cli import app
from nfslam.cli.console import console, err_console
from nfslam.cli.options import (
    CalibOpt,
    ConfigOpt,
    CsvOpt,
    DatasetOpt,
    FramesOpt,
    GtPosesOpt,
    MarkdownOpt,
    PoseSourceOpt,
    RootOpt,
    VerticalCorrectionOpt,
    open_from_cli,
    select_frames,
    table_style,
)
from nfslam.comparison import compare_rows, evaluate_for_compare, method_runner
from nfslam.datasets import Sequence
from nfslam.errors import InputError
from nfslam.results import Run, run_dir_name

METHODS = ("kiss-icp", "icp", "nfslam")


@app.command("compare")
def compare(
    dataset: DatasetOpt = "kitti",
    root: RootOpt = None,
    seq: Annotated[
        str | None,
        typer.Option(
            "--seq",
            "-s",
            help="Sequences, comma-separated: 00,05. Default: the loader's own (KITTI 00, MaiCity 01; the folder "
            "loader's --root is its one sequence).",
        ),
    ] = None,
    baselines: Annotated[
        str, typer.Option("--baselines", "-b", help=f"Methods, comma-separated: {', '.join(METHODS)}.")
    ] = "kiss-icp,icp",
    output: Annotated[Path, typer.Option("--output", "-o", help="Folder of run directories.")] = Path("results"),
    frames: FramesOpt = None,
    rerun: Annotated[bool, typer.Option("--rerun", help="Run methods again even when their run exists.")] = False,
    baseline_config: Annotated[
        Path | None, typer.Option("--baseline-config", help="Baseline parameters (default configs/baselines.yaml).")
    ] = None,
    config: ConfigOpt = None,
    markdown: MarkdownOpt = False,
    csv: CsvOpt = False,
    pose_source: PoseSourceOpt = None,
    vertical_correction: VerticalCorrectionOpt = None,
    gt_poses: GtPosesOpt = None,
    calib: CalibOpt = None,
) -> None:
    """Run KISS-ICP, ICP (and nfslam) on sequences and compare their ATE in one table (the paper's Table I).

    An existing nfslam run is reused only if it was made with the preset asked for now (`--config`, or the
    dataset's default), so that the table never shows one preset's figures under another's name."""
    from nfslam.evaluation.tables import render
    from nfslam.results import to_plain
    from nfslam.runconfig import config_dict, load_run_config
    from nfslam.runner import default_preset

    style = table_style(markdown, csv)
    methods = _methods(baselines)
    opened = [
        open_from_cli(dataset, root, s, pose_source, vertical_correction, gt_poses, calib) for s in _sequence_ids(seq)
    ]
    selections = [select_frames(sequence, frames) for sequence in opened]  # a:b:step: strided views
    sequences = [sequence for sequence, _ in selections]
    ran, reused, failed = [], [], {}
    runs: dict[tuple[str, str], Run] = {}
    with Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeRemainingColumn(),
        console=err_console,
        transient=False,
    ) as progress:
        for sequence, span in selections:
            slam_config = load_run_config(config or default_preset(sequence)) if "nfslam" in methods else None
            for method in methods:
                run_dir = output / run_dir_name(sequence, method)
                label = f"{method} on {sequence.name}"
                wanted = to_plain(config_dict(slam_config)) if method == "nfslam" and slam_config else None
                if not rerun and _complete(run_dir, sequence, span, wanted):
                    reused.append(label)
                    runs[(method, sequence.name)] = Run.load(run_dir)
                    continue
                runner = method_runner(method, baseline_config, slam_config)
                if isinstance(runner, str):
                    failed[label] = runner
                    continue
                task = progress.add_task(label, total=span[1] - span[0])
                runner(sequence, run_dir, span, lambda _i, t=task: progress.advance(t))
                ran.append(label)
                runs[(method, sequence.name)] = Run.load(run_dir)

    by_name = {s.name: s for s in sequences}
    results = {key: evaluate_for_compare(run, by_name[key[1]]) for key, run in runs.items()}
    rows, columns = compare_rows(results, methods, [s.name for s in sequences])
    render(rows, columns, style, console, title="ATE after SE(3) alignment")
    if ran:
        err_console.print(f"ran: {', '.join(ran)}")
    if reused:
        err_console.print(f"reused existing runs (--rerun to redo): {', '.join(reused)}")
    for label, why in failed.items():
        err_console.print(f"[yellow]could not run[/] {label}: {why}")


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


def _complete(run_dir: Path, sequence: Sequence, span: tuple[int, int], config: dict | None = None) -> bool:
    """A finished run over the same frames (and, given `config`, made with that configuration) exists;
    anything else is run again. Frames compare as the ground-truth rows they stand for, so a strided run
    (`--frames a:b:step`) is never taken for another stride or range of the same length."""
    try:
        run = Run.load(run_dir)
        rows = run.rows
    except InputError:
        return False
    return (
        run.info.get("status") == "complete"
        and tuple(run.frames) == tuple(span)
        and rows == sequence.rows[span[0] : span[1]]
        and len(run.poses) == span[1] - span[0]
        and (config is None or run.info.get("config") == config)
    )
