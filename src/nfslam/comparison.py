"""What `nfslam compare` computes: each method's run on each sequence (run, or reused when a finished run
of the same frames and configuration exists), and the Table-I-style table of their figures.

Rows are methods, column groups are sequences (ATE m, ATE %), plus fps; the best value of each column is
bold, as in the paper's Table I. It prints through `evaluation.tables`, as `eval-ate` does.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from nfslam.datasets import Sequence
from nfslam.errors import InputError
from nfslam.evaluation.tables import Column, emphasise_best
from nfslam.results import Run, run_dir_name

if TYPE_CHECKING:
    from nfslam.runconfig import RunConfig

METHODS = ("kiss-icp", "icp", "genz-icp", "nfslam")
Runner = Callable[[Sequence, Path, tuple[int, int], Callable[[int], None]], Path]
Selection = tuple[Sequence, tuple[int, int]]  # a sequence (or strided view) and its frame range


@dataclass
class CompareRuns:
    """The run of each (method, sequence name) a comparison shows, and what was done to get it."""

    runs: dict[tuple[str, str], Run] = field(default_factory=dict)
    ran: list[str] = field(default_factory=list)  # "method on sequence" labels
    reused: list[str] = field(default_factory=list)
    failed: dict[str, str] = field(default_factory=dict)  # label: why it could not run


class MethodUnavailable(ValueError):
    """A method that cannot run here (an unknown name); the message says why."""


def run_or_reuse(
    selections: list[Selection],
    methods: list[str],
    output: Path,
    rerun: bool = False,
    baseline_config: Path | None = None,
    config: str | None = None,
    start: Callable[[str, int], Callable[[int], None]] | None = None,
) -> CompareRuns:
    """Each method's run on each selection in `output`, through `run_one`; `start(label, frames)` gives the
    per-frame callback of each run started (a progress bar's task)."""
    from nfslam.runconfig import load_run_config
    from nfslam.runner import default_preset

    out = CompareRuns()
    for sequence, span in selections:
        slam_config = load_run_config(config or default_preset(sequence)) if "nfslam" in methods else None
        for method in methods:
            run_dir = output / run_dir_name(sequence, method)
            label = f"{method} on {sequence.name}"
            begin = functools.partial(start, label, span[1] - span[0]) if start is not None else None
            try:
                outcome = run_one(method, sequence, span, run_dir, rerun, baseline_config, slam_config, begin)
            except MethodUnavailable as why:
                out.failed[label] = str(why)
                continue
            (out.reused if outcome == "reused" else out.ran).append(label)
            out.runs[(method, sequence.name)] = Run.load(run_dir)
    return out


def run_one(
    method: str,
    sequence: Sequence,
    span: tuple[int, int],
    run_dir: Path,
    rerun: bool = False,
    baseline_config: Path | None = None,
    slam_config: RunConfig | None = None,
    start: Callable[[], Callable[[int], None]] | None = None,
) -> str:
    """One method's run in `run_dir`: "reused" when a finished run of the same frames is there (nfslam: made
    with `slam_config`), else "ran" once it is made (`start()` gives its per-frame callback). The one body
    of the serial loop and of a Dask task (`sweep.execute`); MethodUnavailable for a method that cannot run."""
    from nfslam.results import to_plain
    from nfslam.runconfig import config_dict

    wanted = to_plain(config_dict(slam_config)) if method == "nfslam" and slam_config else None
    if not rerun and is_complete(run_dir, sequence, span, wanted):
        return "reused"
    runner = method_runner(method, baseline_config, slam_config)
    if isinstance(runner, str):
        raise MethodUnavailable(runner)
    runner(sequence, run_dir, span, start() if start is not None else lambda _i: None)
    return "ran"


def is_complete(run_dir: Path, sequence: Sequence, span: tuple[int, int], config: dict | None = None) -> bool:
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


def comparison_table(
    compared: CompareRuns, methods: list[str], sequences: list[Sequence]
) -> tuple[list[dict], list[Column]]:
    """Every run evaluated against its sequence's ground truth (`evaluate_for_compare`), as the rows and
    columns of the table (`compare_rows`)."""
    by_name = {s.name: s for s in sequences}
    results = {key: evaluate_for_compare(run, by_name[key[1]]) for key, run in compared.runs.items()}
    return compare_rows(results, methods, [s.name for s in sequences])


def method_runner(
    method: str, baseline_config: Path | None = None, slam_config: RunConfig | None = None
) -> Runner | str:
    """A function that runs `method` into a run directory, or the reason it cannot run here; nfslam runs
    with `slam_config` (default: the dataset's default preset)."""
    from nfslam.baselines import BASELINES, load_baseline_settings, run_baseline

    if method in BASELINES:
        settings = load_baseline_settings(baseline_config)

        def run(sequence: Sequence, run_dir: Path, frames: tuple[int, int], on_frame: Callable[[int], None]) -> Path:
            return run_baseline(method, sequence, run_dir, settings, frames, overwrite=True, on_frame=on_frame)

        return run
    if method == "nfslam":
        return _nfslam_runner(slam_config)
    return f"unknown method '{method}'"


def _nfslam_runner(config: RunConfig | None) -> Runner:
    from nfslam.runner import run_slam

    def run(sequence: Sequence, run_dir: Path, frames: tuple[int, int], on_frame: Callable[[int], None]) -> Path:
        return run_slam(sequence, run_dir, frames=frames, on_frame=on_frame, overwrite=True, config=config)

    return run


def evaluate_for_compare(run: Run, sequence: Sequence) -> dict[str, float | None]:
    """ATE (m), ATE (%) and fps of one run through the evaluation harness; also recorded in metrics.json.

    The reference is `sequence`'s ground-truth file (the one this compare asked for, e.g. SemanticKITTI's
    poses), not necessarily the one the run was first made with: the estimate does not depend on it.
    """
    from nfslam.evaluation.ate import evaluate_pair, pair_from_run
    from nfslam.results import write_metrics

    if sequence.gt_pose_file is None:
        return {"ate": None, "ate_pct": None, "fps": run.fps()}
    result = evaluate_pair(pair_from_run(run, gt_file=sequence.gt_pose_file), align="se3")
    write_metrics(run.run_dir, "ate", result.as_dict())
    return {"ate": result.ate["rmse"], "ate_pct": result.ate_percent, "fps": run.fps()}


def compare_rows(
    results: dict[tuple[str, str], dict[str, float | None]], methods: list[str], sequences: list[str]
) -> tuple[list[dict], list[Column]]:
    """Rows (one per method: per sequence ATE [m] and ATE [%], mean fps) and their columns, for
    `evaluation.tables.render`; the lowest ATE and the highest fps of each column are emphasised."""
    columns = [Column("method", "Method", numeric=False)]
    for s in sequences:
        columns += [Column(f"{s}/ate", f"{s}\nATE [m]", "{:.3f}"), Column(f"{s}/ate_pct", f"{s}\nATE [%]", "{:.2f}")]
    columns.append(Column("fps", "fps", "{:.1f}"))
    shown = [m for m in methods if any((m, s) in results for s in sequences)] or methods
    rows = []
    for m in shown:
        row: dict = {"method": m}
        for s in sequences:
            got = results.get((m, s), {})
            row[f"{s}/ate"], row[f"{s}/ate_pct"] = got.get("ate"), got.get("ate_pct")
        fps = [results[(m, s)]["fps"] for s in sequences if (m, s) in results and results[(m, s)]["fps"]]
        row["fps"] = sum(fps) / len(fps) if fps else None  # type: ignore[arg-type]
        rows.append(row)
    emphasise_best(rows, [c.key for c in columns[1:]], higher={"fps"})
    return rows, columns
