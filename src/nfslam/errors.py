"""The one exception type for bad user input.

Every loader and evaluator raises `InputError` for problems a user can fix (a missing file, a truncated
scan, a pose count that does not match); the CLI turns it into a one-line message and exit code 2, so no
user ever sees a traceback for their own data.
"""

from __future__ import annotations

from pathlib import Path


class InputError(Exception):
    """Bad input: names the file (or folder) and what is wrong with it."""

    def __init__(self, path: str | Path | None, problem: str) -> None:
        self.path = None if path is None else Path(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}" if self.path is not None else problem)
