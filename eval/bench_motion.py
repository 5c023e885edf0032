"""Motion robustness: nfslam and KISS-ICP on the same scans, driven through one street corner many ways.

    python eval/bench_motion.py [--cells yaw4,every3,...] [--frames N] [--work /tmp/bench_motion]
                                [--out eval/results/motion.json] [--threads 1] [--mesh-cells yaw6,...] [--mesh-seeds N]

One simulated scene family (a street grid with one 90° left turn at a junction, 64-beam scans at 10 Hz)
is driven with different motion: the turn's peak yaw rate (yaw2..yaw8, °/frame), the cruise speed
(speed1..3, m/frame), sensor vibration (vib03, vib05, °), road grade (grade4, grade8, %), and motion
distortion (distort_*: the 6°/frame drive with per-point sweep times, nfslam deskewing or not). Other cells
feed a subset of the 4°/frame drive's scans: every 2nd or 3rd scan (every2, every3), the cut that starts
where the yaw rate peaks (turnstart4, turnstart6), and single dropped-scan gaps, one step 3× the previous
on the straight and one 6× in the middle of the turn (gap_t; gap_not with every frame time hidden, NaN, so
the prediction cannot scale its step to the interval). kitti1 / kitti3 are the real KITTI 00 tiny scans
0:25 and 0:25:3 (SemanticKITTI poses), skipped with a note when ../shared/data/kitti00_tiny is absent.
stop6 brakes to a stop on a straight, stands for 6 s and pulls away into a curve: a car waiting at a light.

The turn speed of each drive is solved for so that the route's peak yaw change between frames is the
target (the simulator blends speed and curvature over several metres, so turn_speed / radius is not the
peak); the table reports the peak and the longest step realised in the ground truth of the fed frames.

Per cell: ATE (RMSE, m, SE(3)-aligned by evo over the fed frames, in the ground-truth file's frame as
`nfslam eval-ate` computes it) of nfslam (`kitti` preset) and of KISS-ICP (its defaults); nfslam's
flagged frames (tracker flags != ""), its "silently lost" frames (unflagged, with a relative pose error
to the previous fed frame above 0.25 m or 1°), KISS-ICP's frames over the same threshold, nfslam's fps
(fed frames / (track + map time)), and a verdict: PASS (nfslam ATE <= KISS-ICP's and nothing silently
lost), FLAGGED (ATE above KISS-ICP's, every bad frame flagged), FAIL (otherwise).

On the `--mesh-cells` (by default the envelope's edges, MESH_CELLS: 6° per frame, 3 m per frame, 0.3°
vibration, 8 % grade, every 3rd scan, a start inside a 4° per frame turn) the fed frames are also mapped by
`nfslam run --mesh` with nfslam's own poses and with ground-truth poses (`--poses gt`), and both meshes
scored by `nfslam eval-mesh` against the simulator's mesh without alignment: the pose must be good in
height and pitch, not only after an SE(3) alignment, for the two maps to agree. With `--mesh-seeds N` each
pair is made with mapping seeds 0..N-1 and the ratio is their mean (one draw spreads ±10 %).

KISS-ICP 1.3.0 deskews a scan to the end of its sweep; where it deskews (scans with per-point times) its
ATE is taken against the ground truth half a frame later (interpolated), the mid-sweep figure is kept as
`kiss_ate_mid_sweep_m`. Simulated sequences are cached under `--work` (re-used while their
simulation.yaml holds the same configuration). Torch and KISS-ICP run on `--threads` threads (default 1:
on a shared machine more threads than free cores slow torch down by an order of magnitude).
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import os
import re
import shutil
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import torch
import yaml
from bench_sequences import mesh_cells, mesh_pair  # eval/ is on the path, as for provenance
from provenance import git_info, write_json  # eval/ is on the path: run as a script or by render_report
from rich.console import Console
from rich.table import Table
from scipy.spatial.transform import Rotation

from nfslam.baselines import load_baseline_settings, make_odometry
from nfslam.datasets import Frame, Sequence, StridedSequence, open_sequence
from nfslam.evaluation.ate import TrajectoryPair, evaluate_pair
from nfslam.pipeline import Pipeline
from nfslam.results import package_versions
from nfslam.runconfig import RunConfig, load_run_config
from nfslam.simulate import SimConfig, simulate
from nfslam.simulate.trajectory import build_route, frame_times

ROOT = Path(__file__).resolve().parents[1]
KITTI_TINY = ROOT / ".." / "shared" / "data" / "kitti00_tiny"
PRESET = "kitti"
LOST_M, LOST_DEG = 0.25, 1.0  # relative pose error to the previous fed frame that makes a frame "bad"
# cells whose mesh from nfslam's poses is scored against the mesh from ground-truth poses: the envelope's edges
# (the gaps' frames are not evenly spaced, which `--frames` needs); each costs about 7 minutes, most of it
# eval-mesh's sampling of the scene's ground truth
MESH_CELLS = ("yaw6", "speed3", "vib03", "grade8", "every3", "turnstart4")
FRAMES_AFTER_TURN = 25  # frames driven after the heading has settled on the new street
FRAME_RATE = 10.0
BASE = SimConfig(
    preset="motion",
    streets_x=(0.0, 80.0),
    streets_y=(0.0, 64.0),
    route=((28.0, 0.0), (80.0, 0.0), (80.0, 64.0)),
    margin_m=40.0,
    azimuth_steps=1024,
    turn_radius_m=9.0,
    speed_mps=12.0,
    start_speed_mps=12.0,
    # No mesh evaluation here: a sparse ground-truth cloud keeps the simulation short.
    gt_cloud_density=1.0,
    gt_cloud_max_points=100_000,
)
CURVE_LEGS_M = (60.0, 60.0)  # straight before and after a cruising curve
CURVE_RAMP_S = 1.0  # the yaw rate ramps in and out over this long (a clothoid's entry)
STOP_LEGS_M = (40.0, 30.0)  # straight before the stop, and either side of the curve after it
STOP_CURVE_RADIUS_M = 30.0  # 1.9° per frame at 10 m/s
STOP_DECEL, STOP_ACCEL = 3.0, 2.0  # m/s²: a normal stop at a light, and pulling away
console = Console(width=None if sys.stdout.isatty() else 160)


# -- the drives -----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Drive:
    """A simulated sequence: the targets it is built for and what SimConfig changes it needs."""

    yaw_deg: float = 4.0  # peak yaw change between frames
    speed_mps: float = 12.0  # cruise speed (the first frames already move at it)
    vibration_deg: float = 0.0
    grade: float = 0.0
    motion_distortion: bool = False
    # 9 m; 15 m where the simulator's speed blend cannot reach the target at 9 m (2°/frame at 12 m/s: the
    # car comes into the curve too fast even at a crawling turn speed; 4°/frame at 20 or 30 m/s). 15 m keeps
    # the corner's cut (radius · (√2 − 1) = 6.2 m) on the road, 5 m either side of the centre line.
    turn_radius_m: float = 9.0
    # A 90° curve taken at the cruise speed (no braking), driven as a trajectory file: the simulator builds
    # its street around the path. At 2-3 m per frame a 4°/frame turn is a 29-43 m radius, a fast road's
    # curve, which would cut through the corner lots of the street grid.
    curve: bool = False
    # Seconds standing still mid-street (braking into the stop at STOP_DECEL and pulling away at
    # STOP_ACCEL, straight, flat), driven as a trajectory file: a car waiting at a light.
    stop_s: float = 0.0


def cruising_turn(speed_mps: float, yaw_deg: float) -> Drive:
    """A drive that takes a 90° curve at its cruise speed, turning `yaw_deg` per frame at the apex."""
    return Drive(yaw_deg=yaw_deg, speed_mps=speed_mps, curve=True)


def frame_poses(t: np.ndarray, speed: np.ndarray, heading: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(times, (N, 4, 4) flat sensor poses at FRAME_RATE) of a drive given on the fine clock `t` (evenly
    spaced) by its speed and heading there: the position integrated on that clock, then sampled."""
    dt = float(t[1] - t[0])
    xy = np.cumsum(speed[:, None] * np.stack([np.cos(heading), np.sin(heading)], 1), axis=0) * dt
    pick = np.arange(0, len(t), int(round(1.0 / (FRAME_RATE * dt))))
    poses = np.tile(np.eye(4), (len(pick), 1, 1))
    c, s = np.cos(heading[pick]), np.sin(heading[pick])
    poses[:, 0, 0], poses[:, 0, 1], poses[:, 1, 0], poses[:, 1, 1] = c, -s, s, c
    poses[:, :2, 3] = xy[pick]
    return t[pick], poses


def curve_poses(speed: float, yaw_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """(times, (N, 4, 4) sensor poses at 10 Hz) of a straight, a 90° left curve whose yaw rate ramps to
    `yaw_deg` per frame over CURVE_RAMP_S, and a straight; flat, the sensor at the origin's height."""
    dt, rate = 0.005, np.radians(yaw_deg * FRAME_RATE)
    hold = (np.pi / 2 - rate * CURVE_RAMP_S) / rate  # two half ramps turn rate · ramp together
    before, after = (m / speed for m in CURVE_LEGS_M)
    t = np.arange(0.0, before + 2 * CURVE_RAMP_S + hold + after, dt)
    up = np.clip((t - before) / CURVE_RAMP_S, 0, 1)
    down = np.clip((before + 2 * CURVE_RAMP_S + hold - t) / CURVE_RAMP_S, 0, 1)
    heading = np.cumsum(rate * np.minimum(up, down)) * dt
    return frame_poses(t, np.full_like(t, speed), heading)


def stop_poses(speed: float, stand_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(times, (N, 4, 4) sensor poses at 10 Hz) of a straight driven at `speed`, a stop of `stand_s`
    seconds, and a 90° left curve of STOP_CURVE_RADIUS_M after pulling away (a straight alone would leave
    the SE(3) alignment of the ATE undetermined about its axis); flat."""
    dt = 0.005
    brake, pull = speed / STOP_DECEL, speed / STOP_ACCEL
    before, after = (m / speed for m in STOP_LEGS_M)
    curve = np.pi / 2 * STOP_CURVE_RADIUS_M / speed
    t = np.arange(0.0, before + brake + stand_s + pull + after + curve + after, dt)
    v = np.full_like(t, speed)
    braking = (t >= before) & (t < before + brake)
    v[braking] = speed - STOP_DECEL * (t[braking] - before)
    v[(t >= before + brake) & (t < before + brake + stand_s)] = 0.0
    going = (t >= before + brake + stand_s) & (t < before + brake + stand_s + pull)
    v[going] = STOP_ACCEL * (t[going] - before - brake - stand_s)
    turning = (t >= t[-1] - after - curve) & (t < t[-1] - after)
    heading = np.cumsum(np.where(turning, v / STOP_CURVE_RADIUS_M, 0.0)) * dt
    return frame_poses(t, v, heading)


def write_tum(path: Path, times: np.ndarray, poses: np.ndarray) -> Path:
    """Planar sensor poses as a TUM file (`time x y z qx qy qz qw`)."""
    half = np.arctan2(poses[:, 1, 0], poses[:, 0, 0]) / 2
    zero = np.zeros_like(times)
    rows = np.column_stack([times, poses[:, 0, 3], poses[:, 1, 3], zero, zero, zero, np.sin(half), np.cos(half)])
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savetxt(path, rows, fmt="%.9f")
    return path


def write_curve(path: Path, speed: float, yaw_deg: float) -> Path:
    """The curve of `curve_poses` as a TUM file."""
    return write_tum(path, *curve_poses(speed, yaw_deg))


def write_stop(path: Path, speed: float, stand_s: float) -> Path:
    """The stop of `stop_poses` as a TUM file."""
    return write_tum(path, *stop_poses(speed, stand_s))


WIDE = 15.0
DRIVES = {
    "yaw2": Drive(yaw_deg=2.0, turn_radius_m=WIDE),
    "yaw4": Drive(),
    "yaw6": Drive(yaw_deg=6.0),
    "yaw8": Drive(yaw_deg=8.0),
    "speed1": Drive(speed_mps=10.0),
    # 2 and 3 m per frame on the street grid: the car brakes hard into the 15 m corner (about -20 and
    # -57 m/s² at its peak), which no car does; the curve drives below take the turn at speed instead
    "speed2": Drive(speed_mps=20.0, turn_radius_m=WIDE),
    "speed3": Drive(speed_mps=30.0, turn_radius_m=WIDE),
    # 2 and 3 m per frame through a 4°/frame curve taken at speed, and a 1 m-per-frame curve at 2° per
    # frame whose every 2nd / 3rd scan is 2-3 m and 4-6° per fed step: driven as trajectory files
    "curve2": cruising_turn(20.0, 4.0),
    "curve3": cruising_turn(30.0, 4.0),
    "stride": cruising_turn(10.0, 2.0),
    "vib03": Drive(vibration_deg=0.3),
    "vib05": Drive(vibration_deg=0.5),
    "grade4": Drive(grade=0.04),
    "grade8": Drive(grade=0.08),
    "yaw6_distorted": Drive(yaw_deg=6.0, motion_distortion=True),
    "stop6": Drive(speed_mps=10.0, stop_s=6.0),
}


def route_yaws(cfg: SimConfig) -> np.ndarray:
    """Heading (degrees, unwrapped, before vibration) at every frame the route allows."""
    route = build_route(cfg)
    tau = frame_times(dataclasses.replace(cfg, frames=None, first_frame=0), route)
    return np.degrees(np.interp(route.arc_length_at(tau), route.s, route.yaw))


def peak_yaw_rate(cfg: SimConfig) -> float:
    """Largest heading change between consecutive frames of the route (degrees)."""
    return float(np.abs(np.diff(route_yaws(cfg))).max())


def with_turn_speed(cfg: SimConfig, cruise: float, turn: float) -> SimConfig:
    """`cfg` turning at `turn` m/s, cruising at `cruise` or at the turn speed where that is faster."""
    speed = round(max(cruise, turn), 3)
    return dataclasses.replace(cfg, turn_speed_mps=round(turn, 3), speed_mps=speed, start_speed_mps=speed)


def solve_turn_speed(cfg: SimConfig, cruise: float, yaw_deg: float) -> SimConfig:
    """Bisect the turn speed so that the route's peak yaw change per frame is `yaw_deg`."""
    lo, hi = 0.2, 40.0
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if peak_yaw_rate(with_turn_speed(cfg, cruise, mid)) < yaw_deg else (lo, mid)
    return with_turn_speed(cfg, cruise, 0.5 * (lo + hi))


def frames_through_turn(cfg: SimConfig) -> int:
    """Frames up to the one whose heading is within 1° of the final street's, plus `FRAMES_AFTER_TURN`."""
    yaws = route_yaws(cfg)
    settled = int(np.flatnonzero(np.abs(yaws - yaws[-1]) < 1.0)[0])
    return min(len(yaws), settled + FRAMES_AFTER_TURN)


def drive_config(drive: Drive, frames_cap: int | None, work: Path | None = None) -> SimConfig:
    """The SimConfig of a drive: turn speed solved for its peak yaw rate, frames through the turn; a
    curve drive writes its trajectory file under `work`."""
    if drive.curve or drive.stop_s:
        folder = (work or Path(".")) / "trajectories"
        if drive.stop_s:
            path = write_stop(
                folder / f"stop-{drive.speed_mps:g}mps-{drive.stop_s:g}s.txt", drive.speed_mps, drive.stop_s
            )
        else:
            name = f"curve-{drive.speed_mps:g}mps-{drive.yaw_deg:g}deg.txt"
            path = write_curve(folder / name, drive.speed_mps, drive.yaw_deg)
        return dataclasses.replace(BASE, trajectory=str(path.resolve()), frames=frames_cap)
    cfg = dataclasses.replace(
        BASE,
        vibration_deg=drive.vibration_deg,
        grade=drive.grade,
        motion_distortion=drive.motion_distortion,
        turn_radius_m=drive.turn_radius_m,
    )
    cfg = solve_turn_speed(cfg, drive.speed_mps, drive.yaw_deg)
    frames = frames_through_turn(cfg)
    return dataclasses.replace(cfg, frames=frames if frames_cap is None else min(frames, frames_cap))


def cached_simulation(work: Path, name: str, cfg: SimConfig) -> Path:
    """The sequence root for `cfg` under `work`, simulated unless its simulation.yaml holds `cfg` already."""
    digest = hashlib.md5(json.dumps(cfg.to_dict(), sort_keys=True).encode()).hexdigest()[:8]
    root = work / f"{name}-{digest}"
    manifest = root / "simulation.yaml"
    if manifest.is_file() and (yaml.safe_load(manifest.read_text()) or {}).get("config") == cfg.to_dict():
        return root
    t0 = time.perf_counter()
    simulate(root, cfg, force=True)
    console.print(f"  simulated {name}: {cfg.frames} frames in {time.perf_counter() - t0:.0f} s", highlight=False)
    return root


# -- sequences and frame lists -------------------------------------------------------------------------------


class HiddenTimes(StridedSequence):
    """All scans of `parent`, with every frame time NaN: the interval between scans is unknown."""

    def __init__(self, parent: Sequence) -> None:
        super().__init__(parent, range(len(parent)))
        self.times = np.full(len(self), np.nan)

    def _read(self, i: int) -> Frame:
        frame = super()._read(i)
        frame.time = float("nan")
        return frame


def step_motion(poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Length (m) and rotation angle (degrees) of each step between consecutive poses."""
    delta = np.linalg.inv(poses[:-1]) @ poses[1:]
    angles = np.degrees(Rotation.from_matrix(delta[:, :3, :3]).magnitude())
    return np.linalg.norm(delta[:, :3, 3], axis=1), angles


def yaw_steps(poses: np.ndarray) -> np.ndarray:
    """Heading change (degrees) of each step between consecutive poses (the rotation's part about the
    world's vertical; the rest of it is pitch and roll from the road's relief, vibration and grade)."""
    heading = np.unwrap(np.arctan2(poses[:, 1, 0], poses[:, 0, 0]))
    return np.degrees(np.diff(heading))


def peak_step(gt: np.ndarray) -> int:
    """The frame that starts the largest heading change between consecutive frames."""
    return int(np.argmax(np.abs(yaw_steps(gt))))


def turning(gt: np.ndarray) -> np.ndarray:
    """The frames that start a step turning the heading by more than 0.5°."""
    return np.flatnonzero(np.abs(yaw_steps(gt)) > 0.5)


def gap_indices(gt: np.ndarray) -> list[int]:
    """All frames but two gaps: one step 3× the previous halfway along the straight before the turn, one
    6× in the middle of the turn (frames mid-3 → mid+3), where the yaw rate is steady, so that a
    prediction scaled to the interval is right and one that is not is 5 steps short."""
    n, turn = len(gt), turning(gt)
    if len(turn) == 0:
        raise ValueError(f"the {n} frames hold no turn")
    a, mid = int(turn[0]) // 2, int(turn[0] + turn[-1]) // 2
    if not (a >= 2 and a + 5 <= mid - 3 and mid + 5 <= n):
        raise ValueError(f"no room for the gaps in {n} frames (straight gap at {a}, turn's middle at {mid})")
    return [*range(0, a + 1), *range(a + 3, mid - 2), *range(mid + 3, n)]


@dataclass(frozen=True)
class Cell:
    """One row: a sequence, the frames both methods are fed, and how nfslam is configured."""

    name: str
    group: str
    source: str  # a DRIVES key, or "kitti"
    frames: Callable[[np.ndarray], list[int]]  # ground truth of the whole sequence → fed frames
    target: dict = field(default_factory=dict)
    hide_times: bool = False
    deskew: str | None = None  # preprocess.deskew for nfslam; None: the preset's


def every(k: int, start: int = 0, stop: int | None = None) -> Callable[[np.ndarray], list[int]]:
    """Frames start, start+k, ... below stop (or the end)."""
    return lambda gt: list(range(start, len(gt) if stop is None else min(stop, len(gt)), k))


def from_peak(gt: np.ndarray) -> list[int]:
    """From the frame where the yaw rate peaks to the end: the first step is the largest heading change."""
    return list(range(peak_step(gt), len(gt)))


def build_cells() -> list[Cell]:
    """Every cell of the benchmark, in the order the table prints them."""
    cells = [Cell(f"yaw{y}", "yaw", f"yaw{y}", every(1), {"yaw_deg_per_frame": y}) for y in (2, 4, 6, 8)]
    cells += [Cell(f"speed{m}", "speed", f"speed{m}", every(1), {"m_per_frame": m, "yaw_deg_per_frame": 4})
              for m in (1, 2, 3)]  # fmt: skip
    cells += [
        Cell("vib03", "vibration", "vib03", every(1), {"vibration_deg": 0.3, "yaw_deg_per_frame": 4}),
        Cell("vib05", "vibration", "vib05", every(1), {"vibration_deg": 0.5, "yaw_deg_per_frame": 4}),
        Cell("grade4", "grade", "grade4", every(1), {"grade": 0.04, "yaw_deg_per_frame": 4}),
        Cell("grade8", "grade", "grade8", every(1), {"grade": 0.08, "yaw_deg_per_frame": 4}),
        Cell("every2", "stride", "yaw4", every(2), {"stride": 2, "yaw_deg_per_frame": 8}),
        Cell("every3", "stride", "yaw4", every(3), {"stride": 3, "yaw_deg_per_frame": 12}),
        Cell("turnstart4", "turn start", "yaw4", from_peak, {"start": "peak yaw rate", "yaw_deg_per_frame": 4}),
        Cell("turnstart6", "turn start", "yaw6", from_peak, {"start": "peak yaw rate", "yaw_deg_per_frame": 6}),
        Cell("gap_t", "gaps", "yaw4", gap_indices, {"gaps": "3x straight, 6x mid-turn", "times": True}),
        Cell("gap_not", "gaps", "yaw4", gap_indices, {"gaps": "3x straight, 6x mid-turn", "times": False}, True),
        Cell("distort_deskew", "distortion", "yaw6_distorted", every(1), {"yaw_deg_per_frame": 6}, False, "auto"),
        Cell("distort_raw", "distortion", "yaw6_distorted", every(1), {"yaw_deg_per_frame": 6}, False, "off"),
        # the street around a trajectory file (simulate --trajectory): curves taken at speed
        Cell("curve2", "trajectory", "curve2", every(1), {"m_per_frame": 2, "yaw_deg_per_frame": 4}),
        Cell("curve3", "trajectory", "curve3", every(1), {"m_per_frame": 3, "yaw_deg_per_frame": 4}),
        Cell("curve_every2", "trajectory", "stride", every(2), {"stride": 2, "yaw_deg_per_frame": 4, "m_per_frame": 2}),
        Cell("curve_every3", "trajectory", "stride", every(3), {"stride": 3, "yaw_deg_per_frame": 6, "m_per_frame": 3}),
        # braking to a stop, 6 s standing, pulling away into a curve (a trajectory file)
        Cell("stop6", "trajectory", "stop6", every(1), {"m_per_frame": 1, "stand_s": 6}),
        Cell("kitti1", "kitti tiny", "kitti", every(1, 0, 25), {"frames": "0:25"}),
        Cell("kitti3", "kitti tiny", "kitti", every(3, 0, 25), {"frames": "0:25:3"}),
    ]
    return cells


# -- the methods ------------------------------------------------------------------------------------------


@dataclass
class NfslamRun:
    """What the benchmark keeps of an nfslam run."""

    poses: np.ndarray  # (N, 4, 4) T_world_lidar
    flags: list[str]
    ms: float  # track + map, all frames


def run_nfslam(sequence: Sequence, frames: list[int], config: RunConfig) -> NfslamRun:
    """nfslam SLAM over `frames` (the first at its ground-truth pose)."""
    pipe = Pipeline(config, sequence)
    poses, flags, ms = [], [], 0.0
    for i in frames:
        result = pipe.step(i)
        poses.append(result.pose)
        flags.append(result.flags)
        ms += result.track_ms + result.map_ms
    return NfslamRun(np.asarray(poses), flags, ms)


def run_kiss(sequence: Sequence, frames: list[int], threads: int) -> tuple[np.ndarray, bool]:
    """KISS-ICP over `frames`, started at the first one's ground-truth pose (as `run_baseline` does);
    also whether it deskewed (the scans carry per-point times and its settings allow it)."""
    settings = load_baseline_settings()
    kiss = dataclasses.replace(settings.kiss_icp, max_num_threads=threads)
    odometry = make_odometry("kiss-icp", dataclasses.replace(settings, kiss_icp=kiss))
    origin = np.asarray(sequence.gt_poses[frames[0]])
    poses, deskewed = [], False
    for i in frames:
        frame = sequence[i]
        poses.append(origin @ odometry.register(frame.points, frame.timestamps))
        deskewed = deskewed or (frame.timestamps is not None and kiss.deskew != "off")
    return np.asarray(poses), deskewed


# -- figures ----------------------------------------------------------------------------------------------


def ate(sequence: Sequence, gt: np.ndarray, est: np.ndarray, name: str) -> float:
    """ATE RMSE (m) after SE(3) alignment by evo, both in the ground-truth file's frame."""
    pair = TrajectoryPair(gt=sequence.to_gt_file_frame(gt), est=sequence.to_gt_file_frame(est), name=name, method=name)
    return float(evaluate_pair(pair, "se3").ate["rmse"])


def relative_errors(gt: np.ndarray, est: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per step between consecutive fed frames: translation (m) and rotation (degrees) of the estimated
    relative motion against the ground truth's."""
    rel_gt = np.linalg.inv(gt[:-1]) @ gt[1:]
    rel_est = np.linalg.inv(est[:-1]) @ est[1:]
    err = np.linalg.inv(rel_gt) @ rel_est
    return np.linalg.norm(err[:, :3, 3], axis=1), np.degrees(Rotation.from_matrix(err[:, :3, :3]).magnitude())


def bad_frames(gt: np.ndarray, est: np.ndarray) -> np.ndarray:
    """(N,) bool: the frames whose relative pose error to the previous fed frame exceeds the threshold."""
    t, r = relative_errors(gt, est)
    return np.concatenate([[False], (t > LOST_M) | (r > LOST_DEG)])


def sweep_end_poses(all_gt: np.ndarray, frames: list[int]) -> np.ndarray:
    """Ground truth half a frame after each of `frames` (the end of its sweep for mid-sweep poses):
    halfway along the step to the next scan (the previous step repeated for the last scan)."""
    out = []
    for i in frames:
        a, b = (all_gt[i], all_gt[i + 1]) if i + 1 < len(all_gt) else (all_gt[i - 1], all_gt[i])
        delta = np.linalg.inv(a) @ b
        half = np.eye(4)
        half[:3, :3] = Rotation.from_rotvec(0.5 * Rotation.from_matrix(delta[:3, :3]).as_rotvec()).as_matrix()
        half[:3, 3] = 0.5 * delta[:3, 3]
        out.append(all_gt[i] @ half)
    return np.asarray(out)


def verdict(nf_ate: float, kiss_ate: float, silent: int) -> str:
    """PASS: at least as accurate as KISS-ICP, nothing silently lost; FLAGGED: less accurate, but every
    bad frame was flagged; FAIL: a bad frame went unflagged."""
    if silent:
        return "FAIL"
    return "PASS" if nf_ate <= kiss_ate else "FLAGGED"


def cell_figures(cell: Cell, sequence: Sequence, frames: list[int], config: RunConfig, threads: int) -> dict:
    """Run both methods on the cell's frames and compute its row."""
    all_gt = np.asarray(sequence.gt_poses)
    gt = all_gt[frames]
    steps, angles = step_motion(gt)
    t0 = time.perf_counter()
    nf = run_nfslam(sequence, frames, config)
    t1 = time.perf_counter()
    kiss, kiss_deskewed = run_kiss(sequence, frames, threads)
    t2 = time.perf_counter()
    flagged = np.array([f != "" for f in nf.flags])
    bad = bad_frames(gt, nf.poses)
    kiss_mid = ate(sequence, gt, kiss, "kiss-icp")
    kiss_ref = ate(sequence, sweep_end_poses(all_gt, frames), kiss, "kiss-icp") if kiss_deskewed else kiss_mid
    nf_ate = ate(sequence, gt, nf.poses, "nfslam")
    silent = int((bad & ~flagged).sum())
    t_err, r_err = relative_errors(gt, nf.poses)
    return {
        "frames": len(frames),
        "first_frame": frames[0],
        "peak_yaw_deg_per_frame": float(np.abs(yaw_steps(gt)).max()),
        "peak_rotation_deg_per_frame": float(angles.max()),
        "max_step_m": float(steps.max()),
        "path_m": float(steps.sum()),
        "nfslam_ate_m": nf_ate,
        "kiss_ate_m": kiss_ref,
        "kiss_ate_mid_sweep_m": kiss_mid,
        "kiss_deskewed": kiss_deskewed,
        "nfslam_flagged": int(flagged.sum()),
        "nfslam_bad": int(bad.sum()),
        "nfslam_silently_lost": silent,
        "kiss_bad": int(bad_frames(gt, kiss).sum()),
        "nfslam_max_rel_err_m": float(t_err.max()),
        "nfslam_max_rel_err_deg": float(r_err.max()),
        "nfslam_fps": len(frames) / (nf.ms / 1000.0),
        "nfslam_wall_s": t1 - t0,
        "kiss_fps": len(frames) / (t2 - t1),
        "verdict": verdict(nf_ate, kiss_ref, silent),
        "flags": {str(i): f for i, f in zip(frames, nf.flags, strict=True) if f},
        "silently_lost_frames": [i for i, b, f in zip(frames, bad, flagged, strict=True) if b and not f],
    }


# -- running cells --------------------------------------------------------------------------------------


def open_source(cell: Cell, args: argparse.Namespace, sims: dict[str, tuple[Path, SimConfig]]) -> Sequence | None:
    """The cell's sequence (simulated on first use), or None for KITTI when the folder is absent."""
    if cell.source == "kitti":
        if not KITTI_TINY.is_dir():
            return None
        sequence = open_sequence("kitti", KITTI_TINY, "00", pose_source="semantickitti")
    else:
        if cell.source not in sims:
            cfg = drive_config(DRIVES[cell.source], args.frames, args.work)
            sims[cell.source] = (cached_simulation(args.work, cell.source, cfg), cfg)
        sequence = open_sequence("kitti", sims[cell.source][0], "00")
    return HiddenTimes(sequence) if cell.hide_times else sequence


def run_cell(cell: Cell, args: argparse.Namespace, sims: dict, base: RunConfig) -> dict:
    """One cell's JSON record (its figures, or why it was skipped)."""
    record = {"cell": cell.name, "group": cell.group, "source": cell.source, "target": cell.target}
    sequence = open_source(cell, args, sims)
    if sequence is None:
        return {**record, "skipped": f"{KITTI_TINY} is absent"}
    try:
        frames = [i for i in cell.frames(np.asarray(sequence.gt_poses)) if args.frames is None or i < args.frames]
    except ValueError as exc:
        return {**record, "skipped": str(exc)}
    if len(frames) < 3:
        return {**record, "skipped": f"{len(frames)} frames: SE(3) alignment needs 3"}
    config = base
    if cell.deskew is not None:
        config = dataclasses.replace(base, preprocess=dataclasses.replace(base.preprocess, deskew=cell.deskew))
    record["nfslam_deskew"] = config.preprocess.deskew
    record["frame_list"] = frames
    if cell.source in sims:
        cfg = sims[cell.source][1]
        keys = ("speed_mps", "turn_speed_mps", "turn_radius_m", "vibration_deg", "grade", "motion_distortion", "frames")
        record["sim"] = {"root": str(sims[cell.source][0]), **{k: getattr(cfg, k) for k in keys}}
    record = {**record, **cell_figures(cell, sequence, frames, config, args.threads)}
    if cell.name in args.mesh_cells.split(","):
        record["mesh"] = cell_mesh(cell, sims, frames, args.work, args.mesh_seeds)
    return record


def frames_argument(frames: list[int]) -> str | None:
    """`frames` as the CLI's `--frames a:b:step`, or None where they are not evenly spaced (the gaps)."""
    steps = set(np.diff(frames).tolist())
    return f"{frames[0]}:{frames[-1] + 1}:{steps.pop()}" if len(steps) == 1 else None


def cell_mesh(cell: Cell, sims: dict, frames: list[int], work: Path, seeds: int = 1) -> dict:
    """The cell's frames mapped by `nfslam run --mesh` with nfslam's own poses and with ground-truth poses,
    both meshes scored by `nfslam eval-mesh` against the simulator's mesh without alignment (as
    bench_sequences does): a pose that is good in height and pitch, not only after an SE(3) alignment,
    gives the same map. Only for simulated cells with evenly spaced frames and the preset's deskewing;
    over `seeds` mapping seeds, the mean of their ratios (`bench_sequences.mesh_pair`)."""
    cut = frames_argument(frames)
    if cell.source not in sims or cut is None or cell.hide_times or cell.deskew not in (None, "auto"):
        return {"skipped": "not a simulated, evenly spaced cut with the preset's deskewing"}
    out = work / "meshes" / cell.name
    shutil.rmtree(out, ignore_errors=True)  # a mesh of other code is not re-used
    return {"frames": cut, **mesh_pair(sims[cell.source][0], out, "--frames", cut, seeds=seeds)}


def header(args: argparse.Namespace, config: RunConfig) -> dict:
    """Everything about this run that is not a cell: commit, date, machine, command, thresholds."""
    return {
        "benchmark": "motion",
        "git": git_info(),
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "machine": {
            "cpu_cores": os.cpu_count(),
            "load_average_at_start": list(os.getloadavg()),
            "torch": torch.__version__,
            "device": config.device,
            "threads": args.threads,
            "packages": package_versions(),
        },
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "preset": PRESET,
        "lost_threshold": {"m": LOST_M, "deg": LOST_DEG},
        "ate": "RMSE after SE(3) alignment (evo), ground-truth file frame, over the fed frames",
        "peak_yaw_deg_per_frame": "largest heading change between consecutive fed frames, from the ground truth",
        "peak_rotation_deg_per_frame": "largest rotation (any axis) between consecutive fed frames",
        "max_step_m": "longest translation between consecutive fed frames, from the ground truth",
    }


# -- output -------------------------------------------------------------------------------------------------

COLUMNS = ("cell", "frames", "peak yaw °/frame", "max step m", "nfslam ATE m", "KISS ATE m", "flagged", "silently lost",
           "KISS bad", "fps", "verdict")  # fmt: skip
STYLE = {"PASS": "green", "FLAGGED": "yellow", "FAIL": "bold red"}


def table_row(r: dict) -> list[str]:
    """A cell's record as table text."""
    if "skipped" in r:
        return [r["cell"], "-", "-", "-", "-", "-", "-", "-", "-", "-", f"skipped: {r['skipped']}"]
    kiss = f"{r['kiss_ate_m']:.3f}" + ("*" if r["kiss_deskewed"] else "")
    return [
        r["cell"], str(r["frames"]), f"{r['peak_yaw_deg_per_frame']:.2f}", f"{r['max_step_m']:.2f}",
        f"{r['nfslam_ate_m']:.3f}", kiss, str(r["nfslam_flagged"]), str(r["nfslam_silently_lost"]),
        str(r["kiss_bad"]), f"{r['nfslam_fps']:.2f}", f"[{STYLE[r['verdict']]}]{r['verdict']}[/]",
    ]  # fmt: skip


def progress_text(r: dict) -> str:
    """A cell's figures on one line, for the log while the benchmark runs."""
    if "skipped" in r:
        return f"skipped: {r['skipped']}"
    return (
        f"{r['frames']} frames, peak yaw {r['peak_yaw_deg_per_frame']:.2f}°, step {r['max_step_m']:.2f} m, ATE nfslam "
        f"{r['nfslam_ate_m']:.3f} / KISS {r['kiss_ate_m']:.3f} m, flagged {r['nfslam_flagged']}, silently lost "
        f"{r['nfslam_silently_lost']}, {r['nfslam_fps']:.2f} fps: {r['verdict']}"
    )


def print_table(records: list[dict], wall_s: float) -> None:
    """The results table, one row per cell."""
    table = Table(title=f"motion robustness: nfslam ({PRESET}) vs KISS-ICP on the same scans ({wall_s / 60:.0f} min)")
    for i, col in enumerate(COLUMNS):
        table.add_column(col, justify="left" if i == 0 else "right")
    for r in records:
        table.add_row(*table_row(r))
    console.print(table)
    console.print(
        f"bad frame: relative pose error to the previous fed frame > {LOST_M} m or {LOST_DEG}°; silently lost: "
        "bad and not flagged; fps: nfslam's track + map time; * KISS-ICP deskewed, ATE against the "
        "ground truth at the end of the sweep (its pose's time)",
        highlight=False,
    )


def markdown(doc: dict) -> str:
    """The results file as a Markdown report: what ran, on what, and the table (bold: the better ATE)."""
    m = doc.get("machine", {})
    lines = [
        "# Motion robustness: nfslam vs KISS-ICP on the same scans",
        "",
        f"Rendered from `eval/results/{Path(doc.get('out', 'motion.json')).name}` by "
        "`python eval/bench_motion.py --render`; do not edit by hand.",
        "",
        f"- command: `{doc.get('command', '')}`",
        f"- commit: `{(doc.get('git') or {}).get('commit', '')}`, {doc.get('date', '')}",
        f"- machine: {m.get('cpu_cores', '?')} CPU cores, torch {m.get('torch', '?')}, "
        f"device {m.get('device', 'cpu')}, {m.get('threads', '?')} thread(s); wall {doc.get('wall_s', 0) / 60:.0f} min",
        "",
        "| " + " | ".join(COLUMNS) + " |",
        "|" + "|".join(["---"] + ["---:"] * (len(COLUMNS) - 1)) + "|",
    ]
    for r in doc.get("cells", []):
        row = [re.sub(r"\[/?[a-z ]*\]", "", v) for v in table_row(r)]
        if "skipped" not in r and r["nfslam_ate_m"] <= r["kiss_ate_m"]:
            row[4] = f"**{row[4]}**"
        elif "skipped" not in r:
            row[5] = f"**{row[5]}**"
        lines.append("| " + " | ".join(row) + " |")
    lines += mesh_lines(doc.get("cells", []))
    lines += [
        "",
        f"Bad frame: relative pose error to the previous fed frame above {LOST_M} m or {LOST_DEG}°; silently lost: "
        "bad and not flagged. PASS: nfslam's ATE ≤ KISS-ICP's and no frame silently lost; FLAGGED: worse, but "
        "every bad frame flagged. fps: nfslam's track + map time. *: KISS-ICP deskewed, its ATE taken against "
        "the ground truth at the end of the sweep (its pose's time).",
        "",
    ]
    return "\n".join(lines)


def mesh_lines(cells: list[dict]) -> list[str]:
    """The table of the cells' own- vs gt-pose meshes (none where no cell has one)."""
    meshed = [c for c in cells if "mesh" in c and "skipped" not in c["mesh"]]
    if not meshed:
        return []
    lines = ["", "Mesh from nfslam's poses against the mesh from ground-truth poses (eval-mesh, no alignment):", "",
             "| cell | frames | C-L1 own cm | C-L1 gt poses cm | ratio | F own % | F gt poses % | ratio |",
             "|---|---|---:|---:|---:|---:|---:|---:|"]  # fmt: skip
    lines += [f"| {c['cell']} | {c['mesh']['frames']} | {mesh_cells(c['mesh'])} |" for c in meshed]
    return lines


def merged(kept: list[dict], ran: list[dict], order: list[str]) -> list[dict]:
    """`kept` cells with those of `ran` replacing their namesakes, in the benchmark's cell order (cells it no
    longer has are dropped)."""
    by_name = {c["cell"]: c for c in kept if c["cell"] in order} | {c["cell"]: c for c in ran}
    return sorted(by_name.values(), key=lambda c: order.index(c["cell"]))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cells", help="comma-separated cell names (default: all)")
    parser.add_argument("--frames", type=int, help="simulate and feed at most this many frames per sequence")
    parser.add_argument("--work", type=Path, default=Path("/tmp/bench_motion"), help="simulated sequences cache")
    parser.add_argument("--out", type=Path, default=ROOT / "eval" / "results" / "motion.json")
    parser.add_argument("--threads", type=int, default=1, help="torch and KISS-ICP threads")
    parser.add_argument(
        "--mesh-cells", default=",".join(MESH_CELLS), help="cells whose own- vs gt-pose meshes are scored ('': none)"
    )
    parser.add_argument("--mesh-seeds", type=int, default=1, help="mapping seeds per mesh pair (ratios: their mean)")
    parser.add_argument("--render", action="store_true", help="only write the Markdown report of --out")
    parser.add_argument(
        "--update", action="store_true", help="keep the other cells of an existing --out, replacing those run"
    )
    args = parser.parse_args(argv)
    if args.render:
        doc = json.loads(args.out.read_text())
        args.out.with_suffix(".md").write_text(markdown({**doc, "out": str(args.out)}))
        console.print(f"wrote {args.out.with_suffix('.md')}", highlight=False)
        return
    cells = build_cells()
    if args.cells:
        wanted = args.cells.split(",")
        unknown = sorted(set(wanted) - {c.name for c in cells})
        if unknown:
            parser.error(f"unknown cells {', '.join(unknown)} (known: {', '.join(c.name for c in cells)})")
        cells = [c for c in cells if c.name in wanted]
    torch.set_num_threads(args.threads)
    base = load_run_config(PRESET)
    doc = {**header(args, base), "cells": []}
    kept = json.loads(args.out.read_text())["cells"] if args.update and args.out.is_file() else []
    sims: dict[str, tuple[Path, SimConfig]] = {}
    t0 = time.perf_counter()
    for cell in cells:
        t = time.perf_counter()
        record = {**run_cell(cell, args, sims, base), "commit": git_info()["commit"]}  # cells may mix commits
        doc["cells"].append(record)
        doc["cells"] = merged(kept, doc["cells"], [c.name for c in build_cells()])
        doc["wall_s"] = time.perf_counter() - t0
        write_json(args.out, doc)
        console.print(f"{cell.name}: {time.perf_counter() - t:.0f} s  {progress_text(record)}", highlight=False)
    print_table(doc["cells"], doc["wall_s"])
    args.out.with_suffix(".md").write_text(markdown({**doc, "out": str(args.out)}))
    console.print(f"wrote {args.out} and {args.out.with_suffix('.md')}", highlight=False)


if __name__ == "__main__":
    main()
