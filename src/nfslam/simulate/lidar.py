"""A spinning multi-beam LiDAR (HDL-64E-like) cast against the scene in one batched call per scan.

Points are reported the way the sensor reports them: beam direction × measured range in the sensor frame at
the instant the column fired. With motion distortion off every column fires from the frame pose; with it
on each column fires from the pose at its own time, so the scan is skewed exactly like a real sweep.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import open3d as o3d

from nfslam.simulate.config import SimConfig
from nfslam.simulate.scene import Scene


@dataclass(frozen=True)
class LidarModel:
    """Beam geometry. Columns run clockwise seen from above, starting straight behind the vehicle, so the
    middle of the sweep looks forward (as in KITTI, where the cameras fire at the forward crossing)."""

    elevation: np.ndarray  # B, radians, top beam first
    azimuth: np.ndarray  # A, radians
    column_time: np.ndarray  # A, normalised sweep time in [0, 1)
    directions: np.ndarray  # B×A×3 unit vectors, sensor frame

    @classmethod
    def from_config(cls, cfg: SimConfig) -> LidarModel:
        elevation = np.deg2rad(np.linspace(cfg.fov_up_deg, cfg.fov_down_deg, cfg.beams))
        column_time = np.arange(cfg.azimuth_steps) / cfg.azimuth_steps
        azimuth = np.pi - 2.0 * np.pi * column_time
        e, a = np.meshgrid(elevation, azimuth, indexing="ij")
        directions = np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], -1)
        return cls(elevation, azimuth, column_time, directions)

    @property
    def rays_per_scan(self) -> int:
        return int(self.directions.shape[0] * self.directions.shape[1])


@dataclass(frozen=True)
class Scan:
    """One sweep's returns, ring by ring (top beam first), each ring in firing order."""

    points: np.ndarray  # N×3 float32, sensor frame
    intensity: np.ndarray  # N float32 in [0, 1]
    labels: np.ndarray  # N uint32: semantic | instance << 16
    times: np.ndarray  # N float32 normalised sweep time in [0, 1)
    triangles: np.ndarray  # N int64 index of the scene triangle hit


def cast_scan(
    raycaster: o3d.t.geometry.RaycastingScene,
    scene: Scene,
    lidar: LidarModel,
    column_poses: np.ndarray,
    cfg: SimConfig,
    rng: np.random.Generator,
) -> Scan:
    """Cast one sweep. `column_poses` is A×4×4 (one T_world_lidar per column) or 4×4 (a static sweep)."""
    d = lidar.directions
    n_beams, n_cols = d.shape[:2]
    # A spinning LiDAR's revolutions are not phase-locked to the frame clock: each sweep starts at its own
    # azimuth within one column step. Without this, consecutive scans sample the ground on exactly the
    # same sensor-fixed pattern, and scan matching is pulled towards "no motion" by the ring artefact.
    phase = rng.uniform(0.0, 2.0 * np.pi / n_cols)
    c, s_ = np.cos(phase), np.sin(phase)
    d = d @ np.array([[c, s_, 0.0], [-s_, c, 0.0], [0.0, 0.0, 1.0]])
    if column_poses.ndim == 2:
        rot, origin = column_poses[:3, :3], column_poses[:3, 3]
        world_dirs = d @ rot.T
        origins = np.broadcast_to(origin, world_dirs.shape)
    else:
        rot, trans = column_poses[:, :3, :3], column_poses[:, :3, 3]
        world_dirs = np.einsum("aij,baj->bai", rot, d)
        origins = np.broadcast_to(trans[None, :, :], world_dirs.shape)
    rays = np.concatenate([origins, world_dirs], -1).reshape(-1, 6).astype(np.float32)
    hit = raycaster.cast_rays(o3d.core.Tensor(rays))
    t_hit = hit["t_hit"].numpy().astype(np.float64)
    prim = hit["primitive_ids"].numpy().astype(np.int64)
    normals = hit["primitive_normals"].numpy()

    # Draw noise for every ray, hit or not, so the random stream does not depend on what was hit.
    measured = t_hit + cfg.range_noise_m * rng.standard_normal(len(rays))
    kept = rng.random(len(rays)) >= cfg.dropout
    with np.errstate(invalid="ignore"):
        keep = np.isfinite(t_hit) & kept & (measured >= cfg.min_range_m) & (measured <= cfg.max_range_m)
    idx = np.flatnonzero(keep)
    tri = prim[idx]
    dirs_sensor = d.reshape(-1, 3)[idx]
    points = (dirs_sensor * measured[idx, None]).astype(np.float32)
    n = normals[idx].astype(np.float64)
    cos = np.abs(np.einsum("ij,ij->i", n, world_dirs.reshape(-1, 3)[idx]))
    cos /= np.maximum(np.linalg.norm(n, axis=1), 1e-12)
    intensity = np.clip(scene.reflectance[tri] * cos, 0.0, 1.0).astype(np.float32)
    labels = scene.semantic[tri].astype(np.uint32) | (scene.instance[tri].astype(np.uint32) << 16)
    times = np.broadcast_to(lidar.column_time[None, :], (n_beams, n_cols)).reshape(-1)[idx].astype(np.float32)
    return Scan(points=points, intensity=intensity, labels=labels, times=times, triangles=tri)
