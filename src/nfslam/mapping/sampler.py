"""Training samples from one scan: where to query the field and what signed distance it should say there.

Per measured point: `surface` samples along the ray at Gaussian offsets around the hit, `free` samples in
front of it (between the sensor and the hit), a few `behind` it, and optionally `normal` samples off the
hit along the surface normal, on either side. Ray samples alone leave the space just behind a grazingly
seen surface (a road 20 m away) almost untouched: a sample 0.3 m past the hit along a ray at 3° lies
1.5 cm below the road. There the field's sign is free, and a mesh a voxel beyond the measured strips
grows spurious sheets; samples along the normal reach that space at any incidence.

The target is the distance from the sample to the closest measured point (paper Sec. 3.A: y(x)
approximated as the distance to the closest LiDAR point), signed by the side of the surface the sample
lies on along its ray, and truncated: far from any surface the nearest point says little about the true
distance.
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
    normals: torch.Tensor | None = None,
    normal_samples: int = 0,
    normal_range: tuple[float, float] = (0.05, 0.3),
) -> RaySamples:
    """Samples on the rays from `origin` (3,) to `hits` (N, 3), all in one batched draw.

    Offsets are signed distances along the ray from the hit (negative: towards the sensor). Free-space
    samples never go behind the sensor: their offset is capped at 95% of the ray length. `normal_samples`
    per hit go along `normals` (N, 3, unit, facing the sensor) instead, |offset| uniform in `normal_range`
    and a random side each: in front count as free space, behind as behind. Samples are laid out hit by
    hit, so sample i belongs to hit i // (samples per hit).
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
    if not offsets and not normal_samples:
        raise ValueError("no samples per point: surface, free, behind and normal counts are all zero")
    along_ray = sum(o.shape[1] for o in offsets)
    kind = torch.cat(
        [torch.full((o.shape[1],), k, dtype=torch.uint8, device=device) for o, k in zip(offsets, kinds, strict=True)]
        + [torch.zeros(0, dtype=torch.uint8, device=device)]
    ).expand(n, -1)
    offset = torch.cat(offsets, dim=1) if offsets else hits.new_zeros((n, 0))  # (N, M)
    step = direction[:, None, :].expand(n, along_ray, 3)
    if normal_samples:
        if normals is None:
            raise ValueError("normal samples need the hits' normals")
        side = torch.randint(0, 2, (n, normal_samples), generator=generator, device=device).to(dtype) * 2 - 1
        offset = torch.cat((offset, side * uniform(normal_samples, normal_range[0], normal_range[1])), dim=1)
        kind = torch.cat((kind, torch.where(side > 0, BEHIND, FREE).to(torch.uint8)), dim=1)
        # Positive offsets go away from the sensor's side of the surface, as along the ray.
        step = torch.cat((step, -normals[:, None, :].expand(n, normal_samples, 3)), dim=1)
    points = hits[:, None, :] + offset[..., None] * step
    sign = torch.where(offset > 0, -1.0, 1.0).to(dtype)
    return RaySamples(points=points.reshape(-1, 3), sign=sign.reshape(-1), kind=kind.reshape(-1))


class NearestPoints:
    """Distance to the closest point of a cloud: SciPy's KD-tree (`cKDTree`, queries on the threads torch
    uses), with Open3D's normal estimation where normals are asked for.

    Built once per scan; queries come in as one array, so there is no Python loop per point. SciPy is
    already loaded with the pose files (evo), Open3D is not: a run that needs no normals does not pay its
    0.4-0.6 s import.
    With `normals_k` > 0 the distance is measured to the closest point's tangent plane (normals from its
    `normals_k` nearest neighbours) within `disc_radius` of it, and to the point itself beyond: LiDAR
    points are sparse across scan lines, so the distance to the nearest *point* from just above a
    grazingly seen road is mostly the gap to the next scan line, not the height above the road.
    """

    def __init__(self, cloud: np.ndarray, normals_k: int = 0, disc_radius: float = 0.0, plane: bool = True) -> None:
        from scipy.spatial import cKDTree

        self.size = int(len(cloud))
        self.cloud = np.ascontiguousarray(cloud, np.float32)
        self.disc_radius = float(disc_radius)
        self.plane = bool(plane)  # False: normals only for `normals_at`, distances to the points
        self.normals: np.ndarray | None = None
        if normals_k > 0 and self.size >= 3:
            import open3d as o3d

            pcd = o3d.t.geometry.PointCloud(o3d.core.Tensor(self.cloud))
            pcd.estimate_normals(max_nn=int(normals_k))
            self.normals = pcd.point.normals.numpy()
        self._tree = cKDTree(self.cloud)

    def _nearest(self, queries: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(distance (Q,) float32, index (Q,)) of each query's nearest cloud point."""
        dist, idx = self._tree.query(queries, k=1, workers=max(1, torch.get_num_threads()))
        return dist.astype(np.float32), idx

    def normals_at(self, points: np.ndarray, origin: np.ndarray) -> np.ndarray:
        """(P, 3) float32 unit normal of each point's nearest cloud point, turned to face `origin` (3,)
        (estimated normals have no side; the sensor saw the surface from its own)."""
        if self.normals is None:
            raise ValueError("this cloud has no normals: build it with normals_k > 0")
        points = np.ascontiguousarray(points, np.float32)
        n = self.normals[self._nearest(points)[1]]
        flip = np.einsum("ij,ij->i", n, origin[None, :] - points) < 0
        return np.where(flip[:, None], -n, n).astype(np.float32)

    def distance(self, queries: np.ndarray) -> np.ndarray:
        """(Q,) float32 distance from each query to its nearest cloud point (or that point's plane)."""
        if len(queries) == 0:
            return np.zeros(0, np.float32)
        queries = np.ascontiguousarray(queries, np.float32)
        dist, i = self._nearest(queries)
        if self.normals is None or not self.plane:
            return dist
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
