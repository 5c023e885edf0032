"""Loop closure beside the odometry: candidates by proximity, verification by registration, a pose graph.

The odometry (the field tracker, or any method's poses) runs on unchanged; `LoopCloser.add` takes each
frame's odometry pose and scan, and keeps a corrected trajectory: the pose-graph optimum after the last
accepted loop, followed by the odometry's motion since. The map is not moved: it stays in the odometry's
frame, where the tracker needs it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from nfslam.loops.keyframes import KeyframeStore, downsampled
from nfslam.loops.options import LoopOptions
from nfslam.loops.posegraph import LoopConstraint, optimise
from nfslam.loops.registration import register


@dataclass
class LoopCheck:
    """One verified candidate, accepted or not: a row of the run directory's loops.csv."""

    node: int  # the frame (node) that searched
    place: int  # the earlier frame it was registered to
    distance: float  # m between the two, by the corrected poses before the check
    fitness: float
    rmse: float
    correction: float  # m the registration moved the scan from the corrected guess
    accepted: bool
    kind: str = "loop"  # or "anchor": an earlier scan tracked again in the field (`add_anchor`)


@dataclass
class LoopCloser:
    options: LoopOptions
    keyframes: KeyframeStore = field(default_factory=KeyframeStore)
    odometry: list[np.ndarray] = field(default_factory=list)  # per node, T_world_lidar
    travelled: list[float] = field(default_factory=list)  # m along the odometry up to each node
    corrected: np.ndarray = field(default_factory=lambda: np.zeros((0, 4, 4)))  # nodes up to the last optimum
    loops: list[LoopConstraint] = field(default_factory=list)
    weights: np.ndarray = field(default_factory=lambda: np.zeros(0))  # per loop, after the last optimum: 1 kept, 0 not
    checks: list[LoopCheck] = field(default_factory=list)
    stage_ms: dict[str, float] = field(default_factory=dict)  # the last `add`'s

    # -- per frame -------------------------------------------------------------------------------------
    def add(self, pose: np.ndarray, points: np.ndarray) -> LoopCheck | None:
        """Node for the next frame's odometry `pose` (4×4) and scan `points` (sensor frame); every
        `check_every` frames the nearest earlier place is registered to, and an accepted loop re-optimises
        the graph. Returns the check made, if any."""
        self.stage_ms = {}
        node = len(self.odometry)
        step = 0.0 if node == 0 else float(np.linalg.norm(pose[:3, 3] - self.odometry[-1][:3, 3]))
        self.odometry.append(np.asarray(pose, dtype=np.float64).copy())
        self.travelled.append(step + (self.travelled[-1] if node else 0.0))
        scan = self._keyframe(node, points)
        if node % self.options.check_every:
            return None
        if scan is None:
            scan = downsampled(points, self.options.voxel_size, self.options.max_range)
        return self._check(node, scan)

    def _keyframe(self, node: int, points: np.ndarray) -> np.ndarray | None:
        """Keep the scan when the route has moved `keyframe_distance` since the last kept one."""
        t = time.perf_counter()
        last = self.keyframes.nodes[-1] if len(self.keyframes) else None
        if last is not None and self.travelled[node] - self.travelled[last] < self.options.keyframe_distance:
            return None
        o = self.options
        scan = downsampled(points, o.voxel_size, o.max_range)
        self.keyframes.add(node, scan)
        self.stage_ms["keyframe"] = (time.perf_counter() - t) * 1000.0
        return scan

    def _check(self, node: int, points: np.ndarray) -> LoopCheck | None:
        t = time.perf_counter()
        poses = self.poses()
        place = self._candidate(node, poses)
        self.stage_ms["search"] = (time.perf_counter() - t) * 1000.0
        if place is None:
            return None
        t = time.perf_counter()
        check, relative = self._verify(node, place, points, poses)
        self.checks.append(check)
        self.stage_ms["verify"] = (time.perf_counter() - t) * 1000.0
        if check.accepted:
            t = time.perf_counter()
            self.loops.append(LoopConstraint(place=place, node=node, relative=relative))
            self._optimise()
            self.stage_ms["optimise"] = (time.perf_counter() - t) * 1000.0
        return check

    def add_anchor(self, place: int, relative: np.ndarray | None, residual: float, valid: float) -> LoopCheck:
        """An anchor from frame `place` to the newest node: `relative` = T_place_node as the field now puts
        both (`nfslam.loops.anchor`), or None where the field's tracking of the earlier scan was not trusted.
        An accepted anchor re-optimises the graph. `residual` (m) and `valid` (the share of the scan's
        points inside the map) are the tracker's, listed in loops.csv as the rmse and fitness."""
        node = len(self.odometry) - 1
        distance = float(np.linalg.norm(self.odometry[node][:3, 3] - self.odometry[place][:3, 3]))
        expected = np.linalg.inv(self.odometry[place]) @ self.odometry[node]
        moved = 0.0 if relative is None else float(np.linalg.norm(relative[:3, 3] - expected[:3, 3]))
        check = LoopCheck(node, place, distance, valid, residual, moved, relative is not None, "anchor")
        self.checks.append(check)
        if relative is not None:
            t = time.perf_counter()
            self.loops.append(LoopConstraint(place=place, node=node, relative=relative, kind="anchor"))
            self._optimise()
            self.stage_ms["optimise"] = self.stage_ms.get("optimise", 0.0) + (time.perf_counter() - t) * 1000.0
        return check

    # -- the steps -------------------------------------------------------------------------------------
    def _candidate(self, node: int, poses: np.ndarray) -> int | None:
        """The keyframe nearest the corrected pose (of `poses`, every node's) among places travelled
        `min_travel` ago and within the search radius (which grows with the distance travelled since), or
        None."""
        o = self.options
        nodes = self.keyframes.node_array()
        travelled = np.asarray(self.travelled)
        since = travelled[node] - travelled[nodes]
        old = since >= o.min_travel
        if not old.any():
            return None
        nodes, since = nodes[old], since[old]
        distance = np.linalg.norm(poses[nodes, :3, 3] - poses[node, :3, 3], axis=1)
        radius = np.minimum(o.max_radius, o.search_radius + o.drift_ratio * since)
        inside = distance <= radius
        if not inside.any():
            return None
        return int(nodes[inside][np.argmin(distance[inside])])

    def _verify(self, node: int, place: int, points: np.ndarray, poses: np.ndarray) -> tuple[LoopCheck, np.ndarray]:
        """Register the scan to the keyframes around `place` (within `local_map_distance` along the route,
        and old enough themselves), from the corrected poses' (`poses`) relative guess."""
        o = self.options
        nodes = self.keyframes.node_array()
        travelled = np.asarray(self.travelled)
        near = np.abs(travelled[nodes] - travelled[place]) <= o.local_map_distance
        near &= travelled[node] - travelled[nodes] >= o.min_travel / 2
        odometry = np.stack(self.odometry)
        local_map = self.keyframes.local_map(np.flatnonzero(near), odometry, place)
        guess = np.linalg.inv(poses[place]) @ poses[node]
        result = register(points, local_map, guess, o)
        correction = float(np.linalg.norm(result.transform[:3, 3] - guess[:3, 3]))
        accepted = result.fitness >= o.min_fitness and result.rmse <= o.max_rmse
        distance = float(np.linalg.norm(guess[:3, 3]))
        check = LoopCheck(node, place, distance, result.fitness, result.rmse, correction, bool(accepted))
        return check, result.transform

    def _optimise(self) -> None:
        self.corrected, self.weights = optimise(np.stack(self.odometry), self.loops, self.poses(), self.options)

    # -- results ---------------------------------------------------------------------------------------
    def poses(self) -> np.ndarray:
        """(N, 4, 4) corrected poses of every node so far: the last optimum, then the odometry's motion
        from its last node on (the identity correction before any loop)."""
        odometry = np.stack(self.odometry)
        done = len(self.corrected)
        if done == len(odometry):
            return self.corrected.copy()
        if done == 0:
            return odometry
        correction = self.corrected[-1] @ np.linalg.inv(odometry[done - 1])
        return np.concatenate([self.corrected, correction @ odometry[done:]])

    def memory_bytes(self) -> int:
        return self.keyframes.memory_bytes() + sum(p.nbytes for p in self.odometry) + self.corrected.nbytes
