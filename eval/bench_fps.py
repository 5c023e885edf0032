"""Whole-loop speed of SLAM (track + map) on KITTI tiny: frames per second and ATE, per preset variant.

    python eval/bench_fps.py [--root KITTI] [--preset kitti] [--rounds 3] [--baseline TREE]
                             [--out eval/results/fps.json]

Runs the pipeline over all 25 scans of `../shared/data/kitti00_tiny` (SemanticKITTI poses as reference),
`rounds` times, alternating the variants in one process so that they see the same machine state (its
speed changes by up to 1.5x from minute to minute): the preset as it ships, and the same with the pose
search off (`tracking.search: false`), which is the cost of the robustness checks. Run it alone: a second
busy process slows torch's kernels many times over.

With `--baseline TREE` (another checkout of nfslam, e.g. `git worktree add /tmp/base HEAD~3`), every round
also runs the preset with that tree's code, in a child process that imports nfslam from `TREE/src`, and
the preset with this tree's code in a child process of its own (a fresh process each, as a user's run;
a process that has run SLAM before runs it at another speed): a speed-up is then the ratio of two medians
measured in the same minutes, which the machine's drift from hour to hour (up to 1.5x) does not touch.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import subprocess
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import torch
from rich.console import Console
from rich.table import Table

from nfslam.datasets import open_sequence
from nfslam.evaluation.ate import TrajectoryPair, evaluate_pair
from nfslam.pipeline import Pipeline
from nfslam.runconfig import RunConfig, load_run_config

ROOT = Path(__file__).resolve().parents[1]
KITTI_TINY = ROOT / ".." / "shared" / "data" / "kitti00_tiny"
console = Console()


def variants(preset: str) -> dict[str, RunConfig]:
    """The preset, and the preset without the pose search."""
    config = load_run_config(preset)
    off = dataclasses.replace(config, tracking=dataclasses.replace(config.tracking, search=False))
    return {preset: config, f"{preset}, search off": off}


def run_once(config: RunConfig, root: Path) -> dict:
    """One SLAM run over the whole sequence: wall time with start-up, loop ms per frame, ATE."""
    t0 = time.perf_counter()
    sequence = open_sequence("kitti", root, "00", pose_source="semantickitti")
    pipe = Pipeline(config, sequence)
    poses, loop_ms, flagged = [], [], 0
    for i in range(len(sequence)):
        result = pipe.step(i)
        poses.append(result.pose)
        loop_ms.append(result.track_ms + result.map_ms)
        flagged += result.flags != ""
    wall = time.perf_counter() - t0
    gt, est = (sequence.to_gt_file_frame(np.asarray(p)) for p in (sequence.gt_poses, poses))
    pair = TrajectoryPair(gt=gt, est=est, name="kitti-00", method="nfslam")
    ate = float(evaluate_pair(pair, "se3").ate["rmse"])
    n = len(sequence)
    return {"frames": n, "fps": n / (sum(loop_ms) / 1000.0), "wall_fps": n / wall, "ate_m": ate, "flagged": flagged}


def run_child(tree: Path, preset: str, root: Path) -> dict:
    """`run_once` with the code of the checkout `tree`, in a child process (its nfslam first on the path)."""
    env = {**os.environ, "PYTHONPATH": str(tree / "src")}
    cmd = [sys.executable, __file__, "--one-run", "--preset", preset, "--root", str(root)]
    out = subprocess.run(cmd, capture_output=True, text=True, env=env, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def machine() -> dict:
    return {"cores": os.cpu_count(), "torch": torch.__version__, "threads": torch.get_num_threads(), "device": "cpu"}


def commit(tree: Path = ROOT) -> str:
    """The commit checked out in `tree` (this checkout by default)."""
    out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=tree)
    return out.stdout.strip() or "unknown"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--root", type=Path, default=KITTI_TINY)
    parser.add_argument("--preset", default="kitti")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--baseline", type=Path, help="another nfslam checkout, timed in the same rounds")
    parser.add_argument("--out", type=Path, default=ROOT / "eval" / "results" / "fps.json")
    parser.add_argument("--one-run", action="store_true", help=argparse.SUPPRESS)  # a baseline's child process
    args = parser.parse_args(argv)
    if not (args.root / "sequences" / "00").is_dir():
        sys.exit(f"error: {args.root}: no KITTI sequence 00 there")
    if args.one_run:
        print(json.dumps(run_once(load_run_config(args.preset), args.root)))
        return
    if args.baseline is not None and not (args.baseline / "src" / "nfslam").is_dir():
        sys.exit(f"error: {args.baseline}: not an nfslam checkout (no src/nfslam)")
    configs = variants(args.preset)
    runs: dict[str, list[dict]] = {name: [] for name in configs}
    base_commit = None if args.baseline is None else commit(args.baseline)[:7]
    baseline = None if base_commit is None else f"{args.preset} at {base_commit}"
    if baseline is not None:
        runs[baseline] = []
    for _ in range(args.rounds):
        for name, config in configs.items():
            if baseline is not None and name == args.preset:
                runs[name].append(run_child(ROOT, args.preset, args.root))
            else:
                runs[name].append(run_once(config, args.root))
        if baseline is not None:
            runs[baseline].append(run_child(args.baseline, args.preset, args.root))
    table = Table(title=f"KITTI 00 frames 0-24, whole loop, {args.rounds} rounds (median; range)")
    for column in ("variant", "fps (track + map)", "fps (wall, start-up included)", "ATE m", "flagged"):
        table.add_column(column, justify="left" if column == "variant" else "right")
    summary = {}
    for name, rows in runs.items():
        fps, wall, ate = ([r[k] for r in rows] for k in ("fps", "wall_fps", "ate_m"))
        summary[name] = {"fps_median": float(np.median(fps)), "wall_fps_median": float(np.median(wall)), "runs": rows}
        table.add_row(
            name,
            f"{np.median(fps):.2f} ({min(fps):.2f}-{max(fps):.2f})",
            f"{np.median(wall):.2f} ({min(wall):.2f}-{max(wall):.2f})",
            f"{np.median(ate):.4f}",
            str(rows[0]["flagged"]),
        )
    console.print(table)
    doc = {
        "benchmark": "fps",
        "commit": commit(),
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "machine": {**machine(), "platform": platform.platform()},
        "command": " ".join(["python", *sys.argv]),
        "results": summary,
    }
    if baseline is not None:
        ratio = summary[args.preset]["fps_median"] / summary[baseline]["fps_median"]
        doc["baseline"] = {"variant": baseline, "commit": base_commit, "fps_ratio": ratio}
        console.print(f"{args.preset}: {ratio:.2f}x the fps of {baseline} (medians of the same rounds)")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=2) + "\n")
    console.print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
