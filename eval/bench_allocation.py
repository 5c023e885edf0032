"""Allocation speed as the map grows: milliseconds per scan to allocate a scan's voxels and corners, with
the voxel keys in two sorted runs (the map's `SortedKeys`) against one sorted array that every scan is
merged into.

    python eval/bench_allocation.py [--root SIM03] [--passes 2] [--threads 2] [--out eval/results/allocation.json]

The scans of a simulated 64-beam sequence (by default KITTI 03's path, `nfslam simulate --trajectory`,
simulated into `--work` when not there) are down-sampled as the mapper does and allocated at their
ground-truth poses with the kitti preset's field, `passes` times, the route shifted 2 km each pass: a map
as large as full-length KITTI 00's from a shorter sequence, without the cost of training it. Both layouts
allocate the same scans in one process, one after the other, and must end with the same voxels. The
figures (median ms per scan over each eighth of the scans, and the finest level's voxels there) go to
`--out` (commit, date, machine, command beside them; rendered into docs/benchmarks.md). Run it alone.
"""

from __future__ import annotations

import argparse
import subprocess
import time
from pathlib import Path

import numpy as np
import torch
from provenance import ROOT, header, markdown_table, nfslam_cmd, section, write_json
from rich.console import Console
from rich.table import Table

import nfslam.geometry.sortedkeys as sortedkeys
from nfslam.datasets import open_sequence
from nfslam.field import NeuralField
from nfslam.geometry import transform_points, voxel_downsample
from nfslam.geometry.crop import range_mask
from nfslam.runconfig import RunConfig, load_run_config

TRAJECTORY = ROOT / ".." / "shared" / "data" / "kitti_gt_poses" / "03.txt"
SHIFT_M = 2000.0  # between passes: far enough that no voxel of one pass is another's
LAYOUTS = {"two sorted runs": None, "one sorted array": (-1, 0)}  # (MIN_RECENT, RECENT_FACTOR) overrides
PARTS = 8


def scans(root: Path, config: RunConfig) -> tuple[list[torch.Tensor], np.ndarray]:
    """The sequence's scans, range-cropped and down-sampled as the mapper does, and their poses."""
    sequence = open_sequence("kitti", root, "00")
    pre, out = config.preprocess, []
    for i in range(len(sequence)):
        points = sequence[i].points[:, :3]
        kept = torch.as_tensor(points[range_mask(points, pre.min_range, pre.max_range)], dtype=torch.float32)
        out.append(voxel_downsample(kept, config.mapping.voxel_size).double())
    return out, np.asarray(sequence.gt_poses)


def allocate_all(points: list[torch.Tensor], poses: np.ndarray, passes: int, config: RunConfig) -> dict:
    """ms per scan and the finest level's voxels after it, allocating every scan `passes` times."""
    field = NeuralField.from_options(config.field, torch.device("cpu"), config.semantics)
    ms, voxels = [], []
    for k in range(passes):
        shift = torch.eye(4, dtype=torch.float64)
        shift[0, 3] = SHIFT_M * k
        for scan, pose in zip(points, poses, strict=True):
            hits = transform_points(shift @ torch.as_tensor(pose), scan).float()
            start = time.perf_counter()
            field.allocate(hits, config.mapping.dilation, config.mapping.dilation_shape)
            ms.append((time.perf_counter() - start) * 1000.0)
            voxels.append(field.num_voxels()[-1])
    return {"ms": ms, "finest_voxels": voxels}


def by_part(series: list[float]) -> list[float]:
    n = len(series)
    return [float(np.median(series[i * n // PARTS : (i + 1) * n // PARTS])) for i in range(PARTS)]


def rows(doc: dict) -> list[list[str]]:
    out = [["finest voxels (end of the part)", *(f"{v / 1e6:.2f} M" for v in doc["finest_voxels"])]]
    out += [[name, *(f"{v:.1f}" for v in values)] for name, values in doc["ms_per_scan"].items()]
    return out


def columns(doc: dict) -> list[str]:
    n = doc["scans"]
    return ["scans", *(f"{i * n // PARTS}-{(i + 1) * n // PARTS}" for i in range(PARTS))]


def markdown(doc: dict) -> str:
    """docs/benchmarks.md's section: ms per scan over the eighths of the run, for both key layouts."""
    about = (
        f"Allocating the voxels and corners of {doc['scans']} scans ({doc['passes']} passes over the "
        f"sequence, the route shifted {SHIFT_M / 1000:.0f} km each pass) with the `{doc['preset']}` preset's "
        "field: median ms per scan over each eighth of the scans, the voxel keys in two sorted runs (the map's "
        "layout) against one sorted array that every scan is merged into."
    )
    data = f"- data: `{doc['data']}` (simulated along KITTI 03's ground truth)"
    return section("Allocation as the map grows", about, doc, [data], markdown_table(columns(doc), rows(doc)))


def print_table(doc: dict) -> None:
    table = Table(title="allocation, ms per scan")
    for c in columns(doc):
        table.add_column(c, justify="right")
    for row in rows(doc):
        table.add_row(*row)
    Console().print(table)


def sequence_root(args: argparse.Namespace) -> Path:
    """--root, or KITTI 03's path simulated into --work (once)."""
    if args.root is not None:
        return args.root
    root = args.work / "sim03"
    if not (root / "simulation_cost.yaml").is_file():
        subprocess.run(nfslam_cmd("simulate", root, "--trajectory", TRAJECTORY, "--force"), check=True)
    return root


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--root", type=Path, help="a simulated sequence (default: KITTI 03's path, simulated)")
    parser.add_argument("--work", type=Path, default=Path("/tmp/bench_allocation"))
    parser.add_argument("--passes", type=int, default=2)
    parser.add_argument("--preset", default="kitti")
    parser.add_argument("--threads", type=int, default=2, help="torch threads (the runs' default: 2)")
    parser.add_argument("--out", type=Path, default=ROOT / "eval" / "results" / "allocation.json")
    args = parser.parse_args(argv)

    torch.set_num_threads(args.threads)
    doc = header("allocation")
    config = load_run_config(args.preset, {})
    root = sequence_root(args)
    points, poses = scans(root, config)
    doc.update(data=root.name, preset=args.preset, passes=args.passes, scans=len(points) * args.passes)
    results = {}
    for name, override in LAYOUTS.items():
        saved = sortedkeys.MIN_RECENT, sortedkeys.RECENT_FACTOR
        if override is not None:
            sortedkeys.MIN_RECENT, sortedkeys.RECENT_FACTOR = override
        try:
            results[name] = allocate_all(points, poses, args.passes, config)
        finally:
            sortedkeys.MIN_RECENT, sortedkeys.RECENT_FACTOR = saved
    first, *others = results.values()
    if any(r["finest_voxels"] != first["finest_voxels"] for r in others):
        raise SystemExit("the two layouts allocated different voxels")
    doc["ms_per_scan"] = {name: by_part(r["ms"]) for name, r in results.items()}
    n = len(first["finest_voxels"])
    doc["finest_voxels"] = [first["finest_voxels"][(i + 1) * n // PARTS - 1] for i in range(PARTS)]
    write_json(args.out, doc)
    print_table(doc)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
