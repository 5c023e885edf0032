"""KISS-ICP through its own Python API, configured as its authors run it."""

from __future__ import annotations

import numpy as np

from nfslam.baselines.odometry import deskew_stamps
from nfslam.baselines.settings import KissIcpSettings


class KissIcpOdometry:
    name = "kiss-icp"

    def __init__(self, settings: KissIcpSettings) -> None:
        from kiss_icp.config import KISSConfig
        from kiss_icp.kiss_icp import KissICP

        s = settings
        config = KISSConfig()
        config.data.min_range = s.min_range
        config.data.max_range = s.max_range
        config.data.deskew = s.deskew != "off"
        # KISS-ICP's own heuristic (load_config): voxel size from the max range.
        config.mapping.voxel_size = s.voxel_size if s.voxel_size is not None else float(s.max_range / 100.0)
        config.mapping.max_points_per_voxel = s.max_points_per_voxel
        config.adaptive_threshold.initial_threshold = s.initial_threshold
        config.adaptive_threshold.min_motion_th = s.min_motion_th
        config.registration.max_num_iterations = s.max_num_iterations
        config.registration.convergence_criterion = s.convergence_criterion
        config.registration.max_num_threads = s.max_num_threads
        self.settings = settings
        self.config = config
        self._kiss = KissICP(config=config)

    def register(self, points: np.ndarray, timestamps: np.ndarray | None = None) -> np.ndarray:
        stamps = deskew_stamps(self.settings.deskew, timestamps)
        self._kiss.register_frame(np.asarray(points, dtype=np.float64), stamps)
        return self._kiss.last_pose.copy()
