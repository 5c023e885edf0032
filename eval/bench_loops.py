"""Loop closure on full-length simulated KITTI sequences: ATE before and after, loops found, false loops, cost.

    python eval/bench_loops.py [--seqs 05,03,07] [--work /tmp/bench_sequences] [--out eval/results/loops.json]
                               [--render]

Works on `eval/bench_sequences.py`'s runs (its `--work` folder; a sequence it has not run yet is simulated
and run first, about an hour per sequence): for nfslam and KISS-ICP, a copy of the run directory goes
through `nfslam close-loops` (the loop closer replayed over the run's odometry poses and scans: on scans
without per-point times it is the same computation as `nfslam run`'s own loop closure, which
`tests/test_loops.py` checks), then `eval-ate` reads both trajectories. Per sequence and method: the ATE
of the odometry and of the corrected poses (RMSE after SE(3) alignment, evo), candidates registered, loops
accepted and kept by the pose graph, false loops (accepted constraints more than `FALSE_M` from the true
relative pose), the loop closer's ms per frame (keyframes, search, verification, optimisation) beside the
run's own ms per frame, and the keyframes' memory.

Run it alone: the times are only as good as the machine's idleness.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

import numpy as np
from bench_sequences import header as sequences_header  # eval/ is on the path: run as a script or rendered
from bench_sequences import run_sequence
from provenance import git_info, markdown_table, section, write_json

from nfslam.evaluation.ate import evaluate_pair, pair_from_run
from nfslam.loops.replay import close_run_loops
from nfslam.results import Run

ROOT = Path(__file__).resolve().parents[1]
METHODS = ("nfslam", "kiss-icp")
FALSE_M = 0.5  # m; an accepted loop this far from the true relative pose is a false loop


def _runs(seq: str, work: Path) -> dict[str, Path]:
    """bench_sequences' run directories of `seq` per method, made first where missing."""
    out = work / f"runs{seq}"
    found = {m: sorted(out.glob(f"*-{m}")) for m in METHODS}
    if not all(found.values()):
        run_sequence(seq, work, None)
        found = {m: sorted(out.glob(f"*-{m}")) for m in METHODS}
    return {m: dirs[0] for m, dirs in found.items()}


def false_loops(closer, gt: np.ndarray) -> int:
    """Accepted constraints farther than FALSE_M from the true relative pose."""
    count = 0
    for loop in closer.loops:
        truth = np.linalg.inv(gt[loop.place]) @ gt[loop.node]
        count += bool(np.linalg.norm(loop.relative[:3, 3] - truth[:3, 3]) > FALSE_M)
    return count


def method_figures(run_dir: Path, copy: Path) -> dict:
    """Close the loops of a copy of `run_dir`; ATE before and after, loops, false loops, cost."""
    shutil.rmtree(copy, ignore_errors=True)
    shutil.copytree(run_dir, copy)
    summary = close_run_loops(copy)
    run = Run.load(copy)
    gt = np.asarray(run.sequence().gt_poses)
    closer = summary.closer
    t = run.timings
    return {
        "ate_odometry_m": evaluate_pair(pair_from_run(run, odometry=True)).ate["rmse"],
        "ate_closed_m": evaluate_pair(pair_from_run(run)).ate["rmse"],
        "checks": summary.checks,
        "accepted": summary.loops,
        "kept": int(np.sum(closer.weights > 0.5)),
        "false": false_loops(closer, gt),
        "loop_ms_per_frame": summary.loop_ms,
        "run_ms_per_frame": float(np.mean(t["track_ms"] + t["map_ms"])),
        "keyframes": len(closer.keyframes),
        "keyframe_mib": closer.keyframes.memory_bytes() / 2**20,
    }


def header() -> dict:
    doc = sequences_header()
    doc.pop("revisit", None)
    return {**doc, "benchmark": "loops", "false_loop_m": FALSE_M, "method": "nfslam close-loops on each run"}


def markdown(doc: dict) -> str:
    """docs/benchmarks.md's section."""
    about = (
        "`nfslam close-loops` on bench_sequences' runs of each method: the odometry's ATE and the corrected "
        "poses' ATE (RMSE after SE(3) alignment, evo), candidates registered, loops accepted by verification "
        "and kept by the pose graph, false loops (an accepted constraint more than "
        f"{doc.get('false_loop_m', FALSE_M)} m from the true relative pose), the loop closer's time per frame "
        "beside the run's own, and the keyframes' memory."
    )
    columns = ("sequence", "frames", "method", "ATE odometry m", "ATE closed m", "registered", "accepted", "kept",
               "false", "loop ms / frame", "run ms / frame", "keyframes MiB")  # fmt: skip
    rows = []
    for r in doc.get("records", []):
        for m, f in r["methods"].items():
            rows.append([
                r["seq"], r["frames"], m, f"{f['ate_odometry_m']:.3f}", f"{f['ate_closed_m']:.3f}", f["checks"],
                f["accepted"], f["kept"], f["false"], f"{f['loop_ms_per_frame']:.1f}", f"{f['run_ms_per_frame']:.0f}",
                f"{f['keyframe_mib']:.0f}",
            ])  # fmt: skip
    title = "Loop closure on full-length simulated KITTI sequences"
    return section(title, about, doc, [], markdown_table(columns, rows, left=3))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seqs", default="05,03,07", help="comma-separated sequences (03, 05, 07, 00)")
    ap.add_argument("--work", type=Path, default=Path("/tmp/bench_sequences"), help="bench_sequences' folder")
    ap.add_argument("--out", type=Path, default=ROOT / "eval" / "results" / "loops.json")
    ap.add_argument("--render", action="store_true", help="print the Markdown report of --out and stop")
    args = ap.parse_args()
    if args.render:
        print(markdown(json.loads(args.out.read_text())))
        return
    seqs = args.seqs.split(",")
    kept = json.loads(args.out.read_text()).get("records", []) if args.out.is_file() else []
    doc = {**header(), "records": [r for r in kept if r["seq"] not in seqs]}
    for seq in seqs:
        runs = _runs(seq, args.work)
        methods = {m: method_figures(d, args.work / f"loops{seq}" / d.name) for m, d in runs.items()}
        frames = len(Run.load(runs["nfslam"]).poses)
        doc["records"].append({"seq": seq, "frames": frames, "methods": methods, "git": git_info()})
        write_json(args.out, doc)
        print(markdown(doc), file=sys.stderr)
    print(markdown(doc))


if __name__ == "__main__":
    main()
