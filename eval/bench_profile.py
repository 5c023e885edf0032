"""Whole-loop profile of SLAM: milliseconds per frame in every stage, and the sizes behind them.

    python eval/bench_profile.py [--sequences kitti-tiny,town] [--town-frames 200]
                                 [--trajectory FILE --trajectory-frames A:B] [--preset kitti]
                                 [--device cpu] [--work /tmp/bench_profile] [--out eval/results/profile.json]
                                 [--cli kitti-tiny,town] [--render]

Runs `nfslam run`'s loop (`runner.run_pipeline`: run directory, checkpoints every 50 frames or, where writing
would take more than 3 % of the time, later) with the preset on each sequence and splits every frame's time
into the pipeline's own stages (`FrameResult.stage_ms`): load and preprocess; deskew; tracking (scan
down-sampling, the Gauss–Newton stages by the number of levels active, the fit and validity checks, the pose
search); mapping (down-sampling, ray sampling, nearest-point targets, voxel allocation, replay, look-ups, the
optimiser's forward/backward and steps, the write-back); then the checkpoints, and what is left of the wall
time (recording the run directory, the loop itself). Beside them: points per scan and after down-sampling,
training samples, voxels per level at the end, and the map's memory, the number and size of the checkpoints,
and the process's peak resident memory. "With start-up" adds the run's own set-up (pipeline, run directory)
to the loop; the sequences of `--cli` are also run as `nfslam run` from the shell, which adds the
interpreter, the imports, opening the sequence and the ATE at the end: what a user waits for. Speed-ups are
chosen from this table and shown in it.

Sequences: `kitti-tiny` (`../shared/data/kitti00_tiny`, 25 real scans), `town` (`nfslam simulate --preset
town`, its first `--town-frames` scans) and, with `--trajectory`, a sequence simulated along a KITTI pose
file. Simulations are cached under `--work`. Run it alone: a second busy process slows torch many times.
"""

from __future__ import annotations

import argparse
import dataclasses
import resource
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
from provenance import ROOT, dataset, dataset_text, header, markdown_table, nfslam_cmd, section, write_json
from rich.console import Console
from rich.table import Table

from nfslam.datasets import open_sequence
from nfslam.pipeline import FrameResult
from nfslam.runconfig import load_run_config
from nfslam.runner import run_pipeline

KITTI_TINY = ROOT / ".." / "shared" / "data" / "kitti00_tiny"
console = Console()

# Stage groups, in loop order: (group, the stage keys of `FrameResult.stage_ms` it sums by prefix)
GROUPS = (
    ("load + preprocess", ("load", "preprocess", "deskew")),
    ("track", ("track_",)),
    ("map", ("map_",)),
)


def simulated(work: Path, name: str, args: list[str]) -> Path:
    """A sequence `nfslam simulate` writes into `work/name` (once: a finished one is reused)."""
    root = work / name
    if not (root / "simulation_cost.yaml").is_file():
        subprocess.run(nfslam_cmd("simulate", root, *args, "--force"), check=True, stdout=subprocess.DEVNULL)
    return root


def sequences(args: argparse.Namespace) -> dict[str, Path]:
    """name → root of the sequences to profile."""
    out: dict[str, Path] = {}
    for name in [s.strip() for s in args.sequences.split(",") if s.strip()]:
        if name == "kitti-tiny":
            out[name] = KITTI_TINY
        elif name == "town":
            out[name] = simulated(
                args.work, f"town{args.town_frames}", ["--preset", "town", "--frames", str(args.town_frames)]
            )
        else:
            sys.exit(f"unknown sequence '{name}' (kitti-tiny, town)")
    if args.trajectory is not None:
        cut = ["--frames", args.trajectory_frames] if args.trajectory_frames else []
        tag = (args.trajectory_frames or "all").replace(":", "_")
        name = f"{args.trajectory.stem}-{tag}"
        out[name] = simulated(args.work, f"traj-{name}", ["--trajectory", str(args.trajectory), *cut])
    return out


def profile(root: Path, preset: str, run_dir: Path, device: str = "cpu") -> dict:
    """One run of the loop on `root`: mean ms per frame per stage, wall and sizes."""
    # KITTI tiny's reference is SemanticKITTI's poses (the official file is ~0.3 m off on these scans)
    source = "official" if (root / "simulation.yaml").is_file() else "semantickitti"
    sequence = open_sequence("kitti", root, "00", pose_source=source)
    config = dataclasses.replace(load_run_config(preset), device=device)
    frames: list[FrameResult] = []
    t0 = time.perf_counter()
    outcome = run_pipeline(
        config, sequence, run_dir, (0, len(sequence)), "nfslam", overwrite=True, on_frame=frames.append
    )
    total_s = time.perf_counter() - t0
    n = len(frames)
    stages: dict[str, float] = defaultdict(float)
    for f in frames:
        for k, ms in f.stage_ms.items():
            stages[k] += ms / n
    loop_ms = sum(stages.values())
    checkpoint_ms = outcome.checkpoint_ms / n
    rest_ms = outcome.wall_s * 1000.0 / n - loop_ms - checkpoint_ms
    field = outcome.pipeline.field
    return {
        "data": dataset(root),
        "frames": n,
        "stage_ms": dict(sorted(stages.items(), key=lambda kv: kv[0])),
        "checkpoint_ms": checkpoint_ms,
        "checkpoints": outcome.checkpoints,
        "checkpoint_mib": outcome.checkpoint_bytes / 2**20,  # the last one written
        "record_ms": rest_ms,
        "startup_s": total_s - outcome.wall_s,
        "frame_ms": outcome.wall_s * 1000.0 / n,
        "first_frame_ms": sum(frames[0].stage_ms.values()) if frames else 0.0,
        "fps": n / outcome.wall_s,
        "wall_fps": n / total_s,
        "points": float(np.mean([f.points for f in frames])),
        "map_points": float(np.mean([f.stats.points for f in frames])),
        "samples": float(np.mean([f.stats.samples for f in frames])),
        "voxels": [int(v) for v in field.num_voxels()],
        "map_mib": frames[-1].map_mib if frames else 0.0,
        "flagged": outcome.flagged,
        # KiB on Linux; the process's peak so far (the simulator runs in its own process)
        "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }


def cli_run(root: Path, frames: int, preset: str, out: Path, device: str = "cpu") -> dict:
    """`nfslam run` on `root` as a user types it, timed from the shell: interpreter, imports, opening the
    sequence, the loop and the ATE at the end. What the user waits for, beside the loop's own figures."""
    source = [] if (root / "simulation.yaml").is_file() else ["--pose-source", "semantickitti"]
    cmd = nfslam_cmd("run", "--dataset", "kitti", "--root", root, "--seq", "00", "-c", preset, *source)
    cmd += ["--device", device, "-o", str(out), "--overwrite"]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    wall_s = time.perf_counter() - t0
    return {"wall_s": wall_s, "fps": frames / wall_s}


def group_ms(fig: dict, prefixes: tuple[str, ...]) -> float:
    return sum(ms for k, ms in fig["stage_ms"].items() if k.startswith(prefixes))


def rows(doc: dict) -> list[tuple[str, list[str], bool]]:
    """(label, one value per sequence, is a group total) rows of the profile table."""
    seqs = doc["sequences"]
    names = list(seqs)
    fmt = lambda v: f"{v:.1f}"  # noqa: E731
    out: list[tuple[str, list[str], bool]] = []
    for group, prefixes in GROUPS:
        out.append((group, [fmt(group_ms(seqs[s], prefixes)) for s in names], True))
        keys = sorted({k for s in names for k in seqs[s]["stage_ms"] if k.startswith(prefixes)})
        for k in keys:
            out.append((f"  {k}", [fmt(seqs[s]["stage_ms"].get(k, 0.0)) for s in names], False))
    out.append(("checkpoints", [fmt(seqs[s]["checkpoint_ms"]) for s in names], True))
    out.append(("record, loop", [fmt(seqs[s]["record_ms"]) for s in names], True))
    out.append(("ms per frame (wall)", [fmt(seqs[s]["frame_ms"]) for s in names], True))
    out.append(
        ("fps (loop) / with start-up", [f"{seqs[s]['fps']:.2f} / {seqs[s]['wall_fps']:.2f}" for s in names], True)
    )
    if any("cli" in seqs[s] for s in names):
        out.append(("`nfslam run` from the shell: fps / s", [cli_text(seqs[s]) for s in names], True))
    out.append(("first frame ms", [fmt(seqs[s]["first_frame_ms"]) for s in names], False))
    out.append(("start-up s", [f"{seqs[s]['startup_s']:.2f}" for s in names], False))
    out.append(("points per scan (cropped)", [f"{seqs[s]['points']:.0f}" for s in names], False))
    out.append(("mapped points (down-sampled)", [f"{seqs[s]['map_points']:.0f}" for s in names], False))
    out.append(("training samples", [f"{seqs[s]['samples']:.0f}" for s in names], False))
    out.append(("voxels per level (end)", [" / ".join(map(str, seqs[s]["voxels"])) for s in names], False))
    out.append(("map MiB (end)", [f"{seqs[s]['map_mib']:.0f}" for s in names], False))
    out.append(("checkpoints written / MiB of the last", [checkpoint_text(seqs[s]) for s in names], False))
    out.append(("peak resident memory MiB (process, so far)", [f"{seqs[s]['peak_rss_mib']:.0f}" for s in names], False))
    out.append(("flagged frames", [str(seqs[s]["flagged"]) for s in names], False))
    return out


def cli_text(fig: dict) -> str:
    return f"{fig['cli']['fps']:.2f} / {fig['cli']['wall_s']:.1f}" if "cli" in fig else "–"


def checkpoint_share(fig: dict) -> float:
    """Per cent of the wall time spent writing checkpoints."""
    return 100.0 * fig["checkpoint_ms"] / fig["frame_ms"]


def checkpoint_text(fig: dict) -> str:
    if not fig["checkpoints"]:
        return "0"
    return f"{fig['checkpoints']} / {fig['checkpoint_mib']:.0f} ({checkpoint_share(fig):.1f} % of the time)"


def markdown(doc: dict) -> str:
    """docs/benchmarks.md's section."""
    about = (
        "Where a frame's time goes: `nfslam run`'s loop with the preset, mean milliseconds per frame in each "
        "stage (the pipeline's own stage clock), checkpoints every 50 frames (later where writing would take "
        "more than 3 % of the time), and the sizes behind them."
    )
    names = list(doc["sequences"])
    details = [f"- preset: `{doc['preset']}`"]
    details += [
        f"- {s}: {dataset_text(doc['sequences'][s]['data'])}, {doc['sequences'][s]['frames']} frames" for s in names
    ]
    body = [(f"**{label}**" if total else label, *values) for label, values, total in rows(doc)]
    return section("Whole-loop profile", about, doc, details, markdown_table(("stage [ms/frame]", *names), body))


def show(doc: dict) -> None:
    device = doc.get("machine", {}).get("device", "cpu")
    table = Table(title=f"whole-loop profile, {doc['preset']} preset, {device}, ms per frame")
    table.add_column("stage")
    for s in doc["sequences"]:
        table.add_column(s, justify="right")
    for label, values, total in rows(doc):
        table.add_row(label, *values, style="bold" if total else None)
    console.print(table)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sequences", default="kitti-tiny,town", help="comma-separated: kitti-tiny, town")
    parser.add_argument("--town-frames", type=int, default=200, help="scans of the simulated town")
    parser.add_argument("--trajectory", type=Path, help="also a sequence simulated along this KITTI pose file")
    parser.add_argument("--trajectory-frames", help="A:B cut of --trajectory's frames (default: all)")
    parser.add_argument("--preset", default="kitti")
    parser.add_argument("--device", default="cpu", help="torch device of the runs (cpu, cuda)")
    parser.add_argument("--work", type=Path, default=Path("/tmp/bench_profile"))
    parser.add_argument("--out", type=Path, default=ROOT / "eval" / "results" / "profile.json")
    parser.add_argument(
        "--cli", default="kitti-tiny,town", help="sequences also timed as `nfslam run` from the shell (comma-separated)"
    )
    parser.add_argument("--render", action="store_true", help="print the results file's table only")
    args = parser.parse_args(argv)
    if args.render:
        import json

        show(json.loads(args.out.read_text()))
        return
    doc = {**header("profile", args.device), "preset": args.preset, "sequences": {}}
    for name, root in sequences(args).items():
        console.print(f"profiling {name} ({root})", highlight=False)
        doc["sequences"][name] = profile(root, args.preset, args.work / "runs" / name, args.device)
        if name in args.cli.split(","):
            fig = doc["sequences"][name]
            fig["cli"] = cli_run(root, fig["frames"], args.preset, args.work / "cli" / name, args.device)
    show(doc)
    write_json(args.out, doc)
    console.print(f"wrote {args.out}", highlight=False)


if __name__ == "__main__":
    main()
