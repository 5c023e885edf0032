"""Where a mesh misses the observed ground truth of a simulated sequence: by class, by range, by height.

    python eval/mesh_misses.py RUN_DIR --root SIM_ROOT [--threshold 0.1] [--out eval/results/mesh_misses.json]

Takes the simulator's `gt_observed.ply` points (the sampled ground truth inside the 0.5 m voxels LiDAR
points hit), their classes from `gt_cloud.label`, and measures each point's exact distance to the run's
`mesh.ply` (Open3D's ray-casting scene, no sampling of the mesh). A point farther than the threshold is a
miss (what lowers recall). Misses are broken down by class, by the distance to the nearest sensor
position of the sequence (how far away the surface was seen from, at best) and by height.

The exact distances also show what `nfslam eval-mesh` costs in recall on a large mesh: it samples the
mesh (at most 10 M points), so on a city block the samples are centimetres apart and a ground-truth
point's distance to the nearest sample exceeds its distance to the surface.

The figures go to `--out` (commit, date, machine, command, the run and how the data was simulated beside
them; rendered into docs/benchmarks.md).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import open3d as o3d
import yaml
from provenance import ROOT, dataset, dataset_text, header, markdown_table, section, write_json
from rich.console import Console
from rich.table import Table

from nfslam.datasets import open_sequence
from nfslam.geometry.nearest import nearest_neighbours

NAMES = {10: "car", 40: "road", 48: "sidewalk", 50: "building", 70: "vegetation", 71: "trunk", 80: "pole"}


COLUMNS = ("group", "points", "recall %", "share of misses %")


def groups(points: np.ndarray, labels: np.ndarray, seen_from: np.ndarray) -> list[tuple[str, np.ndarray]]:
    """The breakdown: (name, mask) by class, by the distance to the nearest sensor position, by height."""
    out = [(NAMES.get(int(c), str(int(c))), labels == c) for c in np.unique(labels)]
    for lo, hi in ((0, 5), (5, 10), (10, 20), (20, 40), (40, 1000)):
        out.append((f"seen from {lo}-{hi} m", (seen_from >= lo) & (seen_from < hi)))
    z = points[:, 2]
    for lo, hi in ((-100, -1.2), (-1.2, 1.0), (1.0, 5.0), (5.0, 100)):
        out.append((f"height {lo}..{hi} m", (z >= lo) & (z < hi)))
    return out


def rows(doc: dict) -> list[list[str]]:
    return [[r["group"], f"{r['points']:,}", f"{r['recall']:.1f}", f"{r['share_of_misses']:.1f}"] for r in doc["rows"]]


def summary(doc: dict) -> str:
    return (
        f"{doc['points']:,} observed ground-truth points; exact recall@{doc['threshold_m']} m "
        f"{doc['recall']:.1f} %, mean distance {doc['mean_distance_cm']:.2f} cm"
    )


def run_info(run: Path) -> dict:
    """The run directory as a results file names it: its name, and method, tag, frames, status from run.yaml."""
    meta = (yaml.safe_load((run / "run.yaml").read_text()) if (run / "run.yaml").is_file() else None) or {}
    return {"name": run.name, **{k: meta[k] for k in ("method", "tag", "frames", "status") if k in meta}}


def markdown(doc: dict) -> str:
    """docs/benchmarks.md's section: provenance, recall, and the misses by class, range and height."""
    about = (
        "Exact distance (Open3D ray-casting scene, no sampling of the mesh) from each observed ground-truth point "
        f"(`gt_observed.ply`) to the run's `mesh.ply`; a point farther than {doc['threshold_m']} m is a miss. "
        "Share of misses: the group's part of all misses."
    )
    run = doc["run"]
    details = [
        f"- data: {dataset_text(doc['data'])}, sequence {doc['seq']}",
        f"- run: `{run['name']}`" + (", frames {}:{}".format(*run["frames"]) if "frames" in run else ""),
    ]
    body = [summary(doc) + ".", "", *markdown_table(COLUMNS, rows(doc))]
    return section("Where a mesh misses the observed ground truth", about, doc, details, body)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run", type=Path)
    parser.add_argument("--root", type=Path, required=True)
    parser.add_argument("--seq", default="00")
    parser.add_argument("--threshold", type=float, default=0.1)
    parser.add_argument("--out", type=Path, default=ROOT / "eval" / "results" / "mesh_misses.json")
    args = parser.parse_args(argv)
    doc = {**header("mesh_misses"), "data": dataset(args.root), "seq": args.seq, "run": run_info(args.run)}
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
    doc.update({
        "threshold_m": args.threshold, "points": len(points), "recall": float(100 * (1 - miss.mean())),
        "mean_distance_cm": float(100 * np.minimum(dist, 2.0).mean()),
        "rows": [
            {"group": name, "points": int(mask.sum()), "recall": float(100 * (1 - miss[mask].mean())),
             "share_of_misses": float(100 * (miss & mask).sum() / total)}
            for name, mask in groups(points, labels, seen_from) if mask.any()
        ],
    })  # fmt: skip

    console = Console()
    console.print(summary(doc), highlight=False)
    table = Table(title=f"misses (> {args.threshold} m from {args.run.name}/mesh.ply)")
    for col in COLUMNS:
        table.add_column(col, justify="right")
    for row in rows(doc):
        table.add_row(*row)
    console.print(table)
    write_json(args.out, doc)
    console.print(f"wrote {args.out}", highlight=False)


if __name__ == "__main__":
    main()
