"""Benchmark: `nfslam eval-mesh` on a 1-million-point prediction against a 1-million-point ground truth.

Prints a table of wall time per stage (load + sample, crop + down-sample + nearest neighbours, total).
Run on a quiet machine:  .venv/bin/python eval/bench_mesh_eval.py [--points 1000000]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import open3d as o3d
from rich.console import Console
from rich.table import Table

from nfslam.evaluation.mesh_metrics import MeshEvalOptions, evaluate_geometries, load_geometry


def street_mesh(size: float = 60.0, cells: int = 400) -> o3d.geometry.TriangleMesh:
    """A wavy ground sheet with a row of boxes on it: a scene with the extent of a MaiCity street."""
    xs = np.linspace(-size / 2, size / 2, cells)
    X, Y = np.meshgrid(xs, xs, indexing="ij")
    Z = 0.3 * np.sin(X / 7.0) * np.cos(Y / 5.0)
    vertices = np.stack((X, Y, Z), axis=-1).reshape(-1, 3)
    i = np.arange(cells - 1)
    a = (i[:, None] * cells + i[None, :]).reshape(-1)
    tris = np.concatenate((np.stack((a, a + cells, a + 1), 1), np.stack((a + 1, a + cells, a + cells + 1), 1)))
    ground = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(vertices), o3d.utility.Vector3iVector(tris))
    for k in range(6):
        box = o3d.geometry.TriangleMesh.create_box(6.0, 6.0, 4.0 + k).translate((-27.0 + 9.0 * k, 12.0, 0.0))
        ground += box.subdivide_midpoint(3)
    return ground


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--points", type=int, default=1_000_000, help="points on each side")
    args = parser.parse_args()
    n = args.points
    with tempfile.TemporaryDirectory() as tmp:
        gt_mesh = street_mesh()
        gt_cloud = gt_mesh.sample_points_uniformly(number_of_points=n)
        pred = street_mesh().translate((0.0, 0.0, 0.03))  # a prediction 3 cm off the truth
        gt_path, pred_path = Path(tmp) / "gt.ply", Path(tmp) / "pred.ply"
        o3d.io.write_point_cloud(str(gt_path), gt_cloud)
        o3d.io.write_triangle_mesh(str(pred_path), pred)

        options = MeshEvalOptions(sample_points=n)
        t0 = time.perf_counter()
        g_gt = load_geometry(gt_path, options)
        g_pred = load_geometry(pred_path, options, seed_offset=1)
        t1 = time.perf_counter()
        result = evaluate_geometries(g_pred, g_gt, options)
        t2 = time.perf_counter()

    table = Table(title=f"eval-mesh, {n:,} predicted (mesh-sampled) vs {n:,} ground-truth points")
    for column in ("stage", "seconds"):
        table.add_column(column, justify="right" if column == "seconds" else "left")
    table.add_row("read PLYs + sample the mesh", f"{t1 - t0:.2f}")
    table.add_row("crop + 2 cm down-sampling + NN both ways", f"{t2 - t1:.2f}")
    table.add_row("total", f"{t2 - t0:.2f}")
    table.add_row("accuracy / completeness (cm)", f"{result.accuracy * 100:.2f} / {result.completeness * 100:.2f}")
    table.add_row("points after down-sampling (pred / gt)", f"{result.pred_points:,} / {result.gt_points:,}")
    Console().print(table)


if __name__ == "__main__":
    main()
