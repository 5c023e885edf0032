"""Finely triangulated primitives (quads, boxes, cylinders, ellipsoids) as plain numpy arrays.

Faces are cut into small triangles on purpose: the ground-truth mesh keeps only the triangles some ray hit,
and with big faces that crop would keep whole walls nobody saw. All triangles wind counter-clockwise seen
from outside, so normals point out of the solid.
"""

from __future__ import annotations

import math

import numpy as np

Mesh = tuple[np.ndarray, np.ndarray]  # (V×3 float64 vertices, F×3 int64 triangle indices)


def grid_faces(nu: int, nv: int) -> np.ndarray:
    """Triangles of an (nu+1)×(nv+1) vertex grid stored u-fastest, two per cell, wound so u×v is out."""
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="xy")
    a = (j * (nu + 1) + i).ravel()
    b, c = a + 1, a + nu + 1
    d = c + 1
    return np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)]).astype(np.int64)


def quad(origin: np.ndarray, u: np.ndarray, v: np.ndarray, max_edge: float) -> Mesh:
    """Parallelogram origin + [0,1]u + [0,1]v cut into cells no longer than `max_edge` on a side."""
    nu = max(1, math.ceil(float(np.linalg.norm(u)) / max_edge))
    nv = max(1, math.ceil(float(np.linalg.norm(v)) / max_edge))
    s, t = np.meshgrid(np.linspace(0.0, 1.0, nu + 1), np.linspace(0.0, 1.0, nv + 1), indexing="xy")
    verts = origin[None, :] + s.reshape(-1, 1) * u[None, :] + t.reshape(-1, 1) * v[None, :]
    return verts, grid_faces(nu, nv)


def merge(parts: list[Mesh]) -> Mesh:
    """Concatenate meshes, offsetting indices."""
    verts, faces, offset = [], [], 0
    for v, f in parts:
        verts.append(v)
        faces.append(f + offset)
        offset += len(v)
    if not verts:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    return np.concatenate(verts), np.concatenate(faces)


def box(lo: np.ndarray, hi: np.ndarray, max_edge: float, bottom: bool = False) -> Mesh:
    """Axis-aligned box; the bottom is left out by default because it is buried or never seen."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    dx, dy, dz = np.diag(hi - lo)
    x0, y0, z0 = lo
    x1, y1, z1 = hi
    parts = [
        quad(np.array([x0, y0, z0]), dx, dz, max_edge),  # -y face: x × z = -y
        quad(np.array([x1, y1, z0]), -dx, dz, max_edge),  # +y face
        quad(np.array([x1, y0, z0]), dy, dz, max_edge),  # +x face: y × z = +x
        quad(np.array([x0, y1, z0]), -dy, dz, max_edge),  # -x face
        quad(np.array([x0, y0, z1]), dx, dy, max_edge),  # top: x × y = +z
    ]
    if bottom:
        parts.append(quad(np.array([x0, y1, z0]), dx, -dy, max_edge))
    return merge(parts)


def cylinder(base: np.ndarray, radius: float, height: float, max_edge: float, segments: int = 12) -> Mesh:
    """Vertical open-bottom cylinder with a flat top cap."""
    n_up = max(1, math.ceil(height / max_edge))
    theta = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    z = np.linspace(0.0, height, n_up + 1)
    ring = np.stack([radius * np.cos(theta), radius * np.sin(theta)], 1)
    side = np.concatenate([np.repeat(ring[None], n_up + 1, 0).reshape(-1, 2), np.repeat(z, segments)[:, None]], 1)
    k, lvl = np.meshgrid(np.arange(segments), np.arange(n_up), indexing="xy")
    a = (lvl * segments + k).ravel()
    b = (lvl * segments + (k + 1) % segments).ravel()
    c, d = a + segments, b + segments
    faces = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])
    top_centre = len(side)
    top_ring = n_up * segments + np.arange(segments)
    cap = np.stack([np.full(segments, top_centre), top_ring, np.roll(top_ring, -1)], 1)
    verts = np.concatenate([side, [[0.0, 0.0, height]]]) + np.asarray(base, float)[None, :]
    return verts, np.concatenate([faces, cap]).astype(np.int64)


def ellipsoid(centre: np.ndarray, radii: np.ndarray, max_edge: float) -> Mesh:
    """Latitude-longitude ellipsoid fine enough that no edge exceeds about `max_edge`."""
    radii = np.asarray(radii, float)
    n_lon = max(8, math.ceil(2.0 * np.pi * float(radii[:2].max()) / max_edge))
    n_lat = max(4, math.ceil(np.pi * float(radii.max()) / max_edge))
    lat = np.linspace(0.0, np.pi, n_lat + 1)[1:-1]  # interior rings; the poles are single vertices
    lon = np.linspace(0.0, 2.0 * np.pi, n_lon, endpoint=False)
    la, lo = np.meshgrid(lat, lon, indexing="ij")
    unit = np.stack([np.sin(la) * np.cos(lo), np.sin(la) * np.sin(lo), np.cos(la)], -1).reshape(-1, 3)
    verts = np.concatenate([[[0.0, 0.0, 1.0]], unit, [[0.0, 0.0, -1.0]]])
    n_rings = n_lat - 1
    k, r = np.meshgrid(np.arange(n_lon), np.arange(n_rings - 1), indexing="xy")
    a = (1 + r * n_lon + k).ravel()
    b = (1 + r * n_lon + (k + 1) % n_lon).ravel()
    c, d = a + n_lon, b + n_lon
    # Going down in latitude and east in longitude: (a, c, d) winds outward.
    bands = np.concatenate([np.stack([a, c, d], 1), np.stack([a, d, b], 1)])
    first = 1 + np.arange(n_lon)
    north = np.stack([np.zeros(n_lon, np.int64), first, np.roll(first, -1)], 1)
    last = 1 + (n_rings - 1) * n_lon + np.arange(n_lon)
    south_idx = len(verts) - 1
    south = np.stack([np.full(n_lon, south_idx), np.roll(last, -1), last], 1)
    faces = np.concatenate([north, bands, south]).astype(np.int64)
    return verts * radii[None, :] + np.asarray(centre, float)[None, :], faces
