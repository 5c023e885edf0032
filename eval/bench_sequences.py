"""Full-length simulated KITTI sequences through the CLI: the paper's Table I, map memory, time, revisits.

    python eval/bench_sequences.py [--seqs 03,07,05,00] [--work /tmp/bench_sequences]
                                   [--out eval/results/sequences.json] [--frames A:B] [--render]
                                   [--mesh-only] [--mesh-frames A:B] [--mesh-seeds N] [--mesh-full]

Each sequence is simulated along its official ground-truth trajectory (`../shared/data/kitti_gt_poses/SS.txt`;
00: `../shared/data/kitti00_trajectories/KITTI_00_gt.txt`) with `nfslam simulate OUT --trajectory FILE`:
the 64-beam sensor in a procedural street around the real path, every frame of it. Then, exactly as a user
would:

- `nfslam run -c kitti` under `/usr/bin/time` (the process's peak memory);
- `nfslam compare -b kiss-icp,icp,nfslam -c kitti --markdown` (re-uses the nfslam run; the Table I layout).

Per sequence it records each method's ATE, nfslam's fps (track + map time) and flagged frames, the peak
RSS, the map memory (`timings.csv`'s `map_mib`) against the distance travelled, and the revisits: every
stretch where the ground truth comes back within `REVISIT_M` of a place passed at least `REVISIT_GAP`
frames earlier. For each, the ATE of the first and of the second pass (the same SE(3) alignment as the
whole run) and the offset between them (RMS of the estimated minus the true displacement between matched
frames: how far apart the two passes put the same street, the doubled walls a map would show), and the map
memory each pass added per 100 m. PNG plots (memory vs distance, time per frame vs frame) go beside the
results file, under `eval/figures/`. `--render` prints the Markdown report of the results file only.
`--mesh-only` measures the own- vs gt-pose mesh cut of the named sequences alone, into their existing
records (the mesh row names its own commit and command). `--mesh-seeds N` makes each mesh pair with mapping
seeds 0..N-1 and reports the mean of their ratios, each seed's beside it (one draw spreads ±10 %).
`--mesh-only --mesh-full` makes the pair over the whole sequence instead, into the record's `mesh_full` (its
cut's figures stay): no alignment over a whole route, so what the map pays for the trajectory's drift.

Simulations and runs are cached under `--work` (a completed run is not redone). Run it alone: the fps
figures are only as good as the machine's idleness.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import torch
from provenance import git_info, nfslam_cmd, write_json  # eval/ is on the path: run as a script or by render_report

from nfslam.results import Run, read_metrics

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT / ".." / "shared" / "data"
TRAJECTORIES = {
    "00": SHARED / "kitti00_trajectories" / "KITTI_00_gt.txt",
    **{s: SHARED / "kitti_gt_poses" / f"{s}.txt" for s in ("03", "05", "07")},
}
PRESET = "kitti"
METHODS = ("kiss-icp", "icp", "nfslam")
REVISIT_M = 5.0  # a frame revisits a place when the ground truth passes within this of an earlier frame
REVISIT_GAP = 300  # ... at least this many frames earlier (30 s: not the same pass)
MESH_KEYS = ("accuracy", "completeness", "chamfer_l1", "precision", "recall", "fscore")  # eval-mesh's, m and %
MIN_SEGMENT = 20  # revisit stretches shorter than this many frames are not reported


def simulate(seq: str, work: Path, frames: str | None) -> Path:
    """The simulated sequence root, simulated unless a finished simulation of the same cut is there."""
    root = work / f"sim{seq}" if frames is None else work / f"sim{seq}-{frames.replace(':', '_')}"
    manifest = root / "simulation_cost.yaml"
    if not manifest.is_file():
        cmd = ["simulate", root, "--trajectory", TRAJECTORIES[seq], "--force"]
        subprocess.run(nfslam_cmd(*cmd, *(["--frames", frames] if frames else [])), check=True)
    return root


def timed(cmd: list[str], log: Path) -> float:
    """Run `cmd` under /usr/bin/time; its peak RSS in MiB (output to `log`)."""
    rss = log.with_suffix(".rss")
    with open(log, "w") as out:
        command = ["/usr/bin/time", "-f", "%M", "-o", str(rss), *cmd]
        subprocess.run(command, stdout=out, stderr=subprocess.STDOUT, check=True)
    return int(rss.read_text().split()[-1]) / 1024.0


def run_sequence(seq: str, work: Path, frames: str | None) -> dict:
    """Simulate, run nfslam (timed), compare the three methods; the sequence's figures."""
    root = simulate(seq, work, frames)
    out = work / f"runs{seq}" if frames is None else work / f"runs{seq}-{frames.replace(':', '_')}"
    common = ["--dataset", "kitti", "--root", root, "--seq", "00", "-c", PRESET, "--output", out]
    cached = work / f"run{seq}.json"
    if not cached.is_file():  # the nfslam run, timed once; later calls re-use it
        t0 = time.perf_counter()
        peak = timed(nfslam_cmd("run", *common, "--overwrite"), work / f"run{seq}.log")
        cached.write_text(json.dumps({"peak_rss_mib": peak, "wall_s": time.perf_counter() - t0}))
    timing = json.loads(cached.read_text())
    compare = nfslam_cmd("compare", *common, "-b", ",".join(METHODS), "--markdown")
    table = subprocess.run(compare, capture_output=True, text=True, check=True).stdout
    runs = {m: Run.load(next(iter(sorted(out.glob(f"*-{m}"))))) for m in METHODS}
    record = {"seq": seq, "frames": len(runs["nfslam"].poses), "root": str(root), "compare_markdown": table}
    record["ate_m"] = {m: read_metrics(r.run_dir)["ate"]["ate_m"]["rmse"] for m, r in runs.items()}
    record["nfslam"] = nfslam_figures(runs["nfslam"], timing["peak_rss_mib"], timing["wall_s"])
    record["revisits"] = revisits(runs["nfslam"], runs["kiss-icp"])
    return record


def mesh_figures(seq: str, work: Path, frames: str, seeds: int = 1) -> dict:
    """On the cut `frames` of the sequence (simulated as a cut, so its ground-truth mesh covers what the
    cut sees): the mesh of nfslam's own poses and the mesh of the ground-truth poses (`--poses gt`), both
    scored by `nfslam eval-mesh` against the simulator's mesh, without alignment. The pose is good in
    height and pitch only when the two agree."""
    root = simulate(seq, work, frames)
    return {"frames": frames, **mesh_pair(root, work / f"mesh{seq}-{frames.replace(':', '_')}", seeds=seeds)}


def mesh_pair(root: Path, out: Path, *run_args: str, seeds: int = 1) -> dict:
    """`nfslam run --mesh` (with `run_args`, e.g. a `--frames` cut) of the sequence at `root` twice, with
    nfslam's own poses and with the ground truth's (`--poses gt`), into `out`; each mesh scored by
    `nfslam eval-mesh` against the simulator's mesh, without alignment; the two and their ratios. Runs
    with a mesh already in `out` are re-used.

    With `seeds` > 1 the pair is made once per mapping seed (`mapping.seed` 0, 1, ...; seed 0 in `out`
    itself, the others in `out/seed<s>`): one 100–200-frame mesh is a draw of its frames' random samples
    (the ground-truth-pose mesh alone spreads ±10 % over seeds), so a 10 % bound is read on the mean of the
    seeds' ratios. The own and gt figures are then the seeds' means, and `seeds` lists each pair."""
    pairs = [one_pair(root, out if s == 0 else out / f"seed{s}", s, run_args) for s in range(max(seeds, 1))]
    if len(pairs) == 1:
        return pairs[0]
    mean = {src: {k: float(np.mean([p[src][k] for p in pairs])) for k in MESH_KEYS} for src in ("own", "gt")}
    ratios = {k: float(np.mean([p[k] for p in pairs])) for k in ("c_l1_ratio", "f_ratio")}
    return {**mean, **ratios, "seeds": [{"seed": s, **p} for s, p in enumerate(pairs)]}


def one_pair(root: Path, out: Path, seed: int, run_args: tuple[str, ...]) -> dict:
    """`mesh_pair`'s own- and gt-pose meshes with mapping seed `seed` (0: the preset as it ships)."""
    preset = PRESET
    if seed:
        out.mkdir(parents=True, exist_ok=True)
        preset = str(out / "preset.yaml")
        Path(preset).write_text(f"base: {PRESET}\nmapping:\n  seed: {seed}\n")
    common = ["--dataset", "kitti", "--root", root, "--seq", "00", "-c", preset, "--output", out, "--mesh", *run_args]
    figures = {}
    for source, extra in (("own", []), ("gt", ["--poses", "gt", "--tag", "gt-poses"])):
        run_dir = next(iter(sorted(out.glob("*-nfslam" if source == "own" else "*-gt-poses"))), None)
        if run_dir is None or not (run_dir / "mesh.ply").is_file():
            subprocess.run(nfslam_cmd("run", *common, *extra, "--overwrite"), capture_output=True, check=True)
            run_dir = next(iter(sorted(out.glob("*-nfslam" if source == "own" else "*-gt-poses"))))
        subprocess.run(nfslam_cmd("eval-mesh", run_dir), capture_output=True, check=True)
        mesh = read_metrics(run_dir)["mesh"]
        figures[source] = {k: mesh[k] for k in MESH_KEYS}
    own, gt = figures["own"], figures["gt"]
    figures["c_l1_ratio"] = own["chamfer_l1"] / gt["chamfer_l1"]
    figures["f_ratio"] = own["fscore"] / gt["fscore"]
    return figures


def nfslam_figures(run: Run, peak_rss_mib: float | None, wall_s: float) -> dict:
    """fps, flags, memory at the end and against the distance travelled."""
    t = run.timings
    gt = np.asarray(run.sequence().gt_poses)[: len(run.poses)]
    distance = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(gt[:, :3, 3], axis=0), axis=1))])
    return {
        "fps": run.fps(),
        "flagged": int(np.sum(t["flags"] != "")),
        "flags": sorted(set(t["flags"].tolist()) - {""}),
        "peak_rss_mib": peak_rss_mib,
        "wall_s": wall_s,
        "distance_m": float(distance[-1]),
        "map_mib_final": float(t["map_mib"][-1]),
        "map_mib_per_100m": float(t["map_mib"][-1] / max(distance[-1], 1e-9) * 100.0),
        "series": {
            "distance_m": distance.tolist(),
            "map_mib": t["map_mib"].tolist(),
            "ms_per_frame": (t["track_ms"] + t["map_ms"]).tolist(),
        },  # fmt: skip
    }


def revisit_pairs(positions: np.ndarray) -> np.ndarray:
    """(K, 2) frame pairs (earlier i, later j): j's nearest frame among those at least REVISIT_GAP before
    it, where that lies within REVISIT_M."""
    from scipy.spatial import cKDTree

    near = cKDTree(positions).query_ball_point(positions, REVISIT_M)
    pairs = []
    for j, candidates in enumerate(near):
        earlier = np.asarray([i for i in candidates if i <= j - REVISIT_GAP], dtype=np.int64)
        if len(earlier):
            nearest = earlier[np.argmin(np.linalg.norm(positions[earlier] - positions[j], axis=1))]
            pairs.append((int(nearest), j))
    return np.asarray(pairs, dtype=np.int64).reshape(-1, 2)


def segments(pairs: np.ndarray) -> list[np.ndarray]:
    """The pairs split into stretches of consecutive revisiting frames, at least MIN_SEGMENT long."""
    if len(pairs) == 0:
        return []
    cut = np.flatnonzero(np.diff(pairs[:, 1]) > 1) + 1
    return [s for s in np.split(pairs, cut) if len(s) >= MIN_SEGMENT]


def aligned_positions(run: Run) -> tuple[np.ndarray, np.ndarray]:
    """(ground truth, estimate) positions in the ground-truth file's frame, the estimate SE(3)-aligned by
    evo over the whole run."""
    from evo.core.trajectory import PosePath3D

    seq = run.sequence()
    gt = PosePath3D(poses_se3=list(seq.to_gt_file_frame(np.asarray(seq.gt_poses)[: len(run.poses)])))
    est = PosePath3D(poses_se3=list(seq.to_gt_file_frame(run.poses)))
    est.align(gt, correct_scale=False)
    return gt.positions_xyz, est.positions_xyz


def revisits(run: Run, kiss: Run) -> list[dict]:
    """Per revisit stretch: first- and second-pass ATE, the offset between the passes, memory added."""
    gt, est = aligned_positions(run)
    _, kiss_est = aligned_positions(kiss)
    mib = run.timings["map_mib"]
    out = []
    for s in segments(revisit_pairs(gt)):
        i, j = s[:, 0], s[:, 1]
        err = np.linalg.norm(est - gt, axis=1)
        offset = np.linalg.norm((est[j] - est[i]) - (gt[j] - gt[i]), axis=1)
        kiss_offset = np.linalg.norm((kiss_est[j] - kiss_est[i]) - (gt[j] - gt[i]), axis=1)
        length = float(np.sum(np.linalg.norm(np.diff(gt[j], axis=0), axis=1)))
        added = float(mib[j[-1]] - mib[max(j[0] - 1, 0)])
        out.append({
            "frames": [int(j[0]), int(j[-1])], "first_pass": [int(i.min()), int(i.max())], "length_m": length,
            "ate_first_m": float(np.sqrt(np.mean(err[i] ** 2))), "ate_second_m": float(np.sqrt(np.mean(err[j] ** 2))),
            "offset_m": float(np.sqrt(np.mean(offset**2))), "kiss_offset_m": float(np.sqrt(np.mean(kiss_offset**2))),
            "map_mib_added_per_100m": added / max(length, 1e-9) * 100.0,
        })  # fmt: skip
    return out


# -- plots and output -----------------------------------------------------------------------------------


def plot(records: list[dict], folder: Path) -> list[Path]:
    """Map memory against distance and time per frame against frame index, one line per sequence."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for key, xlabel, ylabel, name in (
        ("map_mib", "distance travelled [m]", "map memory [MiB]", "sequences_memory.png"),
        ("ms_per_frame", "frame", "track + map [ms]", "sequences_time.png"),
    ):
        fig, ax = plt.subplots(figsize=(7, 4))
        for r in records:
            series = r["nfslam"]["series"]
            y = np.asarray(series[key])
            x = np.asarray(series["distance_m"]) if key == "map_mib" else np.arange(len(y))
            if key == "ms_per_frame":  # a 25-frame running median: the trend, not the single slow frames
                y = np.array([np.median(y[max(0, k - 12) : k + 13]) for k in range(len(y))])
            ax.plot(x, y, label=f"sim {r['seq']}", linewidth=1)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.legend()
        fig.tight_layout()
        fig.savefig(folder / name, dpi=110)
        plt.close(fig)
        paths.append(folder / name)
    return paths


def header() -> dict:
    return {
        "benchmark": "sequences",
        "git": git_info(),
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "machine": {"cpu_cores": os.cpu_count(), "torch": torch.__version__, "device": "cpu"},
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "preset": PRESET,
        "ate": "RMSE after SE(3) alignment (evo), as nfslam compare reports it",
        "revisit": {"radius_m": REVISIT_M, "gap_frames": REVISIT_GAP, "min_frames": MIN_SEGMENT},
    }


def markdown(doc: dict) -> str:
    """The report: Table I (ATE per method, best bold), nfslam's speed and memory, the revisits."""
    m = doc.get("machine", {})
    lines = [
        "# Full-length simulated KITTI sequences",
        "",
        "Rendered from `eval/results/sequences.json` by `python eval/bench_sequences.py --render`; do not edit.",
        "",
        f"- command: `{doc.get('command', '')}`",
        f"- commit: `{doc.get('git', {}).get('commit', '')}`, {doc.get('date', '')} (per sequence: "
        + ", ".join(f"{r['seq']} `{r.get('git', {}).get('commit', '?')[:7]}`" for r in doc.get("records", []))
        + ")",
        f"- machine: {m.get('cpu_cores', '?')} CPU cores, torch {m.get('torch', '?')}, device {m.get('device', 'cpu')}",
        "",
        "| sequence | frames | km | " + " | ".join(f"{x} ATE m" for x in METHODS)
        + " | nfslam fps | flagged | peak RSS GiB | map MiB | map MiB / 100 m |",
        "|---|---:|---:|" + "---:|" * (len(METHODS) + 5),
    ]  # fmt: skip
    for r in doc.get("records", []):
        ate = r["ate_m"]
        best = min(ate.values())
        cells = [f"**{ate[x]:.3f}**" if ate[x] == best else f"{ate[x]:.3f}" for x in METHODS]
        n = r["nfslam"]
        rss = "-" if n["peak_rss_mib"] is None else f"{n['peak_rss_mib'] / 1024:.2f}"
        lines.append(
            f"| {r['seq']} | {r['frames']} | {n['distance_m'] / 1000:.2f} | " + " | ".join(cells)
            + f" | {n['fps']:.2f} | {n['flagged']} | {rss} | {n['map_mib_final']:.0f} | {n['map_mib_per_100m']:.1f} |"
        )  # fmt: skip
    lines += ["", "Revisits (nfslam; offset: RMS of the estimated minus the true displacement between passes):", ""]
    lines += ["| sequence | frames | first pass | m | ATE 1st m | ATE 2nd m | offset m | KISS offset m | MiB / 100 m |",
              "|---|---|---|---:|---:|---:|---:|---:|---:|"]  # fmt: skip
    for r in doc.get("records", []):
        for v in r["revisits"]:
            lines.append(
                f"| {r['seq']} | {v['frames'][0]}-{v['frames'][1]} | {v['first_pass'][0]}-{v['first_pass'][1]} | "
                f"{v['length_m']:.0f} | {v['ate_first_m']:.3f} | {v['ate_second_m']:.3f} | {v['offset_m']:.3f} | "
                f"{v['kiss_offset_m']:.3f} | {v['map_mib_added_per_100m']:.2f} |"
            )
    lines += [
        "",
        "Mesh with nfslam's own poses against the mesh with ground-truth poses (eval-mesh, no alignment):",
        "",
    ]
    lines += ["| sequence | frames | C-L1 own cm | C-L1 gt poses cm | ratio | F own | F gt poses | ratio | commit |",
              "|---|---|---:|---:|---:|---:|---:|---:|---|"]  # fmt: skip
    for r, m in ((r, r[key]) for r in doc.get("records", []) for key in MESH_RECORDS if key in r):
        commit = m.get("git", r.get("git", {})).get("commit", "?")[:7]
        lines.append(f"| {r['seq']} | {m['frames']} | {mesh_cells(m)} | `{commit}` |")
    lines += ["", "![map memory](../figures/sequences_memory.png) ![time per frame](../figures/sequences_time.png)", ""]
    return "\n".join(lines)


def mesh_cells(m: dict) -> str:
    """A `mesh_pair` result as table cells: C-L1 own, C-L1 gt poses (cm), ratio, F own, F gt poses (%), ratio."""
    own, gt = m["own"], m["gt"]
    return (
        f"{100 * own['chamfer_l1']:.1f} | {100 * gt['chamfer_l1']:.1f} | {ratio_text(m, 'c_l1_ratio')} | "
        f"{own['fscore']:.1f} | {gt['fscore']:.1f} | {ratio_text(m, 'f_ratio')}"
    )


def ratio_text(m: dict, key: str) -> str:
    """A ratio, and over several mapping seeds its mean with each seed's value after it."""
    if "seeds" not in m:
        return f"{m[key]:.2f}"
    return f"{m[key]:.2f} ({' / '.join(f'{p[key]:.2f}' for p in m['seeds'])}; {len(m['seeds'])} seeds)"


MESH_RECORDS = ("mesh", "mesh_full")  # a record's mesh pairs: on the cut, over the whole sequence


def remesh(seqs: list[str], work: Path, out: Path, frames: str, seeds: int = 1, full: bool = False) -> None:
    """The own- vs gt-pose mesh cut of `seqs` (measured on this commit, which the mesh row names) into their
    records in `out`, which keep their full runs' figures: the cut costs minutes, a full run hours. With
    `full`, the pair over each whole sequence instead (`mesh_full`; the cut's `mesh` stays)."""
    doc = json.loads(out.read_text())
    records = {r["seq"]: r for r in doc["records"]}
    for seq in seqs:
        if seq not in records:
            raise SystemExit(f"{out}: no record of sequence {seq} to add a mesh to (run the benchmark on it first)")
        command = f"python eval/bench_sequences.py --seqs {seq} --mesh-only"
        command += " --mesh-full" if full else f" --mesh-frames {frames}"
        command += f" --mesh-seeds {seeds}" if seeds > 1 else ""
        cut = f"0:{records[seq]['frames']}" if full else frames
        key = MESH_RECORDS[1] if full else MESH_RECORDS[0]
        m = records[seq][key] = {**mesh_figures(seq, work, cut, seeds), "git": git_info(), "command": command}
        print(f"{seq} {cut}: C-L1 x{m['c_l1_ratio']:.2f}, F x{m['f_ratio']:.2f}", flush=True)
        write_json(out, doc)
    out.with_suffix(".md").write_text(markdown(doc))
    print(markdown(doc))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seqs", default="03,07,05,00", help="comma-separated sequences (03, 05, 07, 00)")
    ap.add_argument("--work", type=Path, default=Path("/tmp/bench_sequences"), help="simulations and runs")
    ap.add_argument("--out", type=Path, default=ROOT / "eval" / "results" / "sequences.json")
    ap.add_argument("--frames", default=None, help="a cut A:B of every sequence (a quick check, not the benchmark)")
    ap.add_argument("--mesh-frames", default="0:200", help="cut for the own- vs gt-pose mesh ('': none)")
    ap.add_argument("--mesh-seeds", type=int, default=1, help="mapping seeds of the mesh cut (ratios: their mean)")
    ap.add_argument("--render", action="store_true", help="print the Markdown report of --out and stop")
    ap.add_argument("--mesh-only", action="store_true", help="only the mesh cut, into the sequences' records")
    ap.add_argument("--mesh-full", action="store_true", help="with --mesh-only: the mesh pair over each whole sequence")
    args = ap.parse_args()
    if args.render:
        print(markdown(json.loads(args.out.read_text())))
        return
    if args.mesh_only:
        remesh(args.seqs.split(","), args.work, args.out, args.mesh_frames, args.mesh_seeds, args.mesh_full)
        return
    args.work.mkdir(parents=True, exist_ok=True)
    seqs = args.seqs.split(",")
    # every record in --out stays until its sequence's new run has finished (each names the commit it was
    # measured on), so a run cut off half-way leaves the file whole
    kept = json.loads(args.out.read_text()).get("records", []) if args.out.is_file() else []
    doc = {**header(), "records": kept}
    for seq in seqs:
        record = {**run_sequence(seq, args.work, args.frames), "git": git_info()}
        if args.mesh_frames:
            record["mesh"] = mesh_figures(seq, args.work, args.mesh_frames, args.mesh_seeds)
        others = [r for r in doc["records"] if r["seq"] != seq]
        doc["records"] = sorted([*others, record], key=lambda r: r["seq"])
        write_json(args.out, doc)
        n = record["nfslam"]
        ates = ", ".join(f"{k} {v:.3f}" for k, v in record["ate_m"].items())
        print(f"{seq}: {record['frames']} frames, ATE {ates} m; nfslam {n['fps']:.2f} fps, {n['flagged']} flagged, "
              f"map {n['map_mib_final']:.0f} MiB", flush=True)  # fmt: skip
    plot(doc["records"], args.out.parent.parent / "figures")
    args.out.with_suffix(".md").write_text(markdown(doc))
    print(markdown(doc))


if __name__ == "__main__":
    main()
