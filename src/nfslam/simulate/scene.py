"""A procedural street scene: ground, buildings along a street grid, poles, trees and parked cars.

The scene is one triangle soup with per-triangle arrays (semantic class, instance, reflectance) aligned to
it, because a single `RaycastingScene` geometry makes `primitive_ids` index those arrays directly: labels
and intensities for a whole scan are then one fancy-indexing step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import open3d as o3d

from nfslam.simulate.config import SimConfig
from nfslam.simulate.primitives import Mesh, box, cylinder, ellipsoid, grid_faces
from nfslam.simulate.terrain import HeightField, Terrain

# SemanticKITTI label ids.
ROAD, BUILDING, POLE, TRUNK, VEGETATION, CAR = 40, 50, 80, 71, 70, 10
CLASS_NAMES: dict[int, str] = {
    ROAD: "road",
    BUILDING: "building",
    POLE: "pole",
    TRUNK: "trunk",
    VEGETATION: "vegetation",
    CAR: "car",
}
# Rough diffuse reflectance per class, in the range KITTI's intensities live in.
REFLECTANCE: dict[int, float] = {
    ROAD: 0.25,
    BUILDING: 0.45,
    POLE: 0.6,
    TRUNK: 0.35,
    VEGETATION: 0.3,
    CAR: 0.7,
}


@dataclass(frozen=True)
class Scene:
    """Triangle soup plus per-triangle labels; world frame, z up, metres."""

    vertices: np.ndarray  # V×3 float64
    triangles: np.ndarray  # F×3 int64
    semantic: np.ndarray  # F uint16 (SemanticKITTI id)
    instance: np.ndarray  # F uint16 (0 = stuff)
    reflectance: np.ndarray  # F float32
    terrain: HeightField
    bounds: tuple[float, float, float, float]  # xmin, xmax, ymin, ymax

    def raycasting_scene(self) -> o3d.t.geometry.RaycastingScene:
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(
            o3d.core.Tensor(self.vertices.astype(np.float32)),
            o3d.core.Tensor(self.triangles.astype(np.uint32)),
        )
        return scene

    def to_open3d(self) -> o3d.geometry.TriangleMesh:
        mesh = o3d.geometry.TriangleMesh(
            o3d.utility.Vector3dVector(self.vertices), o3d.utility.Vector3iVector(self.triangles.astype(np.int32))
        )
        return mesh

    def submesh(self, keep: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Vertices and re-indexed triangles of the triangles where `keep` is true, unused vertices dropped."""
        tris = self.triangles[keep]
        used, inverse = np.unique(tris.ravel(), return_inverse=True)
        return self.vertices[used], inverse.reshape(-1, 3).astype(np.int64)


class _Builder:
    """Accumulates labelled parts; one object = one reflectance draw, so objects differ in brightness."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.parts: list[Mesh] = []
        self.semantic: list[np.ndarray] = []
        self.instance: list[np.ndarray] = []
        self.reflectance: list[np.ndarray] = []
        self.next_instance: dict[int, int] = {}

    def new_instance(self, cls: int) -> int:
        self.next_instance[cls] = self.next_instance.get(cls, 0) + 1
        return self.next_instance[cls]

    def add(self, mesh: Mesh, cls: int, instance: int = 0, rng: np.random.Generator | None = None) -> None:
        """Append one object; `rng` (default: the builder's stream) draws its brightness, so a scene built
        object by object from per-object streams gives each object the same look whatever else is built."""
        rng = self.rng if rng is None else rng
        n = len(mesh[1])
        obj = REFLECTANCE[cls] * rng.uniform(0.8, 1.2)
        self.parts.append(mesh)
        self.semantic.append(np.full(n, cls, np.uint16))
        self.instance.append(np.full(n, instance, np.uint16))
        self.reflectance.append((obj * rng.uniform(0.9, 1.1, n)).astype(np.float32))

    def add_with_reflectance(self, mesh: Mesh, cls: int, instance: int, reflectance: np.ndarray) -> None:
        """Append one object whose per-triangle reflectance the caller computed (no draws here)."""
        n = len(mesh[1])
        self.parts.append(mesh)
        self.semantic.append(np.full(n, cls, np.uint16))
        self.instance.append(np.full(n, instance, np.uint16))
        self.reflectance.append(np.asarray(reflectance, np.float32))

    def build(self, terrain: HeightField, bounds: tuple[float, float, float, float]) -> Scene:
        verts, tris, offset = [], [], 0
        for v, f in self.parts:
            verts.append(v)
            tris.append(f + offset)
            offset += len(v)
        return Scene(
            vertices=np.concatenate(verts),
            triangles=np.concatenate(tris),
            semantic=np.concatenate(self.semantic),
            instance=np.concatenate(self.instance),
            reflectance=np.concatenate(self.reflectance),
            terrain=terrain,
            bounds=bounds,
        )


def _ground(terrain: Terrain, bounds: tuple[float, float, float, float], cell: float) -> Mesh:
    xmin, xmax, ymin, ymax = bounds
    nx = math.ceil((xmax - xmin) / cell)
    ny = math.ceil((ymax - ymin) / cell)
    x, y = np.meshgrid(np.linspace(xmin, xmax, nx + 1), np.linspace(ymin, ymax, ny + 1), indexing="xy")
    verts = np.stack([x.ravel(), y.ravel(), terrain.height(x.ravel(), y.ravel())], 1)
    return verts, grid_faces(nx, ny)


def _intervals(lines: tuple[float, ...], lo: float, hi: float) -> list[tuple[float, float, bool, bool]]:
    """Blocks between street lines along one axis: (start, end, start is a street, end is a street)."""
    edges = [lo, *sorted(lines), hi]
    street = [False] + [True] * len(lines) + [False]
    return [
        (edges[i], edges[i + 1], street[i], street[i + 1])
        for i in range(len(edges) - 1)
        if edges[i + 1] - edges[i] > 1.0
    ]


def _building(b: _Builder, terrain: Terrain, lo_xy: np.ndarray, hi_xy: np.ndarray, cfg: SimConfig) -> None:
    """A box (sometimes with a set-back upper storey) sunk a little into the ground so no gap shows."""
    rng = b.rng
    corners_x = np.array([lo_xy[0], hi_xy[0], lo_xy[0], hi_xy[0], 0.5 * (lo_xy[0] + hi_xy[0])])
    corners_y = np.array([lo_xy[1], lo_xy[1], hi_xy[1], hi_xy[1], 0.5 * (lo_xy[1] + hi_xy[1])])
    z0 = float(terrain.height(corners_x, corners_y).min()) - 0.5
    ground = float(terrain.height(corners_x, corners_y).max())
    height = rng.uniform(*cfg.building_height_m)
    b.add(box(np.r_[lo_xy, z0], np.r_[hi_xy, ground + height], cfg.max_edge_m), BUILDING)
    size = hi_xy - lo_xy
    if rng.random() < 0.35 and size.min() > 6.0:
        inset = rng.uniform(1.0, 0.25 * size.min(), 2)
        top = ground + height + rng.uniform(2.5, 7.0)
        b.add(box(np.r_[lo_xy + inset, ground + height - 0.2], np.r_[hi_xy - inset, top], cfg.max_edge_m), BUILDING)


def _building_row(
    b: _Builder,
    terrain: Terrain,
    cfg: SimConfig,
    along: int,
    start: float,
    end: float,
    front: float,
    inward: float,
    max_depth: float,
) -> None:
    """Buildings side by side along axis `along` from `start` to `end`, fronts on the line `front`
    (coordinate on the other axis), extending towards `inward` (+1 or -1)."""
    rng = b.rng
    pos = start + rng.uniform(0.0, cfg.building_gap_m[1])
    while pos < end - 0.6 * cfg.building_width_m[0]:
        width = min(rng.uniform(*cfg.building_width_m), end - pos)
        setback = rng.uniform(*cfg.building_setback_m)
        depth = min(rng.uniform(*cfg.building_depth_m), max_depth - setback)
        if depth > 3.0:
            f0 = front + inward * setback
            f1 = f0 + inward * depth
            lo, hi = np.empty(2), np.empty(2)
            lo[along], hi[along] = pos, pos + width
            lo[1 - along], hi[1 - along] = min(f0, f1), max(f0, f1)
            _building(b, terrain, lo, hi, cfg)
        pos += width + rng.uniform(*cfg.building_gap_m)


def _buildings(b: _Builder, terrain: Terrain, cfg: SimConfig, bounds: tuple[float, float, float, float]) -> None:
    """Fill every block's street-facing sides with buildings; rows along x own the corners."""
    xmin, xmax, ymin, ymax = bounds
    kerb = cfg.road_half_width_m + cfg.sidewalk_width_m
    reach = cfg.building_depth_m[1] + cfg.building_setback_m[1]
    for x0, x1, sx0, sx1 in _intervals(cfg.streets_x, xmin, xmax):
        for y0, y1, sy0, sy1 in _intervals(cfg.streets_y, ymin, ymax):
            ix0, ix1 = x0 + (kerb if sx0 else 0.0), x1 - (kerb if sx1 else 0.0)
            iy0, iy1 = y0 + (kerb if sy0 else 0.0), y1 - (kerb if sy1 else 0.0)
            if ix1 - ix0 < 4.0 or iy1 - iy0 < 4.0:
                continue
            depth_y = (iy1 - iy0) / (2.0 if (sy0 and sy1) else 1.0) - 0.5
            depth_x = (ix1 - ix0) / (2.0 if (sx0 and sx1) else 1.0) - 0.5
            if sy0:
                _building_row(b, terrain, cfg, 0, ix0, ix1, iy0, +1.0, depth_y)
            if sy1:
                _building_row(b, terrain, cfg, 0, ix0, ix1, iy1, -1.0, depth_y)
            ry0 = iy0 + (min(reach, depth_y) + 0.5 if sy0 else 0.0)
            ry1 = iy1 - (min(reach, depth_y) + 0.5 if sy1 else 0.0)
            if ry1 - ry0 > cfg.building_width_m[0]:
                if sx0:
                    _building_row(b, terrain, cfg, 1, ry0, ry1, ix0, +1.0, depth_x)
                if sx1:
                    _building_row(b, terrain, cfg, 1, ry0, ry1, ix1, -1.0, depth_x)


def _free_spans(cross: tuple[float, ...], lo: float, hi: float, clear: float) -> list[tuple[float, float]]:
    """Stretches of a street between intersections (and the scene edge), kept `clear` away from them."""
    cuts = sorted(cross)
    edges = [lo + 2.0] + [c for x in cuts for c in (x - clear, x + clear)] + [hi - 2.0]
    return [(edges[i], edges[i + 1]) for i in range(0, len(edges), 2) if edges[i + 1] - edges[i] > 2.0]


def _placements(rng: np.random.Generator, span: tuple[float, float], spacing: float) -> np.ndarray:
    """Jittered regular positions: evenly spread objects, but not a perfect lattice ICP could alias on."""
    start, end = span
    n = max(0, math.floor((end - start) / spacing))
    pos = start + spacing * (np.arange(n) + 0.5) + rng.uniform(-0.3, 0.3, n) * spacing
    return np.clip(pos, start, end)


def _street_furniture(b: _Builder, terrain: Terrain, cfg: SimConfig, bounds: tuple[float, float, float, float]) -> None:
    """Poles at the kerb, trees on the sidewalk and parked cars in the kerb lane, on both sides of every
    street, keeping intersections clear."""
    rng = b.rng
    xmin, xmax, ymin, ymax = bounds
    hw, sw = cfg.road_half_width_m, cfg.sidewalk_width_m
    clear = hw + sw + 1.0
    streets = [(0, y, cfg.streets_x, xmin, xmax) for y in cfg.streets_y] + [
        (1, x, cfg.streets_y, ymin, ymax) for x in cfg.streets_x
    ]

    def at(along: int, s: float, centre: float, offset: float) -> tuple[float, float]:
        return (s, centre + offset) if along == 0 else (centre + offset, s)

    for along, centre, cross, lo, hi in streets:
        for span in _free_spans(cross, lo, hi, clear):
            for side in (-1.0, 1.0):
                for s in _placements(rng, span, cfg.pole_spacing_m):
                    x, y = at(along, s, centre, side * (hw + 0.5))
                    h = float(terrain.height(x, y))
                    radius, height = rng.uniform(0.08, 0.15), rng.uniform(4.0, 9.0)
                    b.add(
                        cylinder(np.array([x, y, h - 0.3]), radius, height + 0.3, cfg.max_edge_m),
                        POLE,
                        b.new_instance(POLE),
                    )
                for s in _placements(rng, span, cfg.tree_spacing_m):
                    if rng.random() < 0.25:
                        continue
                    x, y = at(along, s, centre, side * (hw + 0.65 * sw))
                    h = float(terrain.height(x, y))
                    trunk_h = rng.uniform(1.9, 3.5)
                    tree = b.new_instance(TRUNK)
                    b.add(
                        cylinder(np.array([x, y, h - 0.3]), rng.uniform(0.12, 0.25), trunk_h + 0.5, cfg.max_edge_m, 10),
                        TRUNK,
                        tree,
                    )
                    radii = np.array([rng.uniform(1.2, 2.4), 0.0, rng.uniform(1.2, 2.4)])
                    radii[1] = radii[0] * rng.uniform(0.8, 1.2)
                    centre_z = h + trunk_h + 0.8 * radii[2]
                    b.add(ellipsoid(np.array([x, y, centre_z]), radii, cfg.max_edge_m), VEGETATION, tree)
                for s in _placements(rng, span, cfg.car_spacing_m):
                    if rng.random() > cfg.car_probability:
                        continue
                    x, y = at(along, s, centre, side * (hw - 1.1))
                    _car(b, terrain, cfg, along, np.array([x, y]))


def _car(b: _Builder, terrain: Terrain, cfg: SimConfig, along: int, centre: np.ndarray) -> None:
    """A body box and a cabin box, long axis along the street."""
    rng = b.rng
    length, width = rng.uniform(3.8, 4.8), rng.uniform(1.65, 1.9)
    body_h, cabin_h = rng.uniform(0.7, 0.95), rng.uniform(0.45, 0.6)
    h = float(terrain.height(centre[0], centre[1]))
    half = np.empty(2)
    half[along], half[1 - along] = 0.5 * length, 0.5 * width
    z0 = h + 0.3
    car = b.new_instance(CAR)
    edge = min(cfg.max_edge_m, 0.5)
    b.add(box(np.r_[centre - half, z0], np.r_[centre + half, z0 + body_h], edge, bottom=True), CAR, car)
    cabin = half.copy()
    cabin[along] *= rng.uniform(0.45, 0.6)
    cabin[1 - along] -= 0.08
    shift = np.zeros(2)
    shift[along] = rng.uniform(-0.15, 0.05) * length
    lo = np.r_[centre + shift - cabin, z0 + body_h]
    hi = np.r_[centre + shift + cabin, z0 + body_h + cabin_h]
    b.add(box(lo, hi, edge), CAR, car)


def build_scene(cfg: SimConfig) -> Scene:
    """The whole scene for `cfg`; the same seed and parameters always give the same arrays."""
    rng = np.random.default_rng(cfg.seed)
    terrain = Terrain.random(rng, cfg.ground_relief_m, cfg.ground_bumps_m)
    if cfg.grade != 0.0:
        start = np.asarray(cfg.route[0], float)
        terrain = terrain.with_grade(start, np.asarray(cfg.route[1], float) - start, cfg.grade)
    bounds = (
        min(cfg.streets_x) - cfg.margin_m,
        max(cfg.streets_x) + cfg.margin_m,
        min(cfg.streets_y) - cfg.margin_m,
        max(cfg.streets_y) + cfg.margin_m,
    )
    b = _Builder(rng)
    b.add(_ground(terrain, bounds, cfg.ground_cell_m), ROAD)
    _buildings(b, terrain, cfg, bounds)
    _street_furniture(b, terrain, cfg, bounds)
    return b.build(terrain, bounds)
