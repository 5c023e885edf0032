"""Milliseconds per named stage of a frame, for the run's own timings and the whole-loop profile
(`eval/bench_profile.py`), which chooses speed-ups from them."""

from __future__ import annotations

import time
from collections import defaultdict

import torch


class StageClock:
    """Adds the time since the previous lap to a named stage. With `sync` on a CUDA device it waits for
    the device first, so that a stage is charged for its own kernels and not the next one's wait."""

    def __init__(self, device: torch.device | None = None, sync: bool = False) -> None:
        self.sync = sync and device is not None and device.type == "cuda"
        self.device = device
        self.ms: dict[str, float] = defaultdict(float)
        self._t = time.perf_counter()

    def lap(self, stage: str) -> None:
        if self.sync:
            torch.cuda.synchronize(self.device)  # the run's device, not the current one (cuda:1 runs)
        now = time.perf_counter()
        self.ms[stage] += (now - self._t) * 1000.0
        self._t = now

    def restart(self) -> None:
        """Charge nothing for the time since the last lap (spent outside the stages this clock times)."""
        self._t = time.perf_counter()
