"""Integer voxel coordinates packed into one int64 key, sorted-key look-up, and voxel down-sampling.

A sorted int64 key tensor searched with `torch.searchsorted` is the map's "hash table": it needs no Python
dict, no fixed bounding box and no dense grid, allocation and look-up are batched tensor operations, and
it runs unchanged on CPU and CUDA. Keys hold 21 bits per axis (±2^20 cells: ±105 km at 0.1 m).
"""

from __future__ import annotations

import torch

BITS = 21
OFFSET = 1 << (BITS - 1)
# Largest |coordinate| a key can hold; one less than the offset so that corner coordinates (voxel + 1)
# of an in-range voxel are in range too.
COORD_LIMIT = OFFSET - 2
_MASK = (1 << BITS) - 1


def encode_keys(coords: torch.Tensor, dim: int = -1) -> torch.Tensor:
    """Integer coordinates with x, y, z along `dim` (size 3) → int64 keys; order of keys = lexicographic
    (x, y, z). `dim=0` on (3, Q) coordinates reads contiguous rows (the voxel look-up's layout)."""
    x, y, z = (coords.long() + OFFSET).unbind(dim)
    return (x << (2 * BITS)) | (y << BITS) | z


def decode_keys(keys: torch.Tensor) -> torch.Tensor:
    """Inverse of `encode_keys`: (...) int64 keys → (..., 3) int64 coordinates."""
    x = (keys >> (2 * BITS)) & _MASK
    y = (keys >> BITS) & _MASK
    z = keys & _MASK
    return torch.stack((x, y, z), dim=-1) - OFFSET


def in_key_range(coords: torch.Tensor, dim: int = -1) -> torch.Tensor:
    """Bool per coordinate triple (along `dim`): whether it fits a key (points farther out are unmapped)."""
    return (coords.abs() <= COORD_LIMIT).all(dim=dim)


def cube_offsets(radius: int, device: torch.device | str = "cpu") -> torch.Tensor:
    """((2r+1)³, 3) int64 offsets of the voxels within `radius` of one (a cube, the centre included): the
    neighbourhood that allocation dilates into and mesh masks grow into."""
    r = torch.arange(-radius, radius + 1, device=device)
    return torch.stack(torch.meshgrid(r, r, r, indexing="ij"), dim=-1).reshape(-1, 3)


def voxel_keys(points: torch.Tensor, size: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Keys and integer coordinates of the voxels (edge `size`) that contain `points` (N, 3)."""
    coords = torch.floor(points / size).long()
    return encode_keys(coords), coords


def sorted_lookup(sorted_keys: torch.Tensor, queries: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Position of each query in `sorted_keys` and whether it is there (positions of misses are clamped
    to a valid index, so callers can gather without branching and mask afterwards)."""
    if sorted_keys.numel() == 0:
        zeros = torch.zeros_like(queries)
        return zeros, torch.zeros(queries.shape, dtype=torch.bool, device=queries.device)
    pos = torch.searchsorted(sorted_keys, queries).clamp_(max=sorted_keys.numel() - 1)
    return pos, sorted_keys.index_select(0, pos.reshape(-1)).view(pos.shape) == queries


def merge_sorted(
    a_keys: torch.Tensor, a_vals: torch.Tensor | None, b_keys: torch.Tensor, b_vals: torch.Tensor | None
) -> tuple[torch.Tensor, torch.Tensor | None]:
    """Merge two sorted, disjoint key arrays (with rows of values alongside, or None) in O(len(a) + len(b)).

    Re-sorting the whole table each frame would cost O(V log V) for a handful of new voxels; instead each
    new key's final slot is its insertion point in `a` plus its rank in `b`, and `a` fills the rest, in
    order (`masked_scatter_`: 1.2-1.7x faster than assigning through the boolean mask, which first lists
    the mask's positions; 300 k keys, 2 CPU cores).
    """
    n = a_keys.numel() + b_keys.numel()
    slot_b = torch.searchsorted(a_keys, b_keys) + torch.arange(b_keys.numel(), device=b_keys.device)
    is_a = torch.ones(n, dtype=torch.bool, device=a_keys.device)
    is_a[slot_b] = False
    keys = torch.empty(n, dtype=a_keys.dtype, device=a_keys.device)
    keys[slot_b] = b_keys
    keys.masked_scatter_(is_a, a_keys)
    if a_vals is None or b_vals is None:
        return keys, None
    vals = torch.empty((n, *a_vals.shape[1:]), dtype=a_vals.dtype, device=a_vals.device)
    vals[slot_b] = b_vals
    vals.masked_scatter_(is_a[(...,) + (None,) * (a_vals.dim() - 1)].expand_as(vals), a_vals)
    return keys, vals


def voxel_downsample(
    points: torch.Tensor, size: float, reduce: str = "mean", origin: torch.Tensor | None = None
) -> torch.Tensor:
    """One point per occupied voxel of edge `size`: the mean of its points ("mean", as Open3D's
    `voxel_down_sample`) or the first one in input order ("first", keeps measured positions exactly).
    The grid has a voxel corner at `origin` (3,) (default the world origin; Open3D puts it at the cloud's
    minimum less half a voxel).

    Batched: `torch.unique` groups the points, a scatter reduces each group; `size <= 0` returns the input.
    """
    if size <= 0 or points.shape[0] == 0:
        return points
    keys, _ = voxel_keys(points if origin is None else points - origin, size)
    _, inverse = torch.unique(keys, return_inverse=True)
    m = int(inverse.max()) + 1
    if reduce == "first":
        order = torch.arange(points.shape[0], device=points.device)
        first = torch.full((m,), points.shape[0], dtype=torch.long, device=points.device)
        first.scatter_reduce_(0, inverse, order, reduce="amin")
        return points[first]
    if reduce != "mean":
        raise ValueError(f"reduce must be 'mean' or 'first', not {reduce!r}")
    sums = torch.zeros((m, 3), dtype=points.dtype, device=points.device).index_add_(0, inverse, points)
    counts = torch.bincount(inverse, minlength=m).to(points.dtype)
    return sums / counts[:, None]
