"""Where a mesh misses the observed ground truth of a simulated sequence: by class, by range, by height.

    python eval/mesh_misses.py RUN_DIR --root SIM_ROOT [--threshold 0.1]

Takes the simulator's `gt_observed.ply` points (the sampled ground truth inside the 0.5 m voxels LiDAR
points hit), their classes from `gt_cloud.label`, and measures each point's exact distance to the run's
`mesh.ply` (Open3D's ray-casting scene, no sampling of the mesh). A point farther than the threshold is a
miss (what lowers recall). Misses are broken down by class, by the distance to the nearest sensor
position of the sequence (how far away the surface was seen from, at best) and by height.

The exact distances also show what `nfslam eval-mesh` costs in recall on a large mesh: it samples the
mesh (at most 10 M points), so on a city block the samples are centimetres apart and a ground-truth
point's distance to the nearest sample exceeds its distance to the surface.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import open3d as o3d
from rich.console import Console
from rich.table import Table

from nfslam.datasets import open_sequence
from nfslam.geometry.nearest import nearest_neighbours

NAMES = {10: "car", 40: "road", 48: "sidewalk", 50: "building", 70: "vegetation", 71: "trunk", 80: "pole"}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run", type=Path)
    parser.add_argument("--root", type=Path, required=True)
    parser.add_argument("--seq", default="00")
    parser.add_argument("--threshold", type=float, default=0.1)
    args = parser.parse_args(argv)
    seq_dir = args.root / "sequences" / args.seq
    cloud = np.asarray(o3d.io.read_point_cloud(str(seq_dir / "gt_cloud.ply")).points)
    labels = np.fromfile(seq_dir / "gt_cloud.label", dtype=np.uint32) & 0xFFFF
    observed = np.asarray(o3d.io.read_point_cloud(str(seq_dir / "gt_observed.ply")).points)
    idx, d = nearest_neighbours(cloud, observed)  # gt_observed is a subset of gt_cloud: recover the classes
    points, labels = observed[d < 1e-4], labels[idx[d < 1e-4]]
    mesh = o3d.io.read_triangle_mesh(str(args.run / "mesh.ply"))
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
    dist = scene.compute_distance(o3d.core.Tensor(points.astype(np.float32))).numpy()
    positions = np.asarray(open_sequence("kitti", args.root, args.seq).gt_poses)[:, :3, 3]
    _, seen_from = nearest_neighbours(positions, points)
    miss = dist > args.threshold
    total = max(int(miss.sum()), 1)

    console = Console()
    console.print(
        f"{len(points):,} observed ground-truth points; exact recall@{args.threshold} m "
        f"{100 * (1 - miss.mean()):.1f} %, mean distance {100 * np.minimum(dist, 2.0).mean():.2f} cm",
        highlight=False,
    )
    table = Table(title=f"misses (> {args.threshold} m from {args.run.name}/mesh.ply)")
    for col in ("group", "points", "recall %", "share of misses %"):
        table.add_column(col, justify="right")

    def row(name: str, mask: np.ndarray) -> None:
        if mask.any():
            recall = 100 * (1 - miss[mask].mean())
            share = 100 * (miss & mask).sum() / total
            table.add_row(name, f"{int(mask.sum()):,}", f"{recall:.1f}", f"{share:.1f}")

    for c in np.unique(labels):
        row(NAMES.get(int(c), str(int(c))), labels == c)
    for lo, hi in ((0, 5), (5, 10), (10, 20), (20, 40), (40, 1000)):
        row(f"seen from {lo}-{hi} m", (seen_from >= lo) & (seen_from < hi))
    z = points[:, 2]
    for lo, hi in ((-100, -1.2), (-1.2, 1.0), (1.0, 5.0), (5.0, 100)):
        row(f"height {lo}..{hi} m", (z >= lo) & (z < hi))
    console.print(table)


if __name__ == "__main__":
    main()
