"""`nfslam eval-ate` as a library call: many inputs (run directories, folders of them, pose files), each
paired with its ground truth, evaluated, recorded in its run's metrics.json and optionally plotted.

The command only parses and prints; what is said along the way (notes, files written) goes to the
caller's `note` and `wrote`, in the order it happens.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from nfslam.errors import InputError
from nfslam.evaluation.ate import ALIGNMENTS, AteResult, TrajectoryPair, evaluate_pair, pair_from_files, pair_from_run
from nfslam.results import POSES_ODOMETRY_KITTI, Run, runs_in, write_metrics

POSE_FORMATS = ("auto", "kitti", "tum")


@dataclass(frozen=True)
class AteRequest:
    """How to evaluate, as `nfslam eval-ate` takes it."""

    gt: Path | None = None  # a ground-truth file: needed for pose files, replaces a run's own
    fmt: str = "auto"  # pose file format: auto, kitti or tum
    align: str = "se3"
    allow_partial: bool = False
    max_diff: float = 0.01  # TUM association: largest timestamp difference (s)
    save: bool = True  # into each run directory's metrics.json
    plot: bool = False
    plot_dir: Path | None = None  # default: each run directory; for pose files the current folder

    def check(self) -> None:
        """InputError for an option that cannot work, before any file is read."""
        if self.align not in ALIGNMENTS:
            raise InputError(None, f"--align '{self.align}' unknown (use one of {', '.join(ALIGNMENTS)})")
        if self.fmt not in POSE_FORMATS:
            raise InputError(None, f"--format '{self.fmt}' unknown (use auto, kitti or tum)")
        if self.plot_dir is not None and not self.plot_dir.is_dir():
            raise InputError(self.plot_dir, "plot folder does not exist")


def evaluate_trajectories(
    paths: list[Path],
    request: AteRequest,
    note: Callable[[str], None] = lambda _text: None,
    wrote: Callable[[Path], None] = lambda _path: None,
) -> list[AteResult]:
    """The ATE of every input in `paths` (all are read before any is evaluated, so a bad one fails first)."""
    request.check()
    results = []
    for pair in trajectory_pairs(paths, request):
        result = evaluate_pair(pair, request.align)
        results.append(result)
        for text in pair.notes:
            note(f"{pair.name}: {text}")
        if pair.run_dir is not None and request.save:
            write_metrics(pair.run_dir, pair.metrics_key, result.as_dict())
        if request.plot:
            from nfslam.evaluation.plots import plot_ate

            wrote(plot_ate(result, plot_path(pair, request.plot_dir)))
    return results


def trajectory_pairs(paths: list[Path], request: AteRequest) -> list[TrajectoryPair]:
    """Each pose file against `request.gt`, each run directory (of a folder, searched recursively) against
    its dataset's ground truth or `request.gt`; a run that closed loops also with its odometry's poses."""
    r = request
    pairs = []
    for path in paths:
        if path.is_file():
            if r.gt is None:
                raise InputError(path, "a pose file needs a ground truth: pass --gt FILE")
            pairs.append(pair_from_files(path, r.gt, r.fmt, r.allow_partial, r.max_diff))
            continue
        if not path.exists():
            raise InputError(path, "does not exist")
        for run_dir in runs_in(path):
            run = Run.load(run_dir)
            pairs.append(pair_from_run(run, r.gt, r.fmt, r.allow_partial, r.max_diff))
            if (run_dir / POSES_ODOMETRY_KITTI).is_file():
                pairs.append(pair_from_run(run, r.gt, r.fmt, r.allow_partial, r.max_diff, odometry=True))
    return pairs


def plot_path(pair: TrajectoryPair, plot_dir: Path | None) -> Path:
    """Where a pair's ate.png goes: its run directory (or `<run>_ate.png` in `plot_dir`); for a pose file
    `<stem>_ate.png` in `plot_dir` or the current folder."""
    if pair.run_dir is not None:
        stem = "ate" if pair.metrics_key == "ate" else pair.metrics_key
        return (plot_dir / f"{pair.run_dir.name}_{stem}.png") if plot_dir else pair.run_dir / f"{stem}.png"
    return (plot_dir or Path.cwd()) / f"{Path(pair.name).stem}_ate.png"
