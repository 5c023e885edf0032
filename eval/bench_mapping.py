"""Mapping benchmark: speed per stage, memory, and map quality of `nfslam`'s known-pose mapping.

    python eval/bench_mapping.py speed   [--root KITTI] [--presets paper fast] [--frames 12] [--repeat 3]
    python eval/bench_mapping.py memory  --root SIM_TOWN [--preset fast] [--frames 400]
    python eval/bench_mapping.py quality --root SIM_TOWN [--preset synthetic] [--frames 0:564] [--out DIR]
    python eval/bench_mapping.py masks   --root SIM_TOWN150 [--preset synthetic] [--set JSON] [--frames 150]
    python eval/bench_mapping.py exact   RUN/mesh.ply ... --gt SIM_TOWN/sequences/00/gt_mesh.ply

`speed` maps the first frames of a real 64-beam sequence (KITTI 00 in ../shared/data by default) with
each preset and prints milliseconds per stage (mean over frames after a warm-up, best of `--repeat` runs,
since the CPU may be shared); `memory` maps many frames and prints the map's size and the process' peak
resident memory; `quality` maps a simulated sequence with ground-truth poses, writes a run directory
with the full mesh and the coarse-level-only mesh, and evaluates both against the simulator's ground truth
with the code behind `nfslam eval-mesh` (the run's gt_mesh.ply, its default, and gt_observed.ply: the
sampled ground truth inside the 0.5 m voxels that LiDAR points hit, i.e. what the scans observed);
`masks` maps the same way and meshes with several masks (`mesh.mask_level`, `mesh.grow`, `mesh.grow_along`
and its plane tolerance and angle), measured with
exact point-to-triangle distances to gt_mesh.ply, which a large map's capped mesh samples cannot give.
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch
from rich.console import Console
from rich.table import Table

from nfslam.datasets import open_sequence
from nfslam.pipeline import FrameResult, Pipeline
from nfslam.runconfig import load_run_config

if TYPE_CHECKING:
    import open3d as o3d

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
    from nfslam.results import run_dir_name
    from nfslam.runner import run_pipeline

    overrides: dict = {}
    if args.resolution:
        overrides["field"] = {"resolution": args.resolution}
    cfg = load_run_config(args.preset, overrides)
    seq = open_sequence("kitti", args.root, "00")
    start, stop = (int(v) if v else d for v, d in zip(args.frames.split(":"), (0, len(seq)), strict=True))
    stop = min(stop, len(seq))
    tag = f"bench-{args.preset}"
    run_dir = args.out / run_dir_name(seq, "nfslam-map", tag)
    t0 = time.perf_counter()
    ms: list[float] = []

    def report(r: FrameResult) -> None:
        ms.append(r.map_ms)
        if len(ms) % 50 == 0:
            console.print(f"  {len(ms)} frames, {np.mean(ms[-50:]):.0f} ms/frame", highlight=False)

    # `nfslam run --poses gt --mesh`'s loop and run directory; the preset's `mesh` section applies
    outcome = run_pipeline(
        cfg, seq, run_dir, (start, stop), "nfslam-map", poses=seq.gt_poses, tag=tag, overwrite=True,
        checkpoint_every=0, mesh=True, on_frame=report,
    )  # fmt: skip
    pipe = outcome.pipeline
    res = pipe.field.resolution
    coarse = pipe.mesh(res, levels=1)
    write_mesh(coarse, run_dir / "mesh_coarse.ply")
    triangles = {"full": outcome.triangles, "coarse level only": len(coarse.triangles)}
    if args.save_field:  # the whole mapped field, pickled: re-meshing a 35-minute map needs no re-mapping
        torch.save(pipe.field, args.save_field)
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
    for name, count in triangles.items():
        path = run_dir / ("mesh.ply" if name == "full" else "mesh_coarse.ply")
        for gname, gt in gts.items():
            r = evaluate_mesh(path, gt, MeshEvalOptions())
            table.add_row(
                name, gname, f"{r.accuracy * 100:.2f}", f"{r.completeness * 100:.2f}", f"{r.chamfer_l1 * 100:.2f}",
                f"{r.chamfer_l2 * 100:.2f}", f"{r.precision:.1f}", f"{r.recall:.1f}", f"{r.fscore:.1f}",
                f"{count:,}",
            )  # fmt: skip
    console.print(table)
    console.print(f"run directory: {run_dir}  (check: nfslam eval-mesh {run_dir} --no-save)", highlight=False)


def _exact_ground_truth(path: Path, samples: int) -> tuple[o3d.t.geometry.RaycastingScene, np.ndarray]:
    """The ground-truth mesh as a distance query scene and as `samples` points on it (fixed seed)."""
    import open3d as o3d

    gt = o3d.io.read_triangle_mesh(str(path))
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(gt))
    o3d.utility.random.seed(0)
    return scene, np.asarray(gt.sample_points_uniformly(samples).points).astype(np.float32)


def _exact_cells(r: tuple[float, ...]) -> list[str]:
    return [f"{v:.2f}" for v in r[:3]] + [f"{v:.1f}" for v in r[3:6]] + [f"{r[6]:,.0f}"]


def _exact_quality(
    mesh: o3d.geometry.TriangleMesh, gt_scene: o3d.t.geometry.RaycastingScene, gt_points: np.ndarray, samples: int
) -> tuple[float, ...]:
    """acc, comp, C-L1 (cm), P, R, F (%) and area (m²) from exact point-to-triangle distances.

    `eval-mesh`'s protocol measures to points sampled on the other mesh, so on a large map (whose samples
    are capped at 10 M) the sample spacing adds to every distance; comparing mask variants wants the
    distances themselves. Same crop, truncations and 0.1 m threshold as the protocol."""
    import open3d as o3d

    o3d.utility.random.seed(1)
    pred = np.asarray(mesh.sample_points_uniformly(samples).points).astype(np.float32)
    lo, hi = gt_points.min(0) - 0.02, gt_points.max(0) + 0.02
    pred = pred[((pred >= lo) & (pred <= hi)).all(1)]
    d_pred = gt_scene.compute_distance(o3d.core.Tensor(pred)).numpy()
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
    d_gt = scene.compute_distance(o3d.core.Tensor(gt_points)).numpy()
    inlier = d_pred <= 0.2
    acc, comp = float(d_pred[inlier].mean()), float(np.minimum(d_gt, 2.0).mean())
    precision, recall = float((d_pred[inlier] < 0.1).mean() * 100), float((d_gt < 0.1).mean() * 100)
    fscore = 2 * precision * recall / max(precision + recall, 1e-9)
    return acc * 100, comp * 100, (acc + comp) * 50, precision, recall, fscore, mesh.get_surface_area()


def masks(args: argparse.Namespace) -> None:
    """Map `--frames` scans with ground-truth poses, then mesh with each mask and measure exactly."""
    from nfslam.mesh import extract_mesh

    pipe = _pipeline(args.preset, args.root, json.loads(args.set), profile=False)
    t0 = time.perf_counter()
    for i in range(min(args.frames, len(pipe.sequence))):
        pipe.step(i)
    console.print(f"mapped {args.frames} frames in {time.perf_counter() - t0:.0f} s", highlight=False)
    gt_scene, gt_points = _exact_ground_truth(
        pipe.sequence.root / "sequences" / pipe.sequence.sequence / "gt_mesh.ply", args.samples
    )
    table = Table(title=f"mesh masks, exact distances: {pipe.sequence.name} 0:{args.frames}, {args.preset} {args.set}")
    for col in ("mask level", "grow", "along", "Acc cm", "Comp cm", "C-L1 cm", "P %", "R %", "F@0.1 %", "area m²"):
        table.add_column(col, justify="right")
    defaults = pipe.config.mesh
    for spec in args.masks:  # LEVEL:GROW[:ALONG[:TOLERANCE:ANGLE]], e.g. fine:0, fine:1, 1:0, fine:1:surface
        parts = spec.split(":")
        level, grow = (-1 if parts[0] == "fine" else int(parts[0])), int(parts[1])
        along = parts[2] if len(parts) > 2 else defaults.grow_along
        tolerance, angle = (
            (float(v) for v in parts[3:5]) if len(parts) > 3 else (defaults.plane_tolerance, defaults.plane_angle)
        )
        mesh = extract_mesh(
            pipe.field, pipe.field.resolution, mask_level=level, grow=grow, grow_along=along,
            plane_tolerance=tolerance, plane_angle=angle,
        )  # fmt: skip
        r = _exact_quality(mesh, gt_scene, gt_points, args.samples)
        shown = f"{along} {tolerance:g}, {angle:g}°" if along == "surface" else along
        table.add_row(str(level), str(grow), shown, *_exact_cells(r))
    console.print(table)


def exact(args: argparse.Namespace) -> None:
    """Meshes already written (run directories' mesh.ply), measured as `masks` measures."""
    import open3d as o3d

    gt_scene, gt_points = _exact_ground_truth(args.gt, args.samples)
    table = Table(title=f"exact distances to {args.gt}")
    for col in ("mesh", "Acc cm", "Comp cm", "C-L1 cm", "P %", "R %", "F@0.1 %", "area m²"):
        table.add_column(col, justify="right")
    for path in args.meshes:
        r = _exact_quality(o3d.io.read_triangle_mesh(str(path)), gt_scene, gt_points, args.samples)
        table.add_row(str(path), *_exact_cells(r))
    console.print(table)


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
    p.add_argument("--save-field", type=Path, default=None, help="also pickle the mapped field (torch.save) here")
    p.add_argument("--threads", type=int, default=None)
    p.set_defaults(run=quality)
    p = sub.add_parser("masks", help="mesh masks compared by exact point-to-mesh distances")
    p.add_argument("--root", type=Path, required=True)
    p.add_argument("--preset", default="synthetic")
    p.add_argument("--set", default="{}", help='JSON overrides of the preset, e.g. \'{"mapping": {"iters": 30}}\'')
    p.add_argument("--frames", type=int, default=150)
    p.add_argument(
        "--masks",
        nargs="+",
        default=["fine:0", "fine:1:cube", "fine:1:surface", "1:0"],
        help="LEVEL:GROW[:ALONG[:TOLERANCE:ANGLE]] per mesh (LEVEL: 0 coarsest .. fine; ALONG: cube or surface)",
    )
    p.add_argument("--samples", type=int, default=2_000_000, help="points sampled on each mesh")
    p.add_argument("--threads", type=int, default=None)
    p.set_defaults(run=masks)
    p = sub.add_parser("exact", help="written meshes measured with exact point-to-mesh distances")
    p.add_argument("meshes", type=Path, nargs="+")
    p.add_argument("--gt", type=Path, required=True, help="ground-truth mesh (a simulated sequence's gt_mesh.ply)")
    p.add_argument("--samples", type=int, default=2_000_000)
    p.add_argument("--threads", type=int, default=None)
    p.set_defaults(run=exact)
    args = parser.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    args.run(args)


if __name__ == "__main__":
    sys.exit(main())
