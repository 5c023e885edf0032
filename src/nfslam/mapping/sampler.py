"""Training samples from one scan: where to query the field and what signed distance it should say there.

Per measured point: `surface` samples along the ray at Gaussian offsets around the hit, `free` samples in
front of it (between the sensor and the hit) and a few `behind` it. The target is the distance from the
sample to the closest measured point (paper Sec. 3.A: y(x) approximated as the distance to the closest
LiDAR point), signed by the side of the surface the sample lies on along its ray, and truncated: far
from any surface the nearest point says little about the true distance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

SURFACE, FREE, BEHIND, REPLAY = 0, 1, 2, 3
KIND_NAMES = ("surface", "free", "behind", "replay")


@dataclass
class RaySamples:
    """Samples along the rays of one scan (world frame)."""

    points: torch.Tensor  # (S, 3)
    sign: torch.Tensor  # (S,) +1 in front of the hit (sensor side), -1 behind it
    kind: torch.Tensor  # (S,) uint8: SURFACE, FREE or BEHIND

    def __len__(self) -> int:
        return int(self.points.shape[0])


def sample_rays(
    hits: torch.Tensor,
    origin: torch.Tensor,
    surface_samples: int,
    surface_std: float,
    free_samples: int,
    free_range: tuple[float, float],
    behind_samples: int,
    behind_range: tuple[float, float],
    generator: torch.Generator | None = None,
) -> RaySamples:
    """Samples on the rays from `origin` (3,) to `hits` (N, 3), all in one batched draw.

    Offsets are signed distances along the ray from the hit (negative: towards the sensor). Free-space
    samples never go behind the sensor: their offset is capped at 95% of the ray length.
    """
    device, dtype = hits.device, hits.dtype
    n = hits.shape[0]
    ray = hits - origin
    length = torch.linalg.vector_norm(ray, dim=1, keepdim=True).clamp_min(1e-6)  # (N, 1)
    direction = ray / length

    def uniform(count: int, lo: float, hi: float) -> torch.Tensor:
        u = torch.rand((n, count), generator=generator, device=device, dtype=dtype)
        return lo + (hi - lo) * u

    offsets = []
    kinds = []
    if surface_samples:
        offsets.append(torch.randn((n, surface_samples), generator=generator, device=device, dtype=dtype) * surface_std)
        kinds.append(SURFACE)
    if free_samples:
        free = uniform(free_samples, free_range[0], free_range[1])
        offsets.append(-torch.minimum(free, 0.95 * length))
        kinds.append(FREE)
    if behind_samples:
        offsets.append(uniform(behind_samples, behind_range[0], behind_range[1]))
        kinds.append(BEHIND)
    if not offsets:
        raise ValueError("no samples per point: surface, free and behind counts are all zero")
    offset = torch.cat(offsets, dim=1)  # (N, M)
    kind = torch.cat(
        [torch.full((o.shape[1],), k, dtype=torch.uint8, device=device) for o, k in zip(offsets, kinds, strict=True)]
    ).expand(n, -1)
    points = hits[:, None, :] + offset[..., None] * direction[:, None, :]
    sign = torch.where(offset > 0, -1.0, 1.0).to(dtype)
    return RaySamples(points=points.reshape(-1, 3), sign=sign.reshape(-1), kind=kind.reshape(-1))


class NearestPoints:
    """Distance to the closest point of a cloud: Open3D's batched, multi-threaded KD-tree (CPU).

    Built once per scan; queries come in as one array, so there is no Python loop per point.
    With `normals_k` > 0 the distance is measured to the closest point's tangent plane (normals from its
    `normals_k` nearest neighbours) within `disc_radius` of it, and to the point itself beyond: LiDAR
    points are sparse across scan lines, so the distance to the nearest *point* from just above a
    grazingly seen road is mostly the gap to the next scan line, not the height above the road.
    """

    def __init__(self, cloud: np.ndarray, normals_k: int = 0, disc_radius: float = 0.0) -> None:
        import open3d as o3d

        self._o3d = o3d
        self.size = int(len(cloud))
        self.cloud = np.ascontiguousarray(cloud, np.float32)
        self.disc_radius = float(disc_radius)
        self.normals: np.ndarray | None = None
        tensor = o3d.core.Tensor(self.cloud)
        if normals_k > 0 and self.size >= 3:
            pcd = o3d.t.geometry.PointCloud(tensor)
            pcd.estimate_normals(max_nn=int(normals_k))
            self.normals = pcd.point.normals.numpy()
        self._nns = o3d.core.nns.NearestNeighborSearch(tensor)
        self._nns.knn_index()

    def distance(self, queries: np.ndarray) -> np.ndarray:
        """(Q,) float32 distance from each query to its nearest cloud point (or that point's plane)."""
        if len(queries) == 0:
            return np.zeros(0, np.float32)
        queries = np.ascontiguousarray(queries, np.float32)
        idx, d2 = self._nns.knn_search(self._o3d.core.Tensor(queries), 1)
        dist = np.sqrt(d2.numpy()[:, 0])
        if self.normals is None:
            return dist
        i = idx.numpy()[:, 0]
        plane = np.abs(np.einsum("ij,ij->i", queries - self.cloud[i], self.normals[i]))
        # Distance to a disc of radius r around the nearest point: the plane distance near it, growing
        # towards the point distance farther away (continuous; never more than the point distance).
        return np.maximum(plane, dist - self.disc_radius).astype(np.float32)


def signed_targets(
    samples: torch.Tensor, sign: torch.Tensor, nearest: NearestPoints, truncation: float
) -> torch.Tensor:
    """sign · min(distance to the closest measured point, truncation), on the samples' device."""
    dist = nearest.distance(samples.detach().cpu().numpy())
    dist_t = torch.from_numpy(dist).to(samples.device, samples.dtype)
    return sign * dist_t.clamp_max(truncation)
