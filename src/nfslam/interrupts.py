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


@contextlib.contextmanager
def interrupts_deferred() -> Iterator[None]:
    """Within the block, SIGINT and SIGTERM wait; after it, each one received acts as it would have.

    For writes that belong together (a frame's pose, TUM and timing lines and its count): a Ctrl-C between
    them would leave files that disagree with each other and with run.yaml. Outside the main thread, where
    no signal arrives, the block changes nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[tuple[int, FrameType | None]] = []
    signums = (signal.SIGINT, signal.SIGTERM)
    previous = {s: signal.signal(s, lambda signum, frame: pending.append((signum, frame))) for s in signums}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        for signum, frame in pending:
            handler = previous[signum]
            if callable(handler):
                handler(signum, frame)
            elif handler == signal.SIG_DFL:
                signal.raise_signal(signum)
