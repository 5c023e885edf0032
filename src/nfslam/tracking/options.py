"""Tracking settings (the `tracking` section of a run config)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal


@dataclass
class TrackingOptions:
    # "gn": Gauss–Newton/Levenberg–Marquardt on the SDF residuals (Jacobian from the field's gradient,
    # `gradient` below, as PIN-SLAM tracks); "gd": the paper's gradient descent (Adam) on the se(3) increment.
    optimizer: Literal["gn", "gd"] = "gn"
    # Coarse-to-fine schedule: iterations with the 1, 2, ..., K coarsest levels active (paper: 20, 20, 40).
    schedule: list[int] = field(default_factory=lambda: [2, 2, 12])
    voxel_size: float = 0.6  # m; the scan is down-sampled to this before tracking
    # The point that stands for a voxel: "first", a measured point (on its surface up to the noise, as
    # KISS-ICP keeps one), or the "mean" of the voxel's points, which lies off any surface that curves or
    # meets another inside the voxel (within a pole, a trunk or a car, in front of a wall's foot) and puts
    # a residual on points the map fits; on a simulated 2 m/frame curve "mean" made every step 0.08 % short
    # and 1 mm low (ATE 0.031 m, "first" 0.014 m)
    voxel_point: Literal["first", "mean"] = "first"
    max_points: int = 8000  # at most this many points per scan (random subset after down-sampling)
    # ∇sdf for the Gauss–Newton Jacobian: "central" differences over gradient_step (sees the slope of a
    # field that varies mostly between voxels) or "autograd" (exact within a voxel)
    gradient: Literal["central", "autograd"] = "central"
    gradient_step: float = 0.2  # m
    robust_kernel: Literal["geman-mcclure", "huber", "none"] = "geman-mcclure"
    kernel_scale: float = 0.1  # m; residual scale of the robust kernel at the last (finest) stage
    # m; the kernel's scale at the first (coarsest) stage, shrinking geometrically to kernel_scale: a wide
    # basin while the coarse levels pull the pose in, outlier rejection once all levels are active (0: off)
    kernel_scale_coarse: float = 0.4
    max_residual: float = 1.5  # m; points whose |sdf| exceeds this are not used in a step
    lr: float = 0.01  # gd: Adam step size on the translation (m)
    lr_rotation: float = 0.002  # gd: Adam step size on the rotation (rad)
    damping: float = 1e-4  # gn: Levenberg–Marquardt damping, relative to the Hessian diagonal
    max_step_translation: float = 0.3  # m; gn trust region per iteration
    max_step_rotation: float = 0.05  # rad; gn trust region per iteration
    converged_step: float = 1e-4  # stop a level early when the step is below this (m / rad)
    converged_gain: float = 0.003  # gn: ... or when a step lowers the robust cost by less than this fraction
    max_refusals: int = 3  # gn: ... or when this many steps in a row raised the cost (damping grows each time)
    # gn: where the coarse-to-fine result fits the map worse than the start by this factor, the last stage
    # alone is run again from the start and the better fit kept (the coarse levels' minimum can lie off the
    # pose: 11-62 % worse on the town's height jumps). Below it, a difference is noise (< 1 % in a young
    # map, where retracking from the prediction only swapped one pose for an equally good one)
    retrack_ratio: float = 1.05
    # failure checks: fall back to the prediction (and flag the frame) when any trips
    min_valid_ratio: float = 0.2  # fraction of points inside the allocated field
    max_correction: float = 2.0  # m; a correction larger than this from the prediction is a divergence
    max_residual_growth: float = 1.5  # final robust residual / initial one above this is a divergence
    min_hessian_eig: float = 1e-3  # gn: smallest eigenvalue of the normalised Hessian (degeneracy)
    # Fraction of the last frame's roll and pitch rates the motion prediction repeats. A vehicle's roll and
    # pitch jitter about its attitude on the road instead of persisting (repeating a bump's pitch rate can
    # put the guess outside the tracker's 1.5° basin), while its speed and yaw rate persist.
    roll_pitch_rate: float = 0.0
    # Pose search (tracking/search.py) where the prediction may lie outside the tracker's basin (about 2°
    # of yaw): always for the second scan (no velocity yet), and whenever the tracked scan fits the map
    # worse than the recent frames did. Its cost is the bounded robust cost over all points (`fit cost`:
    # an off-map point costs 1), which falls towards the true pose from ±10° and ±3 m away.
    search: bool = True
    search_ratio: float = 1.2  # search when the fit cost exceeds the median of the last frames' × this
    fit_window: int = 10  # frames the median fit cost is taken over
    # frames searched whatever their fit while the map is young (a scan fits a map of one or two scans
    # poorly even at its true pose, so a failure does not stand out: a start inside a fast turn needs it)
    young_frames: int = 6
    # flag the pose ("poor-fit") when even the best pose found fits worse than that median × this
    lost_ratio: float = 1.6
    # ... and by at least this much (a fit cost is a mean in [0, 1]; a scan at its true pose in a mature
    # street map costs 0.25-0.45): ratios of near-zero costs say nothing
    fit_margin: float = 0.05
    # after a frame that fell back to the prediction or was moved by the search and still flagged, the frames
    # that follow are flagged too ("recovering") until one fits within the median × this: their prediction
    # comes from a pose nothing vouches for, so the fit is the only evidence left (deskew off at 6° per
    # frame: a frame 0.28 m off after a lost one fitted 1.55× worse)
    recover_ratio: float = 1.2
    # hypotheses: the last frame's motion repeated this many times (0: stopped; 3-6: dropped scans) ...
    search_scales: list[float] = field(default_factory=lambda: [0.0, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0])
    # ... or, with no motion known yet, these forward moves (m; 3 m per frame is 108 km/h at 10 Hz), 0.25 m
    # apart: the search's cost falls to the true pose from about 0.25 m along the path in a one-scan map
    search_forward: list[float] = field(default_factory=lambda: [x * 0.25 for x in range(-2, 15)])
    # ... each combined with these yaw offsets (degrees; a turn that began or ended since the last scan)
    search_yaws: list[float] = field(default_factory=lambda: [-9.0, -6.0, -3.0, 0.0, 3.0, 6.0, 9.0])
    # compass search from the best hypothesis: first steps along x, y (m), yaw, pitch, roll (degrees),
    # halved when no move helps, down to the Gauss–Newton basin (min steps); at most this many rounds
    search_steps: list[float] = field(default_factory=lambda: [0.5, 0.5, 1.5, 1.0, 1.0])
    search_min_steps: list[float] = field(default_factory=lambda: [0.1, 0.1, 0.4, 0.3, 0.3])
    search_rounds: int = 16
    search_points: int = 1500  # of the tracking points, this many (a fixed subset) score the search
    # levels (coarsest first) the search's cost uses: the coarsest alone falls smoothly towards the true
    # pose over metres, where all levels' sharper minimum let a 3°-spaced grid settle 0.6 m off. Its kernel
    # is the first stage's (kernel_scale_coarse, `Tracker.stage_scale(0)`): that cost falls to the true pose
    # from metres along the path, where the fine 0.1 m kernel's flattens 0.1-0.25 m from it in a well-fitted
    # young map (a hypothesis that close scored as badly as no motion)
    search_levels: int = 1
    seed: int = 0
