"""A derivative-free search for a scan's pose where the prediction lies outside the tracker's basin.

Why it is needed (measured on a simulated street turning at 8° per frame, the map trained with the
ground-truth poses, `kitti` preset): Gauss–Newton in the field recovers a yaw error of 2° and no more; from
3°, 4°, 6° or 8° it ends where it started. The field is a truncated SDF (targets clamped at ±0.5 m) stored
only in voxels near observed surfaces, so a wall point moved a metre sideways lands where the field is flat
or absent and gives no gradient, while the ground, which stays under the scan whatever the yaw, holds the
pose. The bounded robust cost over all the scan's points (`Tracker.fit_costs`: off-map points cost the
maximum) has no such blind spot: over ±10° of yaw and ±3 m along the path it falls monotonically to its
minimum at the true pose. The same holds for pitch and roll beyond about 1.5° (a car on a bumpy road at speed):
the far ground leaves the field. A coarse set of motion hypotheses followed by a compass search on that cost
brings the pose inside the Gauss–Newton basin, from which the paper's coarse-to-fine tracking takes over.

Every step evaluates its candidate poses in one batched field call.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import torch

from nfslam.geometry.transforms import scale_motion, se3_exp

CostFn = Callable[[torch.Tensor], torch.Tensor]  # (H, 4, 4) poses → (H,) costs


@dataclass
class SearchResult:
    pose: torch.Tensor  # (4, 4) float64, the best pose found
    cost: float
    evaluations: int  # poses evaluated


def planar_offset(x: float, y: float, yaw: float) -> torch.Tensor:
    """(4, 4) motion in the sensor frame: `x`, `y` metres and `yaw` radians about the sensor's z axis."""
    T = torch.eye(4, dtype=torch.float64)
    c, s = math.cos(yaw), math.sin(yaw)
    T[:2, :2] = torch.tensor([[c, -s], [s, c]], dtype=torch.float64)
    T[0, 3], T[1, 3] = x, y
    return T


def motion_hypotheses(
    last: torch.Tensor,
    velocity: torch.Tensor | None,
    scales: list[float],
    forward: list[float],
    yaws_deg: list[float],
) -> torch.Tensor:
    """(H, 4, 4) starting poses for the next scan around the last pose `last`.

    With a known last motion `velocity` (4×4, per frame), that motion repeated `scales` times (0: the
    vehicle stopped; 1: the prediction; 3-6: scans were dropped, or it accelerated); without one, pure
    forward moves of `forward` metres. Each is combined with the yaw offsets `yaws_deg` (a turn that began
    or ended since the last scan)."""
    if velocity is None:
        moves = [planar_offset(dx, 0.0, 0.0) for dx in forward]
    else:
        moves = [scale_motion(velocity, s) for s in scales]
    yaws = [planar_offset(0.0, 0.0, math.radians(d)) for d in yaws_deg]
    return torch.stack([last @ m @ y for m in moves for y in yaws])


def compass_search(
    cost: CostFn,
    start: torch.Tensor,
    start_cost: float,
    axes: torch.Tensor,
    steps: list[float],
    min_steps: list[float],
    max_rounds: int,
) -> SearchResult:
    """Compass (pattern) search along `axes` (A, 6), unit twists in the sensor frame: each round tries ±
    each axis's step (2A poses, one batched evaluation), moves to the best if it is lower, else halves the
    steps; it ends when every step is below its `min_steps` entry (the Gauss–Newton basin: the tracker
    finishes from there) or after `max_rounds` rounds."""
    pose, best = start, start_cost
    step = torch.as_tensor(steps, dtype=torch.float64)
    floor = torch.as_tensor(min_steps, dtype=torch.float64)
    signs = torch.tensor([1.0, -1.0], dtype=torch.float64)
    evaluations = 0
    for _ in range(max_rounds):
        if bool((step < floor).all()):
            break
        twists = (signs[:, None, None] * (step[:, None] * axes)[None]).reshape(-1, 6)
        candidates = pose @ se3_exp(twists)
        costs = cost(candidates)
        evaluations += len(candidates)
        i = int(torch.argmin(costs))
        if float(costs[i]) < best:
            pose, best = candidates[i], float(costs[i])
        else:
            step = step / 2
    return SearchResult(pose, best, evaluations)


def search_axes() -> torch.Tensor:
    """(5, 6) the compass search's directions: x, y (metres) and yaw, pitch, roll (radians); z is left to
    the tracker, which the ground always constrains."""
    axes = torch.zeros((5, 6), dtype=torch.float64)
    axes[0, 0] = axes[1, 1] = 1.0  # x, y
    axes[2, 5] = axes[3, 4] = axes[4, 3] = 1.0  # yaw (about z), pitch (about y), roll (about x)
    return axes


def search_pose(
    cost: CostFn, hypotheses: torch.Tensor, steps: list[float], min_steps: list[float], max_rounds: int
) -> SearchResult:
    """The lowest-cost hypothesis, refined by `compass_search` along x, y, yaw, pitch and roll (`steps`
    and `min_steps` in metres and radians, in that order)."""
    costs = cost(hypotheses)
    i = int(torch.argmin(costs))
    refined = compass_search(cost, hypotheses[i], float(costs[i]), search_axes(), steps, min_steps, max_rounds)
    return SearchResult(refined.pose, refined.cost, refined.evaluations + len(hypotheses))
