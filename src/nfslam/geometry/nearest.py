"""Nearest neighbours of NumPy point sets through Open3D's KD-tree (CPU), for the evaluation code.

One function, so that every evaluator builds and queries the index the same way (float32, one neighbour,
distances not squared). The mapper's per-scan targets have their own, cached index (`NearestPoints`).
"""

from __future__ import annotations

import numpy as np


def nearest_neighbours(reference: np.ndarray, queries: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(index into `reference` (Q,) int64, distance (Q,) float) of the nearest reference point of each
    query; both (N, 3) arrays, `reference` non-empty."""
    import open3d as o3d

    nns = o3d.core.nns.NearestNeighborSearch(o3d.core.Tensor(np.ascontiguousarray(reference, np.float32)))
    nns.knn_index()
    idx, d2 = nns.knn_search(o3d.core.Tensor(np.ascontiguousarray(queries, np.float32)), 1)
    return idx.numpy()[:, 0].astype(np.int64), np.sqrt(d2.numpy()[:, 0])
