"""SIGTERM stops a run the way Ctrl-C does.

Python turns SIGINT (Ctrl-C) into `KeyboardInterrupt`, which the frame loop records as `interrupted` and
answers by keeping its checkpoint for `--resume`. SIGTERM, what `kill`, `timeout`, job schedulers and
container runtimes send, would end the process at once and leave `run.yaml` saying `running`. Here it
raises `Terminated`, a `KeyboardInterrupt`, so that every handler of Ctrl-C handles it as well.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from types import FrameType


class Terminated(KeyboardInterrupt):
    """The process received SIGTERM."""


def _raise_terminated(signum: int, frame: FrameType | None) -> None:
    raise Terminated(f"signal {signum}")


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """Within the block, SIGTERM raises `Terminated` in the main thread; the previous handler after it.

    Only the main thread may set signal handlers (and only it receives them), so elsewhere, e.g. a frame
    loop run in a worker thread, the block changes nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
