"""Benchmark: `nfslam compare --mapping` (the paper's Table II) on the simulated town, KITTI tiny and the tiny preset.

Runs the command as a user does — nfslam with its own poses, nfslam with ground-truth poses, TSDF fusion at
ground-truth and at KISS-ICP's poses, every mesh through eval-mesh's protocol — prints one table per
sequence and writes the figures to `--out` (commit, date, machine, command beside them; rendered into
docs/benchmarks.md and the README's headline table). Sequences (`--tables`): `town` (`nfslam simulate
--preset town`, the first `--town-frames` scans; its exact mesh is the reference), `kitti-tiny`
(`../shared/data/kitti00_tiny`, 25 real scans; KITTI has no map, so the reference is its own scans moved by
the SemanticKITTI poses, range-cropped as the kitti preset crops and down-sampled to 5 cm: completeness
counts what the scans saw, accuracy includes the sensor's noise), `tiny` (the tiny preset, 40 scans).
`--update` keeps the tables of the results file that this run does not measure.
Run on a quiet machine:  .venv/bin/python eval/bench_mapping_table.py [--tables town,kitti-tiny] [--town-frames N]
                                     [--root SIM] [--update] [--out eval/results/mapping_table.json]
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import subprocess
import sys
import time
from pathlib import Path

from bench_profile import KITTI_TINY, simulated  # the profile's sequences, made the same way
from provenance import ROOT, dataset, dataset_text, header, markdown_table, section, write_json
from rich.console import Console

COLUMNS = ("method", "Acc [cm]", "Comp [cm]", "C-L1 [cm]", "C-L2 [cm]", "F [%]", "time [s]", "memory [MiB]")
KEYS = ("acc_cm", "comp_cm", "cl1_cm", "cl2_cm", "fscore_percent", "time_s", "memory_mib")


TABLES = ("town", "kitti-tiny", "tiny")


def compare_mapping(root: Path, output: Path, frames: str | None, extra: list[str]) -> tuple[list[dict], str]:
    """`nfslam compare --mapping --csv` on `root` (with the arguments `extra`): its rows (numbers as floats,
    None where empty) and the command line that ran."""
    args = [sys.executable, "-m", "nfslam", "compare", "--mapping", "--root", str(root), "-o", str(output), "--csv"]
    args += [*extra, *(["--frames", frames] if frames else [])]
    done = subprocess.run(args, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        sys.exit(f"nfslam compare --mapping failed:\n{done.stderr}")
    rows = []
    for row in csv.DictReader(io.StringIO(done.stdout.strip())):
        rows.append({"method": row["method"], **{k: float(row[k]) if row.get(k) else None for k in KEYS}})
    return rows, " ".join(["nfslam", *args[3:]])


def cells(row: dict) -> list[str]:
    number = lambda v, f: "–" if v is None else f.format(v)  # noqa: E731
    return [row["method"], *(number(row[k], "{:.1f}" if k in ("time_s", "memory_mib") else "{:.2f}") for k in KEYS)]


def tables_of(doc: dict) -> list[dict]:
    """The results file's tables; a file of one table (no `tables` key) is that table."""
    return doc.get("tables") or [{"name": "tiny", **doc}]


def table_title(table: dict) -> str:
    """'the simulated `town` preset, frames 0:200, nfslam's `kitti` preset' or '`kitti00_tiny`, frames all'
    (the nfslam preset where the file records it)."""
    data = table.get("dataset", {})
    sim = data.get("simulated") or {}
    where = f"the simulated `{sim['preset']}` preset" if sim.get("preset") else f"`{data.get('root', '?')}`"
    preset = f", nfslam's `{table['preset']}` preset" if table.get("preset") else ""
    return f"{where}, frames {table.get('frames') or 'all'}{preset}"


def nfslam_preset(root: Path) -> str:
    """The preset `compare` runs nfslam with on the KITTI-layout sequence at `root` (no `--config` given)."""
    from nfslam.datasets import open_sequence
    from nfslam.runner import default_preset

    return default_preset(open_sequence("kitti", root, "00"))


def markdown(doc: dict) -> str:
    """docs/benchmarks.md's section: provenance, then each sequence's table with its own command."""
    about = (
        "`nfslam compare --mapping` on one sequence: nfslam with its own and with ground-truth poses, TSDF "
        "fusion (Open3D) at ground-truth and at KISS-ICP's poses; meshes evaluated by `eval-mesh`'s protocol "
        "against the reference named under each table. time: tracking + mapping summed; memory: the map's "
        "largest allocation."
    )
    body = []
    for t in tables_of(doc):
        body += [f"**{table_title(t)[0].upper()}{table_title(t)[1:]}**", ""]
        body += [f"- data: {dataset_text(t['dataset'])}; reference: {t.get('reference', 'the simulated mesh')}"]
        if t.get("git"):
            body += [f"- measured at commit `{t['git']['commit']}`, {t['date']}, by `{t['command']}`"]
        body += [f"- runs: `{t['compare_command']}`" if t.get("compare_command") else "", ""]
        body += [*markdown_table(COLUMNS, [cells(r) for r in t["rows"]]), ""]
    return section("Mapping table", about, doc, [], body)


def scans_reference(root: Path, out: Path, voxel: float = 0.05) -> Path:
    """KITTI tiny's scans moved by the SemanticKITTI poses, range-cropped as the kitti preset crops its
    scans and down-sampled to `voxel` metres, written to `out` (a cloud in the first scan's LiDAR frame,
    what `--gt-map` takes): the map a KITTI sequence has none of."""
    import numpy as np
    import open3d as o3d
    import torch

    from nfslam.datasets import open_sequence
    from nfslam.geometry import range_mask, voxel_downsample
    from nfslam.runconfig import load_run_config

    pre = load_run_config("kitti").preprocess
    sequence = open_sequence("kitti", root, "00", pose_source="semantickitti")
    clouds = []
    for i in range(len(sequence)):  # one array operation per scan
        points, pose = sequence[i].points, np.asarray(sequence.gt_poses[i], dtype=np.float64)
        points = points[range_mask(points, pre.min_range, pre.max_range)].astype(np.float64)
        clouds.append(points @ pose[:3, :3].T + pose[:3, 3])
    merged = voxel_downsample(torch.from_numpy(np.concatenate(clouds)), voxel).numpy()
    out.parent.mkdir(parents=True, exist_ok=True)
    o3d.io.write_point_cloud(str(out), o3d.geometry.PointCloud(o3d.utility.Vector3dVector(merged)))
    return out


def table_input(name: str, args: argparse.Namespace) -> tuple[Path, list[str], str | None, str]:
    """(sequence root, extra compare arguments, frames, reference) of the table `name`."""
    if name == "town":
        root = simulated(args.work, "sim_town", ["--preset", "town"])
        return root, [], args.town_frames, "the simulated mesh (gt_mesh.ply)"
    if name == "kitti-tiny":
        if not KITTI_TINY.is_dir():
            sys.exit(f"{KITTI_TINY}: not found (the shared KITTI tiny scans)")
        reference = scans_reference(KITTI_TINY, args.work / "kitti_tiny_reference.ply")
        extra = ["--dataset", "kitti", "--seq", "00", "--pose-source", "semantickitti", "--gt-map", str(reference)]
        return KITTI_TINY, extra, None, "the 25 scans at the SemanticKITTI poses (0.05 m voxels, 1.5-80 m)"
    root = args.root or simulated(args.work, "sim_tiny", ["--preset", "tiny"])
    return root, [], args.frames, "the simulated mesh (gt_mesh.ply)"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tables", default="town,kitti-tiny", help=f"comma-separated, of {', '.join(TABLES)}")
    parser.add_argument("--town-frames", default=None, help="A:B[:STEP] of the town (default: all)")
    parser.add_argument("--root", type=Path, help="the `tiny` table's sequence (default: the tiny preset)")
    parser.add_argument("--frames", help="A:B[:STEP] of the `tiny` table's sequence (default: all)")
    parser.add_argument("--work", type=Path, default=Path("/tmp/bench_mapping_table"), help="sequences and runs")
    parser.add_argument("--update", action="store_true", help="keep the results file's other tables")
    parser.add_argument("--out", type=Path, default=ROOT / "eval" / "results" / "mapping_table.json")
    args = parser.parse_args(argv)
    names = [n.strip() for n in args.tables.split(",") if n.strip()]
    unknown = [n for n in names if n not in TABLES]
    if unknown:
        sys.exit(f"unknown table(s) {', '.join(unknown)} (of {', '.join(TABLES)})")
    doc = header("mapping_table")
    kept = tables_of(json.loads(args.out.read_text())) if args.update and args.out.is_file() else []
    console = Console()
    measured = []
    for name in names:
        root, extra, frames, reference = table_input(name, args)
        t0 = time.perf_counter()
        rows, ran = compare_mapping(root, args.work / f"results-{name}", frames, extra)
        table = {"name": name, "dataset": dataset(root), "frames": frames, "reference": reference,
                 "preset": nfslam_preset(root),
                 "compare_command": ran, "rows": rows, "wall_s": time.perf_counter() - t0,
                 "git": doc["git"], "date": doc["date"], "command": doc["command"]}  # fmt: skip
        measured.append(table)
        console.print(table_title(table), highlight=False, markup=False)
        for line in markdown_table(COLUMNS, [cells(r) for r in rows]):
            console.print(line, highlight=False, markup=False)
    order = {n: i for i, n in enumerate(TABLES)}
    others = [t for t in kept if t.get("name") not in names]
    doc["tables"] = sorted(others + measured, key=lambda t: order.get(t.get("name"), len(order)))
    write_json(args.out, doc)
    console.print(f"wrote {args.out}", highlight=False)


if __name__ == "__main__":
    main()
