"""Verification of a loop candidate: the scan registered to the earlier place's local map (Open3D ICP)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from nfslam.loops.options import LoopOptions

if TYPE_CHECKING:  # heavy to import; `register` imports it where a run needs it
    import open3d as o3d


@dataclass
class Registration:
    transform: np.ndarray  # 4×4 T_anchor_scan
    fitness: float  # fraction of the scan's points within the last stage's distance of the map
    rmse: float  # m, RMS distance of those points


def _cloud(points: np.ndarray) -> o3d.geometry.PointCloud:
    import open3d as o3d

    return o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, dtype=np.float64)))


def register(scan: np.ndarray, local_map: np.ndarray, guess: np.ndarray, options: LoopOptions) -> Registration:
    """Point-to-plane ICP of `scan` (sensor frame) to `local_map` (the anchor's frame) from `guess`, one
    stage per `options.icp_distances`, each starting where the last ended (a wide first stage pulls in a
    guess a few metres off, the narrow last one measures the overlap)."""
    import open3d as o3d

    source = _cloud(scan)
    target = _cloud(local_map).voxel_down_sample(options.voxel_size)
    radius = 3.0 * options.voxel_size
    target.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=radius, max_nn=20))
    transform = np.asarray(guess, dtype=np.float64)
    result = None
    for distance in options.icp_distances:
        result = o3d.pipelines.registration.registration_icp(
            source,
            target,
            distance,
            transform,
            o3d.pipelines.registration.TransformationEstimationPointToPlane(),
            o3d.pipelines.registration.ICPConvergenceCriteria(max_iteration=options.icp_iterations),
        )
        transform = np.asarray(result.transformation).copy()
    return Registration(transform=transform, fitness=float(result.fitness), rmse=float(result.inlier_rmse))
