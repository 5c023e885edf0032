"""Mapping benchmark: speed per stage, memory, and map quality of `nfslam`'s known-pose mapping.

    python eval/bench_mapping.py speed   [--root KITTI] [--presets paper fast] [--frames 12] [--repeat 3]
    python eval/bench_mapping.py memory  --root SIM_TOWN [--preset fast] [--frames 400]
    python eval/bench_mapping.py quality --root SIM_TOWN [--preset synthetic] [--frames 0:564] [--out DIR]

`speed` maps the first frames of a real 64-beam sequence (KITTI 00 in ../shared/data by default) with
each preset and prints milliseconds per stage (mean over frames after a warm-up, best of `--repeat` runs,
since the CPU may be shared); `memory` maps many frames and prints the map's size and the process' peak
resident memory; `quality` maps a simulated sequence with ground-truth poses, writes a run directory
with the full mesh and the coarse-level-only mesh, and evaluates both against the simulator's ground truth
with the code behind `nfslam eval-mesh` (the run's gt_mesh.ply, its default, and gt_observed.ply: the
sampled ground truth inside the 0.5 m voxels that LiDAR points hit, i.e. what the scans observed).
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
from pathlib import Path

import numpy as np
import torch
from rich.console import Console
from rich.table import Table

from nfslam.datasets import open_sequence
from nfslam.pipeline import Pipeline
from nfslam.runconfig import config_dict, load_run_config

ROOT = Path(__file__).resolve().parents[1]
KITTI_TINY = ROOT / ".." / "shared" / "data" / "kitti00_tiny"
STAGES = (
    "downsample",
    "sampling",
    "allocate",
    "replay",
    "lookup",
    "nn",
    "setup",
    "forward_backward",
    "optimizer",
    "writeback",
)
console = Console()


def _pipeline(preset: str, root: Path, overrides: dict | None = None, profile: bool = True) -> Pipeline:
    cfg = load_run_config(preset, overrides or {})
    seq = open_sequence("kitti", root, "00")
    return Pipeline(cfg, seq, seq.gt_poses, profile=profile)


def speed(args: argparse.Namespace) -> None:
    table = Table(
        title=f"mapping ms per frame ({args.root.name}, {torch.get_num_threads()} threads, best of {args.repeat})"
    )
    table.add_column("stage")
    results = {}
    for preset in args.presets:
        best = None
        for _ in range(args.repeat):
            pipe = _pipeline(preset, args.root)
            frames = []
            for i in range(args.frames):
                result = pipe.step(i)
                if i >= args.warmup:
                    frames.append({**result.stats.stage_ms, "total": result.map_ms, "samples": result.stats.samples})
            mean = {k: float(np.mean([f.get(k, 0.0) for f in frames])) for k in (*STAGES, "total", "samples")}
            if best is None or mean["total"] < best["total"]:
                best = mean
        results[preset] = best
        table.add_column(preset, justify="right")
    groups = {
        "sampling (downsample, rays, allocate, replay, lookup)": (
            "downsample",
            "sampling",
            "allocate",
            "replay",
            "lookup",
        ),
        "nearest neighbours": ("nn",),
        "forward/backward": ("setup", "forward_backward"),
        "optimiser (+ write-back)": ("optimizer", "writeback"),
    }
    for stage in STAGES:
        table.add_row(f"  {stage}", *(f"{results[p][stage]:.1f}" for p in args.presets))
    for name, keys in groups.items():
        table.add_row(name, *(f"{sum(results[p][k] for k in keys):.1f}" for p in args.presets), style="bold")
    table.add_row("total map ms", *(f"{results[p]['total']:.1f}" for p in args.presets), style="bold green")
    table.add_row("fps", *(f"{1000.0 / results[p]['total']:.2f}" for p in args.presets))
    table.add_row("samples per frame", *(f"{results[p]['samples']:.0f}" for p in args.presets))
    console.print(table)


def memory(args: argparse.Namespace) -> None:
    pipe = _pipeline(args.preset, args.root, profile=False)
    n = min(args.frames, len(pipe.sequence))
    t0 = time.perf_counter()
    ms = []
    growth = Table(title="growth: memory follows the mapped area (finest voxels), not the frame count")
    for col in ("frames", "path m", "finest voxels", "field MiB", "mapper MiB", "peak RSS MiB", "ms/frame"):
        growth.add_column(col, justify="right")
    gt = pipe.sequence.gt_poses
    for i in range(n):
        ms.append(pipe.step(i).map_ms)
        if (i + 1) % args.every == 0 or i + 1 == n:
            path = float(np.linalg.norm(np.diff(gt[: i + 1, :3, 3], axis=0), axis=1).sum())
            growth.add_row(
                str(i + 1), f"{path:.0f}", f"{pipe.field.num_voxels()[-1]:,}",
                f"{pipe.field.memory_bytes() / 2**20:.1f}", f"{pipe.mapper.memory_bytes() / 2**20:.1f}",
                f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f}", f"{np.mean(ms[-args.every:]):.0f}",
            )  # fmt: skip
    console.print(growth)
    wall = time.perf_counter() - t0
    peak_rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB → MiB on Linux
    table = Table(title=f"memory after {n} frames ({args.preset}, {args.root.name})")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    table.add_row("voxels per level (coarse → fine)", " / ".join(f"{v:,}" for v in pipe.field.num_voxels()))
    table.add_row("corners per level", " / ".join(f"{v:,}" for v in pipe.field.num_corners()))
    table.add_row("field (features, MLPs, indices)", f"{pipe.field.memory_bytes() / 2**20:.1f} MiB")
    table.add_row("mapper (importance, anchors, replay)", f"{pipe.mapper.memory_bytes() / 2**20:.1f} MiB")
    table.add_row("replay buffer points", f"{len(pipe.mapper.replay):,}")
    table.add_row("peak resident memory (process)", f"{peak_rss:.0f} MiB")
    table.add_row("mean map ms per frame", f"{np.mean(ms):.0f}")
    table.add_row("wall time", f"{wall:.0f} s")
    console.print(table)


def quality(args: argparse.Namespace) -> None:
    from nfslam.evaluation.mesh_metrics import MeshEvalOptions, evaluate_mesh
    from nfslam.mesh import write_mesh
    from nfslam.results import RunWriter, run_dir_name

    overrides: dict = {}
    if args.resolution:
        overrides["field"] = {"resolution": args.resolution}
    pipe = _pipeline(args.preset, args.root, overrides, profile=False)
    seq = pipe.sequence
    start, stop = (int(v) if v else d for v, d in zip(args.frames.split(":"), (0, len(seq)), strict=True))
    stop = min(stop, len(seq))
    run_dir = args.out / run_dir_name(seq, "nfslam-map", f"bench-{args.preset}")
    t0 = time.perf_counter()
    ms = []
    with RunWriter(
        run_dir, seq, "nfslam-map", config_dict(pipe.config), (start, stop), f"bench-{args.preset}", True
    ) as w:
        for i in range(start, stop):
            r = pipe.step(i)
            w.add_frame(r.index, r.pose, r.track_ms, r.map_ms, r.points, r.flags)
            ms.append(r.map_ms)
            if (i + 1 - start) % 50 == 0:
                console.print(f"  {i + 1 - start} frames, {np.mean(ms[-50:]):.0f} ms/frame", highlight=False)
        res = pipe.field.resolution
        # The preset's `mesh` section (mask level, growth) applies, as in `nfslam run --mesh`.
        meshes = {"full": pipe.mesh(res), "coarse level only": pipe.mesh(res, levels=1)}
        w.write_mesh(meshes["full"])
    write_mesh(meshes["coarse level only"], run_dir / "mesh_coarse.ply")
    console.print(f"mapped {stop - start} frames in {time.perf_counter() - t0:.0f} s ({np.mean(ms):.0f} ms/frame)")
    seq_dir = seq.root / "sequences" / seq.sequence
    gts = {"gt_mesh (seen triangles; eval-mesh default)": seq_dir / "gt_mesh.ply"}
    if (seq_dir / "gt_observed.ply").is_file():
        gts["gt_observed (within hit 0.5 m voxels)"] = seq_dir / "gt_observed.ply"

    table = Table(
        title=f"mesh quality: {seq.name} frames {start}:{stop}, {args.preset}, finest {res} m, mesh at {res} m"
    )
    for col in (
        "mesh",
        "ground truth",
        "Acc cm",
        "Comp cm",
        "C-L1 cm",
        "C-L2 cm",
        "P %",
        "R %",
        "F@0.1 %",
        "triangles",
    ):
        table.add_column(col, justify="right")
    for name, mesh in meshes.items():
        path = run_dir / ("mesh.ply" if name == "full" else "mesh_coarse.ply")
        for gname, gt in gts.items():
            r = evaluate_mesh(path, gt, MeshEvalOptions())
            table.add_row(
                name, gname, f"{r.accuracy * 100:.2f}", f"{r.completeness * 100:.2f}", f"{r.chamfer_l1 * 100:.2f}",
                f"{r.chamfer_l2 * 100:.2f}", f"{r.precision:.1f}", f"{r.recall:.1f}", f"{r.fscore:.1f}",
                f"{len(mesh.triangles):,}",
            )  # fmt: skip
    console.print(table)
    console.print(f"run directory: {run_dir}  (check: nfslam eval-mesh {run_dir} --no-save)", highlight=False)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("speed", help="ms per stage per frame for each preset")
    p.add_argument("--root", type=Path, default=KITTI_TINY)
    p.add_argument("--presets", nargs="+", default=["paper", "fast"])
    p.add_argument("--frames", type=int, default=12)
    p.add_argument("--warmup", type=int, default=4)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--threads", type=int, default=None)
    p.set_defaults(run=speed)
    p = sub.add_parser("memory", help="map size and peak memory after many frames")
    p.add_argument("--root", type=Path, required=True)
    p.add_argument("--preset", default="fast")
    p.add_argument("--frames", type=int, default=400)
    p.add_argument("--every", type=int, default=100, help="frames between rows of the growth table")
    p.add_argument("--threads", type=int, default=None)
    p.set_defaults(run=memory)
    p = sub.add_parser("quality", help="mesh quality against the simulator's ground truth")
    p.add_argument("--root", type=Path, required=True)
    p.add_argument("--preset", default="synthetic")
    p.add_argument("--frames", default=":")
    p.add_argument("--resolution", type=float, default=None)
    p.add_argument("--out", type=Path, default=ROOT / "results")
    p.add_argument("--threads", type=int, default=None)
    p.set_defaults(run=quality)
    args = parser.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    args.run(args)


if __name__ == "__main__":
    sys.exit(main())
