"""The vehicle's path: street centre lines with rounded corners, a speed profile, and 6-DoF poses.

The route is sampled densely once (arc length, heading, time) so that any set of query times — one per
frame, or one per azimuth column for motion distortion — is a single vectorised interpolation. Pitch and
roll come from putting four wheels on the analytic terrain, which is what a real car's attitude does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from nfslam.errors import InputError
from nfslam.simulate.config import SimConfig
from nfslam.simulate.terrain import HeightField

_DS = 0.02  # route sampling step (m): far below a scan's motion, so linear interpolation is exact enough


@dataclass(frozen=True)
class Route:
    """Dense samples along the driven curve, all aligned: arc length, xy, unwrapped heading, time."""

    s: np.ndarray
    xy: np.ndarray
    yaw: np.ndarray
    t: np.ndarray

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    @property
    def length(self) -> float:
        return float(self.s[-1])

    def arc_length_at(self, tau: np.ndarray) -> np.ndarray:
        return np.interp(np.asarray(tau, float), self.t, self.s)


def _line(p0: np.ndarray, p1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    length = float(np.linalg.norm(p1 - p0))
    n = max(1, math.ceil(length / _DS))
    u = np.linspace(0.0, 1.0, n + 1)[:-1]
    d = (p1 - p0) / max(length, 1e-12)
    return p0[None, :] + u[:, None] * (p1 - p0)[None, :], np.full(n, math.atan2(d[1], d[0]))


def _arc(start: np.ndarray, yaw0: float, radius: float, turn: float) -> tuple[np.ndarray, np.ndarray]:
    """Circular arc leaving `start` with heading `yaw0` and turning by `turn` radians (left positive)."""
    sign = 1.0 if turn > 0 else -1.0
    normal = sign * np.array([-math.sin(yaw0), math.cos(yaw0)])
    centre = start + radius * normal
    n = max(1, math.ceil(radius * abs(turn) / _DS))
    phi = np.linspace(0.0, turn, n + 1)[:-1]
    start_angle = math.atan2(start[1] - centre[1], start[0] - centre[0])
    pts = centre[None, :] + radius * np.stack([np.cos(start_angle + phi), np.sin(start_angle + phi)], 1)
    return pts, yaw0 + phi


def _ease_curvature(xy: np.ndarray, length_m: float = 6.0) -> np.ndarray:
    """Blur the line-arc-line path with a raised-cosine window so curvature ramps in (like a clothoid)
    instead of jumping: a real car cannot step its yaw rate, and a step would make the pose inside a sweep
    impossible to predict from neighbouring frames. Moves the path by a few centimetres at most."""
    half = max(1, int(round(0.5 * length_m / _DS)))
    window = np.hanning(2 * half + 1)
    window /= window.sum()
    k = np.arange(1, half + 1)[:, None]
    d0 = (xy[1] - xy[0]) / np.linalg.norm(xy[1] - xy[0])
    d1 = (xy[-1] - xy[-2]) / np.linalg.norm(xy[-1] - xy[-2])
    # Extend both ends straight so the blur leaves the first and last legs untouched.
    padded = np.concatenate([xy[0] - _DS * k[::-1] * d0, xy, xy[-1] + _DS * k * d1])
    return np.stack([np.convolve(padded[:, i], window, mode="valid") for i in range(2)], 1)


def build_route(cfg: SimConfig) -> Route:
    """Waypoints joined by straight legs, each corner replaced by a tangent arc of `turn_radius_m`."""
    pts = np.asarray(cfg.route, float)
    if np.any(np.linalg.norm(np.diff(pts, axis=0), axis=1) < 1e-6):
        raise InputError(None, "the route has two identical consecutive waypoints")
    legs = np.diff(pts, axis=0)
    heading = np.arctan2(legs[:, 1], legs[:, 0])
    turns = (np.diff(heading) + np.pi) % (2.0 * np.pi) - np.pi
    leg_len = np.linalg.norm(legs, axis=1)
    xy_parts, yaw_parts, kind_parts = [], [], []
    cursor = pts[0]
    for i, turn in enumerate(turns):
        corner = pts[i + 1]
        d_in = legs[i] / leg_len[i]
        if abs(turn) < 1e-6:
            continue
        if abs(abs(turn) - np.pi) < 1e-3:
            raise InputError(None, f"the route reverses at waypoint {i + 1}; U-turns are not supported")
        # Shrink the radius where the legs are too short for a full-size tangent arc.
        tangent = math.tan(abs(turn) / 2.0)
        radius = min(cfg.turn_radius_m, 0.45 * min(leg_len[i], leg_len[i + 1]) / tangent)
        t1 = corner - d_in * radius * tangent
        line_xy, line_yaw = _line(cursor, t1)
        arc_xy, arc_yaw = _arc(t1, float(heading[i]), radius, float(turn))
        xy_parts += [line_xy, arc_xy]
        yaw_parts += [line_yaw, arc_yaw]
        kind_parts += [np.zeros(len(line_yaw)), np.ones(len(arc_yaw))]
        d_out = legs[i + 1] / leg_len[i + 1]
        cursor = corner + d_out * radius * tangent
    line_xy, line_yaw = _line(cursor, pts[-1])
    xy = _ease_curvature(np.concatenate([*xy_parts, line_xy, pts[-1][None, :]]))
    step = np.gradient(xy, axis=0)
    yaw = np.unwrap(np.arctan2(step[:, 1], step[:, 0]))
    on_arc = np.concatenate([*kind_parts, np.zeros(len(line_yaw) + 1)])
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])

    # Brake into and accelerate out of turns smoothly: a raised-cosine blur of the target speed over
    # about 2 s of driving keeps longitudinal acceleration near 1 m/s².
    target = np.where(on_arc > 0, cfg.turn_speed_mps, cfg.speed_mps)
    half = max(1, int(round(8.0 / _DS)))
    window = np.hanning(2 * half + 1)
    window /= window.sum()
    speed = np.convolve(np.pad(target, half, mode="edge"), window, mode="valid")
    # Pull away from (almost) standstill, as recorded sequences start: v² = v0² + 2 a s until cruising.
    # Odometry that starts with a zero-velocity guess (KISS-ICP, any constant-velocity model) sees the
    # same start-up a real car gives it, instead of a jump to full speed between the first two scans.
    speed = np.minimum(speed, np.sqrt(cfg.start_speed_mps**2 + 2.0 * cfg.accel_mps2 * s))
    ds = np.diff(s)
    t = np.concatenate([[0.0], np.cumsum(ds / (0.5 * (speed[1:] + speed[:-1])))])
    return Route(s=s, xy=xy, yaw=yaw, t=t)


@dataclass(frozen=True)
class Trajectory:
    """T_world_lidar at any route time: the sensor rides `sensor_height_m` above the wheels' plane."""

    route: Route
    terrain: HeightField
    sensor_height_m: float
    wheelbase_m: float
    track_m: float

    @classmethod
    def from_config(cls, cfg: SimConfig, terrain: HeightField) -> Trajectory:
        return cls(build_route(cfg), terrain, cfg.sensor_height_m, cfg.wheelbase_m, cfg.track_m)

    def poses(self, tau: np.ndarray) -> np.ndarray:
        """N×4×4 poses at route times `tau` (clamped to the route), vectorised."""
        tau = np.clip(np.atleast_1d(np.asarray(tau, float)), 0.0, self.route.duration)
        s = self.route.arc_length_at(tau)
        x = np.interp(s, self.route.s, self.route.xy[:, 0])
        y = np.interp(s, self.route.s, self.route.xy[:, 1])
        yaw = np.interp(s, self.route.s, self.route.yaw)
        f2 = np.stack([np.cos(yaw), np.sin(yaw)], -1)
        l2 = np.stack([-np.sin(yaw), np.cos(yaw)], -1)
        xy = np.stack([x, y], -1)
        wheels = np.stack(
            [
                xy + 0.5 * self.wheelbase_m * f2,
                xy - 0.5 * self.wheelbase_m * f2,
                xy + 0.5 * self.track_m * l2,
                xy - 0.5 * self.track_m * l2,
            ],
            1,
        )  # N×4×2: front, rear, left, right
        h = self.terrain.height(wheels[..., 0], wheels[..., 1])
        w3 = np.concatenate([wheels, h[..., None]], -1)
        forward = w3[:, 0] - w3[:, 1]
        forward /= np.linalg.norm(forward, axis=-1, keepdims=True)
        up = np.cross(forward, w3[:, 2] - w3[:, 3])
        up /= np.linalg.norm(up, axis=-1, keepdims=True)
        left = np.cross(up, forward)
        ground = np.concatenate([xy, h.mean(axis=1, keepdims=True)], -1)
        poses = np.zeros((len(tau), 4, 4))
        poses[:, :3, 0], poses[:, :3, 1], poses[:, :3, 2] = forward, left, up
        poses[:, :3, 3] = ground + self.sensor_height_m * up
        poses[:, 3, 3] = 1.0
        return poses


def frame_times(cfg: SimConfig, route: Route) -> np.ndarray:
    """Route time of each frame's pose, chosen so every sweep lies inside the route; frames
    `first_frame .. first_frame + frames - 1` of the whole drive."""
    period = 1.0 / cfg.frame_rate_hz
    available = int(math.floor((route.duration - period) / period + 1e-9)) + 1
    if available < 1:
        raise InputError(None, f"the route is too short for a single {period:g} s sweep")
    first = cfg.first_frame
    n = available - first if cfg.frames is None else cfg.frames
    if n < 1 or first + n > available:
        asked = f"{n}" if first == 0 else f"frames {first}:{first + max(n, 0)}"
        raise InputError(
            None,
            f"the '{cfg.preset}' route gives at most {available} frames at {cfg.frame_rate_hz:g} Hz (asked {asked})",
        )
    return cfg.pose_sweep_time * period + period * (first + np.arange(n))
