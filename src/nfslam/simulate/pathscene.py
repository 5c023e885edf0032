"""A procedural street scene around a recorded path: the same primitives and classes as `scene.py`.

The path is taken as a road's centre line, which goes on straight for `_LEAD_M` before the first pose and
after the last (a log starts and ends on a street, not at the edge of the world). The ground is a height
field through the road under the poses (`heightfield.PathTerrain`), triangulated only within
`GROUND_RADIUS_M` of the path. Along both sides stand poles at the kerb, trees on the sidewalk, parked cars
in the kerb lane and buildings set back behind the sidewalk, with gaps; nothing is placed within its
clearance of *any* part of the path, which is what opens junctions where the path crosses itself or turns
into another street.

Placement is world-fixed, so a place looks the same on every visit: each kind of object has a grid of cells;
every centre-line sample offers a candidate at the object's offset on each side, and a cell keeps the one
candidate nearest to a point hashed from the cell; candidates that break clearances or overlap a
higher-priority neighbour (priority also hashed from the cell) are dropped. Each object's sizes and looks
come from a generator keyed by its cell. The layout is decided over the whole file, and only what lies
within sensor range of the written cut is meshed, so a cut of a trajectory sees the same world as the full
run.

With `SimConfig.repeat_period` the layout is decided once on a torus: the path wrapped into one square tile
of that side (a periodic KD-tree), cells keyed by their place in the tile, clearances kept from every
wrapped part of the path, and the tile's objects copied into every tile near the route. Every block then
looks exactly like its neighbours, the perceptual aliasing a loop closer must not fall for.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from nfslam.simulate.config import SimConfig
from nfslam.simulate.heightfield import PathTerrain
from nfslam.simulate.primitives import Mesh, box, cylinder, ellipsoid
from nfslam.simulate.scene import (
    BUILDING,
    CAR,
    POLE,
    REFLECTANCE,
    ROAD,
    TRUNK,
    VEGETATION,
    Scene,
    _Builder,
)
from nfslam.simulate.terrain import Terrain

GROUND_RADIUS_M = 50.0  # ground is triangulated this far from the path (beyond it rays see sky)
_SAMPLE_M = 0.5  # centre-line sample spacing
_OBJECT_PAD_M = 25.0  # objects are meshed when within max range + this of a written pose
_BUILDING_CELL_M = 4.0  # one candidate building per cell: many candidates, so rows fill up with gaps
_CLEAR_TOL_M = 0.25  # sampled clearance checks are conservative by this much (sample spacing / 2)
_LEAD_M = 100.0  # the road goes on this far straight before the file's first pose and after its last
_LEAD_HEADING_M = 5.0  # the lead's direction: from the end pose to the first one this far along the path

# Seed-sequence streams, one per use, so no two draws share a generator.
_S_BUMPS, _S_GROUND, _S_BUILDING, _S_POLE, _S_TREE, _S_CAR = 4, 5, 11, 12, 13, 14


@dataclass(frozen=True)
class CentreLine:
    """The path resampled every `_SAMPLE_M` metres of xy travel: positions, unit tangents, a KD-tree; with
    a `period`, positions wrapped into the tile [0, period)² and a periodic tree (the layout's torus)."""

    xy: np.ndarray
    tangent: np.ndarray
    tree: cKDTree
    period: float | None = None

    @classmethod
    def from_positions(cls, xy: np.ndarray) -> CentreLine:
        step = np.linalg.norm(np.diff(xy, axis=0), axis=1)
        s = np.concatenate([[0.0], np.cumsum(step)])
        keep = np.concatenate([[True], step > 1e-9])  # standstill: drop repeated positions
        s, xy = s[keep], xy[keep]
        grid = np.linspace(0.0, s[-1], max(2, math.ceil(s[-1] / _SAMPLE_M) + 1))
        line = np.stack([np.interp(grid, s, xy[:, 0]), np.interp(grid, s, xy[:, 1])], 1)
        tangent = np.gradient(line, axis=0)
        tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-12)
        return cls(line, tangent, cKDTree(line))

    def wrapped(self, period: float) -> CentreLine:
        """The same samples on the torus of side `period`: distances to them are to every tile's copy."""
        xy = _wrap(self.xy, period)
        return CentreLine(xy, self.tangent, cKDTree(xy, boxsize=period), period)

    def wrap(self, xy: np.ndarray) -> np.ndarray:
        """`xy` in the layout's coordinates: as given, or wrapped into the tile."""
        return xy if self.period is None else _wrap(xy, self.period)

    def kdtree(self, xy: np.ndarray) -> cKDTree:
        """A KD-tree of layout points (`wrap`ped), periodic on the torus, for neighbour pairs."""
        return cKDTree(xy) if self.period is None else cKDTree(xy, boxsize=self.period)

    def offset(self, d: np.ndarray) -> np.ndarray:
        """Differences of layout points: as given, or the shortest on the torus (minimum image)."""
        return d if self.period is None else d - self.period * np.round(d / self.period)

    def distance(self, points: np.ndarray, upper: float = np.inf) -> np.ndarray:
        """Distance (m) of xy `points` (any leading shape) to the nearest centre-line sample; inf where
        it is beyond `upper` (a bound makes the queries much faster)."""
        flat = self.wrap(points.reshape(-1, 2))
        return self.tree.query(flat, distance_upper_bound=upper)[0].reshape(points.shape[:-1])


def _wrap(xy: np.ndarray, period: float) -> np.ndarray:
    """`xy` modulo `period`, strictly inside [0, period) (a periodic KD-tree refuses the upper bound)."""
    out = np.mod(xy, period)
    out[out >= period] = 0.0
    return out


@dataclass(frozen=True)
class Placement:
    """Objects of one kind: position, unit direction of the road there, seed-key (cell) and instance."""

    xy: np.ndarray  # K×2
    along: np.ndarray  # K×2
    side: np.ndarray  # K, +1 left of the path direction, -1 right
    cell: np.ndarray  # K×2 int64
    instance: np.ndarray  # K uint16, stable over the whole file


# --- hashing: world-fixed random numbers, vectorised ---------------------------------------------------

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)


def _mix(h: np.ndarray) -> np.ndarray:
    """splitmix64's finaliser: a bijective avalanche on uint64 (wrap-around arithmetic intended)."""
    with np.errstate(over="ignore"):
        h = (h ^ (h >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        h = (h ^ (h >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return h ^ (h >> np.uint64(31))


def hash_uniform(seed: int, stream: int, *keys: np.ndarray) -> np.ndarray:
    """Uniform [0, 1) numbers that depend only on (seed, stream, keys), elementwise over the int keys."""
    shape = np.broadcast_shapes(*(np.shape(k) for k in keys))
    with np.errstate(over="ignore"):
        h = np.full(shape, _mix(np.array([seed & 0xFFFFFFFF], np.uint64) * _GOLDEN + np.uint64(stream))[0])
        for k in keys:
            key = np.ascontiguousarray(np.broadcast_to(np.asarray(k, np.int64), shape)).view(np.uint64)
            h = _mix(h ^ (key + _GOLDEN))
    return (h >> np.uint64(11)).astype(np.float64) * 2.0**-53


def _cell_rng(seed: int, stream: int, cell: np.ndarray) -> np.random.Generator:
    """The generator of one object, keyed by its cell (zig-zag mapped: seed sequences take no negatives)."""
    zz = [int(2 * c) if c >= 0 else int(-2 * c - 1) for c in cell]
    return np.random.default_rng([seed, stream, *zz])


# --- layout ---------------------------------------------------------------------------------------------


def _candidates(line: CentreLine, offset: float, cell_m: float, seed: int, stream: int) -> Placement:
    """One candidate per cell among the points `offset` left and right of every centre-line sample."""
    normal = np.stack([-line.tangent[:, 1], line.tangent[:, 0]], 1)
    side = np.repeat([1.0, -1.0], len(line.xy))
    xy = line.wrap(np.concatenate([line.xy + offset * normal, line.xy - offset * normal]))
    along = np.concatenate([line.tangent, line.tangent])
    cell = np.floor(xy / cell_m).astype(np.int64)
    target = (cell + np.stack([hash_uniform(seed, stream, cell[:, 0], cell[:, 1], k) for k in (0, 1)], 1)) * cell_m
    d2 = np.sum(line.offset(xy - target) ** 2, axis=1)
    order = np.lexsort((d2, cell[:, 1], cell[:, 0]))
    _, first = np.unique(cell[order], axis=0, return_index=True)
    pick = order[first]
    return Placement(xy[pick], along[pick], side[pick], cell[pick], np.zeros(len(pick), np.uint16))


def _subset(p: Placement, keep: np.ndarray) -> Placement:
    return Placement(p.xy[keep], p.along[keep], p.side[keep], p.cell[keep], p.instance[keep])


def _numbered(p: Placement) -> Placement:
    """Instance ids 1..65535 in the layout's (cell) order, the same whatever part is meshed."""
    ids = (np.arange(len(p.xy)) % 65535 + 1).astype(np.uint16)
    return Placement(p.xy, p.along, p.side, p.cell, ids)


def _greedy(priority: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """Keep objects in priority order, dropping any that conflicts (a row of `pairs`) with a kept one."""
    neighbours: list[list[int]] = [[] for _ in priority]
    for i, j in pairs:
        neighbours[i].append(j)
        neighbours[j].append(i)
    keep = np.zeros(len(priority), bool)
    blocked = np.zeros(len(priority), bool)
    for i in np.argsort(priority, kind="stable"):
        if not blocked[i]:
            keep[i] = True
            blocked[neighbours[i]] = True
    return keep


def _spaced(line: CentreLine, p: Placement, min_gap: float, seed: int, stream: int) -> Placement:
    """Drop candidates closer than `min_gap` to a higher-priority one (cells next to each other)."""
    if len(p.xy) < 2:
        return p
    pairs = line.kdtree(p.xy).query_pairs(min_gap, output_type="ndarray")
    return _subset(p, _greedy(hash_uniform(seed, stream + 100, p.cell[:, 0], p.cell[:, 1]), pairs))


def _clear(line: CentreLine, points: np.ndarray, clearance: float) -> np.ndarray:
    """(K,) whether all sample points (K×S×2) of each object keep `clearance` from every part of the path."""
    need = clearance + _CLEAR_TOL_M
    return line.distance(points, upper=need + 1.0).min(axis=1) >= need


def _point_objects(
    line: CentreLine, cfg: SimConfig, offset: float, spacing: float, stream: int, min_gap: float
) -> Placement:
    """Poles or trees: candidates at `offset`, kept `offset` clear of the path and `min_gap` apart."""
    p = _candidates(line, offset, 0.5 * spacing, cfg.seed, stream)
    p = _subset(p, _clear(line, p.xy[:, None, :], offset - 2.0 * _CLEAR_TOL_M))
    return _numbered(_spaced(line, p, min_gap, cfg.seed, stream))


@dataclass(frozen=True)
class BuildingPlan:
    """Oriented footprints: centre, unit axis along the road, half sizes (along, across), and cell."""

    centre: np.ndarray
    along: np.ndarray
    half: np.ndarray
    cell: np.ndarray


def _rect_samples(centre: np.ndarray, along: np.ndarray, half: np.ndarray, step: float) -> np.ndarray:
    """K×S×2 points of oriented rectangles: the outline at most `step` apart plus a coarse 5×5 interior grid
    (S fixed per call: a unit square's samples scaled to each rectangle). A path can only come near a
    rectangle across its outline, or by ending inside it, which the interior grid catches."""
    n = max(2, math.ceil(2.0 * float(half.max(initial=0.0)) / step) + 1)
    u = np.linspace(-1.0, 1.0, n)
    ones = np.ones(n)
    outline = np.concatenate([np.stack(p, 1) for p in ((u, -ones), (u, ones), (-ones, u), (ones, u))])
    g = np.linspace(-1.0, 1.0, 5)
    a, b = np.meshgrid(g, g, indexing="ij")
    local = np.concatenate([outline, np.stack([a.ravel(), b.ravel()], 1)])
    across = np.stack([-along[:, 1], along[:, 0]], 1)
    return (
        centre[:, None, :]
        + (local[None, :, 0:1] * half[:, None, 0:1]) * along[:, None, :]
        + (local[None, :, 1:2] * half[:, None, 1:2]) * across[:, None, :]
    )


def _rects_overlap(line: CentreLine, plan: BuildingPlan, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """Separating-axis test of footprint pairs (i, j): true where the rectangles intersect."""
    d = line.offset(plan.centre[j] - plan.centre[i])
    axes_i = [plan.along[i], np.stack([-plan.along[i][:, 1], plan.along[i][:, 0]], 1)]
    axes_j = [plan.along[j], np.stack([-plan.along[j][:, 1], plan.along[j][:, 0]], 1)]
    overlap = np.ones(len(i), bool)
    for axis in (*axes_i, *axes_j):
        ri = sum(plan.half[i][:, k] * np.abs(np.sum(axes_i[k] * axis, 1)) for k in range(2))
        rj = sum(plan.half[j][:, k] * np.abs(np.sum(axes_j[k] * axis, 1)) for k in range(2))
        overlap &= np.abs(np.sum(d * axis, 1)) <= ri + rj
    return overlap


def _buildings(line: CentreLine, cfg: SimConfig) -> BuildingPlan:
    """Footprints behind the sidewalk on both sides, clear of every part of the path, not overlapping."""
    kerb = cfg.road_half_width_m + cfg.sidewalk_width_m
    p = _candidates(line, kerb, _BUILDING_CELL_M, cfg.seed, _S_BUILDING)
    sizes = np.array([_building_size(cfg, c) for c in p.cell]).reshape(-1, 3)  # width, depth, setback
    normal = p.side[:, None] * np.stack([-p.along[:, 1], p.along[:, 0]], 1)
    back = _CLEAR_TOL_M + 0.05 + sizes[:, 2] + 0.5 * sizes[:, 1]
    plan = BuildingPlan(line.wrap(p.xy + back[:, None] * normal), p.along, 0.5 * sizes[:, :2], p.cell)
    ok = _clear(line, _rect_samples(plan.centre, plan.along, plan.half, 0.5), kerb)
    plan = BuildingPlan(plan.centre[ok], plan.along[ok], plan.half[ok], plan.cell[ok])
    if len(plan.centre) < 2:
        return plan
    reach = 2.0 * float(np.linalg.norm(plan.half, axis=1).max())
    pairs = line.kdtree(plan.centre).query_pairs(reach, output_type="ndarray").reshape(-1, 2)
    pairs = pairs[_rects_overlap(line, plan, pairs[:, 0], pairs[:, 1])]
    keep = _greedy(hash_uniform(cfg.seed, _S_BUILDING + 100, plan.cell[:, 0], plan.cell[:, 1]), pairs)
    return BuildingPlan(plan.centre[keep], plan.along[keep], plan.half[keep], plan.cell[keep])


def _building_size(cfg: SimConfig, cell: np.ndarray) -> tuple[float, float, float]:
    """The first draws of a building's own generator: width, depth, setback."""
    rng = _cell_rng(cfg.seed, _S_BUILDING, cell)
    return rng.uniform(*cfg.building_width_m), rng.uniform(*cfg.building_depth_m), rng.uniform(*cfg.building_setback_m)


def _cars(line: CentreLine, cfg: SimConfig) -> Placement:
    """Parked cars in the kerb lane, footprints clear of every part of the path the vehicle drives."""
    offset = cfg.road_half_width_m - 1.1
    p = _candidates(line, offset, 0.65 * cfg.car_spacing_m, cfg.seed, _S_CAR)
    parked = hash_uniform(cfg.seed, _S_CAR + 200, p.cell[:, 0], p.cell[:, 1]) < cfg.car_probability
    p = _subset(p, parked)
    half = np.tile([2.5, 1.0], (len(p.xy), 1))
    p = _subset(p, _clear(line, _rect_samples(p.xy, p.along, half, 0.5), offset - 1.0 - 2.0 * _CLEAR_TOL_M))
    return _numbered(_spaced(line, p, 5.2, cfg.seed, _S_CAR))


# --- meshing --------------------------------------------------------------------------------------------


def _placed(mesh: Mesh, centre: np.ndarray, along: np.ndarray) -> Mesh:
    """A mesh built about the origin with x along the road, turned to `along` and moved to `centre` (xy)."""
    v, f = mesh
    c, s = float(along[0]), float(along[1])
    out = v.copy()
    out[:, 0] = c * v[:, 0] - s * v[:, 1] + centre[0]
    out[:, 1] = s * v[:, 0] + c * v[:, 1] + centre[1]
    return out, f


def _add_building(b: _Builder, terrain: PathTerrain, cfg: SimConfig, plan: BuildingPlan, k: int) -> None:
    """Like `scene._building`, turned to face the road: a box, sometimes with a set-back upper storey."""
    rng = _cell_rng(cfg.seed, _S_BUILDING, plan.cell[k])
    rng.uniform(size=3)  # width, depth, setback: already drawn by the layout
    hw, hd = plan.half[k]
    centre, along = plan.centre[k], plan.along[k]
    corners = np.array([[-hw, -hd, 0.0], [hw, -hd, 0.0], [-hw, hd, 0.0], [hw, hd, 0.0], [0.0, 0.0, 0.0]])
    footprint = _placed((corners, np.zeros((0, 3), np.int64)), centre, along)[0]
    h = terrain.height(footprint[:, 0], footprint[:, 1])
    z0, ground = float(h.min()) - 0.5, float(h.max())
    height = rng.uniform(*cfg.building_height_m)
    lo, hi = np.array([-hw, -hd]), np.array([hw, hd])
    b.add(_placed(box(np.r_[lo, z0], np.r_[hi, ground + height], cfg.max_edge_m), centre, along), BUILDING, 0, rng)
    if rng.random() < 0.35 and 2.0 * min(hw, hd) > 6.0:
        inset = rng.uniform(1.0, 0.5 * min(hw, hd), 2)
        top = ground + height + rng.uniform(2.5, 7.0)
        upper = box(np.r_[lo + inset, ground + height - 0.2], np.r_[hi - inset, top], cfg.max_edge_m)
        b.add(_placed(upper, centre, along), BUILDING, 0, rng)


def _add_pole(b: _Builder, terrain: PathTerrain, cfg: SimConfig, p: Placement, k: int) -> None:
    rng = _cell_rng(cfg.seed, _S_POLE, p.cell[k])
    x, y = p.xy[k]
    h = float(terrain.height(np.array(x), np.array(y)))
    radius, height = rng.uniform(0.08, 0.15), rng.uniform(4.0, 9.0)
    b.add(cylinder(np.array([x, y, h - 0.3]), radius, height + 0.3, cfg.max_edge_m), POLE, int(p.instance[k]), rng)


def _add_tree(b: _Builder, terrain: PathTerrain, cfg: SimConfig, p: Placement, k: int) -> None:
    rng = _cell_rng(cfg.seed, _S_TREE, p.cell[k])
    x, y = p.xy[k]
    h = float(terrain.height(np.array(x), np.array(y)))
    trunk_h = rng.uniform(1.9, 3.5)
    tree = int(p.instance[k])
    trunk = cylinder(np.array([x, y, h - 0.3]), rng.uniform(0.12, 0.25), trunk_h + 0.5, cfg.max_edge_m, 10)
    b.add(trunk, TRUNK, tree, rng)
    radii = np.array([rng.uniform(1.2, 2.4), 0.0, rng.uniform(1.2, 2.4)])
    radii[1] = radii[0] * rng.uniform(0.8, 1.2)
    crown = ellipsoid(np.array([x, y, h + trunk_h + 0.8 * radii[2]]), radii, cfg.max_edge_m)
    b.add(crown, VEGETATION, tree, rng)


def _add_car(b: _Builder, terrain: PathTerrain, cfg: SimConfig, p: Placement, k: int) -> None:
    """Like `scene._car`: a body box and a cabin box, long axis along the road."""
    rng = _cell_rng(cfg.seed, _S_CAR, p.cell[k])
    length, width = rng.uniform(3.8, 4.8), rng.uniform(1.65, 1.9)
    body_h, cabin_h = rng.uniform(0.7, 0.95), rng.uniform(0.45, 0.6)
    cabin_len, shift = rng.uniform(0.45, 0.6) * 0.5 * length, rng.uniform(-0.15, 0.05) * length
    x, y = p.xy[k]
    z0 = float(terrain.height(np.array(x), np.array(y))) + 0.3
    edge = min(cfg.max_edge_m, 0.5)
    half = np.array([0.5 * length, 0.5 * width])
    body = box(np.r_[-half, z0], np.r_[half, z0 + body_h], edge, bottom=True)
    cabin_half = np.array([cabin_len, 0.5 * width - 0.08])
    centre = np.array([shift, 0.0])
    cabin = box(np.r_[centre - cabin_half, z0 + body_h], np.r_[centre + cabin_half, z0 + body_h + cabin_h], edge)
    for part in (body, cabin):
        b.add(_placed(part, p.xy[k], p.along[k]), CAR, int(p.instance[k]), rng)


def _ground_cells(line: CentreLine, near: cKDTree, cfg: SimConfig) -> np.ndarray:
    """(C, 2) world-lattice indices of the ground cells within the ground radius of the path and within
    sensor range of a written pose, row block by row block to bound memory."""
    cell, reach = cfg.ground_cell_m, cfg.max_range_m + 5.0
    lo = np.maximum(near.mins - reach, line.xy.min(axis=0) - GROUND_RADIUS_M)
    hi = np.minimum(near.maxes + reach, line.xy.max(axis=0) + GROUND_RADIUS_M)
    i = np.arange(math.floor(lo[0] / cell), math.ceil(hi[0] / cell))
    kept = []
    for j0 in range(math.floor(lo[1] / cell), math.ceil(hi[1] / cell), 256):
        j = np.arange(j0, min(j0 + 256, math.ceil(hi[1] / cell)))
        ii, jj = np.meshgrid(i, j, indexing="xy")
        ij = np.stack([ii.ravel(), jj.ravel()], 1)
        centre = (ij + 0.5) * cell
        ok = np.isfinite(line.tree.query(centre, distance_upper_bound=GROUND_RADIUS_M)[0])
        ok[ok] = np.isfinite(near.query(centre[ok], distance_upper_bound=reach)[0])
        kept.append(ij[ok])
    return np.concatenate(kept) if kept else np.zeros((0, 2), np.int64)


def _add_ground(b: _Builder, terrain: PathTerrain, cfg: SimConfig, cells: np.ndarray) -> None:
    """Two triangles per lattice cell, wound like `grid_faces`, vertices shared; world-fixed looks."""
    corners = cells[:, None, :] + np.array([[0, 0], [1, 0], [0, 1], [1, 1]])[None]  # a, b, c, d
    keys = (corners[..., 0] << 32) + (corners[..., 1] + (1 << 31))
    unique, inverse = np.unique(keys.ravel(), return_inverse=True)
    ij = np.stack([unique >> 32, (unique & 0xFFFFFFFF) - (1 << 31)], 1).astype(np.float64) * cfg.ground_cell_m
    verts = np.stack([ij[:, 0], ij[:, 1], terrain.height(ij[:, 0], ij[:, 1])], 1)
    a, b_, c, d = inverse.reshape(-1, 4).T
    tris = np.concatenate([np.stack([a, b_, d], 1), np.stack([a, d, c], 1)]).astype(np.int64)
    look = REFLECTANCE[ROAD] * b.rng.uniform(0.8, 1.2)  # the builder's own stream: only the ground draws
    half = np.repeat([0, 1], len(cells))
    cell2 = np.tile(cells, (2, 1))
    jitter = 0.9 + 0.2 * hash_uniform(cfg.seed, _S_GROUND, cell2[:, 0], cell2[:, 1], half)
    b.add_with_reflectance((verts, tris), ROAD, 0, (look * jitter).astype(np.float32))


def _near(objects: np.ndarray, near: cKDTree, reach: float) -> list[int]:
    """Indices of the objects whose anchor lies within `reach` of a written pose."""
    if len(objects) == 0:
        return []
    return np.flatnonzero(np.isfinite(near.query(objects, distance_upper_bound=reach)[0])).tolist()


def with_leads(points: np.ndarray, length: float = _LEAD_M) -> np.ndarray:
    """`points` (N×3, a path) with a straight, level lead of `length` metres before its first point and
    after its last, along the path's heading over its first and last `_LEAD_HEADING_M`.

    A recording starts and ends on a street that goes on: without the leads the first scan would see a
    world that begins at the sensor (nothing behind it, every building ahead), an edge no real log has,
    which makes the first scans' motion unobservable."""
    ends = []
    for path in (points, points[::-1]):
        travel = np.linalg.norm(path[:, :2] - path[0, :2], axis=1)
        far = np.flatnonzero(travel >= _LEAD_HEADING_M)
        if len(far) == 0:  # a path shorter than that: no heading to go on
            ends.append(path[:0])
            continue
        heading = (path[0, :2] - path[far[0], :2]) / travel[far[0]]
        steps = np.arange(math.ceil(length), 0, -1, dtype=np.float64)
        lead = np.repeat(path[:1], len(steps), axis=0)
        lead[:, :2] += steps[:, None] * heading
        ends.append(lead)
    return np.concatenate([ends[0], points, ends[1][::-1]])


def build_path_scene(cfg: SimConfig, sensor_xyz: np.ndarray, road: np.ndarray, cut: np.ndarray) -> Scene:
    """The scene around a whole file's path (`sensor_xyz`, `road` under it, N×3), its leads included
    (`with_leads`), meshed near poses `cut`."""
    line = CentreLine.from_positions(with_leads(sensor_xyz)[:, :2])
    bumps = Terrain.random(np.random.default_rng([cfg.seed, _S_BUMPS]), 0.0, cfg.ground_bumps_m)
    terrain = PathTerrain.fit(_densified(with_leads(road)), GROUND_RADIUS_M + cfg.max_range_m, bumps)
    near = cKDTree(sensor_xyz[cut, :2])
    b = _Builder(np.random.default_rng([cfg.seed, _S_GROUND]))
    cells = _ground_cells(line, near, cfg)
    _add_ground(b, terrain, cfg, cells)
    reach = cfg.max_range_m + _OBJECT_PAD_M
    plan, poles, trees, cars = _layout(line, cfg, near, reach)
    for k in _near(plan.centre, near, reach):
        _add_building(b, terrain, cfg, plan, k)
    for k in _near(poles.xy, near, reach):
        _add_pole(b, terrain, cfg, poles, k)
    for k in _near(trees.xy, near, reach):
        if hash_uniform(cfg.seed, _S_TREE + 200, trees.cell[k, 0], trees.cell[k, 1]) >= 0.25:
            _add_tree(b, terrain, cfg, trees, k)
    for k in _near(cars.xy, near, reach):
        _add_car(b, terrain, cfg, cars, k)
    lo, hi = cells.min(axis=0) * cfg.ground_cell_m, (cells.max(axis=0) + 1) * cfg.ground_cell_m
    return b.build(terrain, (float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])))


def _layout(
    line: CentreLine, cfg: SimConfig, near: cKDTree, reach: float
) -> tuple[BuildingPlan, Placement, Placement, Placement]:
    """Buildings, poles, trees and cars around the path; with `cfg.repeat_period`, decided once on the
    torus and copied into every tile within `reach` of a written pose (`near`)."""
    period = cfg.repeat_period
    layout = line if period is None else line.wrapped(period)
    hw, sw = cfg.road_half_width_m, cfg.sidewalk_width_m
    plan = _buildings(layout, cfg)
    poles = _point_objects(layout, cfg, hw + 0.5, cfg.pole_spacing_m, _S_POLE, 0.4 * cfg.pole_spacing_m)
    trees = _point_objects(layout, cfg, hw + 0.65 * sw, cfg.tree_spacing_m, _S_TREE, 0.4 * cfg.tree_spacing_m)
    cars = _cars(layout, cfg)
    if period is None:
        return plan, poles, trees, cars
    shifts = _tile_shifts(near, reach, period)
    return _tiled_plan(plan, shifts), _tiled(poles, shifts), _tiled(trees, shifts), _tiled(cars, shifts)


def _tile_shifts(near: cKDTree, reach: float, period: float) -> np.ndarray:
    """(T, 2) world offsets of the tiles that reach within `reach` of a written pose (`near`'s points)."""
    lo = np.floor((near.mins - reach) / period).astype(np.int64)
    hi = np.floor((near.maxes + reach) / period).astype(np.int64)
    i, j = np.meshgrid(np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1), indexing="ij")
    return np.stack([i.ravel(), j.ravel()], 1) * period


def _tiled(p: Placement, shifts: np.ndarray) -> Placement:
    """The tile's objects copied to every shift, numbered anew (an instance is one copy, not the cell)."""
    xy = (p.xy[None, :, :] + shifts[:, None, :]).reshape(-1, 2)
    n, unnumbered = len(shifts), np.zeros(len(xy), np.uint16)
    return _numbered(Placement(xy, np.tile(p.along, (n, 1)), np.tile(p.side, n), np.tile(p.cell, (n, 1)), unnumbered))


def _tiled_plan(plan: BuildingPlan, shifts: np.ndarray) -> BuildingPlan:
    """The tile's footprints copied to every shift (the same cell, so the same building)."""
    centre = (plan.centre[None, :, :] + shifts[:, None, :]).reshape(-1, 2)
    n = len(shifts)
    return BuildingPlan(centre, np.tile(plan.along, (n, 1)), np.tile(plan.half, (n, 1)), np.tile(plan.cell, (n, 1)))


def _densified(points: np.ndarray, step: float = 1.0) -> np.ndarray:
    """Points on the polyline through `points` at most `step` apart, so every raster cell it crosses
    gets a sample."""
    seg = np.diff(points, axis=0)
    n = np.maximum(1, np.ceil(np.linalg.norm(seg[:, :2], axis=1) / step).astype(np.int64))
    start = np.repeat(points[:-1], n, axis=0)
    frac = (np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)) / np.repeat(n, n)
    return np.concatenate([start + frac[:, None] * np.repeat(seg, n, axis=0), points[-1:]])
