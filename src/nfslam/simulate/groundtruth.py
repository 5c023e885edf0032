"""MaiCity-style reconstruction ground truth: the observed part of the scene, in the first LiDAR frame.

Only triangles some kept ray hit are part of the ground truth, so a reconstruction is not penalised for
surfaces the sensor never saw (building backs, roofs, far-away ground).
"""

from __future__ import annotations

import numpy as np
import torch

from nfslam.geometry.voxel import sorted_lookup, voxel_keys
from nfslam.simulate.scene import Scene


def observed_mesh(scene: Scene, seen: np.ndarray, world_to_frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (in the frame given by `world_to_frame`) and triangles of the seen part of `scene`."""
    verts, tris = scene.submesh(seen)
    verts = verts @ world_to_frame[:3, :3].T + world_to_frame[:3, 3]
    return verts, tris


def mesh_area(vertices: np.ndarray, triangles: np.ndarray) -> float:
    a, b, c = (vertices[triangles[:, k]] for k in range(3))
    return 0.5 * float(np.linalg.norm(np.cross(b - a, c - a), axis=1).sum())


def sample_surface(
    vertices: np.ndarray,
    triangles: np.ndarray,
    density: float,
    max_points: int,
    rng: np.random.Generator,
    faces: list[np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Points uniform by area on the mesh (and their face normals): `density` per m², at most `max_points`.

    With `faces` (an empty list) the triangle index of every point is appended to it, so callers can
    carry per-triangle labels to the points; the random draws are the same either way."""
    a, b, c = (vertices[triangles[:, k]] for k in range(3))
    cross = np.cross(b - a, c - a)
    area2 = np.linalg.norm(cross, axis=1)
    total = 0.5 * float(area2.sum())
    n = int(min(max_points, round(total * density)))
    if n == 0 or total == 0.0:
        if faces is not None:
            faces.append(np.zeros(0, np.int64))
        return np.zeros((0, 3)), np.zeros((0, 3))
    cdf = np.cumsum(area2)
    face = np.minimum(np.searchsorted(cdf, rng.random(n) * cdf[-1], side="right"), len(triangles) - 1)
    u, v = rng.random(n), rng.random(n)
    flip = u + v > 1.0
    u[flip], v[flip] = 1.0 - u[flip], 1.0 - v[flip]
    points = a[face] + u[:, None] * (b[face] - a[face]) + v[:, None] * (c[face] - a[face])
    normals = cross[face] / np.maximum(area2[face, None], 1e-12)
    if faces is not None:
        faces.append(face)
    return points, normals


# Edge of the voxels that define "observed" ground truth: about the scan-line spacing at 10-20 m.
OBSERVED_VOXEL_M = 0.5


def observed_voxel_keys(points: np.ndarray, pose: np.ndarray, voxel: float) -> np.ndarray:
    """Sorted unique keys (the map's own `geometry.voxel` keys) of the `voxel`-sized cells that `points`
    (sensor frame) fall in, after `pose`."""
    world = points @ pose[:3, :3].T + pose[:3, 3]
    return torch.unique(voxel_keys(torch.from_numpy(np.ascontiguousarray(world)), voxel)[0]).numpy()


def in_voxels(points: np.ndarray, keys: np.ndarray, voxel: float) -> np.ndarray:
    """(N,) bool: whether each point lies in one of the cells `keys` (sorted, unique)."""
    queries = voxel_keys(torch.from_numpy(np.ascontiguousarray(points)), voxel)[0]
    return sorted_lookup(torch.from_numpy(keys), queries)[1].numpy()
