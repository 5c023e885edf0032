"""The range crop: which points of a scan lie between a near and a far distance from the sensor.

One definition for every method that crops (nfslam's preprocessing, the ICP baseline, the scans that make
the semantic ground truth), so that a point dropped by one is dropped by all. It works on NumPy arrays,
on a scan as a loader returns it, before anything moves to torch.
"""

from __future__ import annotations

import numpy as np


def range_mask(points: np.ndarray, min_range: float, max_range: float) -> np.ndarray:
    """(N,) bool: the points of `points` (N, 3, sensor frame) whose distance from the sensor lies in
    [min_range, max_range]; a mask rather than the points, so per-point labels and times can follow."""
    r = np.linalg.norm(points, axis=1)
    return (r >= min_range) & (r <= max_range)
