"""One octree level: a sparse grid of voxels whose corners hold learnable features.

Voxels are allocated only where measurements (and the samples around them) fall, and the map grows with
every scan: no dense grid, no bounding box. Voxel keys are kept sorted (`torch.searchsorted` is the hash
look-up, in `SortedKeys`' two runs so that a scan's inserts do not move the whole map) and each voxel
stores the feature-table rows of its 8 corners, so answering a query is one voxel look-up, not eight
corner look-ups. Corners are shared between neighbouring voxels; their rows never
move once allocated (the table only grows, by doubling), so optimiser state and forgetting weights can be
kept per row.
"""

from __future__ import annotations

import torch

from nfslam.geometry.sortedkeys import SortedKeys
from nfslam.geometry.voxel import cube_offsets, decode_keys, encode_keys, in_key_range

# Corner j of a voxel sits at offset ((j >> 2) & 1, (j >> 1) & 1, j & 1): slot order of the MLP input.
CORNER_OFFSETS = torch.tensor([[(j >> 2) & 1, (j >> 1) & 1, j & 1] for j in range(8)], dtype=torch.long)


class SparseGrid:
    """Voxel and corner bookkeeping of one level (the features themselves live in `NeuralField`).

    Sorted key sets carry only small per-entry payloads (a voxel's slot, a corner's row), so merging a
    scan's new voxels in moves 12 bytes per entry; the (V, 8) corner table itself stays in insertion order
    and only grows, by doubling.
    """

    def __init__(self, voxel_size: float, device: torch.device) -> None:
        self.voxel_size = float(voxel_size)
        self.device = device
        self.voxel_slots = SortedKeys(device, with_values=True)  # voxel key -> slot in the corner table
        self._corners = torch.zeros((0, 8), dtype=torch.int32, device=device)  # (capacity, 8) rows, by slot
        self.corner_index = SortedKeys(device, with_values=True)  # corner key -> feature row
        self.observed_keys = SortedKeys(device, with_values=False)  # voxels that held a measured point
        self.offsets = CORNER_OFFSETS.to(device)

    @property
    def num_voxels(self) -> int:
        return len(self.voxel_slots)

    @property
    def num_corners(self) -> int:
        return len(self.corner_index)

    @property
    def keys(self) -> torch.Tensor:
        """(V,) sorted keys of the allocated voxels (merged on demand: whole-map uses only)."""
        return self.voxel_slots.compact()[0]

    @property
    def observed(self) -> torch.Tensor:
        """(O,) sorted keys of the voxels that held a measured point (without the dilation band)."""
        return self.observed_keys.compact()[0]

    @property
    def corners(self) -> torch.Tensor:
        """(V, 8) int32 feature rows of each voxel's corners, in slot (insertion) order."""
        return self._corners[: self.num_voxels]

    def allocate(self, points: torch.Tensor, dilation: int = 0, shape: str = "cube") -> int:
        """Allocate the voxels containing `points` (N, 3) and their corners; returns how many corner rows
        were added (new rows are numbered `num_corners_before + arange(added)`).

        With `dilation` d, every voxel that receives a point for the first time also allocates its
        (2d+1)³ neighbourhood, so that the band around a surface holds voxels on both of its sides (free
        space in front, inside behind) even where rays graze it and all samples stay close to it. Only
        newly observed voxels are dilated, so the cost per scan follows what is new, not the scan size.
        `shape="cross"` dilates along the axes only (offsets with |dx| + |dy| + |dz| <= d: 7 voxels instead
        of 27 for d = 1), which still puts voxels on both sides of any surface at a third of the cost.
        """
        coords = torch.floor(points / self.voxel_size).long()
        coords = coords[in_key_range(coords)]
        keys = encode_keys(coords)
        # Look the points' voxels up first and sort only the unknown ones: after the first scans of a
        # street most points fall in voxels the map already has.
        if dilation > 0:
            seen = self.observed_keys.contains(keys)
            fresh_obs = torch.unique(keys[~seen])
            if fresh_obs.numel() == 0:
                return 0
            self.observed_keys.insert(fresh_obs)
            nbr = cube_offsets(dilation, self.device)
            if shape == "cross":
                nbr = nbr[nbr.abs().sum(dim=1) <= dilation]
            around = (decode_keys(fresh_obs)[:, None, :] + nbr[None]).reshape(-1, 3)
            keys = encode_keys(around[in_key_range(around)])
        found = self.voxel_slots.contains(keys)
        new = torch.unique(keys[~found])
        if new.numel() == 0:
            return 0
        corner_keys = encode_keys(decode_keys(new)[:, None, :] + self.offsets[None])  # (Vn, 8)
        unique_corners, inverse = torch.unique(corner_keys.reshape(-1), return_inverse=True)
        rows, known = self.corner_index.lookup(unique_corners)
        fresh = unique_corners[~known]
        first_row = self.num_corners
        fresh_rows = torch.arange(first_row, first_row + fresh.numel(), dtype=torch.int32, device=self.device)
        rows[~known] = fresh_rows
        self.corner_index.insert(fresh, fresh_rows)
        # New voxels take the next slots of the (insertion-ordered) corner table.
        v = self.num_voxels
        if v + new.numel() > self._corners.shape[0]:
            capacity = max(v + new.numel(), 2 * self._corners.shape[0], 4096)
            grown = torch.empty((capacity, 8), dtype=torch.int32, device=self.device)
            grown[:v] = self._corners[:v]
            self._corners = grown
        self._corners[v : v + new.numel()] = rows[inverse].view(-1, 8)
        self.voxel_slots.insert(new, torch.arange(v, v + new.numel(), dtype=torch.int32, device=self.device))
        return int(fresh.numel())

    def lookup(self, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Corner rows (Q, 8) int32, trilinear weights (Q, 8) and an allocated mask (Q,) for query points.

        Weights are differentiable with respect to the points (the pose optimiser's path) and zero for
        unallocated queries, whose rows are those of some allocated voxel, so gathers need no branch.
        The arithmetic runs on (3, Q) and (2, 2, 2, Q) arrays, query index innermost: the same operations
        on (Q, 3) rows with broadcast size-2 axes took 1.6× as long (21 k queries, 2 CPU cores), and
        tracking does little else but look points up.
        """
        scaled = points.T / self.voxel_size  # (3, Q)
        base = torch.floor(scaled)
        frac = scaled - base  # in [0, 1): the query's position inside its voxel
        coords = base.long()
        slots, found = self.voxel_slots.lookup(encode_keys(coords, dim=0))
        found &= in_key_range(coords, dim=0)
        if self.num_voxels:
            rows = self._corners.index_select(0, slots)
        else:
            rows = torch.zeros((points.shape[0], 8), dtype=torch.int32, device=points.device)
        # Per axis: weight 1 - frac for the corner at 0, frac for the corner at +1; the outer product
        # over the axes gives the 8 weights in corner order (x major, z minor, as CORNER_OFFSETS).
        pair = torch.stack((1 - frac, frac), dim=1) * found.to(points.dtype)  # (3, 2, Q)
        wx, wy, wz = pair[0], pair[1], pair[2]
        weights = (wx[:, None, None] * wy[None, :, None] * wz[None, None, :]).reshape(8, -1).T.contiguous()
        return rows, weights, found

    def contains(self, points: torch.Tensor) -> torch.Tensor:
        """(Q,) bool: whether each point lies in an allocated voxel (cheaper than `lookup`)."""
        return self.in_set(self.voxel_slots, points)

    def observed_contains(self, points: torch.Tensor) -> torch.Tensor:
        """(Q,) bool: whether each point lies in a voxel that held a measured point (without the dilation
        band). Falls back to `contains` for grids allocated without dilation."""
        if len(self.observed_keys) == 0:
            return self.contains(points)
        return self.in_set(self.observed_keys, points)

    def in_set(self, keys: SortedKeys, points: torch.Tensor) -> torch.Tensor:
        """(Q,) bool: whether each point lies in one of the voxels (of this grid's size) in `keys`."""
        coords = torch.floor(points / self.voxel_size).long()
        return keys.contains(encode_keys(coords)) & in_key_range(coords)

    def in_keys(self, sorted_keys: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
        """(Q,) bool: whether each point lies in one of the voxels (of this grid's size) `sorted_keys` names;
        for key sets derived from the grid's own, such as a mesh mask grown around `observed`."""
        return self.in_set(SortedKeys.from_sorted(sorted_keys, None, self.device), points)

    def voxel_coords(self) -> torch.Tensor:
        """(V, 3) integer coordinates of the allocated voxels."""
        return decode_keys(self.keys)

    def __getstate__(self) -> dict:
        """Pickled (a checkpoint) without the (V, 8) corner table, the largest of the index arrays: it
        follows from the voxel and corner keys, and `__setstate__` rebuilds it, capacity included, so
        that a resumed run grows the table when an uninterrupted one would."""
        state = self.__dict__.copy()
        state["_corners"] = self._corners.shape[0]  # its capacity
        return state

    def __setstate__(self, state: dict) -> None:
        capacity = state["_corners"]
        self.__dict__.update(state)
        if isinstance(capacity, torch.Tensor) or "voxel_slots" not in state:
            return  # an older format, which `load_checkpoint` then rejects
        self._corners = torch.zeros((capacity, 8), dtype=torch.int32, device=self.device)
        if self.num_voxels:
            keys, slots = self.voxel_slots.compact()
            corner_keys = encode_keys(decode_keys(keys)[:, None, :] + self.offsets[None])  # (V, 8)
            self._corners[slots.long()] = self.corner_index.lookup(corner_keys)[0]

    def memory_bytes(self) -> int:
        """Bytes of the index: the key sets and the corner table's rows in use (what `state` saves),
        counted without merging the runs (every frame's memory figure reads it)."""
        sets = self.voxel_slots.nbytes() + self.corner_index.nbytes() + self.observed_keys.nbytes()
        return sets + self.corners.numel() * self.corners.element_size()

    def state(self) -> dict[str, torch.Tensor]:
        keys, slots = self.voxel_slots.compact()
        corner_keys, corner_rows = self.corner_index.compact()
        return {
            "keys": keys,
            "slots": slots,
            "corners": self.corners,
            "corner_keys": corner_keys,
            "corner_rows": corner_rows,
            "observed": self.observed,
        }

    def load_state(self, state: dict[str, torch.Tensor]) -> None:
        self.voxel_slots = SortedKeys.from_sorted(state["keys"], state["slots"], self.device)
        self.corner_index = SortedKeys.from_sorted(state["corner_keys"], state["corner_rows"], self.device)
        self.observed_keys = SortedKeys.from_sorted(state["observed"], None, self.device)
        self._corners = state["corners"].to(self.device, torch.int32).clone()
