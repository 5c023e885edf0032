"""`nfslam info`: what a dataset holds, read through the same loaders every other command uses."""

from __future__ import annotations

from typing import Annotated

import numpy as np
import typer
from rich.table import Table

from nfslam.cli import app
from nfslam.cli.console import console
from nfslam.cli.options import (
    CalibOpt,
    DatasetOpt,
    GtPosesOpt,
    PoseSourceOpt,
    RootOpt,
    SeqOpt,
    VerticalCorrectionOpt,
)
from nfslam.datasets.selection import LoaderOptions, open_with


@app.command("info")
def info(
    dataset: DatasetOpt = "kitti",
    root: RootOpt = None,
    seq: SeqOpt = None,
    pose_source: PoseSourceOpt = None,
    vertical_correction: VerticalCorrectionOpt = None,
    gt_poses: GtPosesOpt = None,
    calib: CalibOpt = None,
    sample: Annotated[int, typer.Option(help="Scans read to count points (evenly spaced; 0 = all).")] = 10,
) -> None:
    """Frame count, points per scan, ground truth and labels of a sequence."""
    sequence = open_with(dataset, root, seq, LoaderOptions(pose_source, vertical_correction, gt_poses, calib))
    n = len(sequence)
    picks = np.arange(n) if sample <= 0 or sample >= n else np.unique(np.linspace(0, n - 1, sample).astype(int))
    counts, labelled = [], []
    for i in picks:
        frame = sequence[int(i)]  # reading validates the scan (size, NaN, empty) and its labels
        counts.append(len(frame.points))
        labelled.append(frame.labels is not None)
    counts = np.asarray(counts)

    table = Table(title=f"{sequence.name}  ({sequence.root})", show_header=False)
    table.add_column("key", style="bold")
    table.add_column("value")
    table.add_row("frames", str(n))
    how = "all scans" if len(picks) == n else f"{len(picks)} scans sampled"
    table.add_row("points per scan", f"mean {counts.mean():,.0f}  min {counts.min():,}  max {counts.max():,}  ({how})")
    duration = float(sequence.times[-1] - sequence.times[0]) if n > 1 else 0.0
    table.add_row("duration", f"{duration:.1f} s")
    if sequence.gt_poses is not None:
        table.add_row("ground truth", f"yes: {sequence.gt_pose_file}")
        table.add_row("path length", f"{sequence.path_length():.1f} m")
    else:
        table.add_row("ground truth", "no")
    table.add_row("labels", "yes (SemanticKITTI)" if sequence.has_labels and all(labelled) else "no")
    table.add_row("reference map", str(sequence.gt_map) if sequence.gt_map else "none")
    for key, value in sequence.options.items():
        table.add_row(key.replace("_", " "), str(value))
    console.print(table)
