"""The one interface every baseline odometry implements: feed a scan, get its pose."""

from __future__ import annotations

from typing import Protocol

import numpy as np


class Odometry(Protocol):
    """Scans arrive in order; `register` returns `T_world_lidar` (4×4 float64, first scan = identity)."""

    name: str

    def register(self, points: np.ndarray, timestamps: np.ndarray | None = None) -> np.ndarray: ...
