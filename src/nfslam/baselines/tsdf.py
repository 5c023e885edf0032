"""TSDF fusion of LiDAR scans with Open3D's volumetric integration: the mapping table's classical baseline
(the paper's "SHINE (GT)" / "SHINE (ICP)" rows, with TSDF fusion standing in for a mapper that has no
package), written as a run directory like every other method.

Open3D's `VoxelBlockGrid` integrates pinhole depth images, and a spinning LiDAR's scan is not one. Each scan
is therefore made into depth images first, all of it batched:

1. the scan is triangulated in its own azimuth/elevation plane (one 2-D Delaunay triangulation), dropping
   triangles with an edge longer than `max_edge` (depth jumps between objects);
2. Open3D's ray caster renders that surface into `faces` virtual pinhole cameras around the sensor: every
   pixel gets the depth of the scan's surface, interpolated between beams. Splatting points into pixels
   instead leaves most pixels empty between beams (the beams are ~0.4° apart), so that most voxels are
   never updated and the mesh falls apart into stripes;
3. each face is integrated at the sensor's pose (`VoxelBlockGrid.integrate`), and the mesh is Open3D's
   marching cubes over the grid (`extract_triangle_mesh`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from nfslam.baselines.settings import TsdfSettings
from nfslam.datasets import Sequence
from nfslam.errors import InputError
from nfslam.frameloop import FrameRecord, run_frames
from nfslam.geometry import range_mask
from nfslam.results import RunWriter

if TYPE_CHECKING:
    import open3d

METHOD = "tsdf"


class TsdfFusion:
    """A TSDF volume that scans are fused into at given poses, and its mesh."""

    def __init__(self, settings: TsdfSettings) -> None:
        import open3d as o3d
        import open3d.core as o3c

        s = settings
        self.settings = s
        # Room for 1,000 blocks at first: Open3D grows the grid as scans need, so that its allocation (the
        # memory the table reports) follows the map rather than a guess.
        self.grid = o3d.t.geometry.VoxelBlockGrid(
            ("tsdf", "weight"), (o3c.float32, o3c.float32), ((1), (1)), s.voxel_size, s.block_resolution, 1_000
        )
        self.rotations = face_rotations(s.faces)
        self.intrinsic, shape = face_intrinsic(s)
        self.rays = o3c.Tensor(face_rays(self.rotations, self.intrinsic, shape))

    def integrate(self, points: np.ndarray, pose: np.ndarray) -> None:
        """Fuse one scan (sensor frame) taken at `pose` (4×4 `T_world_lidar`)."""
        import open3d as o3d
        import open3d.core as o3c

        s = self.settings
        depths = self.depth_images(points)
        intrinsic = o3c.Tensor(self.intrinsic, o3c.float64)
        trunc = s.truncation / s.voxel_size  # Open3D takes the band in voxels
        for rotation, depth in zip(self.rotations, depths, strict=True):
            if not depth.any():  # nothing seen this way (Open3D refuses an image that touches no block)
                continue
            camera = np.array(pose, dtype=np.float64)
            camera[:3, :3] = camera[:3, :3] @ rotation
            extrinsic = o3c.Tensor(np.linalg.inv(camera), o3c.float64)  # world → camera
            image = o3d.t.geometry.Image(o3c.Tensor(np.ascontiguousarray(depth)))
            blocks = self.grid.compute_unique_block_coordinates(image, intrinsic, extrinsic, 1.0, s.max_range, trunc)
            self.grid.integrate(blocks, image, intrinsic, extrinsic, 1.0, s.max_range, trunc)

    def depth_images(self, points: np.ndarray) -> np.ndarray:
        """(faces, H, W) float32 depths (m, 0 where the scan's surface is not seen) of one scan."""
        import open3d as o3d
        import open3d.core as o3c

        s = self.settings
        kept = np.asarray(points, dtype=np.float64)[range_mask(points, s.min_range, s.max_range)]
        vertices, triangles = scan_surface(kept, s.max_edge)
        scene = o3d.t.geometry.RaycastingScene()
        if len(triangles):
            scene.add_triangles(o3c.Tensor(vertices.astype(np.float32)), o3c.Tensor(triangles.astype(np.uint32)))
        # The rays' directions have a z of 1 in their camera, so the hit distance is the pixel's depth.
        depth = scene.cast_rays(self.rays, nthreads=s.max_num_threads)["t_hit"].numpy()
        depth[~np.isfinite(depth) | (depth > s.max_range)] = 0.0
        return depth

    def memory_mib(self) -> float:
        """MiB the grid has allocated: its block keys and voxel values (capacity, as Open3D grows it)."""
        hashmap = self.grid.hashmap()
        tensors = [hashmap.key_tensor(), *hashmap.value_tensors()]
        return sum(t.num_elements() * t.dtype.byte_size() for t in tensors) / 2**20

    def mesh(self) -> open3d.geometry.TriangleMesh:
        """Marching cubes over the voxels observed at least `weight_threshold` times (empty if none was)."""
        import open3d as o3d

        if self.grid.hashmap().size() == 0:  # Open3D's extraction refuses an empty grid
            return o3d.geometry.TriangleMesh()
        return self.grid.extract_triangle_mesh(self.settings.weight_threshold).to_legacy()


def face_rotations(faces: int) -> np.ndarray:
    """(faces, 3, 3) `R_lidar_camera` of cameras looking out horizontally, evenly spaced in azimuth, in
    Open3D's camera convention (x right, y down, z forward)."""
    yaw = 2.0 * np.pi * np.arange(faces) / faces
    forward = np.stack([np.cos(yaw), np.sin(yaw), np.zeros(faces)], axis=1)
    right = np.stack([np.sin(yaw), -np.cos(yaw), np.zeros(faces)], axis=1)
    down = np.broadcast_to([0.0, 0.0, -1.0], (faces, 3))
    return np.stack([right, down, forward], axis=2)


def face_intrinsic(settings: TsdfSettings) -> tuple[np.ndarray, tuple[int, int]]:
    """A face's 3×3 intrinsic matrix and (height, width): `pixel_deg` at the centre, 360/faces degrees
    wide, and high enough for the elevation range at its side edges too (where a given elevation lies
    1/cos(180°/faces) farther from the centre row)."""
    s = settings
    f = 1.0 / np.tan(np.deg2rad(s.pixel_deg))
    half_width = f * np.tan(np.pi / s.faces)
    stretch = f / np.cos(np.pi / s.faces)
    above, below = stretch * np.tan(np.deg2rad(s.max_elevation_deg)), -stretch * np.tan(np.deg2rad(s.min_elevation_deg))
    width, height = int(np.ceil(2.0 * half_width)), int(np.ceil(above + below))
    intrinsic = np.array([[f, 0.0, width / 2.0], [0.0, f, above], [0.0, 0.0, 1.0]])
    return intrinsic, (height, width)


def face_rays(rotations: np.ndarray, intrinsic: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """(faces, H, W, 6) float32 rays from the sensor through every pixel centre, in the sensor frame."""
    height, width = shape
    u, v = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    f, cx, cy = intrinsic[0, 0], intrinsic[0, 2], intrinsic[1, 2]
    camera = np.stack([(u - cx) / f, (v - cy) / f, np.ones_like(u)], axis=-1)
    directions = np.einsum("kij,hwj->khwi", rotations, camera)
    return np.concatenate([np.zeros_like(directions), directions], axis=-1).astype(np.float32)


def scan_surface(points: np.ndarray, max_edge: float) -> tuple[np.ndarray, np.ndarray]:
    """The scan as a triangle mesh: (vertices, triangles) of a Delaunay triangulation in azimuth/elevation,
    without triangles that have an edge longer than `max_edge` m. Points near azimuth ±180° are repeated
    on the other side, so that no gap opens behind the sensor."""
    from scipy.spatial import Delaunay

    if len(points) < 3:
        return points, np.zeros((0, 3), dtype=np.int64)
    ranges = np.linalg.norm(points, axis=1)
    azimuth = np.arctan2(points[:, 1], points[:, 0])
    elevation = np.arcsin(np.clip(points[:, 2] / ranges, -1.0, 1.0))
    seam = azimuth > np.pi - np.deg2rad(3.0)
    azimuth = np.concatenate([azimuth, azimuth[seam] - 2 * np.pi])
    elevation = np.concatenate([elevation, elevation[seam]])
    vertices = np.concatenate([points, points[seam]])
    triangles = Delaunay(np.stack([azimuth, elevation], axis=1)).simplices
    corners = vertices[triangles]  # (T, 3, 3)
    edges = np.linalg.norm(corners - np.roll(corners, 1, axis=1), axis=2).max(axis=1)
    return vertices, triangles[edges <= max_edge]


def run_tsdf(
    sequence: Sequence,
    run_dir: Path,
    settings: TsdfSettings,
    poses: np.ndarray,
    frames: tuple[int, int],
    source: dict,
    track_ms: np.ndarray | None = None,
    on_frame: Callable[[int], None] | None = None,
) -> Path:
    """Fuse `frames` of `sequence` at `poses` (one 4×4 `T_world_lidar` per frame of the range) into a run
    directory (poses, timings, run.yaml, mesh.ply), replacing what is there; `source` (where the poses come
    from) is recorded in run.yaml's config. `track_ms`, the time the poses took (an odometry's), is
    recorded as each frame's tracking time, so that the run's time counts what it cost to get them."""
    start, stop = frames
    fusion = TsdfFusion(settings)
    config = {"baseline": METHOD, "settings": settings, "poses": source}
    writer = RunWriter(run_dir, sequence, METHOD, config, frames, tag=source["name"], overwrite=True)

    def step(i: int) -> FrameRecord:
        frame, pose = sequence[i], poses[i - start]
        t0 = time.perf_counter()
        fusion.integrate(frame.points, pose)
        map_ms = (time.perf_counter() - t0) * 1000.0
        tracked = 0.0 if track_ms is None else float(track_ms[i - start])
        return FrameRecord(i, pose, tracked, map_ms, len(frame.points), "given_pose", fusion.memory_mib())

    def finish() -> None:
        mesh = fusion.mesh()
        if not len(mesh.triangles):
            raise InputError(run_dir, f"TSDF fusion found no surface in frames {start}:{stop} to mesh")
        writer.write_mesh(mesh)

    run_frames(writer, range(start, stop), step, None if on_frame is None else lambda r: on_frame(r.index), finish)
    return Path(run_dir)
