"""Tracking speed: milliseconds per scan with the scan's points in voxel-key order, as the tracker sorts
them, against the same points in their random order.

    python eval/bench_tracking_speed.py [--root KITTI] [--preset kitti] [--mapped 12] [--tracked 8] [--rounds 3]
                                        [--out eval/results/tracking_speed.json]

Runs SLAM on frames 0:`mapped` of a 64-beam sequence (KITTI 00 in ../shared/data by default), then tracks
each of the next `tracked` scans from the last estimated pose, with both orders in turn, `rounds` times.
Both orders run in one process and alternate, so that they see the same machine state: this machine's
small kernels change speed by up to 1.5x from minute to minute, more than the difference measured here.
Also printed: the largest difference between the two orders' poses (the Gauss-Newton sums run in another
order, nothing else differs). The figures go to `--out` (commit, date, machine, command beside them;
rendered into docs/benchmarks.md). Run it alone: a second busy process slows torch's kernels many times over.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch
from bench_mapping import KITTI_TINY  # eval/ is on the path: these run as eval/NAME.py
from provenance import ROOT, dataset, dataset_text, header, markdown_table, section, write_json
from rich.console import Console
from rich.table import Table

from nfslam.datasets import open_sequence
from nfslam.pipeline import Pipeline
from nfslam.runconfig import load_run_config

COLUMNS = ("point order", "each round", "median")


def title(doc: dict) -> str:
    return f"Gauss-Newton tracking, ms per scan ({doc['data']['root']}, {doc['preset']}, {doc['scans']} scans)"


def rows(doc: dict) -> list[list[str]]:
    return [
        [name, " / ".join(f"{v:.1f}" for v in values), f"{np.median(values):.1f}"]
        for name, values in doc["ms_per_scan"].items()
    ]


def footer(doc: dict) -> str:
    return f"finest voxels {doc['finest_voxels']:,}; largest pose difference {doc['max_pose_difference_m']:.1e} m"


def markdown(doc: dict) -> str:
    """docs/benchmarks.md's section: provenance and ms per scan for each point order."""
    about = (
        f"SLAM on frames 0:{doc['mapped']}, then Gauss-Newton tracking of the next {doc['scans']} scans from the "
        "last estimated pose, each scan's points in voxel-key order (as the tracker sorts them) against their "
        f"random order, the two alternating in one process, {doc['rounds']} rounds."
    )
    data = f"- data: {dataset_text(doc['data'])}, preset `{doc['preset']}`"
    body = [*markdown_table(COLUMNS, rows(doc)), "", footer(doc) + "."]
    return section("Tracking speed: point order", about, doc, [data], body)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--root", type=Path, default=KITTI_TINY)
    parser.add_argument("--preset", default="kitti")
    parser.add_argument("--mapped", type=int, default=12)
    parser.add_argument("--tracked", type=int, default=8)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--out", type=Path, default=ROOT / "eval" / "results" / "tracking_speed.json")
    args = parser.parse_args(argv)

    doc = header("tracking_speed")
    sequence = open_sequence("kitti", args.root, "00")
    pipe = Pipeline(load_run_config(args.preset, {}), sequence, None)
    for i in range(args.mapped):
        pipe.step(i)
    odometry = pipe.odometry
    assert odometry is not None  # SLAM: no given poses
    tracker = odometry.tracker
    pose = torch.as_tensor(odometry.poses[-1])
    frames = range(args.mapped, min(args.mapped + args.tracked, len(sequence)))
    scans = [odometry.tracking_points(pipe.preprocess(sequence[i].points), i) for i in frames]
    orders = {
        "random (as subsampled)": scans,
        "voxel-key (the tracker's)": [tracker.spatial_order(p, pose) for p in scans],
    }
    ms: dict[str, list[float]] = {name: [] for name in orders}
    poses: dict[str, list[torch.Tensor]] = {}
    for _ in range(args.rounds):
        for name, points in orders.items():
            start = time.perf_counter()
            poses[name] = [tracker.gauss_newton(p, pose)[0] for p in points]
            ms[name].append((time.perf_counter() - start) * 1000.0 / len(points))
    first, second = (poses[name] for name in orders)
    diff = max(float((a[:3, 3] - b[:3, 3]).norm()) for a, b in zip(first, second, strict=True))
    doc.update({
        "data": dataset(args.root), "preset": args.preset, "mapped": args.mapped, "scans": len(scans),
        "rounds": args.rounds, "ms_per_scan": ms, "finest_voxels": int(pipe.field.num_voxels()[-1]),
        "max_pose_difference_m": diff,
    })  # fmt: skip

    table = Table(title=title(doc))
    table.add_column(COLUMNS[0])
    for column in COLUMNS[1:]:
        table.add_column(column, justify="right")
    for row in rows(doc):
        table.add_row(*row)
    console = Console()
    console.print(table)
    console.print(footer(doc))
    write_json(args.out, doc)
    console.print(f"wrote {args.out}", highlight=False)


if __name__ == "__main__":
    main()
