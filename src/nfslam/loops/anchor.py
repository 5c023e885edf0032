"""Anchors: the field tracks an earlier scan again, and the pose graph takes where the field now puts it.

Why: the map moves under the tracker. Mapping retrains the rows a scan sees, and while the map is young
its shared MLPs train on each new scan too, so surfaces mapped before shift a little with every frame; the
tracker follows them, and the trajectory bends with the map, consistent with it but not with the world.
On the simulated town the odometry pitched 0.07° over its first 40 frames this way (6 cm of height after
60 m), and rolled 0.07° through its first turn, with no tracking error of its own: tracked again in the
field at frame 80, the scan of frame 60 reads the same 0.07° of roll the trajectory acquired. No loop sees
such a bend (a rigid tilt about the start above all), and the mesh pays for it everywhere.

So every `loop_closure.anchor_every` frames the field tracks again the scan it tracked that many frames
before (kept as the tracker took it), starting from that frame's odometry pose. If the surfaces around it
moved since, by D, the scan lands at D·T_then, and the current frame, tracked in the moved field, sits at
D·T_now: their relative pose is the true one, where the odometry's chain carries D. That relative pose is
a pose-graph constraint between the two frames (an "anchor", σ `anchor_sigma`: the tracker's accuracy on
one scan, far tighter than a loop's ICP). Where the field did not move, it repeats the odometry and
changes nothing. The first anchor ties the chain to the first scan, whose frame is the world's.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from nfslam.tracking.tracker import Tracker, TrackResult


@dataclass
class FieldAnchors:
    """The scan kept for the next anchor, by frame (node)."""

    every: int  # frames between anchors
    kept: dict[int, torch.Tensor] = field(default_factory=dict)  # node -> tracking points (sensor frame)

    def keep(self, node: int, points: torch.Tensor) -> None:
        """Keep the scan of frame `node` for the anchor `every` frames on (as the tracker took it:
        down-sampled, sensor frame)."""
        self.kept[node] = points.detach().clone()

    def keeps(self, node: int) -> bool:
        """Whether frame `node` is one whose scan is kept for a later anchor."""
        return node % self.every == 0

    def due(self, node: int) -> int | None:
        """The earlier frame to track again at `node`, or None."""
        place = node - self.every
        return place if self.keeps(node) and place in self.kept else None

    def measure(
        self, tracker: Tracker, place: int, place_pose: np.ndarray, node_pose: np.ndarray
    ) -> tuple[np.ndarray | None, TrackResult]:
        """Track the scan of frame `place` in the field as it is now, from its odometry pose `place_pose`;
        returns T_place_node (to the current frame's odometry pose `node_pose`, as the field now puts both),
        or None where the tracker cannot trust the pose it found, and the tracker's result. The scan is
        then dropped: each is tracked again once."""
        points = self.kept.pop(place)
        result = tracker.track(points, torch.as_tensor(place_pose, dtype=torch.float64))
        if result.flags:
            return None, result
        found = result.pose.detach().cpu().numpy().astype(np.float64)
        return np.linalg.inv(found) @ np.asarray(node_pose, dtype=np.float64), result
