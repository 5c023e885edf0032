"""One octree level: a sparse grid of voxels whose corners hold learnable features.

Voxels are allocated only where measurements (and the samples around them) fall, and the map grows with
every scan: no dense grid, no bounding box. Voxel keys are kept sorted (`torch.searchsorted` is the hash
look-up) and each voxel stores the feature-table rows of its 8 corners, so answering a query is one
voxel look-up, not eight corner look-ups. Corners are shared between neighbouring voxels; their rows never
move once allocated (the table only grows, by doubling), so optimiser state and forgetting weights can be
kept per row.
"""

from __future__ import annotations

import torch

from nfslam.geometry.voxel import decode_keys, encode_keys, in_key_range, merge_sorted, sorted_lookup

# Corner j of a voxel sits at offset ((j >> 2) & 1, (j >> 1) & 1, j & 1): slot order of the MLP input.
CORNER_OFFSETS = torch.tensor([[(j >> 2) & 1, (j >> 1) & 1, j & 1] for j in range(8)], dtype=torch.long)


class SparseGrid:
    """Voxel and corner bookkeeping of one level (the features themselves live in `NeuralField`)."""

    def __init__(self, voxel_size: float, device: torch.device) -> None:
        self.voxel_size = float(voxel_size)
        self.device = device
        empty = torch.zeros(0, dtype=torch.long, device=device)
        self.keys = empty.clone()  # (V,) sorted voxel keys
        self.corners = torch.zeros((0, 8), dtype=torch.long, device=device)  # (V, 8) corner rows
        self.corner_keys = empty.clone()  # (C,) sorted corner keys
        self.corner_rows = empty.clone()  # (C,) feature row of each sorted corner key
        self.observed = empty.clone()  # (O,) sorted keys of voxels that held a measured point (dilation)
        self.offsets = CORNER_OFFSETS.to(device)

    @property
    def num_voxels(self) -> int:
        return int(self.keys.numel())

    @property
    def num_corners(self) -> int:
        return int(self.corner_keys.numel())

    def allocate(self, points: torch.Tensor, dilation: int = 0) -> int:
        """Allocate the voxels containing `points` (N, 3) and their corners; returns how many corner rows
        were added (new rows are numbered `num_corners_before + arange(added)`).

        With `dilation` d, every voxel that receives a point for the first time also allocates its
        (2d+1)³ neighbourhood, so that the band around a surface holds voxels on both of its sides (free
        space in front, inside behind) even where rays graze it and all samples stay close to it. Only
        newly observed voxels are dilated, so the cost per scan follows what is new, not the scan size.
        """
        coords = torch.floor(points / self.voxel_size).long()
        coords = coords[in_key_range(coords)]
        keys = torch.unique(encode_keys(coords))
        if dilation > 0:
            _, seen = sorted_lookup(self.observed, keys)
            fresh_obs = keys[~seen]
            if fresh_obs.numel() == 0:
                return 0
            self.observed, _ = merge_sorted(self.observed, self.observed, fresh_obs, fresh_obs)
            r = torch.arange(-dilation, dilation + 1, device=self.device)
            nbr = torch.stack(torch.meshgrid(r, r, r, indexing="ij"), dim=-1).reshape(-1, 3)
            around = decode_keys(fresh_obs)[:, None, :] + nbr[None]
            around = around.reshape(-1, 3)
            keys = torch.unique(encode_keys(around[in_key_range(around)]))
        _, found = sorted_lookup(self.keys, keys)
        new = keys[~found]
        if new.numel() == 0:
            return 0
        corner_keys = encode_keys(decode_keys(new)[:, None, :] + self.offsets[None])  # (Vn, 8)
        unique_corners, inverse = torch.unique(corner_keys.reshape(-1), return_inverse=True)
        pos, known = sorted_lookup(self.corner_keys, unique_corners)
        rows = torch.empty_like(unique_corners)
        rows[known] = self.corner_rows[pos[known]]
        fresh = unique_corners[~known]
        first_row = self.num_corners
        fresh_rows = torch.arange(first_row, first_row + fresh.numel(), device=self.device)
        rows[~known] = fresh_rows
        self.corner_keys, self.corner_rows = merge_sorted(self.corner_keys, self.corner_rows, fresh, fresh_rows)
        self.keys, self.corners = merge_sorted(self.keys, self.corners, new, rows[inverse].view(-1, 8))
        return int(fresh.numel())

    def lookup(self, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Corner rows (Q, 8), trilinear weights (Q, 8) and an allocated mask (Q,) for query points.

        Weights are differentiable with respect to the points (the pose optimiser's path); rows of
        unallocated queries point at row 0 and their weights are zero, so gathers need no branch.
        """
        scaled = points / self.voxel_size
        base = torch.floor(scaled)
        frac = scaled - base  # in [0, 1): the query's position inside its voxel
        coords = base.long()
        pos, found = sorted_lookup(self.keys, encode_keys(coords))
        found &= in_key_range(coords)
        if self.num_voxels:
            rows = self.corners[pos]
        else:
            rows = torch.zeros((points.shape[0], 8), dtype=torch.long, device=points.device)
        rows = torch.where(found[:, None], rows, torch.zeros_like(rows))
        # Per axis: weight 1 - frac for the corner at 0, frac for the corner at +1; the outer product
        # over the axes gives the 8 weights in corner order (x major, z minor, as CORNER_OFFSETS).
        pair = torch.stack((1 - frac, frac), dim=1) * found[:, None, None].to(points.dtype)  # (Q, 2, 3)
        wx, wy, wz = pair[:, :, 0], pair[:, :, 1], pair[:, :, 2]
        weights = (wx[:, :, None, None] * wy[:, None, :, None] * wz[:, None, None, :]).reshape(-1, 8)
        return rows, weights, found

    def contains(self, points: torch.Tensor) -> torch.Tensor:
        """(Q,) bool: whether each point lies in an allocated voxel (cheaper than `lookup`)."""
        coords = torch.floor(points / self.voxel_size).long()
        _, found = sorted_lookup(self.keys, encode_keys(coords))
        return found & in_key_range(coords)

    def observed_contains(self, points: torch.Tensor) -> torch.Tensor:
        """(Q,) bool: whether each point lies in a voxel that held a measured point (without the dilation
        band). Falls back to `contains` for grids allocated without dilation."""
        if self.observed.numel() == 0:
            return self.contains(points)
        coords = torch.floor(points / self.voxel_size).long()
        _, found = sorted_lookup(self.observed, encode_keys(coords))
        return found & in_key_range(coords)

    def voxel_coords(self) -> torch.Tensor:
        """(V, 3) integer coordinates of the allocated voxels."""
        return decode_keys(self.keys)

    def state(self) -> dict[str, torch.Tensor]:
        return {
            "keys": self.keys,
            "corners": self.corners,
            "corner_keys": self.corner_keys,
            "corner_rows": self.corner_rows,
            "observed": self.observed,
        }

    def load_state(self, state: dict[str, torch.Tensor]) -> None:
        for name in ("keys", "corners", "corner_keys", "corner_rows", "observed"):
            setattr(self, name, state[name].to(self.device))
