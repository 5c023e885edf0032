"""The one interface every baseline odometry implements: feed a scan, get its pose."""

from __future__ import annotations

from typing import Protocol

import numpy as np


class Odometry(Protocol):
    """Scans arrive in order; `register` returns `T_world_lidar` (4×4 float64, first scan = identity)."""

    name: str

    def register(self, points: np.ndarray, timestamps: np.ndarray | None = None) -> np.ndarray: ...


def deskew_stamps(deskew: str, timestamps: np.ndarray | None) -> np.ndarray:
    """The per-point times to hand a KISS-style pipeline (KISS-ICP, GenZ-ICP) under a `deskew` setting
    ("auto": where the loader gives times; "on"; "off"); an empty array turns its deskewing off."""
    if timestamps is None or deskew == "off":
        return np.array([])
    return np.asarray(timestamps, dtype=np.float64)
