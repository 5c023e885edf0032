"""Point-to-plane ICP with Open3D: scan-to-scan, constant-velocity initial guess, fixed parameters.

This is the classic baseline of the paper's Table I: no map, no deskew, no adaptive threshold. Each
scan is voxel-down-sampled, the previous scan gets KD-tree normals, and the relative motion is found by
Open3D's point-to-plane ICP starting from the last relative motion.
"""

from __future__ import annotations

import numpy as np
import open3d as o3d

from nfslam.baselines.settings import IcpSettings
from nfslam.geometry.crop import range_mask


class PointToPlaneIcp:
    name = "icp"

    def __init__(self, settings: IcpSettings) -> None:
        self.settings = settings
        self._previous: o3d.geometry.PointCloud | None = None
        self._pose = np.eye(4)
        self._delta = np.eye(4)

    def _prepare(self, points: np.ndarray) -> o3d.geometry.PointCloud:
        s = self.settings
        points = np.asarray(points, dtype=np.float64)
        kept = points[range_mask(points, s.min_range, s.max_range)]
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(kept))
        cloud = cloud.voxel_down_sample(s.voxel_size)
        cloud.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=s.normal_radius, max_nn=s.normal_max_nn))
        return cloud

    def register(self, points: np.ndarray, timestamps: np.ndarray | None = None) -> np.ndarray:
        s = self.settings
        cloud = self._prepare(points)
        if self._previous is not None:
            result = o3d.pipelines.registration.registration_icp(
                cloud,
                self._previous,
                s.max_correspondence_distance,
                self._delta,  # constant velocity: the last relative motion
                o3d.pipelines.registration.TransformationEstimationPointToPlane(),
                o3d.pipelines.registration.ICPConvergenceCriteria(
                    relative_fitness=s.relative_fitness, relative_rmse=s.relative_rmse, max_iteration=s.max_iterations
                ),
            )
            self._delta = np.asarray(result.transformation).copy()
            self._pose = self._pose @ self._delta
        self._previous = cloud
        return self._pose.copy()
