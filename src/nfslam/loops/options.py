"""Loop-closure settings (the `loop_closure` section of a run config)."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class LoopOptions:
    """Loop candidates, their verification and the pose graph (`nfslam.loops.LoopCloser`)."""

    # On for tracked runs; runs with given poses (`--poses`) never close loops. `--no-loop-closure` turns
    # it off: the poses are then the odometry's, as they are written while the run goes on.
    enabled: bool = True
    # m travelled between the scans kept for verification: every frame's pose is in the graph, but a scan
    # every 2 m overlaps its neighbours by far more than a registration needs, at a fraction of the memory.
    keyframe_distance: float = 2.0
    voxel_size: float = 0.5  # m; kept scans and the current scan are down-sampled to this for registration
    max_range: float = 50.0  # m; points kept in a keyframe (farther ones are sparse and overlap poorly)
    # m travelled since a place before the route may close a loop there: nearer places are the odometry's
    # own recent frames, which a loop constraint would only repeat.
    min_travel: float = 40.0
    # m; a place is a candidate within this distance of the current pose (estimated, corrected), ...
    search_radius: float = 4.0
    # ... plus this fraction of the distance travelled since (odometry drift grows with it, 0.5-2 %)
    drift_ratio: float = 0.01
    max_radius: float = 12.0  # m; the radius stops growing here: registration's basin is a few metres
    check_every: int = 5  # frames between loop searches (a revisit lasts tens of frames)
    # m of keyframes on either side of the candidate merged into the map the scan registers to
    local_map_distance: float = 10.0
    # Point-to-plane ICP (Open3D), coarse to fine: the largest point-to-neighbour distance of each stage, m
    icp_distances: list[float] = field(default_factory=lambda: [2.0, 1.0, 0.5])
    icp_iterations: int = 30  # per stage
    # acceptance: fraction of the scan's points within the last stage's distance of the map (a true
    # revisit reads 0.85-1; a street beside the earlier one, or a view across a junction, 0.6-0.65), ...
    min_fitness: float = 0.75
    # m; ... and their RMS distance: about 0.22 m for a true loop at 0.5 m voxels and a 0.5 m last stage,
    # where a scan registered a metre off its place reads 0.3 and more
    max_rmse: float = 0.3
    # Standard deviations of the pose graph's constraints (translation m, rotation rad): the odometry's
    # per frame is small (the tracker is accurate frame to frame), a loop's wider.
    odometry_sigma: list[float] = field(default_factory=lambda: [0.02, 0.002])
    loop_sigma: list[float] = field(default_factory=lambda: [0.1, 0.01])
    # A loop the optimum disagrees with beyond this chi-square quantile (6 dof, in units of loop_sigma) is
    # an outlier, dropped by the graduated non-convexity solver (about 4 sigma at 0.99)
    inlier_probability: float = 0.99
    # Frames between anchors (`nfslam.loops.anchor`; 0: none): every N frames the field tracks again the
    # scan it tracked N frames before, and where the map has moved since, the pose graph takes the motion
    # out of the trajectory. Shorter than the field forgets (`field.forget_after`).
    anchor_every: int = 0
    # Standard deviations of an anchor (translation m, rotation rad). Measured against the ground truth,
    # an anchor is off by about 4 mm and 0.0002 rad (simulated 07), but those errors add up along the chain
    # of anchors, and a chain that stiff bends so little under the loops that what it gathered stays in the
    # trajectory (07, 1101 frames: 8.1 cm RMS off the ground truth without alignment, 5.9 cm without
    # anchors). Five times that rotation is still a ninth of the odometry's over the same 20 frames (0.002
    # rad per frame), so the young map's tilt (about 0.001 rad) is still taken out, and the loops bend the
    # chain where they close: 3.7 cm on 07.
    anchor_sigma: list[float] = field(default_factory=lambda: [0.02, 0.001])
    # The run's mesh is moved onto the corrected trajectory (`nfslam.loops.meshfollow`): each vertex by the
    # correction of the frame that last trained it. The field itself stays where the odometry built it.
    mesh_follows: bool = True

    def __post_init__(self) -> None:
        if self.keyframe_distance <= 0 or self.voxel_size <= 0 or self.check_every < 1:
            raise ValueError("loop_closure: keyframe_distance and voxel_size must be > 0, check_every >= 1")
        if not self.icp_distances or min(self.icp_distances) <= 0:
            raise ValueError("loop_closure.icp_distances must be a non-empty list of distances > 0")
        if len(self.odometry_sigma) != 2 or len(self.loop_sigma) != 2 or len(self.anchor_sigma) != 2:
            raise ValueError(
                "loop_closure: odometry_sigma, loop_sigma and anchor_sigma are [translation m, rotation rad]"
            )
        if self.anchor_every < 0:
            raise ValueError(f"loop_closure.anchor_every must be >= 0 (0: no anchors), not {self.anchor_every}")
