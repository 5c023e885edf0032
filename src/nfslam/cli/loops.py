"""`nfslam close-loops`: loop closure on finished run directories of any method."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from nfslam.cli import app
from nfslam.cli.console import console
from nfslam.cli.options import ConfigOpt

RunDirsArg = Annotated[
    list[Path],
    typer.Argument(help="Run directories, or folders of them (searched recursively).", show_default=False),
]


@app.command("close-loops")
def close_loops(runs: RunDirsArg, config: ConfigOpt = None) -> None:
    """Close loops in finished runs (nfslam's, kiss-icp's, icp's, ...): the run's poses are registered
    where the route returns, a pose graph corrects them; poses_kitti.txt then holds the corrected poses,
    poses_odometry_kitti.txt the ones it had, loops.csv the loops. Evaluate with `nfslam eval-ate`."""
    from nfslam.loops.replay import close_run_loops
    from nfslam.results import runs_in
    from nfslam.runconfig import load_run_config

    options = None if config is None else load_run_config(config).loop_closure
    dirs = [d for path in runs for d in runs_in(path)]
    table = Table(title="loop closure")
    for column in ("run", "frames", "candidates registered", "loops accepted", "ms per frame"):
        table.add_column(column, justify="left" if column == "run" else "right")
    for run_dir in dirs:
        s = close_run_loops(run_dir, options)
        table.add_row(str(s.run_dir), str(s.frames), str(s.checks), str(s.loops), f"{s.loop_ms:.1f}")
    console.print(table)
