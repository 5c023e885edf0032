"""Scoring maps too large to hold at once: the mesh protocol's points binned into cubic tiles on disk.

Why: the ground truth of a whole simulated sequence at the protocol's 2 cm is over 10⁸ points (07, 694 m:
132 M; the prediction 94 M). One down-sampling and one KD-tree over all of them took 19 GB of memory for
07, and 00 (3.7 km) would not fit in 24 GiB. Every step of the protocol is local, though: a voxel's mean
needs only that voxel's points, and every figure needs a distance only up to `max(acc_trunc, comp_trunc)`
(completeness clamps longer ones, accuracy ignores them and the precisions count them as misses whatever
their value). So each tile is scored with its own points plus a *halo*, the neighbours' points within that
margin of it, and the figures are those of the whole map, with memory bounded by a tile.

A voxel belongs to exactly one tile, so down-sampling tile by tile is the down-sampling of the whole. The
points as sampled are kept on disk in float64, because which voxel a point falls in must not change on the
way (surfaces of synthetic maps lie exactly on voxel faces); the down-sampled points, which only distances
are taken of, as float32 offsets from their tile's corner (≤ 4 µm of rounding in a 50 m tile).
"""

from __future__ import annotations

import itertools
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

TILE_SIZE = 50.0  # m; a street block: a few million points at 2 cm, against a 2 m halo (8 % of its volume)
NEIGHBOURS = np.array([d for d in itertools.product((-1, 0, 1), repeat=3) if d != (0, 0, 0)], dtype=np.int64)
Key = tuple[int, int, int]
_OFFSET, _MASK = 1 << 20, (1 << 21) - 1  # tile keys packed 21 bits per axis for one 1-D np.unique


class TileStore:
    """Points in cubic tiles of about `tile` m, aligned to the `voxel` grid, in a temporary folder that
    goes with the object. Each tile has its own points ("core") and, once `deduped`, its "halo"; `exact`
    stores keep float64 coordinates, the others float32 offsets."""

    def __init__(self, voxel: float, tile: float = TILE_SIZE, exact: bool = True) -> None:
        self.voxel = voxel
        self.dtype = np.float64 if exact else np.float32
        self.per_tile = max(1, round(tile / voxel)) if voxel > 0 else 0  # voxels along a tile's edge
        self.tile = self.per_tile * voxel if voxel > 0 else tile
        self._folder = tempfile.TemporaryDirectory(prefix="nfslam-tiles-")
        self.root = Path(self._folder.name)
        self.count = 0
        self.lo = np.full(3, np.inf)
        self.hi = np.full(3, -np.inf)
        self.keys: set[Key] = set()
        self.cropped = 0  # points `deduped` left outside its crop box
        self.consumed = False  # `deduped(consume=True)` deleted the points (count and box stay)

    def tile_keys(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) int64 tile of each point: the tile of its voxel, so that no voxel is split."""
        if self.voxel > 0:
            return np.floor_divide(np.floor(points / self.voxel).astype(np.int64), self.per_tile)
        return np.floor(points / self.tile).astype(np.int64)

    def add(self, points: np.ndarray, key: Key | None = None) -> None:
        """Append (N, 3) float64 points, each to its own tile's core, or all to tile `key`."""
        if len(points) == 0:
            return
        self.count += len(points)
        self.lo = np.minimum(self.lo, points.min(axis=0))
        self.hi = np.maximum(self.hi, points.max(axis=0))
        keys = self.tile_keys(points) if key is None else np.tile(np.asarray(key, dtype=np.int64), (len(points), 1))
        self._append(points, keys, "core")

    def _append(self, points: np.ndarray, keys: np.ndarray, part: str) -> None:
        """Each point to the `part` file of the tile in its row of `keys` (one write per tile)."""
        packed = (keys[:, 0] + _OFFSET) << 42 | (keys[:, 1] + _OFFSET) << 21 | (keys[:, 2] + _OFFSET)
        unique, inverse = np.unique(packed, return_inverse=True)
        order = np.argsort(inverse, kind="stable")
        bounds = np.cumsum(np.bincount(inverse, minlength=len(unique)))[:-1]
        for code, idx in zip(unique.tolist(), np.split(order, bounds), strict=True):
            k: Key = ((code >> 42) - _OFFSET, ((code >> 21) & _MASK) - _OFFSET, (code & _MASK) - _OFFSET)
            stored = points[idx] if self.dtype == np.float64 else (points[idx] - self.origin(k)).astype(self.dtype)
            with open(self._path(k, part), "ab") as f:
                f.write(stored.tobytes())
            if part == "core":
                self.keys.add(k)

    def origin(self, key: Key) -> np.ndarray:
        return np.asarray(key, dtype=np.float64) * self.tile

    def _path(self, key: Key, part: str) -> Path:
        return self.root / f"{part}_{key[0]}_{key[1]}_{key[2]}.f32"

    def read(self, key: Key, part: str = "core", consume: bool = False) -> np.ndarray:
        """(N, 3) float64 points of one tile's core or halo (empty where it has none); `consume` deletes
        the file once read."""
        path = self._path(key, part)
        if not path.is_file():
            return np.empty((0, 3))
        points = np.fromfile(path, dtype=self.dtype).reshape(-1, 3)
        if self.dtype != np.float64:
            points = points.astype(np.float64) + self.origin(key)
        if consume:
            path.unlink()
        return points

    def deduped(
        self, margin: float, crop: tuple[np.ndarray, np.ndarray] | None = None, consume: bool = False
    ) -> TileStore:
        """A new store: each tile's points cropped to the box `crop` (inclusive), reduced to the mean point
        per voxel, and copied into the halo of every neighbour they lie within `margin` of. `consume`
        deletes each tile of this store once read, so that the disk holds about one copy of the points."""
        from nfslam.evaluation.mesh_metrics import downsample

        if margin > self.tile:
            raise ValueError(f"a halo of {margin} m reaches beyond the neighbours of {self.tile} m tiles")
        if self.consumed:
            raise RuntimeError("these tiles were consumed by an earlier down-sampling")
        self.consumed = consume
        out = TileStore(self.voxel, self.tile, exact=False)
        for key in sorted(self.keys):
            points = self.read(key, consume=consume)
            if crop is not None:
                inside = np.all((points >= crop[0]) & (points <= crop[1]), axis=1)
                out.cropped += int((~inside).sum())
                points = points[inside]
            points = downsample(points, self.voxel)
            if len(points) == 0:
                continue
            out.add(points, key)  # a voxel's mean on its face may round into the neighbour tile: kept here
            out._add_halo(key, points, margin)
        return out

    def _add_halo(self, key: Key, points: np.ndarray, margin: float) -> None:
        """The points of tile `key` within `margin` of a face, into each neighbour's halo they reach."""
        lo = self.origin(key)
        near = np.any((points - lo < margin) | (lo + self.tile - points < margin), axis=1)
        shell = points[near]
        if len(shell) == 0:
            return
        for step in NEIGHBOURS:
            n_lo = lo + step * self.tile - margin
            inside = np.all((shell >= n_lo) & (shell <= n_lo + self.tile + 2 * margin), axis=1)
            if inside.any():
                n_key = tuple(int(v) for v in np.asarray(key) + step)
                self._append(shell[inside], np.tile(np.asarray(n_key), (int(inside.sum()), 1)), "halo")


@dataclass
class Distances:
    """Sums over nearest-neighbour distances, tile by tile: everything the protocol's figures need."""

    acc_trunc: float
    comp_trunc: float
    threshold: float
    pred: int = 0
    inliers: int = 0
    acc_sum: float = 0.0
    acc_sq: float = 0.0
    acc_hits: int = 0  # inliers closer than the threshold
    pred_hits: int = 0  # any predicted point closer than the threshold
    gt: int = 0
    comp_sum: float = 0.0
    comp_sq: float = 0.0
    gt_hits: int = 0

    def add(self, d_pred: np.ndarray, d_gt: np.ndarray) -> None:
        inlier = d_pred <= self.acc_trunc
        d_acc = d_pred[inlier]
        d_comp = np.minimum(d_gt, self.comp_trunc)
        self.pred += len(d_pred)
        self.inliers += len(d_acc)
        self.acc_sum += float(d_acc.sum())
        self.acc_sq += float((d_acc**2).sum())
        self.acc_hits += int((d_acc < self.threshold).sum())
        self.pred_hits += int((d_pred < self.threshold).sum())
        self.gt += len(d_gt)
        self.comp_sum += float(d_comp.sum())
        self.comp_sq += float((d_comp**2).sum())
        self.gt_hits += int((d_gt < self.threshold).sum())

    def figures(self) -> dict:
        """Accuracy, completeness, Chamfer-L1/L2, precision, recall, F-score as `mesh_metrics` defines them."""
        nan = float("nan")
        accuracy = self.acc_sum / self.inliers if self.inliers else nan
        completeness = self.comp_sum / self.gt if self.gt else nan
        precision = 100.0 * self.acc_hits / self.inliers if self.inliers else 0.0
        recall = 100.0 * self.gt_hits / self.gt if self.gt else 0.0
        fscore = 0.0 if precision + recall == 0 else 2.0 * precision * recall / (precision + recall)
        l2 = 0.5 * (self.acc_sq / self.inliers + self.comp_sq / max(self.gt, 1)) if self.inliers else nan
        return {
            "accuracy": accuracy,
            "completeness": completeness,
            "chamfer_l1": 0.5 * (accuracy + completeness),
            "chamfer_l2": float(np.sqrt(l2)),
            "precision": precision,
            "recall": recall,
            "fscore": float(fscore),
            "precision_all": 100.0 * self.pred_hits / self.pred if self.pred else 0.0,
            "ignored": self.pred - self.inliers,
            "ignored_percent": 100.0 * (self.pred - self.inliers) / self.pred if self.pred else 0.0,
            "pred_points": self.pred,
            "gt_points": self.gt,
        }


def nearest_distances(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Distance of each source point to its nearest target point (Open3D's KD-tree); inf without targets."""
    import open3d as o3d

    if len(target) == 0:
        return np.full(len(source), np.inf)
    if len(source) == 0:
        return np.empty(0)
    vec = o3d.utility.Vector3dVector
    src, dst = o3d.geometry.PointCloud(vec(source)), o3d.geometry.PointCloud(vec(target))
    return np.asarray(src.compute_point_cloud_distance(dst), dtype=np.float64)


def score_tiles(pred: TileStore, gt: TileStore, sums: Distances) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """Tile by tile (both stores `deduped` with the same margin): distances into `sums`; yields each
    tile's predicted points and their distances to the ground truth (exact up to the halo's margin,
    larger beyond it). The prediction's tiles are consumed: each is read once."""
    for key in sorted(pred.keys | gt.keys):
        p_core, g_core = pred.read(key, consume=True), gt.read(key)
        d_pred = nearest_distances(p_core, np.concatenate((g_core, gt.read(key, "halo"))))
        d_gt = nearest_distances(g_core, np.concatenate((p_core, pred.read(key, "halo", consume=True))))
        sums.add(d_pred, d_gt)
        yield p_core, d_pred
