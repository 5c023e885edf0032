"""When each feature row was last trained, and the field as tracking sees it: only what is current.

The field is fixed in the world frame, and the odometry that builds it drifts. Where the route comes back
to a place mapped long ago, or sees a distant street it saw from elsewhere, the old part of the map sits a
drift away from the part just mapped. Tracking against both at once is tracking against two offset
surfaces: on the simulated town the far end of a street mapped 300 frames earlier, 0.1 m lower, pitched the
pose by 0.6° per frame and the odometry left the road by 0.45 m in height; on a revisit the pose jumps onto
the old pass in a few frames, a jump the pose graph then takes for motion.

With `forget_after` N > 0 the field keeps, per row of every level, the mapping frame that last trained it:

- tracking (`CurrentMap`) leaves out every voxel with a corner row not trained in the last N frames, so it
  follows the map the recent scans made, as KISS-ICP's local map does;
- mapping drops such a row's importance when a scan trains it again (and with `mapping.stale_rows: reset`
  its values too, `NeuralField.refresh`), so a revisited street is refitted to the scans that see it now
  instead of held to the drifted old pass; the loop closer's pose graph, not the tracker, reconciles the
  two passes.

Rows never trained (allocated in the dilation band, no sample yet) count as current: within N frames of
its start a run tracks exactly as without the clock.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch

if TYPE_CHECKING:
    from nfslam.field.neural_field import NeuralField

NEVER = -1  # trained_at of a row no frame has trained yet


def _stale(trained_at: torch.Tensor, since: int) -> torch.Tensor:
    """Trained, but before frame `since` (never-trained rows are current)."""
    return (trained_at != NEVER) & (trained_at < since)


class TrainingClock:
    """Per level, (capacity,) int32: the mapping frame that last trained each feature row (`NEVER`)."""

    def __init__(self, levels: int, forget_after: int, device: torch.device) -> None:
        if forget_after < 0:
            raise ValueError(f"field.forget_after must be >= 0 frames, not {forget_after}")
        self.forget_after = int(forget_after)
        self.frame = 0  # mapping frames finished
        self.trained_at = [torch.full((0,), NEVER, dtype=torch.int32, device=device) for _ in range(levels)]

    @property
    def enabled(self) -> bool:
        return self.forget_after > 0

    def grow(self, level: int, capacity: int) -> None:
        """Follow the level's feature table to `capacity` rows (new rows: never trained); with the clock off
        the tables stay empty and cost nothing."""
        old = self.trained_at[level]
        if self.enabled and old.shape[0] < capacity:
            grown = torch.full((capacity,), NEVER, dtype=torch.int32, device=old.device)
            grown[: old.shape[0]] = old
            self.trained_at[level] = grown

    def since(self) -> int | None:
        """The oldest frame whose training is current, or None while every row is (clock off, or the run
        younger than `forget_after` frames: then nothing is masked and nothing costs a look-up)."""
        if not self.enabled or self.frame <= self.forget_after:
            return None
        return self.frame - self.forget_after

    def stale(self, level: int, rows: torch.Tensor) -> torch.Tensor:
        """(R,) bool: which of `rows` were trained, but not in the last `forget_after` frames."""
        since = self.since()
        if since is None:
            return torch.zeros(rows.shape, dtype=torch.bool, device=rows.device)
        return _stale(self.trained_at[level][rows.long()], since)

    def current(self, level: int, corner_rows: torch.Tensor, since: int) -> torch.Tensor:
        """(Q,) bool: whether none of each query's 8 corner rows (Q, 8) is stale with respect to `since`."""
        return ~_stale(self.trained_at[level][corner_rows.long()], since).any(dim=1)

    def mark(self, level: int, rows: torch.Tensor) -> None:
        """`rows` were trained by the frame being mapped."""
        if self.enabled:
            self.trained_at[level][rows.long()] = self.frame

    def tick(self) -> None:
        """One more mapping frame finished."""
        self.frame += 1

    def memory_bytes(self) -> int:
        return int(sum(t.numel() * t.element_size() for t in self.trained_at))

    def trimmed(self, counts: list[int]) -> TrainingClock:
        """A copy holding only the `counts` rows in use per level (checkpoints: the file follows the map,
        not the headroom; `grow` restores the capacity)."""
        copy = TrainingClock(0, self.forget_after, torch.device("cpu"))  # no tables of its own yet
        copy.frame = self.frame
        copy.trained_at = [t[:n].clone() for t, n in zip(self.trained_at, counts, strict=True)]
        return copy


class CurrentMap:
    """The field as the tracker reads it: `sdf` without the voxels whose training is not current."""

    def __init__(self, field: NeuralField) -> None:
        self.field = field

    @property
    def num_levels(self) -> int:
        return self.field.num_levels

    @property
    def device(self) -> torch.device:
        return self.field.device

    @property
    def voxel_sizes(self) -> list[float]:
        return self.field.voxel_sizes

    def sdf(self, points: torch.Tensor, levels: int | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        return self.field.sdf(points, levels, since=self.field.recency.since())
