"""The `nfslam` command line: typer commands only (parse, call, print).

Each sub-module registers its commands on `app`; `main` is the console-script entry point and the one
place that turns `InputError` into a one-line message with exit code 2.
"""

from __future__ import annotations

import sys

import typer

from nfslam import __version__
from nfslam.cli.console import err_console
from nfslam.errors import InputError
from nfslam.interrupts import sigterm_as_interrupt

app = typer.Typer(
    name="nfslam",
    help="Neural-field LiDAR SLAM with a dataset-evaluation harness.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"nfslam {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(
        False, "--version", callback=_version, is_eager=True, help="Print the version and exit."
    ),
) -> None:
    """Neural-field LiDAR SLAM with a dataset-evaluation harness."""


# Command modules register themselves on `app` when imported.
from nfslam.cli import compare as _compare  # noqa: E402,F401
from nfslam.cli import data as _data  # noqa: E402,F401
from nfslam.cli import evaluate as _evaluate  # noqa: E402,F401
from nfslam.cli import loops as _loops  # noqa: E402,F401
from nfslam.cli import run as _run  # noqa: E402,F401
from nfslam.cli import simulate as _simulate  # noqa: E402,F401


def main() -> None:
    """Entry point: run the app; bad input becomes `error: <file>: <problem>` and exit code 2.

    Typer's standalone mode handles usage errors (exit 2) and `--help` itself; everything a command
    raises propagates here, where only `InputError` and Ctrl-C are turned into messages. SIGTERM raises
    as Ctrl-C does, so that a run stopped either way ends as `status: interrupted` (typer exits 130).
    """
    try:
        with sigterm_as_interrupt():
            app()
    except InputError as exc:
        err_console.print(f"[bold red]error:[/] {exc}", highlight=False, soft_wrap=True)
        sys.exit(2)
    except KeyboardInterrupt:
        err_console.print("interrupted")
        sys.exit(130)
