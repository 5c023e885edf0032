"""Tracking beyond the Gauss–Newton basin: the pose search, the fit check, time-scaled prediction, deskew.

The field here is a street-like hall's SDF truncated as the learned field is (values clamped at ±0.5 m,
defined only within 1 m of a surface), scanned mostly on its floor as a car's LiDAR sees a street: a scan
turned by 5° or more puts its wall points where the field is flat or absent while the floor still holds
it, which is what stalls the tracker in a real turn.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from nfslam.geometry.deskew import deskew, sweep_motion
from nfslam.geometry.transforms import scale_motion, se3_exp, se3_log
from nfslam.tracking import FieldOdometry, Tracker, TrackingOptions, constant_velocity
from tests.test_tracking import pose_error

HALL = torch.tensor([[-40.0, 35.0], [-9.0, 8.0], [0.0, 6.0]])  # x, y, z extents: a street between façades
TRUNCATION, BAND = 0.5, 1.0
SENSOR_HEIGHT = 1.7


class TruncatedHall:
    num_levels = 3
    device = torch.device("cpu")
    voxel_sizes = [2.4, 1.2, 0.6]  # m; the finest orders the points in memory as the tracker's voxel size

    def sdf(self, points: torch.Tensor, levels: int | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        lo, hi = HALL[:, 0].to(points), HALL[:, 1].to(points)
        d = torch.cat((points - lo, hi - points), dim=1).min(dim=1).values
        return d.clamp(-TRUNCATION, TRUNCATION), d.abs() < BAND


def hall_scan(pose: torch.Tensor, n: int = 4000, seed: int = 0, scale: float = 1.0) -> torch.Tensor:
    """Points on the hall's surfaces (70 % on the floor), in the sensor frame of `pose`; `scale` > 1 scans
    a larger hall (another place)."""
    g = torch.Generator().manual_seed(seed)
    lo, hi = HALL[:, 0] * scale, HALL[:, 1] * scale
    pts = lo + torch.rand((n, 3), generator=g) * (hi - lo)
    face = torch.randint(0, 6, (n,), generator=g)
    face[torch.rand(n, generator=g) < 0.7] = 2  # the floor
    axis, side = face % 3, face // 3
    pts[torch.arange(n), axis] = torch.where(side == 0, lo[axis], hi[axis])
    T = torch.linalg.inv(pose).float()
    return pts @ T[:3, :3].T + T[:3, 3]


def planar(x: float, y: float, yaw_deg: float, z: float = 0.0) -> torch.Tensor:
    return se3_exp(torch.tensor([x, y, z, 0.0, 0.0, math.radians(yaw_deg)], dtype=torch.float64))


def street_pose(x: float, y: float = 0.5, yaw_deg: float = 0.0) -> torch.Tensor:
    return planar(x, y, yaw_deg, SENSOR_HEIGHT)


def drive(odometry: FieldOdometry, poses: list[torch.Tensor], times: list[float] | None = None):
    """Feed scans taken at `poses` to the odometry; returns its (pose, result) per frame."""
    out = []
    for k, true in enumerate(poses):
        t = None if times is None else times[k]
        pose, result = odometry.estimate(hall_scan(true, seed=k).numpy(), k, t)
        odometry.accept(pose, t, result)
        out.append((pose, result))
    return out


def test_se3_log_inverts_exp_and_scales_along_the_screw() -> None:
    xi = torch.tensor([1.2, -0.3, 0.05, 0.01, -0.02, 0.1], dtype=torch.float64)
    T = se3_exp(xi)
    assert torch.allclose(se3_log(T), xi, atol=1e-12)
    assert torch.allclose(scale_motion(T, 2.0), T @ T, atol=1e-12)
    assert torch.allclose(scale_motion(T, 0.5) @ scale_motion(T, 0.5), T, atol=1e-12)


def test_tracker_alone_stalls_eight_degrees_off_in_a_truncated_field() -> None:
    """The failure the search exists for: from 8° of yaw the truncated field gives the walls no pull."""
    true = street_pose(1.0, -0.5)
    result = Tracker(TruncatedHall(), TrackingOptions(schedule=[3, 3, 12])).track(
        hall_scan(true), true @ planar(0, 0, 8.0)
    )
    assert pose_error(result.pose, true)[1] > 3.0


def test_search_recovers_a_turn_that_starts_between_two_scans() -> None:
    """Two scans 1 m apart, then the vehicle turns 8° and speeds up: the prediction is 8° and 1 m off."""
    poses = [street_pose(-4.0 + k) for k in range(4)]
    poses.append(poses[-1] @ planar(2.0, 0.0, 8.0))
    options = TrackingOptions(schedule=[3, 3, 12])
    frames = drive(FieldOdometry(TruncatedHall(), options, poses[0].numpy()), poses)
    for (pose, result), true in zip(frames[1:], poses[1:], strict=True):
        t_err, r_err = pose_error(torch.as_tensor(pose), true)
        assert result.flags == "" and t_err < 0.05 and r_err < 0.3, (t_err, r_err, result)
    assert frames[-1][1].searched


def test_without_search_the_same_turn_is_lost_and_flagged() -> None:
    poses = [street_pose(-4.0 + k) for k in range(4)]
    poses.append(poses[-1] @ planar(2.0, 0.0, 8.0))
    options = TrackingOptions(schedule=[3, 3, 12], search=False)
    frames = drive(FieldOdometry(TruncatedHall(), options, poses[0].numpy()), poses)
    pose, result = frames[-1]
    assert pose_error(torch.as_tensor(pose), poses[-1])[1] > 3.0
    assert result.flags != "", "a pose that does not fit must be flagged"


def test_a_scan_of_another_place_is_flagged() -> None:
    poses = [street_pose(-4.0 + k) for k in range(4)]
    odometry = FieldOdometry(TruncatedHall(), TrackingOptions(schedule=[3, 3, 12]), poses[0].numpy())
    drive(odometry, poses)
    # a scan of a room twice as large, which this map cannot explain from any pose
    elsewhere = hall_scan(poses[-1], seed=9, scale=2.0).numpy()
    _, result = odometry.estimate(elsewhere, 4)
    assert result.flags != ""


def scan_partly_off_map(pose: torch.Tensor, seed: int, fraction: float) -> np.ndarray:
    """A hall scan with `fraction` of its points lifted 30 m, above the roof and off the map: each costs
    the fit's maximum wherever the scan is put, so the fraction sets how well the scan fits."""
    pts = hall_scan(pose, seed=seed)
    pts[: int(fraction * len(pts)), 2] += 30.0
    return pts.numpy()


def test_frames_after_a_flagged_one_stay_flagged_until_one_fits_as_before() -> None:
    """A scan of another place is flagged; the next scan, at the right pose but fitting 1.4x worse than
    the recent ones (under the 1.6x that flags a frame on its own), is flagged "recovering", since its
    prediction came from an untrusted pose; a scan that fits as the recent ones did clears it. Without
    the lost frame, the same 1.4x scan is not flagged."""
    poses = [street_pose(-6.0 + k) for k in range(8)]

    def run(lose: bool) -> list[str]:
        odometry = FieldOdometry(TruncatedHall(), TrackingOptions(schedule=[3, 3, 12]), poses[0].numpy())
        flags = []
        for k, true in enumerate(poses):
            scan = scan_partly_off_map(true, k, 0.28 if k == 6 else 0.2)
            if k == 5 and lose:
                scan = hall_scan(true, seed=9, scale=2.0).numpy()
            pose, result = odometry.estimate(scan, k)
            odometry.accept(pose, None, result)
            flags.append("" if result is None else result.flags)
            if k >= 6:
                assert pose_error(torch.as_tensor(pose), true)[0] < 0.05
        return flags

    lost = run(lose=True)
    assert lost[5] not in ("", "recovering") and lost[6:] == ["recovering", ""], lost
    assert run(lose=False)[5:] == ["", "", ""]


def test_prediction_scales_with_the_time_since_the_last_scan() -> None:
    poses = [planar(k * 1.0, 0.0, k * 2.0).numpy() for k in range(2)]
    predicted = constant_velocity(poses, np.eye(4), [0.0, 0.1], 0.4)  # two scans dropped
    expected = planar(0, 0, 0).numpy()
    for _ in range(4):
        expected = expected @ (np.linalg.inv(poses[0]) @ poses[1])
    np.testing.assert_allclose(predicted, expected, atol=1e-9)
    np.testing.assert_allclose(constant_velocity(poses, np.eye(4)), poses[1] @ poses[1], atol=1e-12)


def test_deskew_undoes_the_motion_within_a_sweep() -> None:
    """Points of a hall seen by a sensor turning 6° and moving 1 m over its sweep, each from its firing
    pose, come back to the frame of mid-sweep exactly."""
    rng = np.random.default_rng(0)
    lo, hi = HALL[:, 0].numpy(), HALL[:, 1].numpy()
    world = lo + rng.random((5000, 3)) * (hi - lo)
    world[:, 2] = lo[2]  # floor points
    world[:2500, 0] = hi[0]  # and a wall
    times = rng.random(5000)
    start = planar(0.0, 0.0, 0.0)
    motion = planar(1.0, 0.1, 6.0)
    fired = torch.stack([start @ scale_motion(motion, float(s)) for s in times])  # (N, 4, 4)
    inv = torch.linalg.inv(fired)
    w = torch.as_tensor(world)
    measured = (inv[:, :3, :3] @ w[:, :, None])[:, :, 0] + inv[:, :3, 3]
    mid = torch.linalg.inv(start @ scale_motion(motion, 0.5))
    expected = w @ mid[:3, :3].T + mid[:3, 3]
    out = deskew(measured.numpy().astype(np.float32), times, motion.numpy(), 0.5)
    assert np.abs(out - expected.numpy()).max() < 1e-4
    assert np.abs(measured.numpy() - expected.numpy()).max() > 0.5  # it was smeared


def test_sweep_motion_is_the_motion_over_one_period() -> None:
    a, b = planar(0, 0, 0).numpy(), planar(3.0, 0.0, 9.0).numpy()  # 0.3 s apart
    one = sweep_motion(a, b, 0.3, 0.1)
    np.testing.assert_allclose(one @ one @ one, b, atol=1e-9)
