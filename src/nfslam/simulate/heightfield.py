"""The ground around a recorded path: a smooth height field through the road under each pose.

A recorded trajectory brings its own slopes, so the ground is fitted to it rather than drawn: the heights
of the road points under the poses are averaged into a coarse raster, holes are filled from the nearest
known cell (the road's height carried sideways), the raster is blurred, and one correction pass fits the
residual at the road points again. The result is a continuous, single-valued surface that passes within
millimetres of every road point where the file is self-consistent; where it revisits a place at another
height (GNSS drift) the ground is the average of the passes. The analytic bumps of `Terrain` go on top.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from nfslam.simulate.terrain import Terrain

_CELL_M = 2.0  # raster cell: well under the blur and the ~1 m spacing of 10 Hz poses
_BLUR_M = 4.0  # Gaussian blur of the raster: smooths GNSS noise without flattening real slopes


@dataclass(frozen=True)
class PathTerrain:
    """h(x, y) = bilinear(raster)(x, y) + bumps(x, y); raster cell centres at origin + (i + 0.5) * cell."""

    raster: np.ndarray  # rows along y, columns along x
    origin: tuple[float, float]
    cell: float
    bumps: Terrain

    @classmethod
    def fit(cls, road: np.ndarray, pad_m: float, bumps: Terrain) -> PathTerrain:
        """Fit to `road` (N×3 points under the poses), covering their extent plus `pad_m` on every side."""
        lo = road[:, :2].min(axis=0) - pad_m
        shape = tuple(int(math.ceil(v)) for v in (road[:, :2].max(axis=0) + pad_m - lo)[::-1] / _CELL_M)
        base = cls(np.zeros(shape), (float(lo[0]), float(lo[1])), _CELL_M, bumps)
        first = _rasterise(base, road[:, :2], road[:, 2])
        once = cls(first, base.origin, _CELL_M, bumps)
        residual = road[:, 2] - once.smooth_height(road[:, 0], road[:, 1])
        return cls(first + _rasterise(base, road[:, :2], residual), base.origin, _CELL_M, bumps)

    def smooth_height(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """The fitted surface without the bumps."""
        x, y = np.asarray(x, float), np.asarray(y, float)
        col = (x - self.origin[0]) / self.cell - 0.5
        row = (y - self.origin[1]) / self.cell - 0.5
        coords = np.stack([row.ravel(), col.ravel()])
        return ndimage.map_coordinates(self.raster, coords, order=1, mode="nearest").reshape(x.shape)

    def height(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return self.smooth_height(x, y) + self.bumps.height(x, y)


def _rasterise(grid: PathTerrain, xy: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Mean of `values` per raster cell, nearest-filled where no point fell, then blurred."""
    shape = grid.raster.shape
    col = np.clip(((xy[:, 0] - grid.origin[0]) / grid.cell).astype(np.int64), 0, shape[1] - 1)
    row = np.clip(((xy[:, 1] - grid.origin[1]) / grid.cell).astype(np.int64), 0, shape[0] - 1)
    flat = row * shape[1] + col
    sums = np.bincount(flat, weights=values, minlength=shape[0] * shape[1])
    counts = np.bincount(flat, minlength=shape[0] * shape[1])
    known = (counts > 0).reshape(shape)
    mean = np.divide(sums, counts, out=np.zeros_like(sums), where=counts > 0).reshape(shape)
    nearest = ndimage.distance_transform_edt(~known, return_distances=False, return_indices=True)
    return ndimage.gaussian_filter(mean[nearest[0], nearest[1]], _BLUR_M / grid.cell, mode="nearest")
