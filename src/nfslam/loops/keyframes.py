"""The scans a loop is verified against: one down-sampled scan every `keyframe_distance` metres."""

from __future__ import annotations

import numpy as np

from nfslam.geometry.crop import range_mask


def downsampled(points: np.ndarray, voxel_size: float, max_range: float) -> np.ndarray:
    """(M, 3) float32: `points` within `max_range` of the sensor, one per `voxel_size` voxel (Open3D)."""
    import open3d as o3d  # heavy; imported where a run needs it

    points = np.asarray(points, dtype=np.float64)[:, :3]
    near = points[range_mask(points, 0.0, max_range)]
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(near)).voxel_down_sample(voxel_size)
    return np.asarray(cloud.points, dtype=np.float32)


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
