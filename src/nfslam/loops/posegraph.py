"""The pose graph: odometry and loop constraints optimised by gtsam (graduated non-convexity over
Levenberg–Marquardt)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from nfslam.loops.options import LoopOptions

if TYPE_CHECKING:  # a compiled library; imported where a loop is optimised
    import gtsam


@dataclass
class LoopConstraint:
    place: int  # node of the earlier place
    node: int  # node of the scan that closed the loop
    relative: np.ndarray  # 4×4 T_place_node, as registration measured it
    kind: str = "loop"  # "loop" (registration, `loop_sigma`) or "anchor" (`nfslam.loops.anchor`, `anchor_sigma`)


def orthonormal(poses: np.ndarray) -> np.ndarray:
    """(N, 4, 4) poses with their rotations projected onto SO(3) (SVD): products of many float poses
    drift off it, and gtsam's Pose3 takes a rotation matrix as given."""
    out = np.array(poses, dtype=np.float64)
    u, _, vt = np.linalg.svd(out[:, :3, :3])
    d = np.sign(np.linalg.det(u @ vt))
    u[:, :, 2] *= d[:, None]
    out[:, :3, :3] = u @ vt
    return out


def _noise(sigma: list[float]) -> gtsam.noiseModel.Base:
    """A diagonal model in gtsam's tangent order for Pose3: rotation (rad) first, then translation (m)."""
    import gtsam

    translation, rotation = float(sigma[0]), float(sigma[1])
    return gtsam.noiseModel.Diagonal.Sigmas(np.array([rotation] * 3 + [translation] * 3))


def optimise(
    odometry: np.ndarray, loops: list[LoopConstraint], initial: np.ndarray, options: LoopOptions
) -> tuple[np.ndarray, np.ndarray]:
    """(N, 4, 4) poses agreeing with the odometry's relative motions (N-1 constraints) and with `loops`,
    starting from `initial` (N, 4, 4), and each loop's weight (1 kept, 0 rejected as an outlier).

    The first node stays where it is. gtsam's graduated non-convexity (GNC, truncated least squares)
    decides which loops to keep: it starts from the convex least-squares problem, so a true loop that
    corrects metres of drift is not mistaken for an outlier the way a robust kernel evaluated at the
    drifted initial guess mistakes it, and then down-weights loops that disagree with the rest (beyond
    `options.inlier_probability`'s chi-square bound, in units of `loop_sigma`). The odometry is a
    known inlier."""
    import gtsam

    odometry, initial = orthonormal(odometry), orthonormal(initial)
    graph = gtsam.NonlinearFactorGraph()
    values = gtsam.Values()
    graph.add(gtsam.PriorFactorPose3(0, gtsam.Pose3(initial[0]), gtsam.noiseModel.Constrained.All(6)))
    odometry_noise = _noise(options.odometry_sigma)
    relative = np.linalg.inv(odometry[:-1]) @ odometry[1:]
    for i, step in enumerate(relative):  # one factor per frame: the graph's construction, not a hot path
        graph.add(gtsam.BetweenFactorPose3(i, i + 1, gtsam.Pose3(step), odometry_noise))
    noise = {"loop": _noise(options.loop_sigma), "anchor": _noise(options.anchor_sigma)}
    for loop in loops:
        graph.add(gtsam.BetweenFactorPose3(loop.place, loop.node, gtsam.Pose3(loop.relative), noise[loop.kind]))
    for i, pose in enumerate(initial):
        values.insert(i, gtsam.Pose3(pose))
    params = gtsam.GncLMParams()
    params.setKnownInliers(list(range(len(odometry))))  # the prior and the odometry
    optimizer = gtsam.GncLMOptimizer(graph, values, params)
    optimizer.setInlierCostThresholdsAtProbability(float(options.inlier_probability))
    result = optimizer.optimize()
    poses = np.stack([result.atPose3(i).matrix() for i in range(len(initial))])
    # The graph's relative factors leave a global motion free, which the prior on the first node should
    # take; under GNC's Levenberg–Marquardt it did not hold (simulated 07: the first pose moved 0.20 m and
    # 0.14°, and every pose with it). Moving the optimum back so that the first node is where it was
    # changes no factor's error and keeps the world frame the first scan's, as the map's is.
    poses = orthonormal((initial[0] @ np.linalg.inv(poses[0]))[None] @ poses)
    return poses, np.asarray(optimizer.getWeights())[len(odometry) :]
