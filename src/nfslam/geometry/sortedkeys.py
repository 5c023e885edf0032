"""A growing set of sorted int64 keys (optionally with an int32 value per key) whose inserts stay cheap as
the map grows.

One sorted array costs O(all keys) per insert: every new voxel shifts the whole array, and on a
full-length sequence (millions of fine voxels, a few thousand new per scan) merging the scan's keys in
became the largest part of allocation and kept growing with the distance driven. Here the keys live in
two sorted runs: a large base and a small recent run. A scan's new keys merge into the recent run; the
recent run merges into the base only once it holds more than `64·√(base)` keys (at least 4096), so an
insert costs O(√V) amortised instead of O(V) — 10 M keys: ~200 k moved per scan, not 10 M. A look-up
searches both runs (the recent one is small and stays in cache); answers do not depend on how the keys
are split, so runs and resumed runs agree bit for bit.
"""

from __future__ import annotations

import math

import torch

from nfslam.geometry.voxel import merge_sorted, sorted_lookup

MIN_RECENT = 4096  # keys the recent run may hold before it merges into the base, at least
RECENT_FACTOR = 64  # ... or this many times the square root of the base's size


class SortedKeys:
    """Disjoint int64 keys in sorted runs, with an optional int32 value per key."""

    def __init__(self, device: torch.device, with_values: bool) -> None:
        self.device = device
        self.with_values = with_values
        empty_keys = torch.zeros(0, dtype=torch.long, device=device)
        empty_vals = torch.zeros(0, dtype=torch.int32, device=device) if with_values else None
        self.runs: list[tuple[torch.Tensor, torch.Tensor | None]] = [(empty_keys, empty_vals), (empty_keys, empty_vals)]

    def __len__(self) -> int:
        return sum(int(keys.numel()) for keys, _ in self.runs)

    def nbytes(self) -> int:
        return sum(t.numel() * t.element_size() for run in self.runs for t in run if t is not None)

    def lookup(self, queries: torch.Tensor) -> tuple[torch.Tensor | None, torch.Tensor]:
        """(values, found) per query: each query's value (any stored value where it is missing, so callers
        can gather without branching; None without values) and whether it is stored."""
        found = torch.zeros(queries.shape, dtype=torch.bool, device=queries.device)
        values = None
        for keys, vals in self.runs:
            if keys.numel() == 0:
                continue
            pos, hit = sorted_lookup(keys, queries)
            if vals is not None:
                got = vals.index_select(0, pos.reshape(-1)).view(pos.shape)
                values = got if values is None else torch.where(hit, got, values)
            found |= hit
        if values is None and self.with_values:
            values = torch.zeros(queries.shape, dtype=torch.int32, device=queries.device)
        return values, found

    def contains(self, queries: torch.Tensor) -> torch.Tensor:
        """(Q,) bool: whether each query is stored (`lookup` without gathering values)."""
        found = torch.zeros(queries.shape, dtype=torch.bool, device=queries.device)
        for keys, _ in self.runs:
            if keys.numel():
                found |= sorted_lookup(keys, queries)[1]
        return found

    def insert(self, keys: torch.Tensor, values: torch.Tensor | None = None) -> None:
        """Add sorted `keys` that are not stored yet (with their `values` when the set has values)."""
        base, (recent, recent_vals) = self.runs
        self.runs = [base, merge_sorted(recent, recent_vals, keys, values)]
        if self.runs[1][0].numel() > max(MIN_RECENT, RECENT_FACTOR * math.isqrt(base[0].numel())):
            self.compact()

    def compact(self) -> tuple[torch.Tensor, torch.Tensor | None]:
        """All keys as one sorted array (and their values), merging the runs: O(V), for whole-map uses
        (meshing, saving a map), not per scan."""
        (base, base_vals), (recent, recent_vals) = self.runs
        if recent.numel():
            base, base_vals = merge_sorted(base, base_vals, recent, recent_vals)
            self.runs = [(base, base_vals), (recent[:0], None if recent_vals is None else recent_vals[:0])]
        return base, base_vals

    @classmethod
    def from_sorted(cls, keys: torch.Tensor, values: torch.Tensor | None, device: torch.device) -> SortedKeys:
        """A set holding sorted `keys` (and `values`) in its base run."""
        out = cls(device, values is not None)
        out.runs[0] = (keys.to(device), None if values is None else values.to(device, torch.int32))
        return out
