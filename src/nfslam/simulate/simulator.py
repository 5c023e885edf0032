"""`simulate`: scene + trajectory + LiDAR → a complete KITTI-layout sequence on disk."""

from __future__ import annotations

import dataclasses
import resource
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from nfslam.simulate.config import SimConfig
from nfslam.simulate.groundtruth import (
    OBSERVED_VOXEL_M,
    in_voxels,
    mesh_area,
    observed_mesh,
    observed_voxel_keys,
    sample_surface,
)
from nfslam.simulate.lidar import LidarModel, cast_scan
from nfslam.simulate.pathscene import build_path_scene
from nfslam.simulate.scene import CLASS_NAMES, Scene, build_scene
from nfslam.simulate.track import PoseTrack, load_track
from nfslam.simulate.trajectory import Route, Trajectory, build_route, frame_times
from nfslam.simulate.vibration import vibrate
from nfslam.simulate.writer import (
    check_output,
    staged_output,
    velodyne_to_camera,
    write_calib,
    write_ply_cloud,
    write_ply_mesh,
    write_poses,
    write_scan,
    write_times,
)

SEQUENCE = "00"
COST_FILE = "simulation_cost.yaml"

# Called as progress(stage, done, total); stages are "scene", "scans", "ground truth".
ProgressFn = Callable[[str, int, int], None]


@dataclass(frozen=True)
class SimulationSummary:
    """What a run wrote, for the CLI table and for callers that want the numbers."""

    out: Path
    frames: int
    points_per_scan_mean: float
    path_length_m: float
    gt_mesh_triangles: int
    gt_cloud_points: int
    gt_surface_area_m2: float
    files_written: int
    scene_triangles: int = 0
    # What the run cost (not part of the deterministic output: see `simulation_cost.yaml`).
    wall_s: float = 0.0
    peak_rss_mb: float = 0.0

    def to_dict(self) -> dict[str, int | float]:
        """The path-free part, which is what goes into `simulation.yaml` (so output bytes do not depend on
        where they were written)."""
        return {
            "frames": self.frames,
            "points_per_scan_mean": round(self.points_per_scan_mean, 3),
            "path_length_m": round(self.path_length_m, 4),
            "gt_mesh_triangles": self.gt_mesh_triangles,
            "gt_cloud_points": self.gt_cloud_points,
            "gt_surface_area_m2": round(self.gt_surface_area_m2, 2),
            "files_written": self.files_written,
        }


def check_inputs(out: Path, config: SimConfig, force: bool = False) -> None:
    """Every `InputError` `simulate` can raise, found in well under a second and before anything is
    written, so a CLI can report bad input before it starts drawing progress bars."""
    _plan(Path(out), config.validate(), force)


@dataclass(frozen=True)
class _Plan:
    """What a run drives, decided and checked before anything is written."""

    tau: np.ndarray  # route (or file) time of each written frame's pose
    index: np.ndarray  # index of each written frame in the whole drive
    period: float  # sweep duration (s)
    route: Route | None  # the street-grid route, or
    track: PoseTrack | None  # the trajectory file

    @property
    def route_length(self) -> float:
        return self.route.length if self.route is not None else self.track.length  # type: ignore[union-attr]

    def times(self) -> np.ndarray:
        """times.txt: each frame's time, the first frame's being 0."""
        if self.track is None:
            return self.period * np.arange(len(self.tau))
        return self.track.times[self.index] - self.track.times[self.index[0]]


def _plan(out: Path, cfg: SimConfig, force: bool) -> _Plan:
    if cfg.trajectory is None:
        route = build_route(cfg)
        tau = frame_times(cfg, route)
        plan = _Plan(tau, cfg.first_frame + np.arange(len(tau)), 1.0 / cfg.frame_rate_hz, route, None)
    else:
        track = load_track(cfg)
        index = track.cut(cfg)
        plan = _Plan(track.times[index], index, track.period, None, track)
    check_output(out, force)
    return plan


PoseFn = Callable[[np.ndarray], np.ndarray]


def _world(cfg: SimConfig, plan: _Plan) -> tuple[Scene, PoseFn, PoseFn, np.ndarray]:
    """The scene, poses at any time, the fractional frame index at any time, and the frame poses (all
    before vibration)."""
    if plan.track is None:
        scene = build_scene(cfg)
        trajectory = Trajectory(plan.route, scene.terrain, cfg.sensor_height_m, cfg.wheelbase_m, cfg.track_m)  # type: ignore[arg-type]
        offset = cfg.pose_sweep_time * plan.period
        return scene, trajectory.poses, lambda t: (t - offset) / plan.period, trajectory.poses(plan.tau)
    track = plan.track
    road = track.ground_points(cfg.sensor_height_m)
    scene = build_path_scene(cfg, track.poses[:, :3, 3], road, plan.index)
    return scene, track.interpolate, track.frame_index, track.poses[plan.index]


def simulate(
    out: Path, config: SimConfig, force: bool = False, progress: ProgressFn | None = None
) -> SimulationSummary:
    """Write sequence 00 under `out`; all-or-nothing, and byte-identical for identical `config` (except
    `simulation_cost.yaml`, which records what the run cost)."""
    started = time.perf_counter()
    cfg = config.validate()
    out = Path(out)
    report = progress or (lambda stage, done, total: None)
    plan = _plan(out, cfg, force)
    tau, period = plan.tau, plan.period

    with staged_output(out, force) as stage:
        report("scene", 0, 1)
        scene, poses_at, index_at, poses = _world(cfg, plan)
        raycaster = scene.raycasting_scene()
        lidar = LidarModel.from_config(cfg)
        poses = vibrate(poses, cfg.seed, plan.index, cfg.vibration_deg)
        report("scene", 1, 1)

        seq = stage / "sequences" / SEQUENCE
        for sub in ("velodyne", "labels") + (("point_times",) if cfg.motion_distortion else ()):
            (seq / sub).mkdir(parents=True)
        (stage / "poses").mkdir()

        seen = np.zeros(len(scene.triangles), dtype=bool)
        observed = _VoxelSet()
        to_first = np.linalg.inv(poses[0])
        files = 0
        total_points = 0
        for k in range(len(tau)):
            if cfg.motion_distortion:
                column_tau = tau[k] + (lidar.column_time - cfg.pose_sweep_time) * period
                column_poses = vibrate(poses_at(column_tau), cfg.seed, index_at(column_tau), cfg.vibration_deg)
            else:
                column_poses = poses[k]
            # Noise keyed by the frame's index in the whole drive: a cut's scans are the full run's.
            rng = np.random.default_rng([cfg.seed, 1, int(plan.index[k])])
            scan = cast_scan(raycaster, scene, lidar, column_poses, cfg, rng)
            files += write_scan(seq, k, scan, cfg.motion_distortion)
            seen[scan.triangles] = True
            observed.add(observed_voxel_keys(scan.points, to_first @ poses[k], OBSERVED_VOXEL_M))
            total_points += len(scan.points)
            report("scans", k + 1, len(tau))
        del raycaster

        report("ground truth", 0, 1)
        tr = velodyne_to_camera() if plan.track is None else plan.track.tr
        write_calib(seq / "calib.txt", tr)
        write_times(seq / "times.txt", plan.times())
        write_poses(stage / "poses" / f"{SEQUENCE}.txt", poses, tr)
        verts, tris = observed_mesh(scene, seen, np.linalg.inv(poses[0]))
        write_ply_mesh(seq / "gt_mesh.ply", verts, tris)
        faces: list[np.ndarray] = []
        cloud, normals = sample_surface(
            verts, tris, cfg.gt_cloud_density, cfg.gt_cloud_max_points, np.random.default_rng([cfg.seed, 2]), faces
        )
        write_ply_cloud(seq / "gt_cloud.ply", cloud, normals)
        # The ground-truth cloud's labels (SemanticKITTI .label format, one per point, in PLY order): the
        # class of the triangle each point was drawn on, exact ground truth for semantic evaluation.
        tri_labels = scene.semantic[seen].astype(np.uint32) | (scene.instance[seen].astype(np.uint32) << 16)
        tri_labels[faces[0]].astype("<u4").tofile(seq / "gt_cloud.label")
        # What the scans observed: the cloud's points inside a voxel that holds a LiDAR hit. A triangle hit by
        # one ray is "seen" whole (up to max_edge_m across); the metres of it no ray reached are no
        # reconstruction's to recover, so completeness "on what the scans observed" is measured against this.
        inside = in_voxels(cloud, observed.keys(), OBSERVED_VOXEL_M)
        write_ply_cloud(seq / "gt_observed.ply", cloud[inside], normals[inside])
        files += 8  # calib, times, poses, gt mesh, gt cloud and its labels, observed cloud, simulation.yaml

        positions = poses[:, :3, 3]
        summary = SimulationSummary(
            out=out,
            frames=len(tau),
            points_per_scan_mean=total_points / len(tau),
            path_length_m=float(np.linalg.norm(np.diff(positions, axis=0), axis=1).sum())
            if plan.route is None
            else float(plan.route.arc_length_at(tau[-1]) - plan.route.arc_length_at(tau[0])),
            gt_mesh_triangles=len(tris),
            gt_cloud_points=len(cloud),
            gt_surface_area_m2=mesh_area(verts, tris),
            files_written=files,
            scene_triangles=len(scene.triangles),
        )
        _write_manifest(stage / "simulation.yaml", cfg, lidar, plan, summary)
        summary = dataclasses.replace(summary, wall_s=time.perf_counter() - started, peak_rss_mb=peak_rss_mb())
        _write_cost(stage / COST_FILE, summary)
        report("ground truth", 1, 1)
    return summary


class _VoxelSet:
    """The union of every scan's observed-voxel keys, merged every `_MERGE_EVERY` scans so memory stays
    at the size of the union, not of the sum of the scans (thousands of scans on a long trajectory)."""

    _MERGE_EVERY = 64

    def __init__(self) -> None:
        self._merged = np.zeros(0, np.int64)
        self._pending: list[np.ndarray] = []

    def add(self, keys: np.ndarray) -> None:
        self._pending.append(keys)
        if len(self._pending) >= self._MERGE_EVERY:
            self._merge()

    def keys(self) -> np.ndarray:
        """Sorted unique keys."""
        self._merge()
        return self._merged

    def _merge(self) -> None:
        if self._pending:
            self._merged = np.unique(np.concatenate([self._merged.astype(self._pending[0].dtype), *self._pending]))
            self._pending = []


def peak_rss_mb() -> float:
    """This process's peak resident memory so far (MiB); Linux reports KiB, macOS bytes."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / (1024.0 * 1024.0) if sys.platform == "darwin" else peak / 1024.0


def _write_cost(path: Path, summary: SimulationSummary) -> None:
    """`simulation_cost.yaml`: what the run cost. Kept out of `simulation.yaml` because it differs from run
    to run, and every other file is byte-identical for an identical configuration."""
    doc = {
        "wall_s": round(summary.wall_s, 2),
        "peak_rss_mb": round(summary.peak_rss_mb, 1),
        "scene_triangles": summary.scene_triangles,
        "frames": summary.frames,
        "note": "peak_rss_mb is the whole process's peak (imports included), from getrusage",
    }
    path.write_text(yaml.safe_dump(doc, sort_keys=False, default_flow_style=False, width=110))


def _trajectory_section(cfg: SimConfig, plan: _Plan) -> dict[str, Any]:
    """What was driven: the file (as given, with its md5), the cut and the calibration that took it to the
    LiDAR frame, so the manifest alone identifies the input."""
    track = plan.track
    assert track is not None
    return {
        "file": str(cfg.trajectory),
        "md5": track.md5,
        "format": track.fmt,
        "poses_in_file": len(track),
        "cut": [int(plan.index[0]), int(plan.index[-1]) + 1],
        "calib": cfg.calib if cfg.calib is not None else "nfslam.simulate.writer.velodyne_to_camera()",
        "calib_md5": track.calib_md5,
        "pose_frame": "KITTI left camera: T_lidar = inv(Tr) T_cam Tr" if track.fmt == "kitti" else "the sensor's",
        "frame_period_s": track.period,
    }


def _write_manifest(path: Path, cfg: SimConfig, lidar: LidarModel, plan: _Plan, summary: SimulationSummary) -> None:
    """`simulation.yaml`: its presence marks a simulated root (no KITTI vertical-angle correction needed);
    its `config` section replays the run via `SimConfig.from_dict`."""
    doc: dict[str, Any] = {
        "generator": "nfslam.simulate",
        "format_version": 1,
        "sequence": SEQUENCE,
        "conventions": {
            "lidar_frame": "x forward, y left, z up; points in the sensor frame at their firing time",
            "poses": "poses/00.txt is KITTI's: left-camera frame, Tr @ T_lidar @ inv(Tr), first = identity",
            "gt_mesh_frame": "first LiDAR frame (the frame the poses are relative to)",
            "frame_pose_sweep_time": cfg.pose_sweep_time,
            "point_times": "sequences/00/point_times/*.bin float32 in [0,1), only with motion distortion",
            "labels": "uint32: SemanticKITTI semantic id in the low 16 bits, instance in the high 16 bits",
            "gt_cloud_labels": "sequences/00/gt_cloud.label: one such label per gt_cloud.ply point, in order",
            "kitti_vertical_angle_correction": False,
        },
        "classes": {int(k): v for k, v in CLASS_NAMES.items()},
        "config": cfg.to_dict(),
        "derived": {
            "rays_per_scan": lidar.rays_per_scan,
            "frame_period_s": plan.period,
            "route_length_m": round(plan.route_length, 4),
        },
        "summary": summary.to_dict(),
    }
    if cfg.vibration_deg:
        doc["conventions"]["vibration"] = (
            "poses include it: T @ Rx(roll) @ Ry(pitch), per frame N(0, vibration_deg) from rng([seed, 3, frame]),"
            " linear between frames inside a motion-distorted sweep"
        )
    if plan.track is not None:
        doc["trajectory"] = _trajectory_section(cfg, plan)
        doc["summary"]["scene_triangles"] = summary.scene_triangles
    path.write_text(yaml.safe_dump(doc, sort_keys=False, default_flow_style=False, width=110))
