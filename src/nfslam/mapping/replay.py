"""Replay of surface points reconstructed from the field near the sensor (paper Sec. 3.B).

Feature regularisation protects what was mapped far away; close to the sensor the paper instead replays
data: points sampled at the fine level are projected onto the field's zero level set ("sparsely
reconstructed") and fed back as extra measurements in later frames, so the part of the nearby map the
current scan does not see (occluded, behind the vehicle, inside the minimum range) keeps its shape while
neighbouring voxels are trained. The buffer holds one point per voxel, only within `radius` of the sensor
and at most `capacity` points, so its memory is bounded whatever the sequence length.
"""

from __future__ import annotations

import torch

from nfslam.geometry.voxel import sorted_lookup, voxel_keys


class ReplayBuffer:
    """Reconstructed surface points with their field normals, voxel-deduplicated and sensor-local."""

    def __init__(self, capacity: int, radius: float, voxel_size: float, device: torch.device) -> None:
        self.capacity = int(capacity)
        self.radius = float(radius)
        self.voxel_size = float(voxel_size)
        self.device = device
        self.points = torch.zeros((0, 3), device=device)
        self.normals = torch.zeros((0, 3), device=device)

    def __len__(self) -> int:
        return int(self.points.shape[0])

    def memory_bytes(self) -> int:
        return int((self.points.numel() + self.normals.numel()) * 4)

    def add(self, points: torch.Tensor, normals: torch.Tensor, origin: torch.Tensor) -> None:
        """Insert points (newest win within a voxel), then keep those within `radius` of `origin`, and the
        `capacity` nearest of them."""
        pts = torch.cat((points, self.points))
        nrm = torch.cat((normals, self.normals))
        keys, _ = voxel_keys(pts, self.voxel_size)
        _, inverse = torch.unique(keys, return_inverse=True)
        first = torch.full((int(inverse.max()) + 1,) if len(pts) else (0,), len(pts), device=self.device)
        first.scatter_reduce_(0, inverse, torch.arange(len(pts), device=self.device), reduce="amin")
        pts, nrm = pts[first], nrm[first]
        self.points, self.normals = pts, nrm
        self.prune(origin)

    def prune(self, origin: torch.Tensor) -> None:
        """Drop points beyond `radius` of `origin`, then all but the `capacity` nearest."""
        dist = torch.linalg.vector_norm(self.points - origin, dim=1)
        keep = dist <= self.radius
        self.points, self.normals, dist = self.points[keep], self.normals[keep], dist[keep]
        if len(self.points) > self.capacity:
            idx = torch.topk(dist, self.capacity, largest=False).indices
            self.points, self.normals = self.points[idx], self.normals[idx]

    def select(
        self,
        origin: torch.Tensor,
        observed_keys: torch.Tensor,
        observed_size: float,
        max_points: int,
        generator: torch.Generator | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Buffer points near `origin` that lie in voxels (edge `observed_size`, sorted keys
        `observed_keys`) the current scan did NOT observe: the outer voxels to protect. At most
        `max_points`, drawn at random."""
        self.prune(origin)
        if len(self) == 0 or max_points <= 0:
            return self.points[:0], self.normals[:0]
        keys, _ = voxel_keys(self.points, observed_size)
        _, seen = sorted_lookup(observed_keys, keys)
        idx = torch.nonzero(~seen).squeeze(1)
        if idx.numel() > max_points:
            pick = torch.randperm(idx.numel(), generator=generator, device="cpu")[:max_points].to(idx.device)
            idx = idx[pick]
        return self.points[idx], self.normals[idx]

    def state(self) -> dict[str, torch.Tensor]:
        return {"points": self.points, "normals": self.normals}
