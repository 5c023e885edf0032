"""Mapping benchmark: speed per stage, memory, and map quality of `nfslam`'s known-pose mapping.

    python eval/bench_mapping.py speed   [--root KITTI] [--presets paper fast] [--frames 12] [--repeat 3]
    python eval/bench_mapping.py memory  --root SIM_TOWN [--preset fast] [--frames 400]
    python eval/bench_mapping.py quality --root SIM_TOWN [--preset synthetic] [--frames 0:564] [--out DIR]
    python eval/bench_mapping.py masks   --root SIM_TOWN150 [--preset synthetic] [--set JSON] [--frames 150]
    python eval/bench_mapping.py exact   RUN/mesh.ply ... --gt SIM_TOWN/sequences/00/gt_mesh.ply
    (each also takes [--results eval/results/mapping.json])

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

Each subcommand puts its figures into `--results` under its own name (with its own commit, date, machine,
command and data), keeping the other subcommands' figures there; docs/benchmarks.md renders them all.
`quality`'s `--out` is the folder for its run directory. Run `speed` alone: its milliseconds are only as
good as the machine's idleness.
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
from provenance import ROOT, dataset, dataset_text, header, markdown_table, provenance_lines, write_json
from rich.console import Console
from rich.table import Table

from nfslam.datasets import open_sequence
from nfslam.pipeline import FrameResult, Pipeline
from nfslam.runconfig import load_run_config

if TYPE_CHECKING:
    import open3d as o3d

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
GROUPS = {
    "sampling (downsample, rays, allocate, replay, lookup)": ("downsample", "sampling", "allocate", "replay", "lookup"),
    "nearest neighbours": ("nn",),
    "forward/backward": ("setup", "forward_backward"),
    "optimiser (+ write-back)": ("optimizer", "writeback"),
}
SUBCOMMANDS = ("speed", "memory", "quality", "masks", "exact")
RESULTS = ROOT / "eval" / "results" / "mapping.json"
console = Console()


def record(args: argparse.Namespace, figures: dict) -> None:
    """Put this subcommand's figures (with this run's provenance) into `args.results`, keeping the other
    subcommands' there."""
    path: Path = args.results
    kept = json.loads(path.read_text()).get("runs", {}) if path.is_file() else {}
    run = {**header("mapping"), **figures}
    del run["benchmark"]
    runs = {**kept, args.command: run}
    doc = {**header("mapping"), "runs": {k: runs[k] for k in SUBCOMMANDS if k in runs}}
    write_json(path, doc)
    console.print(f"wrote {path} ({args.command})", highlight=False)


def table_of(title: str, columns: tuple[str, ...], rows: list[list[str]], left: int = 0) -> Table:
    """A rich table of string rows: the first `left` columns left-aligned, the others right-aligned."""
    table = Table(title=title)
    for i, col in enumerate(columns):
        table.add_column(col, justify="left" if i < left else "right")
    for row in rows:
        table.add_row(*row)
    return table


def _pipeline(preset: str, root: Path, overrides: dict | None = None, profile: bool = True) -> Pipeline:
    cfg = load_run_config(preset, overrides or {})
    seq = open_sequence("kitti", root, "00")
    return Pipeline(cfg, seq, seq.gt_poses, profile=profile)


def speed_rows(fig: dict) -> list[tuple[list[str], str | None]]:
    """The speed table's rows (stage, then one column per preset) and their styles."""
    res, presets = fig["presets"], list(fig["presets"])
    rows: list[tuple[list[str], str | None]] = [
        ([f"  {stage}", *(f"{res[p][stage]:.1f}" for p in presets)], None) for stage in STAGES
    ]
    for name, keys in GROUPS.items():
        rows.append(([name, *(f"{sum(res[p][k] for k in keys):.1f}" for p in presets)], "bold"))
    rows.append((["total map ms", *(f"{res[p]['total']:.1f}" for p in presets)], "bold green"))
    rows.append((["fps", *(f"{1000.0 / res[p]['total']:.2f}" for p in presets)], None))
    rows.append((["samples per frame", *(f"{res[p]['samples']:.0f}" for p in presets)], None))
    return rows


def speed_title(fig: dict) -> str:
    return f"mapping ms per frame ({fig['data']['root']}, {fig['threads']} threads, best of {fig['repeat']})"


def speed(args: argparse.Namespace) -> None:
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
    fig = {
        "data": dataset(args.root), "threads": torch.get_num_threads(), "frames": args.frames,
        "warmup": args.warmup, "repeat": args.repeat, "presets": results,
    }  # fmt: skip
    table = Table(title=speed_title(fig))
    table.add_column("stage")
    for preset in args.presets:
        table.add_column(preset, justify="right")
    for row, style in speed_rows(fig):
        table.add_row(*row, style=style)
    console.print(table)
    record(args, fig)


GROWTH = ("frames", "path m", "finest voxels", "field MiB", "mapper MiB", "peak RSS MiB", "ms/frame")
GROWTH_TITLE = "growth: memory follows the mapped area (finest voxels), not the frame count"


def growth_rows(fig: dict) -> list[list[str]]:
    return [
        [str(g["frames"]), f"{g['path_m']:.0f}", f"{g['finest_voxels']:,}", f"{g['field_mib']:.1f}",
         f"{g['mapper_mib']:.1f}", f"{g['peak_rss_mib']:.0f}", f"{g['ms_per_frame']:.0f}"]
        for g in fig["growth"]
    ]  # fmt: skip


def memory_rows(fig: dict) -> list[list[str]]:
    return [
        ["voxels per level (coarse → fine)", " / ".join(f"{v:,}" for v in fig["voxels_per_level"])],
        ["corners per level", " / ".join(f"{v:,}" for v in fig["corners_per_level"])],
        ["field (features, MLPs, indices)", f"{fig['field_mib']:.1f} MiB"],
        ["mapper (importance weights, replay)", f"{fig['mapper_mib']:.1f} MiB"],
        ["replay buffer points", f"{fig['replay_points']:,}"],
        ["peak resident memory (process)", f"{fig['peak_rss_mib']:.0f} MiB"],
        ["mean map ms per frame", f"{fig['mean_map_ms']:.0f}"],
        ["wall time", f"{fig['wall_s']:.0f} s"],
    ]


def memory(args: argparse.Namespace) -> None:
    pipe = _pipeline(args.preset, args.root, profile=False)
    n = min(args.frames, len(pipe.sequence))
    t0 = time.perf_counter()
    ms = []
    growth = []
    gt = pipe.sequence.gt_poses
    for i in range(n):
        ms.append(pipe.step(i).map_ms)
        if (i + 1) % args.every == 0 or i + 1 == n:
            growth.append({
                "frames": i + 1, "path_m": float(np.linalg.norm(np.diff(gt[: i + 1, :3, 3], axis=0), axis=1).sum()),
                "finest_voxels": int(pipe.field.num_voxels()[-1]), "field_mib": pipe.field.memory_bytes() / 2**20,
                "mapper_mib": pipe.mapper.memory_bytes() / 2**20,
                "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                "ms_per_frame": float(np.mean(ms[-args.every :])),
            })  # fmt: skip
    wall = time.perf_counter() - t0
    fig = {
        "data": dataset(args.root), "preset": args.preset, "frames": n, "growth": growth,
        "voxels_per_level": [int(v) for v in pipe.field.num_voxels()],
        "corners_per_level": [int(v) for v in pipe.field.num_corners()],
        "field_mib": pipe.field.memory_bytes() / 2**20, "mapper_mib": pipe.mapper.memory_bytes() / 2**20,
        "replay_points": len(pipe.mapper.replay),
        "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,  # KiB → MiB on Linux
        "mean_map_ms": float(np.mean(ms)), "wall_s": wall,
    }  # fmt: skip
    console.print(table_of(GROWTH_TITLE, GROWTH, growth_rows(fig)))
    title = f"memory after {n} frames ({args.preset}, {args.root.name})"
    console.print(table_of(title, ("quantity", "value"), memory_rows(fig), left=1))
    record(args, fig)


QUALITY = ("mesh", "ground truth", "Acc cm", "Comp cm", "C-L1 cm", "C-L2 cm", "P %", "R %", "F@0.1 %", "triangles")
QUALITY_KEYS = ("accuracy", "completeness", "chamfer_l1", "chamfer_l2", "precision", "recall", "fscore")


def quality_title(fig: dict) -> str:
    res = fig["resolution_m"]
    return f"mesh quality: {fig['sequence']} frames {fig['frames']}, {fig['preset']}, finest {res} m, mesh at {res} m"


def quality_rows(fig: dict) -> list[list[str]]:
    return [
        [r["mesh"], r["ground_truth"], *(f"{r[k] * 100:.2f}" for k in QUALITY_KEYS[:4]),
         *(f"{r[k]:.1f}" for k in QUALITY_KEYS[4:]), f"{r['triangles']:,}"]
        for r in fig["rows"]
    ]  # fmt: skip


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

    rows = []
    for name, count in triangles.items():
        path = run_dir / ("mesh.ply" if name == "full" else "mesh_coarse.ply")
        for gname, gt in gts.items():
            r = evaluate_mesh(path, gt, MeshEvalOptions())
            rows.append({"mesh": name, "ground_truth": gname, "triangles": int(count),
                         **{k: float(getattr(r, k)) for k in QUALITY_KEYS}})  # fmt: skip
    fig = {
        "data": dataset(args.root), "sequence": seq.name, "preset": args.preset, "frames": f"{start}:{stop}",
        "resolution_m": res, "mean_map_ms": float(np.mean(ms)), "wall_s": time.perf_counter() - t0,
        "run": run_dir.name, "rows": rows,
    }  # fmt: skip
    console.print(table_of(quality_title(fig), QUALITY, quality_rows(fig)))
    console.print(f"run directory: {run_dir}  (check: nfslam eval-mesh {run_dir} --no-save)", highlight=False)
    record(args, fig)


def _exact_ground_truth(path: Path, samples: int) -> tuple[o3d.t.geometry.RaycastingScene, np.ndarray]:
    """The ground-truth mesh as a distance query scene and as `samples` points on it (fixed seed)."""
    import open3d as o3d

    gt = o3d.io.read_triangle_mesh(str(path))
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(gt))
    o3d.utility.random.seed(0)
    return scene, np.asarray(gt.sample_points_uniformly(samples).points).astype(np.float32)


EXACT_KEYS = ("accuracy_cm", "completeness_cm", "chamfer_l1_cm", "precision", "recall", "fscore", "area_m2")
EXACT = ("Acc cm", "Comp cm", "C-L1 cm", "P %", "R %", "F@0.1 %", "area m²")


def _exact_cells(r: dict) -> list[str]:
    v = [r[k] for k in EXACT_KEYS]
    return [f"{x:.2f}" for x in v[:3]] + [f"{x:.1f}" for x in v[3:6]] + [f"{v[6]:,.0f}"]


def _exact_quality(
    mesh: o3d.geometry.TriangleMesh, gt_scene: o3d.t.geometry.RaycastingScene, gt_points: np.ndarray, samples: int
) -> dict[str, float]:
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
    figures = (acc * 100, comp * 100, (acc + comp) * 50, precision, recall, fscore, mesh.get_surface_area())
    return dict(zip(EXACT_KEYS, map(float, figures), strict=True))


MASKS = ("mask level", "grow", "along", *EXACT)


def masks_title(fig: dict) -> str:
    return f"mesh masks, exact distances: {fig['sequence']} {fig['frames']}, {fig['preset']} {fig['set']}"


def masks_rows(fig: dict) -> list[list[str]]:
    def along(r: dict) -> str:
        surface = r["along"] == "surface"
        return f"{r['along']} {r['plane_tolerance']:g}, {r['plane_angle']:g}°" if surface else r["along"]

    return [[str(r["level"]), str(r["grow"]), along(r), *_exact_cells(r)] for r in fig["rows"]]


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
    rows = []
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
        rows.append({"mask": spec, "level": level, "grow": grow, "along": along, "plane_tolerance": tolerance,
                     "plane_angle": angle, **_exact_quality(mesh, gt_scene, gt_points, args.samples)})  # fmt: skip
    fig = {
        "data": dataset(args.root), "sequence": pipe.sequence.name, "preset": args.preset, "set": args.set,
        "frames": f"0:{args.frames}", "samples": args.samples, "rows": rows,
    }  # fmt: skip
    console.print(table_of(masks_title(fig), MASKS, masks_rows(fig)))
    record(args, fig)


def exact(args: argparse.Namespace) -> None:
    """Meshes already written (run directories' mesh.ply), measured as `masks` measures."""
    import open3d as o3d

    gt_scene, gt_points = _exact_ground_truth(args.gt, args.samples)
    rows = [
        {"mesh": str(path), **_exact_quality(o3d.io.read_triangle_mesh(str(path)), gt_scene, gt_points, args.samples)}
        for path in args.meshes
    ]
    fig = {"gt": str(args.gt), "samples": args.samples, "rows": rows}
    table = table_of(f"exact distances to {args.gt}", ("mesh", *EXACT), [[r["mesh"], *_exact_cells(r)] for r in rows])
    console.print(table)
    record(args, fig)


def short(path: str, parts: int = 2) -> str:
    """The last `parts` components of a path: a run directory's mesh without the machine's folders."""
    return "/".join(Path(path).parts[-parts:])


def speed_markdown(fig: dict) -> list[str]:
    rows = [[cell.strip() for cell in row] for row, _ in speed_rows(fig)]
    title = f"{speed_title(fig)}, frames {fig['warmup']}:{fig['frames']}:"
    return [title, "", *markdown_table(("stage", *fig["presets"]), rows)]


def memory_markdown(fig: dict) -> list[str]:
    after = f"after {fig['frames']} frames ({fig['preset']}):"
    growth = markdown_table(GROWTH, growth_rows(fig), left=0)
    return [f"{GROWTH_TITLE}:", "", *growth, "", after, "", *markdown_table(("quantity", "value"), memory_rows(fig))]


def quality_markdown(fig: dict) -> list[str]:
    return [f"{quality_title(fig)} (run `{fig['run']}`):", "", *markdown_table(QUALITY, quality_rows(fig), left=2)]


def masks_markdown(fig: dict) -> list[str]:
    title = f"{masks_title(fig)}, {fig['samples']:,} samples per mesh:"
    return [title, "", *markdown_table(MASKS, masks_rows(fig), left=3)]


def exact_markdown(fig: dict) -> list[str]:
    rows = [[f"`{short(r['mesh'])}`", *_exact_cells(r)] for r in fig["rows"]]
    return [f"{fig['samples']:,} samples per mesh:", "", *markdown_table(("mesh", *EXACT), rows)]


def markdown(doc: dict) -> str:
    """docs/benchmarks.md's section: each subcommand's figures, with the command, commit and machine behind them."""
    parts = {"speed": speed_markdown, "memory": memory_markdown, "quality": quality_markdown,
             "masks": masks_markdown, "exact": exact_markdown}  # fmt: skip
    lines = ["# Mapping", "", "Known-pose mapping (`eval/bench_mapping.py`), one part per subcommand run."]
    for name, fig in doc.get("runs", {}).items():
        part = {**fig, "out": doc.get("out", "mapping.json")}
        data = f"- data: {dataset_text(fig['data'])}" if "data" in fig else f"- ground truth: `{short(fig['gt'], 4)}`"
        lines += ["", f"## {name}", "", *provenance_lines(part), data, "", *parts[name](fig)]
    return "\n".join([*lines, ""])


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
    p.add_argument("--results", type=Path, default=RESULTS, help="the results file (JSON) the figures go to")
    p.set_defaults(run=speed)
    p = sub.add_parser("memory", help="map size and peak memory after many frames")
    p.add_argument("--root", type=Path, required=True)
    p.add_argument("--preset", default="fast")
    p.add_argument("--frames", type=int, default=400)
    p.add_argument("--every", type=int, default=100, help="frames between rows of the growth table")
    p.add_argument("--threads", type=int, default=None)
    p.add_argument("--results", type=Path, default=RESULTS, help="the results file (JSON) the figures go to")
    p.set_defaults(run=memory)
    p = sub.add_parser("quality", help="mesh quality against the simulator's ground truth")
    p.add_argument("--root", type=Path, required=True)
    p.add_argument("--preset", default="synthetic")
    p.add_argument("--frames", default=":")
    p.add_argument("--resolution", type=float, default=None)
    p.add_argument("--out", type=Path, default=ROOT / "results")
    p.add_argument("--save-field", type=Path, default=None, help="also pickle the mapped field (torch.save) here")
    p.add_argument("--threads", type=int, default=None)
    p.add_argument("--results", type=Path, default=RESULTS, help="the results file (JSON) the figures go to")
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
    p.add_argument("--results", type=Path, default=RESULTS, help="the results file (JSON) the figures go to")
    p.set_defaults(run=masks)
    p = sub.add_parser("exact", help="written meshes measured with exact point-to-mesh distances")
    p.add_argument("meshes", type=Path, nargs="+")
    p.add_argument("--gt", type=Path, required=True, help="ground-truth mesh (a simulated sequence's gt_mesh.ply)")
    p.add_argument("--samples", type=int, default=2_000_000)
    p.add_argument("--threads", type=int, default=None)
    p.add_argument("--results", type=Path, default=RESULTS, help="the results file (JSON) the figures go to")
    p.set_defaults(run=exact)
    args = parser.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    args.run(args)


if __name__ == "__main__":
    sys.exit(main())
