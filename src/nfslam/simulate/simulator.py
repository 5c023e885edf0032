"""`simulate`: scene + trajectory + LiDAR → a complete KITTI-layout sequence on disk."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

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
from nfslam.simulate.scene import CLASS_NAMES, build_scene
from nfslam.simulate.trajectory import Route, Trajectory, build_route, frame_times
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


def _plan(out: Path, cfg: SimConfig, force: bool) -> tuple[Route, np.ndarray]:
    route = build_route(cfg)
    tau = frame_times(cfg, route)
    check_output(out, force)
    return route, tau


def simulate(
    out: Path, config: SimConfig, force: bool = False, progress: ProgressFn | None = None
) -> SimulationSummary:
    """Write sequence 00 under `out`; all-or-nothing, and byte-identical for identical `config`."""
    cfg = config.validate()
    out = Path(out)
    report = progress or (lambda stage, done, total: None)
    route, tau = _plan(out, cfg, force)
    period = 1.0 / cfg.frame_rate_hz

    with staged_output(out, force) as stage:
        report("scene", 0, 1)
        scene = build_scene(cfg)
        raycaster = scene.raycasting_scene()
        trajectory = Trajectory(route, scene.terrain, cfg.sensor_height_m, cfg.wheelbase_m, cfg.track_m)
        lidar = LidarModel.from_config(cfg)
        poses = trajectory.poses(tau)
        report("scene", 1, 1)

        seq = stage / "sequences" / SEQUENCE
        for sub in ("velodyne", "labels") + (("point_times",) if cfg.motion_distortion else ()):
            (seq / sub).mkdir(parents=True)
        (stage / "poses").mkdir()

        seen = np.zeros(len(scene.triangles), dtype=bool)
        hit_voxels: list[np.ndarray] = []  # per scan: keys of the OBSERVED_VOXEL_M voxels its points hit
        to_first = np.linalg.inv(poses[0])
        files = 0
        total_points = 0
        for k in range(len(tau)):
            if cfg.motion_distortion:
                column_tau = tau[k] + (lidar.column_time - cfg.pose_sweep_time) * period
                column_poses = trajectory.poses(column_tau)
            else:
                column_poses = poses[k]
            scan = cast_scan(raycaster, scene, lidar, column_poses, cfg, np.random.default_rng([cfg.seed, 1, k]))
            files += write_scan(seq, k, scan, cfg.motion_distortion)
            seen[scan.triangles] = True
            hit_voxels.append(observed_voxel_keys(scan.points, to_first @ poses[k], OBSERVED_VOXEL_M))
            total_points += len(scan.points)
            report("scans", k + 1, len(tau))

        report("ground truth", 0, 1)
        tr = velodyne_to_camera()
        write_calib(seq / "calib.txt", tr)
        write_times(seq / "times.txt", period * np.arange(len(tau)))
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
        inside = in_voxels(cloud, np.unique(np.concatenate(hit_voxels)), OBSERVED_VOXEL_M)
        write_ply_cloud(seq / "gt_observed.ply", cloud[inside], normals[inside])
        files += 8  # calib, times, poses, gt mesh, gt cloud and its labels, observed cloud, simulation.yaml

        summary = SimulationSummary(
            out=out,
            frames=len(tau),
            points_per_scan_mean=total_points / len(tau),
            path_length_m=float(route.arc_length_at(tau[-1]) - route.arc_length_at(tau[0])),
            gt_mesh_triangles=len(tris),
            gt_cloud_points=len(cloud),
            gt_surface_area_m2=mesh_area(verts, tris),
            files_written=files,
        )
        _write_manifest(stage / "simulation.yaml", cfg, lidar, route.length, summary)
        report("ground truth", 1, 1)
    return summary


def _write_manifest(
    path: Path, cfg: SimConfig, lidar: LidarModel, route_length: float, summary: SimulationSummary
) -> None:
    """`simulation.yaml`: its presence marks a simulated root (no KITTI vertical-angle correction needed);
    its `config` section replays the run via `SimConfig.from_dict`."""
    doc = {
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
            "frame_period_s": 1.0 / cfg.frame_rate_hz,
            "route_length_m": round(route_length, 4),
        },
        "summary": summary.to_dict(),
    }
    path.write_text(yaml.safe_dump(doc, sort_keys=False, default_flow_style=False, width=110))
