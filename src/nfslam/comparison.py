"""What `nfslam compare` needs beyond the CLI: a runner per method and the Table-I-style table.

Rows are methods, column groups are sequences (ATE m, ATE %), plus fps; the best value of each column is
bold, as in the paper's Table I.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from rich.table import Table
from rich.text import Text

from nfslam.datasets import Sequence
from nfslam.results import Run

Runner = Callable[[Sequence, Path, tuple[int, int], Callable[[int], None]], Path]


def method_runner(method: str, baseline_config: Path | None = None) -> Runner | str:
    """A function that runs `method` into a run directory, or the reason it cannot run here."""
    from nfslam.baselines import BASELINES, load_baseline_settings, run_baseline

    if method in BASELINES:
        settings = load_baseline_settings(baseline_config)

        def run(sequence: Sequence, run_dir: Path, frames: tuple[int, int], on_frame: Callable[[int], None]) -> Path:
            return run_baseline(method, sequence, run_dir, settings, frames, overwrite=True, on_frame=on_frame)

        return run
    if method == "nfslam":
        return _nfslam_runner()
    return f"unknown method '{method}'"


def _nfslam_runner() -> Runner:
    from nfslam.runner import run_slam

    def run(sequence: Sequence, run_dir: Path, frames: tuple[int, int], on_frame: Callable[[int], None]) -> Path:
        return run_slam(sequence, run_dir, frames=frames, on_frame=on_frame, overwrite=True)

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


def _fmt(value: float | None, digits: int) -> str:
    return "–" if value is None else f"{value:.{digits}f}"


def compare_table(
    results: dict[tuple[str, str], dict[str, float | None]],
    methods: list[str],
    sequences: list[str],
    markdown: bool = False,
) -> Table | str:
    """One row per method; per sequence ATE [m] and ATE [%]; mean fps. Lowest ATE / highest fps in bold."""
    columns: list[tuple[str, Callable[[str], float | None], int, bool]] = []
    for s in sequences:
        columns.append((f"{s} ATE [m]", lambda m, s=s: results.get((m, s), {}).get("ate"), 3, False))
        columns.append((f"{s} ATE [%]", lambda m, s=s: results.get((m, s), {}).get("ate_pct"), 2, False))

    def mean_fps(m: str) -> float | None:
        values = [results[(m, s)]["fps"] for s in sequences if (m, s) in results and results[(m, s)]["fps"]]
        return sum(values) / len(values) if values else None

    columns.append(("fps", mean_fps, 1, True))
    shown = [m for m in methods if any((m, s) in results for s in sequences)] or methods
    cells: dict[str, list[str]] = {m: [] for m in shown}
    bold: dict[str, list[bool]] = {m: [] for m in shown}
    for _, get, digits, higher_better in columns:
        values = {m: get(m) for m in shown}
        present = [v for v in values.values() if v is not None]
        best = (max if higher_better else min)(present) if present else None
        for m in shown:
            cells[m].append(_fmt(values[m], digits))
            bold[m].append(best is not None and values[m] is not None and len(present) > 1 and values[m] == best)

    headers = ["Method"] + [c[0] for c in columns]
    if markdown:
        lines = ["| " + " | ".join(headers) + " |", "|" + "|".join(["---"] + ["---:"] * len(columns)) + "|"]
        for m in shown:
            row = [f"**{c}**" if b else c for c, b in zip(cells[m], bold[m], strict=True)]
            lines.append("| " + " | ".join([m, *row]) + " |")
        return "\n".join(lines)
    table = Table(title="ATE after SE(3) alignment")
    table.add_column("Method", style="bold")
    for h in headers[1:]:
        # Text, not markup: "[m]" is a unit; one line per word group reads like the paper's grouped header
        table.add_column(Text(h.replace(" ATE", "\nATE")), justify="right")
    for m in shown:
        table.add_row(m, *[f"[bold]{c}[/]" if b else c for c, b in zip(cells[m], bold[m], strict=True)])
    return table
