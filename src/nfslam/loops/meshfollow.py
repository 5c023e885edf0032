"""The mesh of a run that closed loops, moved onto the corrected trajectory.

Why: the field is fixed in the world frame the odometry built it in, so a mesh extracted from it puts each
street where the odometry was when it mapped it, whatever the pose graph found afterwards (simulated 07,
1101 frames: the odometry up to 0.75 m off in height, the corrected poses 0.24 m). Each part of the map
was last trained by one frame, which the field's training clock records (`nfslam.field.recency`; with
forgetting on, a revisited street is refitted by the scans that see it again rather than held to the
old pass). Moving each vertex by that frame's correction, ΔT_k = T_corrected,k · T_odometry,k⁻¹, puts
the surface where the corrected pose of the scan that made it says. Corrections change slowly along the
route, so neighbouring vertices move alike; where two passes meet, a seam shows what the graph could not
reconcile. Vertices of rows no frame trained, and every vertex when the clock is off (`forget_after: 0`),
take the correction of the nearest pose. The field itself is not moved: tracking goes on in the frame it
was built in, and the pose graph carries the corrections.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import torch

from nfslam.field.recency import NEVER

if TYPE_CHECKING:
    import open3d as o3d

    from nfslam.field.neural_field import NeuralField

BATCH = 262_144  # vertices looked up at once


def vertex_frames(field: NeuralField, vertices: np.ndarray) -> np.ndarray:
    """(V,) int64: the mapping frame that last trained each vertex's finest voxel (the latest of its eight
    corner rows), NEVER where no frame did or the training clock is off."""
    out = np.full(len(vertices), NEVER, dtype=np.int64)
    if not field.recency.enabled:
        return out
    level = field.num_levels - 1
    trained_at = field.recency.trained_at[level]
    for start in range(0, len(vertices), BATCH):
        points = torch.as_tensor(vertices[start : start + BATCH], dtype=torch.float32, device=field.device)
        rows, _, found = field.lookup(points, level)
        latest = trained_at[rows.long()].max(dim=1).values.long()
        latest[~found] = NEVER
        out[start : start + len(points)] = latest.cpu().numpy()
    return out


def corrections(odometry: np.ndarray, corrected: np.ndarray) -> np.ndarray:
    """(N, 4, 4) ΔT_k = T_corrected,k · T_odometry,k⁻¹: what moves a point mapped at frame k's odometry pose
    to where its corrected pose puts it."""
    return np.asarray(corrected, dtype=np.float64) @ np.linalg.inv(np.asarray(odometry, dtype=np.float64))


def follow_corrections(
    mesh: o3d.geometry.TriangleMesh, field: NeuralField, odometry: np.ndarray, corrected: np.ndarray
) -> o3d.geometry.TriangleMesh:
    """`mesh` (extracted from `field`) with every vertex moved by the correction of the frame that last
    trained it, or of the nearest odometry pose; `odometry` and `corrected` (N, 4, 4) per mapping frame."""
    import open3d as o3d

    from nfslam.geometry.nearest import nearest_neighbours

    vertices = np.asarray(mesh.vertices)
    if len(vertices) == 0:
        return mesh
    frames = vertex_frames(field, vertices)
    frames[frames >= len(odometry)] = NEVER  # a frame the trajectory does not hold (none, for a whole run)
    unknown = frames == NEVER
    if unknown.any():
        frames[unknown] = nearest_neighbours(odometry[:, :3, 3], vertices[unknown])[0]
    delta = corrections(odometry, corrected)[frames]  # (V, 4, 4)
    moved = np.einsum("vij,vj->vi", delta[:, :3, :3], vertices) + delta[:, :3, 3]
    mesh.vertices = o3d.utility.Vector3dVector(moved)
    if mesh.has_vertex_normals():
        mesh.compute_vertex_normals()
    return mesh
