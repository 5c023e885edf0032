"""Benchmark: `nfslam eval-mesh` on a 1-million-point prediction against a 1-million-point ground truth, and
on whole maps given as files.

Prints a table of wall time per stage (load + sample, crop + down-sample + nearest neighbours, total) and
writes the figures to `--out` (commit, date, machine, command beside them; rendered into docs/benchmarks.md).
With `--pred FILE --gt FILE --label NAME` it scores that pair instead (a whole sequence's map: tens of
millions of points, scored in tiles) and records its wall time, the process's peak resident memory and the
figures under `maps` in the same file, beside the synthetic street's entry.
Run on a quiet machine:  .venv/bin/python eval/bench_mesh_eval.py [--points 1000000] [--out eval/results/mesh_eval.json]
                         .venv/bin/python eval/bench_mesh_eval.py --pred RUN/mesh.ply --gt SEQ/gt_mesh.ply --label 07
"""

from __future__ import annotations

import argparse
import json
import resource
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import open3d as o3d
from provenance import ROOT, command, git_info, header, markdown_table, section, write_json
from rich.console import Console
from rich.table import Table

from nfslam.evaluation.mesh_metrics import MeshEvalOptions, evaluate_geometries, evaluate_mesh, load_geometry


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


COLUMNS = ("stage", "seconds")


def title(doc: dict) -> str:
    return f"eval-mesh, {doc['points']:,} predicted (mesh-sampled) vs {doc['points']:,} ground-truth points"


def rows(doc: dict) -> list[list[str]]:
    t = doc["seconds"]
    return [
        ["read PLYs + sample the mesh", f"{t['load_and_sample']:.2f}"],
        ["crop + 2 cm down-sampling + NN both ways", f"{t['crop_downsample_nn']:.2f}"],
        ["total", f"{t['total']:.2f}"],
        ["accuracy / completeness (cm)", f"{doc['accuracy_m'] * 100:.2f} / {doc['completeness_m'] * 100:.2f}"],
        ["points after down-sampling (pred / gt)", f"{doc['pred_points']:,} / {doc['gt_points']:,}"],
    ]


MAP_COLUMNS = ("map", "points (pred / gt)", "scored in", "wall s", "peak RSS MiB", "C-L1 cm", "F %", "command")


def map_rows(doc: dict) -> list[list[str]]:
    """One row per whole map scored from files (`--pred/--gt`)."""
    return [
        [
            label,
            f"{m['pred_points']:,} / {m['gt_points']:,}",
            m["tiles"] or "memory",
            f"{m['seconds']:.0f}",
            f"{m['peak_rss_mib']:.0f}",
            f"{m['chamfer_l1_m'] * 100:.2f}",
            f"{m['fscore']:.2f}",
            f"`{m['command']}`",
        ]  # fmt: skip
        for label, m in doc.get("maps", {}).items()
    ]


def markdown(doc: dict) -> str:
    """docs/benchmarks.md's section: provenance, the seconds per stage, and the whole maps."""
    about = (
        "`nfslam eval-mesh`'s code on a synthetic street (a wavy ground sheet with a row of boxes, 60 m across) "
        "against the same street 3 cm higher, sampled to the same number of points on both sides."
    )
    body = [f"{title(doc)}:", "", *markdown_table(COLUMNS, rows(doc))]
    if doc.get("maps"):
        body += [
            "", "Whole maps, scored tile by tile from their files (each row's own command and commit; the peak is "
            "the benchmark process's, which did only this; a whole simulated sequence's pair of meshes comes from "
            "`python eval/bench_sequences.py --seqs 07 --mesh-only --mesh-full`):", "",
            *markdown_table(MAP_COLUMNS, map_rows(doc)),
        ]  # fmt: skip
    return section("eval-mesh speed", about, doc, [], body)


def score_files(pred: Path, gt: Path) -> dict:
    """eval-mesh's protocol on one pair of files, with its wall time and this process's peak memory."""
    t0 = time.perf_counter()
    result = evaluate_mesh(pred, gt, MeshEvalOptions())
    tiles = next((n.split("scored in ")[1].split(" (")[0] for n in result.notes if "scored in" in n), None)
    return {
        "pred_file": str(pred), "gt_file": str(gt), "seconds": time.perf_counter() - t0,
        "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, "tiles": tiles,
        "pred_points": int(result.pred_points), "gt_points": int(result.gt_points),
        "chamfer_l1_m": float(result.chamfer_l1), "fscore": float(result.fscore),
        "git": git_info(), "date": datetime.now(timezone.utc).isoformat(timespec="seconds"), "command": command(),
    }  # fmt: skip


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--points", type=int, default=1_000_000, help="points on each side")
    parser.add_argument("--out", type=Path, default=ROOT / "eval" / "results" / "mesh_eval.json")
    parser.add_argument("--pred", type=Path, help="score this prediction (mesh or cloud) instead ...")
    parser.add_argument("--gt", type=Path, help="... against this ground truth")
    parser.add_argument("--label", help="the pair's name in the results file")
    args = parser.parse_args(argv)
    old = json.loads(args.out.read_text()) if args.out.is_file() else {}
    if args.pred is not None:
        if args.gt is None or not args.label:
            parser.error("--pred needs --gt and --label")
        entry = score_files(args.pred, args.gt)
        old.setdefault("maps", {})[args.label] = entry
        Console().print(f"{args.label}: {entry}")
        write_json(args.out, old)
        return
    doc = header("mesh_eval")
    if old.get("maps"):
        doc["maps"] = old["maps"]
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
    doc.update({
        "points": n,
        "seconds": {"load_and_sample": t1 - t0, "crop_downsample_nn": t2 - t1, "total": t2 - t0},
        "accuracy_m": float(result.accuracy), "completeness_m": float(result.completeness),
        "pred_points": int(result.pred_points), "gt_points": int(result.gt_points),
    })  # fmt: skip

    table = Table(title=title(doc))
    for column in COLUMNS:
        table.add_column(column, justify="right" if column == "seconds" else "left")
    for row in rows(doc):
        table.add_row(*row)
    console = Console()
    console.print(table)
    write_json(args.out, doc)
    console.print(f"wrote {args.out}", highlight=False)


if __name__ == "__main__":
    main()
