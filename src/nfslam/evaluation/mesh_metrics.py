"""Mesh / map quality against a ground-truth mesh or point cloud: the SHINE-Mapping / PIN-SLAM protocol.

Steps (every threshold an option, defaults as in SHINE-Mapping's MaiCity evaluation):

1. meshes are sampled uniformly (`sample_points_uniformly`, `sample_density` points per m², or exactly
   `sample_points`); point clouds are used as they are. A mesh that needs more than `max_points` samples
   is sampled in spatially sorted pieces of whole triangles, each voxel-down-sampled before the next is
   drawn, so that memory stays bounded and the density is still the one asked for. Such maps (and any
   with more than `max_points` points) go through steps 2–7 in tiles of `tile_size` on disk
   (`mesh_tiles`), with the same figures;
2. the prediction is cropped to the ground truth's axis-aligned bounding box, enlarged by `crop_margin`
   on every axis (SHINE pads only z, by the voxel size; a margin on all axes is the same for real maps and
   lets analytic tests with flat ground truth work);
3. both sides are voxel-down-sampled to `voxel` (2 cm; the mean point per voxel, voxels counted from the
   origin), so that dense and sparse regions weigh alike;
4. nearest-neighbour distances both ways with Open3D's batched `compute_point_cloud_distance`:
   `d_pred` (each predicted point to the ground truth) and `d_gt` (each ground-truth point to the
   prediction);
5. accuracy = mean `d_pred` over the predicted points with `d_pred <= acc_trunc` (0.2 m); the others are
   *ignored* and counted (`ignored`, `ignored_percent`); completeness = mean of `min(d_gt, comp_trunc)`
   (2 m) over all ground-truth points;
6. Chamfer-L1 = ½(accuracy + completeness); Chamfer-L2 = √(½(mean d_pred² + mean d_gt²)) over exactly the
   same distances as accuracy and completeness (inlier `d_pred`, clamped `d_gt`), as SHINE computes it;
7. precision = share of the accuracy inliers with `d_pred < threshold` (0.1 m; SHINE's definition, so
   figures compare), recall = share of ground-truth points with `d_gt < threshold`, F-score = their
   harmonic mean; `precision_all` (over every cropped predicted point, outliers included) is reported
   too, because SHINE's precision cannot see outliers beyond `acc_trunc`.

Frames: the prediction and the ground truth are compared as they are, in the same coordinates. A run's
`mesh.ply` is in nfslam's LiDAR world (first scan's LiDAR frame); for the simulator and MaiCity the
ground-truth map is in that frame too. Another dataset's map in another frame must be transformed first.
"""

from __future__ import annotations

import contextlib
import math
import os
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from nfslam.errors import InputError
from nfslam.evaluation.mesh_tiles import TILE_SIZE, Distances, TileStore, score_tiles
from nfslam.results import atomic_path

if TYPE_CHECKING:
    import open3d


@dataclass
class MeshEvalOptions:
    """The protocol's knobs; defaults reproduce SHINE-Mapping / PIN-SLAM's MaiCity set-up."""

    voxel: float = 0.02
    acc_trunc: float = 0.2
    comp_trunc: float = 2.0
    threshold: float = 0.1
    crop: bool = True
    crop_margin: float = 0.02
    sample_density: float = 10_000.0  # points per m² of mesh surface (4 per 2 cm voxel face)
    sample_points: int | None = None  # exact count per mesh; overrides the density
    max_points: int = 10_000_000  # SHINE's fixed sample count, here the most points sampled at once
    seed: int = 0  # Open3D's sampler is random; fixed so that reruns give the same figures
    # Maps with more points than `max_points` are scored in cubic tiles of this edge on disk (`mesh_tiles`),
    # with the same figures: memory follows a tile, not the map (a whole sequence's ground truth is 10⁸
    # points)
    tile_size: float = TILE_SIZE

    def check(self) -> None:
        for name in ("acc_trunc", "comp_trunc", "threshold"):
            if getattr(self, name) <= 0:
                raise InputError(None, f"{name.replace('_', '-')} must be positive")
        if self.voxel < 0 or self.crop_margin < 0 or self.sample_density <= 0:
            raise InputError(None, "voxel, crop margin must be ≥ 0 and the sample density > 0")
        if self.sample_points is not None and self.sample_points <= 0:
            raise InputError(None, "sample-points must be positive")
        if self.max_points <= 0:
            raise InputError(None, "max-points must be positive")
        if self.tile_size < max(self.acc_trunc, self.comp_trunc):
            raise InputError(None, "the tile size must be at least acc-trunc and comp-trunc")


@dataclass
class Geometry:
    """A PLY (or PCD, …) as points to evaluate, with what it was."""

    path: Path
    kind: str  # "mesh" or "cloud"
    points: np.ndarray  # (N, 3) float64, sampled for meshes
    vertices: int
    triangles: int
    area: float | None = None
    # A map sampled in pieces is kept on disk in tiles instead of `points` (which is then empty)
    tiles: TileStore | None = field(default=None, repr=False)
    # The ground truth's side of step 3, kept per voxel size: `eval-mesh` compares several runs with one
    # ground truth, which is down-sampled and handed to Open3D once (tens of millions of points for a town).
    _evaluated: dict[float, tuple[np.ndarray, np.ndarray, Any]] = field(default_factory=dict, repr=False)
    _deduped: dict[tuple[float, float, float], TileStore] = field(default_factory=dict, repr=False)

    @property
    def count(self) -> int:
        return self.tiles.count if self.tiles is not None else len(self.points)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The full point set's bounding box (the crop of step 2)."""
        if self.tiles is not None:
            return self.tiles.lo, self.tiles.hi
        return self.points.min(axis=0), self.points.max(axis=0)

    def evaluated(self, voxel: float) -> tuple[np.ndarray, np.ndarray, Any]:
        """(bounding-box minimum, maximum, Open3D cloud of the points down-sampled to `voxel`)."""
        if voxel not in self._evaluated:
            self._evaluated[voxel] = (*self.bounds(), _cloud(downsample(self.points, voxel)))
        return self._evaluated[voxel]

    def raw_tiles(self, options: MeshEvalOptions) -> TileStore:
        """The points in tiles, as sampled; an in-memory geometry is written out for a tiled comparison."""
        if self.tiles is None or (self.tiles.consumed and len(self.points)):
            self.tiles = TileStore(options.voxel, options.tile_size)
            self.tiles.add(self.points)
        return self.tiles

    def deduped_tiles(self, options: MeshEvalOptions, margin: float) -> TileStore:
        """The ground truth's side of step 3 in tiles with halos of `margin`, kept as `evaluated` is."""
        key = (options.voxel, options.tile_size, margin)
        if key not in self._deduped:  # consumed: the disk holds one copy of a map of 10⁸ points, not two
            self._deduped[key] = self.raw_tiles(options).deduped(margin, consume=True)
        return self._deduped[key]


@dataclass
class MeshResult:
    """The figures eval-mesh reports, in metres and percent; `as_dict` is metrics.json's "mesh" entry."""

    pred: Path
    gt: Path
    accuracy: float
    completeness: float
    chamfer_l1: float
    chamfer_l2: float
    precision: float
    recall: float
    fscore: float
    precision_all: float
    ignored: int
    ignored_percent: float
    pred_points: int  # after crop and voxel down-sampling
    gt_points: int
    cropped: int  # predicted points removed by the bounding-box crop
    pred_kind: str
    gt_kind: str
    options: MeshEvalOptions
    d_pred: np.ndarray = field(repr=False)
    pred_xyz: np.ndarray = field(repr=False)
    notes: list[str] = field(default_factory=list)

    def as_dict(self) -> dict:
        keys = (
            "accuracy", "completeness", "chamfer_l1", "chamfer_l2", "precision", "recall", "fscore",
            "precision_all", "ignored", "ignored_percent", "pred_points", "gt_points", "cropped",
            "pred_kind", "gt_kind",
        )  # fmt: skip
        out: dict[str, Any] = {k: getattr(self, k) for k in keys}
        out["units"] = {"distances": "m", "precision/recall/fscore": "%"}
        out["pred_file"] = str(self.pred)
        out["gt_file"] = str(self.gt)
        out["options"] = asdict(self.options)
        out["notes"] = list(self.notes)
        return out


@contextlib.contextmanager
def _quiet_native_output() -> Iterator[None]:
    """Silence Open3D's (and RPly's) C-level messages: a bad file must give one line, ours, not theirs."""
    import sys

    import open3d as o3d

    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        for fd in (1, 2):
            os.dup2(devnull, fd)
        with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
            yield
    finally:
        for fd, copy in zip((1, 2), saved, strict=True):
            os.dup2(copy, fd)
            os.close(copy)
        os.close(devnull)


def _check_file(path: Path) -> None:
    if not path.exists():
        raise InputError(path, "does not exist")
    if not path.is_file():
        raise InputError(path, "is not a file")
    if path.stat().st_size == 0:
        raise InputError(path, "is empty")
    if not os.access(path, os.R_OK):
        raise InputError(path, "is not readable")


def sample_count(area: float, options: MeshEvalOptions) -> int:
    """How many points to sample on a mesh of `area` m² (in pieces when more than `max_points`)."""
    if options.sample_points is not None:
        return int(options.sample_points)
    return int(max(1, math.ceil(area * options.sample_density)))


def _sample_mesh(
    mesh: open3d.geometry.TriangleMesh, area: float, options: MeshEvalOptions, seed: int
) -> np.ndarray | TileStore:
    """Uniform samples at the protocol's density; in pieces, written to tiles on disk, when they would not
    fit in `max_points`.

    Why pieces: one capped sample of a large map thins it without saying so. The simulated town's ground
    truth (28,000 m²) got 357 points per m² from a 10 M cap, 5.3 cm apart, and that spacing added itself to
    every nearest-neighbour distance. Pieces are runs of whole triangles sorted by a 10 m grid cell of their
    centroid, so that each piece is compact and its 2 cm down-sampling leaves about one point per voxel; the
    union is down-sampled again with everything else (step 3), merging the voxels that pieces share.
    """
    import open3d as o3d

    total = sample_count(area, options)
    if not in_pieces(area, options):
        o3d.utility.random.seed(seed)
        return np.asarray(mesh.sample_points_uniformly(number_of_points=total).points)
    store = TileStore(options.voxel, options.tile_size)
    for piece in _sample_pieces(mesh, options, seed):
        store.add(piece)
    return store


def in_pieces(area: float, options: MeshEvalOptions) -> bool:
    """Whether a mesh of `area` m² is sampled in pieces (and then scored in tiles)."""
    return options.sample_points is None and sample_count(area, options) > options.max_points


def _sample_pieces(mesh: open3d.geometry.TriangleMesh, options: MeshEvalOptions, seed: int) -> Iterator[np.ndarray]:
    """The pieces of `_sample_mesh`, each sampled and down-sampled to the protocol's voxel."""
    import open3d as o3d

    vertices = np.asarray(mesh.vertices)
    triangles = np.asarray(mesh.triangles)
    corners = vertices[triangles]  # (T, 3, 3)
    tri_area = 0.5 * np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1)
    cell = np.floor(corners.mean(axis=1) / 10.0).astype(np.int64)
    order = np.lexsort((cell[:, 2], cell[:, 1], cell[:, 0]))
    piece_area = options.max_points / options.sample_density
    before = np.cumsum(tri_area[order]) - tri_area[order]  # area ahead of each triangle in the order
    piece = (before // piece_area).astype(np.int64)
    bounds = np.flatnonzero(np.diff(piece)) + 1
    for k, idx in enumerate(np.split(order, bounds)):
        count = int(math.ceil(float(tri_area[idx].sum()) * options.sample_density))
        if count == 0:
            continue
        sub = o3d.geometry.TriangleMesh(mesh.vertices, o3d.utility.Vector3iVector(triangles[idx]))
        o3d.utility.random.seed(seed + 7919 * (k + 1))
        yield downsample(np.asarray(sub.sample_points_uniformly(number_of_points=count).points), options.voxel)


def downsample(points: np.ndarray, voxel: float) -> np.ndarray:
    """The mean point of each occupied `voxel` (step 3), through the project's batched
    `geometry.voxel_downsample` rather than Open3D's `voxel_down_sample`: the same reduction, but Open3D's
    hash map took 58.8 s for 10 M points of a plane (5.3 s for 2 M) and this 1.6 s. Voxels are counted from
    the origin, so pieces of one mesh share a grid."""
    import torch

    from nfslam.geometry import voxel_downsample
    from nfslam.geometry.voxel import COORD_LIMIT

    if voxel <= 0 or len(points) == 0:
        return points
    if np.abs(points).max() / voxel > COORD_LIMIT:
        raise InputError(None, f"points lie farther than {COORD_LIMIT} voxels of {voxel} m from the origin")
    return voxel_downsample(torch.from_numpy(np.ascontiguousarray(points, dtype=np.float64)), voxel).numpy()


def load_geometry(path: Path, options: MeshEvalOptions, seed_offset: int = 0) -> Geometry:
    """Read a mesh (sampled uniformly) or a point cloud; InputError for anything Open3D cannot use.

    The sampler is seeded with `options.seed + seed_offset`: predictions use offset 1, so that two copies
    of one mesh are sampled independently (as two different meshes would be), not point for point alike.
    """
    import open3d as o3d

    path = Path(path)
    _check_file(path)
    with _quiet_native_output():
        mesh = o3d.io.read_triangle_mesh(str(path))
    if len(mesh.triangles) > 0:
        area = float(mesh.get_surface_area())
        if not np.isfinite(np.asarray(mesh.vertices)).all():
            raise InputError(path, "mesh has NaN or infinite vertices")
        if area <= 0:
            raise InputError(path, "mesh has zero surface area")
        points = _sample_mesh(mesh, area, options, options.seed + seed_offset)
        if isinstance(points, TileStore):
            return Geometry(path, "mesh", np.empty((0, 3)), len(mesh.vertices), len(mesh.triangles), area, points)
        return Geometry(path, "mesh", points, len(mesh.vertices), len(mesh.triangles), area)
    with _quiet_native_output():
        pcd = o3d.io.read_point_cloud(str(path))
    points = np.asarray(pcd.points)
    if len(points) == 0:
        raise InputError(path, "holds no points or triangles (not a readable PLY/PCD/XYZ mesh or point cloud)")
    finite = np.isfinite(points).all(axis=1)
    if not finite.all():
        raise InputError(path, f"holds {int((~finite).sum())} NaN or infinite points")
    return Geometry(path, "cloud", points, len(points), 0)


def _cloud(points: np.ndarray) -> open3d.geometry.PointCloud:
    import open3d as o3d

    return o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, dtype=np.float64)))


def evaluate_points(
    pred: np.ndarray, gt: Geometry, options: MeshEvalOptions | None = None
) -> tuple[dict[str, Any], np.ndarray, np.ndarray]:
    """Steps 2–7 on the predicted points and the ground truth, all in memory: (figures, per-point d_pred,
    the evaluated predicted points)."""
    o = options or MeshEvalOptions()
    lo, hi, gt_pcd = gt.evaluated(o.voxel)
    pred = np.asarray(pred, dtype=np.float64)
    n_before = len(pred)
    if o.crop:  # inclusive on both sides, as Open3D's AxisAlignedBoundingBox crop
        pred = pred[np.all((pred >= lo - o.crop_margin) & (pred <= hi + o.crop_margin), axis=1)]
    cropped = n_before - len(pred)
    pred_pcd = _cloud(downsample(pred, o.voxel))
    if len(pred_pcd.points) == 0:
        return {"empty": True, "cropped": cropped}, np.empty(0), np.empty((0, 3))

    d_pred = np.asarray(pred_pcd.compute_point_cloud_distance(gt_pcd), dtype=np.float64)
    d_gt = np.asarray(gt_pcd.compute_point_cloud_distance(pred_pcd), dtype=np.float64)
    sums = Distances(o.acc_trunc, o.comp_trunc, o.threshold)
    sums.add(d_pred, d_gt)
    return {**sums.figures(), "cropped": int(cropped)}, d_pred, np.asarray(pred_pcd.points)


def evaluate_tiled(
    g_pred: Geometry, g_gt: Geometry, options: MeshEvalOptions, keep_errors: bool = True
) -> tuple[dict[str, Any], np.ndarray, np.ndarray]:
    """Steps 2–7 tile by tile (`mesh_tiles`), for maps too large to score at once: the same figures, memory
    bounded by a tile. The per-point distances and points come back memory-mapped from disk (empty
    without `keep_errors`); distances beyond max(acc_trunc, comp_trunc) are only known to be larger."""
    o = options
    margin = max(o.acc_trunc, o.comp_trunc)
    gt = g_gt.deduped_tiles(o, margin)
    lo, hi = g_gt.bounds()
    crop = (lo - o.crop_margin, hi + o.crop_margin) if o.crop else None
    pred = g_pred.raw_tiles(o).deduped(margin, crop, consume=True)  # a prediction in tiles is scored once
    if pred.count == 0:
        return {"empty": True, "cropped": pred.cropped}, np.empty(0), np.empty((0, 3))
    sums = Distances(o.acc_trunc, o.comp_trunc, o.threshold)
    errors = pred.root / "errors.f32"  # x, y, z, distance per point
    with open(errors, "wb") if keep_errors else contextlib.nullcontext() as f:
        for points, d_pred in score_tiles(pred, gt, sums):
            if f is not None:
                f.write(np.column_stack((points, d_pred)).astype(np.float32).tobytes())
    tiles = f"{len(pred.keys | gt.keys)} tiles of {gt.tile:g} m"
    figures = {**sums.figures(), "cropped": int(pred.cropped), "tiles": tiles}
    if not keep_errors:
        return figures, np.empty(0), np.empty((0, 3))
    # Mapped, the file outlives the store's folder (removed with `pred`) until the result is dropped
    table = np.memmap(errors, dtype=np.float32, mode="r").reshape(-1, 4)
    return figures, table[:, 3], table[:, :3]


def evaluate_geometries(
    g_pred: Geometry, g_gt: Geometry, options: MeshEvalOptions | None = None, keep_errors: bool = True
) -> MeshResult:
    """The protocol on two loaded geometries (load the ground truth once to compare several predictions).
    A tiled comparison consumes `g_pred`'s tiles (a second one raises); without `keep_errors` it drops the
    per-point errors (`save_errors` needs them), which for a whole sequence are gigabytes on disk."""
    o = options or MeshEvalOptions()
    in_tiles = g_pred.tiles is not None or g_gt.tiles is not None
    if in_tiles or max(g_pred.count, g_gt.count) > o.max_points:
        figures, d_pred, xyz = evaluate_tiled(g_pred, g_gt, o, keep_errors)
    else:
        figures, d_pred, xyz = evaluate_points(g_pred.points, g_gt, o)
    tiles = figures.pop("tiles", None)
    if figures.get("empty"):
        raise InputError(
            g_pred.path,
            f"no point of the prediction lies inside the ground truth's bounding box ({g_gt.path}); "
            "are both in the same frame?",
        )
    notes = []
    for g in (g_pred, g_gt):
        if g.kind == "mesh" and g.area is not None and in_pieces(g.area, o):
            wanted = sample_count(g.area, o)
            pieces = math.ceil(wanted / o.max_points)
            notes.append(f"{g.path.name}: {wanted:,} points sampled in about {pieces} pieces of ≤ {o.max_points:,}")
    if tiles is not None:
        notes.append(f"scored in {tiles} (maps of more than {o.max_points:,} points)")
    if figures["accuracy"] != figures["accuracy"]:
        notes.append(f"every predicted point is farther than {o.acc_trunc} m from the ground truth")
    return MeshResult(
        pred=g_pred.path, gt=g_gt.path, pred_kind=g_pred.kind, gt_kind=g_gt.kind, options=o,
        d_pred=d_pred, pred_xyz=xyz, notes=notes, **figures,
    )  # fmt: skip


def evaluate_mesh(pred: Path, gt: Path, options: MeshEvalOptions | None = None) -> MeshResult:
    """Accuracy, completeness, Chamfer-L1/L2, precision/recall/F-score of `pred` against `gt` (files)."""
    o = options or MeshEvalOptions()
    o.check()
    g_gt = load_geometry(Path(gt), o)
    g_pred = load_geometry(Path(pred), o, seed_offset=1)
    return evaluate_geometries(g_pred, g_gt, o)


def save_errors(result: MeshResult, path: Path) -> Path:
    """The evaluated predicted points coloured by their distance to the ground truth (0 → acc_trunc on the
    'jet' map; ignored outliers saturate), with the distance itself as a float `error` property."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import open3d as o3d
    from matplotlib import colormaps

    path = Path(path)
    if path.suffix.lower() != ".ply":
        raise InputError(path, "--save-errors writes a PLY file: give a name ending in .ply")
    if not path.parent.is_dir():
        raise InputError(path.parent, "folder for --save-errors does not exist")
    scaled = np.clip(result.d_pred / result.options.acc_trunc, 0.0, 1.0)
    colors = (colormaps["jet"](scaled)[:, :3] * 255).round().astype(np.uint8)
    pcd = o3d.t.geometry.PointCloud(o3d.core.Tensor(result.pred_xyz.astype(np.float32)))
    pcd.point["colors"] = o3d.core.Tensor(colors)
    pcd.point["error"] = o3d.core.Tensor(result.d_pred.astype(np.float32)[:, None])
    with atomic_path(path) as tmp:
        if not o3d.t.io.write_point_cloud(str(tmp), pcd):
            raise InputError(path, "Open3D could not write the file")
    return path
