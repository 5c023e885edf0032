"""The simulator's one configuration object.

Everything that changes the written bytes lives in `SimConfig`, so that `simulation.yaml` (a dump of it)
is enough to regenerate a sequence exactly, and so that a preset is nothing more than a `SimConfig` whose
fields any caller may override with `dataclasses.replace`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from nfslam.errors import InputError

# Fields added after format 1 of simulation.yaml: written only when they differ from their default.
_LATER_FIELDS = frozenset({"first_frame", "trajectory", "calib", "vibration_deg", "grade", "repeat_period"})


@dataclass(frozen=True)
class SimConfig:
    """A fully resolved simulator configuration (units: metres, seconds, degrees)."""

    preset: str = "tiny"
    seed: int = 0
    # Number of scans to write; None drives the whole route (or trajectory file).
    frames: int | None = None
    # Index of the first frame written (a cut `first_frame:first_frame+frames` of the route or the file);
    # the written sequence is re-based so that frame's pose is the identity and its time 0.
    first_frame: int = 0
    # A KITTI (3x4, left-camera frame) or TUM pose file to drive instead of the street-grid route, and the
    # KITTI calib.txt whose Tr takes its camera-frame poses to the LiDAR (None: `velodyne_to_camera()`).
    trajectory: str | None = None
    calib: str | None = None

    # --- street grid and route -------------------------------------------------------------------------
    # Centre lines of the streets running along y (their x) and along x (their y).
    streets_x: tuple[float, ...] = (0.0, 40.0)
    streets_y: tuple[float, ...] = (0.0, 36.0)
    # Route waypoints (street intersections or points on centre lines), joined by straight legs.
    route: tuple[tuple[float, float], ...] = ((6.0, 0.0), (40.0, 0.0), (40.0, 36.0))
    # How far the scene (ground and buildings) extends beyond the outermost streets.
    margin_m: float = 30.0
    road_half_width_m: float = 5.0
    sidewalk_width_m: float = 3.0

    # --- vehicle -----------------------------------------------------------------------------------------
    speed_mps: float = 8.0
    turn_speed_mps: float = 5.5
    # Speed at the first scan (then accelerating at accel_mps2 up to speed_mps). A start below ~5 m/s in
    # this scene's flat streets drives KISS-ICP into the ground-ring artefact (it sees no motion).
    start_speed_mps: float = 8.0
    accel_mps2: float = 2.5
    turn_radius_m: float = 9.0
    frame_rate_hz: float = 10.0
    # Per-frame roll and pitch vibration of the sensor (normal, this standard deviation in degrees).
    vibration_deg: float = 0.0
    # Road grade as a fraction (0.08 = 8 %): the terrain rises along the route's first leg.
    grade: float = 0.0
    sensor_height_m: float = 1.73
    wheelbase_m: float = 2.7
    track_m: float = 1.6

    # --- LiDAR (HDL-64E-like) ----------------------------------------------------------------------------
    beams: int = 64
    fov_up_deg: float = 2.0
    fov_down_deg: float = -24.9
    azimuth_steps: int = 512
    max_range_m: float = 80.0
    min_range_m: float = 1.0
    range_noise_m: float = 0.02
    dropout: float = 0.02
    motion_distortion: bool = False
    # Where in the sweep (0 = first column, 1 = end) the frame's pose is taken when motion distortion is
    # on. 0.5 = the middle of the sweep; KISS-ICP 1.3.0 deskews to the end of the sweep (1.0).
    pose_sweep_time: float = 0.5

    # --- scene -------------------------------------------------------------------------------------------
    ground_cell_m: float = 0.5
    # Peak-to-peak scale of the long-wavelength ground relief and of the small bumps on top of it.
    ground_relief_m: float = 0.8
    ground_bumps_m: float = 0.10
    max_edge_m: float = 1.0
    building_height_m: tuple[float, float] = (5.0, 24.0)
    building_width_m: tuple[float, float] = (7.0, 22.0)
    building_depth_m: tuple[float, float] = (8.0, 16.0)
    building_gap_m: tuple[float, float] = (0.0, 4.0)
    building_setback_m: tuple[float, float] = (0.0, 3.0)
    pole_spacing_m: float = 22.0
    tree_spacing_m: float = 14.0
    car_spacing_m: float = 11.0
    car_probability: float = 0.55

    # --- MaiCity-style ground truth ----------------------------------------------------------------------
    gt_cloud_density: float = 100.0
    gt_cloud_max_points: int = 2_000_000

    # --- repetition (a trajectory file's scene) ----------------------------------------------------------
    # m; when set, the buildings, gaps, parked cars, poles and trees around a trajectory file's path repeat
    # identically every this many metres in world x and y (one square tile's layout, copied; the ground's
    # centimetre bumps do not repeat), so distinct places look alike: the perceptual aliasing a loop closer
    # is tested against. Clearances hold from every tile's copy of the path, so a route along the grid's
    # streets (multiples of the period apart) keeps its blocks. None: no repetition.
    repeat_period: float | None = None

    def validate(self) -> SimConfig:
        """Raise `InputError` for values that would make a broken or meaningless sequence."""
        problems: list[str] = []
        if self.frames is not None and self.frames < 1:
            problems.append(f"frames must be >= 1 (got {self.frames})")
        if self.first_frame < 0:
            problems.append(f"the first frame must be >= 0 (got {self.first_frame})")
        if not (self.vibration_deg >= 0.0 and math.isfinite(self.vibration_deg)):
            problems.append(f"vibration must be >= 0 degrees (got {self.vibration_deg})")
        if not (abs(self.grade) <= 0.5 and math.isfinite(self.grade)):
            problems.append(f"grade must be a fraction in [-0.5, 0.5] (got {self.grade})")
        if self.trajectory is not None and self.grade != 0.0:
            problems.append("grade shapes the street-grid route's terrain; a trajectory file brings its own heights")
        if self.repeat_period is not None and not (self.repeat_period > 0.0 and math.isfinite(self.repeat_period)):
            problems.append(f"repeat period must be a positive length in metres (got {self.repeat_period})")
        if self.repeat_period is not None and self.trajectory is None:
            problems.append("a repeat period applies to a trajectory file's scene (the street grid has its own)")
        if self.calib is not None and self.trajectory is None:
            problems.append("a calibration file only applies together with a trajectory file")
        if not (self.turn_radius_m > 0.0 and math.isfinite(self.turn_radius_m)):
            problems.append(f"turn radius must be positive (got {self.turn_radius_m})")
        if self.beams < 1:
            problems.append(f"beams must be >= 1 (got {self.beams})")
        if self.azimuth_steps < 8:
            problems.append(f"azimuth steps must be >= 8 (got {self.azimuth_steps})")
        if not self.fov_up_deg > self.fov_down_deg:
            problems.append("the upper field-of-view bound must be above the lower one")
        if not (0.0 <= self.min_range_m < self.max_range_m):
            problems.append(f"need 0 <= min range < max range (got {self.min_range_m}, {self.max_range_m})")
        if not (0.0 <= self.dropout < 1.0):
            problems.append(f"dropout must be in [0, 1) (got {self.dropout})")
        if not (self.range_noise_m >= 0.0 and math.isfinite(self.range_noise_m)):
            problems.append(f"range noise must be >= 0 (got {self.range_noise_m})")
        if not (0.0 <= self.pose_sweep_time <= 1.0):
            problems.append(f"pose sweep time must be in [0, 1] (got {self.pose_sweep_time})")
        if self.start_speed_mps <= 0 or self.accel_mps2 <= 0:
            problems.append("start speed and acceleration must be positive")
        if not all(math.isfinite(v) and v > 0 for v in (self.speed_mps, self.turn_speed_mps, self.frame_rate_hz)):
            problems.append("speeds and frame rate must be positive")
        if len(self.route) < 2:
            problems.append("the route needs at least two waypoints")
        if self.ground_cell_m <= 0 or self.max_edge_m <= 0:
            problems.append("ground cell and max edge must be positive")
        if self.gt_cloud_density < 0 or self.gt_cloud_max_points < 0:
            problems.append("ground-truth cloud density and cap must be >= 0")
        if problems:
            raise InputError(None, "invalid simulator configuration: " + "; ".join(problems))
        return self

    def to_dict(self) -> dict[str, Any]:
        """Plain YAML-safe types (tuples become lists), in field order.

        Fields added after the first format (`_LATER_FIELDS`) are left out while they hold their default,
        so a configuration that does not use them writes the same `simulation.yaml` bytes as before they
        existed; `from_dict` fills them back in from the defaults."""

        def plain(value: Any) -> Any:
            if isinstance(value, (tuple, list)):
                return [plain(v) for v in value]
            return value

        return {
            f.name: plain(getattr(self, f.name))
            for f in dataclasses.fields(self)
            if not (f.name in _LATER_FIELDS and getattr(self, f.name) == f.default)
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SimConfig:
        """Inverse of `to_dict`, so a `simulation.yaml` can be replayed."""
        fields = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - fields)
        if unknown:
            raise InputError(None, f"unknown simulator parameters: {', '.join(unknown)}")

        def tup(value: Any) -> Any:
            if isinstance(value, list):
                return tuple(tup(v) for v in value)
            return value

        return cls(**{k: tup(v) for k, v in data.items()})
