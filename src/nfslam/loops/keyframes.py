"""The scans a loop is verified against: one down-sampled scan every `keyframe_distance` metres."""

from __future__ import annotations

import numpy as np
import torch

from nfslam.geometry.crop import range_mask
from nfslam.geometry.voxel import voxel_downsample


def downsampled(points: np.ndarray, voxel_size: float, max_range: float) -> np.ndarray:
    """(M, 3) float32: `points` within `max_range` of the sensor, the mean of each `voxel_size` voxel.

    The grid and the mean are those of Open3D's `voxel_down_sample` (voxels counted from the cloud's
    minimum less half a voxel, means in float64), by `voxel_downsample` on the CPU: a keyframe is taken from
    the first frame on, and importing Open3D there would cost every run 0.4-0.6 s before a loop is ever
    verified. As fast as Open3D's (10 ms for a 124 k-point KITTI scan, range crop included).
    """
    points = np.asarray(points, dtype=np.float64)[:, :3]
    near = torch.from_numpy(points[range_mask(points, 0.0, max_range)])
    if len(near) == 0:
        return np.zeros((0, 3), np.float32)
    return voxel_downsample(near, voxel_size, origin=near.min(dim=0).values - voxel_size / 2).float().numpy()


class KeyframeStore:
    """Down-sampled scans in their sensor frames, by the node (frame) they were taken at.

    Kept in the sensor frame, not the world: a pose-graph correction moves the nodes, and a local map is
    assembled from the odometry's relative poses between neighbouring nodes, which no correction changes.
    """

    def __init__(self) -> None:
        self.nodes: list[int] = []
        self.scans: list[np.ndarray] = []

    def add(self, node: int, points: np.ndarray) -> None:
        self.nodes.append(int(node))
        self.scans.append(np.ascontiguousarray(points, dtype=np.float32))

    def __len__(self) -> int:
        return len(self.nodes)

    def node_array(self) -> np.ndarray:
        return np.asarray(self.nodes, dtype=np.int64)

    def local_map(self, chosen: np.ndarray, odometry: np.ndarray, anchor: int) -> np.ndarray:
        """(M, 3) float64: the keyframes at positions `chosen` (into this store) merged in the frame of node
        `anchor`, through the odometry poses `odometry` (N, 4, 4) of the nodes."""
        to_anchor = np.linalg.inv(odometry[anchor])
        parts = []
        for k in chosen:  # a few keyframes (tens), each transformed whole
            T = to_anchor @ odometry[self.nodes[k]]
            parts.append(self.scans[k].astype(np.float64) @ T[:3, :3].T + T[:3, 3])
        return np.concatenate(parts) if parts else np.zeros((0, 3))

    def memory_bytes(self) -> int:
        return sum(s.nbytes for s in self.scans)
