"""What `nfslam compare` needs beyond the CLI: a runner per method and the Table-I-style table.

Rows are methods, column groups are sequences (ATE m, ATE %), plus fps; the best value of each column is
bold, as in the paper's Table I. It prints through `evaluation.tables`, as `eval-ate` does.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from nfslam.datasets import Sequence
from nfslam.evaluation.tables import EMPHASIS, Column
from nfslam.results import Run

if TYPE_CHECKING:
    from nfslam.runconfig import RunConfig

Runner = Callable[[Sequence, Path, tuple[int, int], Callable[[int], None]], Path]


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
    for c in columns[1:]:
        present = [r[c.key] for r in rows if r[c.key] is not None]
        if len(present) < 2:
            continue
        best = (max if c.key == "fps" else min)(present)
        for r in rows:
            if r[c.key] == best:
                r.setdefault(EMPHASIS, set()).add(c.key)
    return rows, columns
