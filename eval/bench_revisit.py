"""Benchmark: the mesh of a revisited street, before the revisit and after it (loop closure, followed mesh).

    python eval/bench_revisit.py [--preset kitti] [--radius 3] [--min-gap 60] [--margin 15]
                                 [--work /tmp/bench_revisit] [--out eval/results/revisit.json] [--render]

The simulated `town` drives its first street again at the end (frames 462-563 retrace frames 0-90). A map
that does not follow the loop closer's corrections holds that street twice, a few centimetres to decimetres
apart, which is what a user sees first in the mesh. This script finds the revisit from the ground truth
(frames within `--radius` m of a pose at least `--min-gap` frames older), the street as the box around the
revisited first-pass poses (`--margin` m on each side, 5 m below and 10 m above), and runs `nfslam run
--mesh` with the preset twice: on the frames before the revisit begins (the first pass's map) and on the
whole sequence (after the revisit). Each run's mesh is scored by eval-mesh's protocol, without alignment,
against the simulator's exact mesh of what *its* frames observed, cropped to the street. The run's
SE(3)-aligned ATE (loop-closed and odometry) is read from its own evaluation. Simulations and runs are
cached under `--work`. The figures go to `--out` with command, commit, date and machine.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
from bench_profile import simulated  # the profile's simulations, made the same way
from provenance import ROOT, dataset, dataset_text, header, markdown_table, nfslam_cmd, section, write_json
from rich.console import Console
from rich.table import Table

from nfslam.datasets import open_sequence
from nfslam.evaluation.ate import evaluate_pair, pair_from_run
from nfslam.evaluation.mesh_metrics import evaluate_mesh
from nfslam.results import Run

console = Console()


def revisit(positions: np.ndarray, radius: float, min_gap: int) -> tuple[np.ndarray, np.ndarray]:
    """(revisiting frames, the older frames they come back to): each frame within `radius` of a frame
    at least `min_gap` older, and the oldest such frame."""
    d = np.linalg.norm(positions[:, None, :2] - positions[None, :, :2], axis=2)
    older = np.arange(len(positions))[None, :] <= np.arange(len(positions))[:, None] - min_gap
    near = (d <= radius) & older
    frames = np.flatnonzero(near.any(axis=1))
    return frames, np.argmax(near[frames], axis=1)


def street_box(positions: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """The box around `positions` (K, 3), `margin` m on each horizontal side, 5 m below and 10 m above."""
    return positions.min(axis=0) - [margin, margin, 5.0], positions.max(axis=0) + [margin, margin, 10.0]


def cropped_gt(gt: Path, box: tuple[np.ndarray, np.ndarray], out: Path) -> Path:
    """The simulator's mesh `gt` cropped to `box`, written to `out`."""
    import open3d as o3d

    mesh = o3d.io.read_triangle_mesh(str(gt))
    o3d.io.write_triangle_mesh(str(out), mesh.crop(o3d.geometry.AxisAlignedBoundingBox(*box)))
    return out


def slam_run(root: Path, preset: str, out: Path) -> Path:
    """`nfslam run --mesh` on `root` with `preset` into `out` (a complete run is reused)."""
    run_dir = out / "sim-town-00-nfslam"
    if not (run_dir / "mesh.ply").is_file():
        cmd = nfslam_cmd("run", "--dataset", "kitti", "--root", root, "--seq", "00", "-c", preset, "--mesh")
        subprocess.run([*cmd, "-o", str(out), "--overwrite"], check=True, stdout=subprocess.DEVNULL)
    return run_dir


def score(root: Path, run_dir: Path, box: tuple[np.ndarray, np.ndarray]) -> dict:
    """The run's mesh on the street (eval-mesh's protocol, no alignment) and its ATE."""
    sequence = open_sequence("kitti", root, "00")
    gt = cropped_gt(Path(sequence.gt_map), box, run_dir / "gt_street.ply")
    mesh = evaluate_mesh(run_dir / "mesh.ply", gt)
    run = Run.load(run_dir)
    odometry = (run_dir / "poses_odometry_kitti.txt").is_file()
    return {
        "data": dataset(root),
        "frames": len(sequence),
        "acc_cm": mesh.accuracy * 100,
        "comp_cm": mesh.completeness * 100,
        "cl1_cm": mesh.chamfer_l1 * 100,
        "precision_percent": mesh.precision,
        "recall_percent": mesh.recall,
        "fscore_percent": mesh.fscore,
        "ate_m": evaluate_pair(pair_from_run(run)).ate["rmse"],
        "ate_odometry_m": evaluate_pair(pair_from_run(run, odometry=True)).ate["rmse"] if odometry else None,
    }


def rows(doc: dict) -> list[tuple[str, ...]]:
    out = []
    for name, label in (("first_pass", "before the revisit"), ("after", "after the revisit")):
        f = doc["passes"][name]
        odo = f"{f['ate_odometry_m']:.3f}" if f["ate_odometry_m"] is not None else "–"
        out.append(
            (f"{label} (frames 0:{f['frames']})", f"{f['acc_cm']:.2f}", f"{f['comp_cm']:.2f}", f"{f['cl1_cm']:.2f}",
             f"{f['fscore_percent']:.1f}", f"{f['ate_m']:.3f}", odo)
        )  # fmt: skip
    return out


COLUMNS = ("map", "Acc [cm]", "Comp [cm]", "C-L1 [cm]", "F [%]", "ATE [m]", "ATE odometry [m]")


def markdown(doc: dict) -> str:
    """docs/benchmarks.md's section."""
    about = (
        "The simulated town's first street, driven again at the end: the mesh of `nfslam run --mesh` on the "
        "frames before the revisit and on the whole sequence (loop closure, the mesh following its "
        "corrections), each scored without alignment against the exact mesh of what its own frames observed, "
        "cropped to the street."
    )
    box = doc["street"]
    details = [
        f"- preset: `{doc['preset']}`; data: {dataset_text(doc['passes']['after']['data'])}",
        f"- revisit: frames {box['revisit'][0]}–{box['revisit'][1]} come back to frames {box['visited'][0]}–"
        f"{box['visited'][1]}; street box {box['lo']} – {box['hi']} m",
    ]
    return section("Revisited street", about, doc, details, markdown_table(COLUMNS, rows(doc)))


def show(doc: dict) -> None:
    table = Table(title=f"the town's revisited street, {doc['preset']} preset")
    for c in COLUMNS:
        table.add_column(c, justify="left" if c == "map" else "right")
    for r in rows(doc):
        table.add_row(*r)
    console.print(table)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", default="kitti")
    parser.add_argument("--radius", type=float, default=3.0, help="m: a pose this near an older one revisits it")
    parser.add_argument("--min-gap", type=int, default=60, help="frames: how much older that pose must be")
    parser.add_argument("--margin", type=float, default=15.0, help="m on each side of the street's poses")
    parser.add_argument("--work", type=Path, default=Path("/tmp/bench_revisit"))
    parser.add_argument("--out", type=Path, default=ROOT / "eval" / "results" / "revisit.json")
    parser.add_argument("--render", action="store_true", help="print the results file's table only")
    args = parser.parse_args(argv)
    if args.render:
        show(json.loads(args.out.read_text()))
        return
    town = simulated(args.work, "town", ["--preset", "town"])
    positions = open_sequence("kitti", town, "00").gt_poses[:, :3, 3]
    frames, visited = revisit(positions, args.radius, args.min_gap)
    if len(frames) == 0:
        sys.exit(f"{town}: no frame comes back within {args.radius} m of one {args.min_gap} frames older")
    box = street_box(positions[visited.min() : visited.max() + 1], args.margin)
    start = int(frames.min())
    before = simulated(args.work, f"town-0_{start}", ["--preset", "town", "--frames", f"0:{start}"])
    doc = {**header("revisit"), "preset": args.preset, "passes": {}}
    doc["street"] = {
        "revisit": [start, int(frames.max())],
        "visited": [int(visited.min()), int(visited.max())],
        "lo": [round(float(v), 1) for v in box[0]],
        "hi": [round(float(v), 1) for v in box[1]],
    }
    for name, root in (("first_pass", before), ("after", town)):
        console.print(f"{name}: nfslam run on {root}", highlight=False)
        doc["passes"][name] = score(root, slam_run(root, args.preset, args.work / f"runs-{name}"), box)
    show(doc)
    write_json(args.out, doc)
    console.print(f"wrote {args.out}", highlight=False)


if __name__ == "__main__":
    main()
