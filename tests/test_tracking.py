"""The tracker recovers known perturbations: against an analytic SDF (exact), and against a trained field."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch

from nfslam.geometry.transforms import se3_exp
from nfslam.tracking import Tracker, TrackingOptions

ROOM = torch.tensor([[-12.0, 9.0], [-7.0, 8.0], [0.0, 4.0]])  # an asymmetric box room: x, y, z extents


class RoomField:
    """SDF of the inside of a box room (positive inside): exact, so errors are the tracker's own."""

    num_levels = 3
    device = torch.device("cpu")
    voxel_sizes = [2.4, 1.2, 0.6]  # m; the finest orders the points in memory as the tracker's voxel size

    def sdf(self, points: torch.Tensor, levels: int | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        lo, hi = ROOM[:, 0].to(points), ROOM[:, 1].to(points)
        d = torch.cat((points - lo, hi - points), dim=1)
        return d.min(dim=1).values, torch.ones(len(points), dtype=torch.bool)


def room_scan(pose: torch.Tensor, n: int = 6000, seed: int = 0) -> torch.Tensor:
    """Points on the room's walls, floor and ceiling, in the LiDAR frame of `pose`."""
    g = torch.Generator().manual_seed(seed)
    lo, hi = ROOM[:, 0], ROOM[:, 1]
    pts = lo + torch.rand((n, 3), generator=g) * (hi - lo)
    face = torch.randint(0, 6, (n,), generator=g)
    axis, side = face % 3, face // 3
    pts[torch.arange(n), axis] = torch.where(side == 0, lo[axis], hi[axis])
    T = torch.linalg.inv(pose).float()
    return pts @ T[:3, :3].T + T[:3, 3]


def perturbation(metres: float, degrees: float) -> torch.Tensor:
    a = math.radians(degrees) / math.sqrt(3)
    t = metres / math.sqrt(3)
    return se3_exp(torch.tensor([t, -t, t, a, a, -a], dtype=torch.float64))


def pose_error(a: torch.Tensor, b: torch.Tensor) -> tuple[float, float]:
    d = torch.linalg.inv(a) @ b
    angle = math.degrees(math.acos(max(-1.0, min(1.0, (float(torch.trace(d[:3, :3])) - 1) / 2))))
    return float(torch.linalg.norm(d[:3, 3])), angle


@pytest.mark.parametrize(
    "optimizer,schedule", [("gn", [3, 3, 6]), ("gd", [20, 20, 40])], ids=["gauss-newton", "gradient-descent"]
)
def test_recovers_half_metre_five_degrees_on_exact_sdf(optimizer: str, schedule: list[int]) -> None:
    true = se3_exp(torch.tensor([1.0, -0.5, 1.5, 0.0, 0.0, 0.3], dtype=torch.float64))
    scan = room_scan(true)
    start = perturbation(0.5, 5.0) @ true
    options = TrackingOptions(optimizer=optimizer, schedule=schedule, lr=0.02, lr_rotation=0.005, kernel_scale=0.3)
    result = Tracker(RoomField(), options).track(scan, start)
    assert result.flags == ""
    t_err, r_err = pose_error(result.pose, true)
    t_tol, r_tol = (0.01, 0.1) if optimizer == "gn" else (0.05, 0.5)
    assert t_err < t_tol and r_err < r_tol, (t_err, r_err)
    assert result.residual < result.initial_residual


@pytest.mark.parametrize("optimizer", ["gn", "gd"], ids=["gauss-newton", "gradient-descent"])
def test_far_from_the_world_origin_tracks_as_near_it(optimizer: str) -> None:
    """The same room and scan 3 km from the world origin (a long sequence's later frames): the result is
    the same as at the origin, not flagged degenerate. A twist turning about the world origin couples
    rotation with metres of translation there, which made a well-constrained scan look degenerate."""
    offset = torch.tensor([2400.0, -1800.0, 30.0])

    class FarRoomField(RoomField):
        def sdf(self, points, levels=None):
            return super().sdf(points - offset.to(points), levels)

    shift = torch.eye(4, dtype=torch.float64)
    shift[:3, 3] = offset.double()
    true = se3_exp(torch.tensor([1.0, -0.5, 1.5, 0.0, 0.0, 0.3], dtype=torch.float64))
    scan = room_scan(true)
    start = perturbation(0.5, 5.0) @ true
    options = TrackingOptions(optimizer=optimizer, schedule=[3, 3, 6] if optimizer == "gn" else [20, 20, 40],
                              lr=0.02, lr_rotation=0.005, kernel_scale=0.3)  # fmt: skip
    near = Tracker(RoomField(), options).track(scan, start)
    far = Tracker(FarRoomField(), options).track(scan, shift @ start)
    assert far.flags == near.flags == ""
    t_err, r_err = pose_error(torch.linalg.inv(shift) @ far.pose, near.pose)
    assert t_err < 1e-3 and r_err < 1e-2, (t_err, r_err)


def test_falls_back_to_prediction_outside_the_map() -> None:
    class EmptyField(RoomField):
        def sdf(self, points, levels=None):
            return torch.zeros(len(points)), torch.zeros(len(points), dtype=torch.bool)

    start = torch.eye(4, dtype=torch.float64)
    result = Tracker(EmptyField(), TrackingOptions()).track(room_scan(start), start)
    assert result.flags == "few-valid"
    np.testing.assert_array_equal(result.pose.numpy(), start.numpy())


def test_degenerate_geometry_is_flagged() -> None:
    """A floor alone cannot fix x, y or yaw: Gauss–Newton must notice and flag it, and correct the pose only
    along what the floor fixes."""

    class FloorField(RoomField):
        def sdf(self, points, levels=None):
            return points[:, 2], torch.ones(len(points), dtype=torch.bool)

    g = torch.Generator().manual_seed(1)
    floor = torch.cat((torch.rand((3000, 2), generator=g) * 20 - 10, torch.full((3000, 1), -1.7)), dim=1)
    start = se3_exp(torch.tensor([0.4, -0.3, 1.9, 0.02, -0.01, 0.1], dtype=torch.float64))  # 20 cm high, tilted
    result = Tracker(FloorField(), TrackingOptions()).track(floor, start)
    assert result.flags == "degenerate"
    # what the floor does constrain is corrected (height, roll, pitch: the sensor level, 1.7 m up) ...
    assert abs(float(result.pose[2, 3]) - 1.7) < 0.01
    assert abs(float(result.pose[2, 0])) < 1e-3 and abs(float(result.pose[2, 1])) < 1e-3
    # ... and what it does not (x, y, yaw) stays where the prediction put it, not somewhere at random
    np.testing.assert_allclose(result.pose[:2, 3].numpy(), start[:2, 3].numpy(), atol=0.02)
    yaw = math.atan2(float(result.pose[1, 0]), float(result.pose[0, 0]))
    assert abs(yaw - math.atan2(float(start[1, 0]), float(start[0, 0]))) < 1e-3


def test_coarse_levels_off_the_pose_do_not_throw_a_good_prediction_away() -> None:
    """A field whose coarse levels have their minimum 25 cm below the true one (as the coarse voxels of a
    trained field can, where the finer levels correct them) and a prediction at the true pose: the coarse
    stages pull the scan down, out of the last stage's 0.1 m kernel, and the schedule ends off the pose
    (here flagged and the frame lost; on the simulated town, 16 cm low and not always flagged). The tracker
    must notice that it fits worse than the prediction and keep the last stage's result from there: the
    returned pose never fits the map worse than the start did."""
    drop = torch.tensor([0.0, 0.0, 0.25])

    class BiasedCoarseRoom(RoomField):
        def sdf(self, points, levels=None):
            shift = drop.to(points) if levels is not None and levels < self.num_levels else 0.0
            return super().sdf(points + shift, levels)

    true = se3_exp(torch.tensor([1.0, -0.5, 1.5, 0.0, 0.0, 0.3], dtype=torch.float64))
    scan = room_scan(true)
    options = TrackingOptions(schedule=[2, 2, 12], kernel_scale=0.1, kernel_scale_coarse=0.4)
    tracker = Tracker(BiasedCoarseRoom(), options)
    coarse_only = Tracker(BiasedCoarseRoom(), TrackingOptions(schedule=[2, 2], kernel_scale_coarse=0.4))
    pulled = coarse_only.track(scan, true)
    assert pose_error(pulled.pose, true)[0] > 0.15  # the coarse stages alone leave the pose
    result = tracker.track(scan, true)
    assert result.flags == ""
    t_err, r_err = pose_error(result.pose, true)
    assert t_err < 0.01 and r_err < 0.05, (t_err, r_err)
    start_fit = float(tracker.fit_costs(scan, true[None])[0])
    assert result.fit <= start_fit + 1e-9


@pytest.fixture(scope="module")
def trained_field(sim_tiny: Path):
    """The `kitti` preset's field (the default for KITTI streets) after mapping the simulated tiny
    sequence's first 6 scans with their ground-truth poses; the last of them is the scan to track, its true
    pose known."""
    from nfslam.datasets import open_sequence
    from nfslam.pipeline import Pipeline
    from nfslam.runconfig import load_run_config
    from nfslam.tracking.odometry import FieldOdometry

    config = load_run_config("kitti")
    seq = open_sequence("kitti", sim_tiny, "00")
    pipe = Pipeline(config, seq, seq.gt_poses)
    k = 5
    for i in range(k + 1):
        pipe.step(i)
    points = FieldOdometry(pipe.field, config.tracking).tracking_points(pipe.preprocess(seq[k].points), k)
    return pipe.field, points, torch.as_tensor(seq.gt_poses[k])


def random_perturbations(metres: float, degrees: float, count: int) -> list[torch.Tensor]:
    """Twists of exactly `metres` and `degrees` in random directions (fixed seed)."""
    g = torch.Generator().manual_seed(0)
    out = []
    for _ in range(count):
        u = torch.randn(6, generator=g, dtype=torch.float64)
        out.append(se3_exp(torch.cat((u[:3] / u[:3].norm() * metres, u[3:] / u[3:].norm() * math.radians(degrees)))))
    return out


# 0.5 m + 5° in 8 random directions (seed 0), both optimisers with central-difference field gradients, a
# schedule long enough for the coarse levels to pull the pose in and no early stop. Measured on this field:
# Gauss–Newton brings 7 of 8 back to 1.1-1.6 cm / 0.03° (the 8th stops at 0.25 m / 1.8°); the paper's
# gradient descent (Adam on the twist) 3 of 8 to 1.2-1.3 cm / ≤ 0.04°, the others stall 5 cm to 0.3 m off
# or start with fewer than 20 % of their points in the map and are flagged "few-valid" (a fall-back, as
# the SLAM loop handles it). Its basin is the narrower for the kitti preset's first scan fitted with 150
# iterations (6 of 8 with 30; 0 to 4 of 8 when the extra iterations leave the decoders or the coarse levels
# alone): a field closer to its truncated targets is flatter away from the surface. Autograd gradients
# (first scan with 30 iterations) gave gradient descent 6 of 8 too (another direction failed); on the
# `tiny` preset's narrower field they left it 20-60 cm off from 0.5 m + 2° in 7 of 8, where
# central differences recover 7 of 8 to ≤ 1.5 cm. The `tiny` field itself is too thin for 5° (the coarse
# levels see too few points): 5 of 8 with Gauss–Newton.
@pytest.mark.parametrize(
    "optimizer,tracking,required",
    [
        ("gn", {"schedule": [20, 20, 40], "converged_gain": 0.0}, 7),
        ("gd", {"schedule": [40, 40, 40], "lr": 0.02, "lr_rotation": 0.003}, 3),
    ],
    ids=["gauss-newton", "gradient-descent"],
)
def test_recovers_half_metre_five_degrees_against_trained_field(
    trained_field, optimizer: str, tracking: dict, required: int
) -> None:
    from nfslam.runconfig import load_run_config

    field, points, true = trained_field
    options = load_run_config("kitti", {"tracking": {"optimizer": optimizer, **tracking}}).tracking
    errors = []
    for delta in random_perturbations(0.5, 5.0, 8):
        result = Tracker(field, options).track(points, true @ delta)
        errors.append((*pose_error(result.pose, true), result.flags))
    recovered = [e for e in errors if e[2] == "" and e[0] < 0.03 and e[1] < 0.1]
    assert len(recovered) >= required, (optimizer, errors)
