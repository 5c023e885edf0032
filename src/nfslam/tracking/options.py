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
    # failure checks: fall back to the prediction (and flag the frame) when any trips
    min_valid_ratio: float = 0.2  # fraction of points inside the allocated field
    max_correction: float = 2.0  # m; a correction larger than this from the prediction is a divergence
    max_residual_growth: float = 1.5  # final robust residual / initial one above this is a divergence
    min_hessian_eig: float = 1e-3  # gn: smallest eigenvalue of the normalised Hessian (degeneracy)
    # m along the sensor's x axis: extra starting guesses for the second scan, when no velocity is known
    first_frame_offsets: list[float] = field(default_factory=lambda: [0.5, 1.0, 1.5, -0.5])
    first_frame_tracked: int = 2  # of those guesses and the prediction, track the best this many at the start (0: all)
    seed: int = 0
