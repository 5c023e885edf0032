"""Benchmark: `nfslam compare --mapping` (the paper's Table II) on a simulated sequence.

Runs the command as a user does — nfslam with its own poses, nfslam with ground-truth poses, TSDF fusion at
ground-truth and at KISS-ICP's poses, every mesh through eval-mesh's protocol — prints its table and writes
the figures to `--out` (commit, date, machine, command beside them; rendered into docs/benchmarks.md and the
README's headline table). Without `--root` it simulates the `tiny` preset into `--work` first.
Run on a quiet machine:  .venv/bin/python eval/bench_mapping_table.py [--root SIM] [--frames A:B]
                                     [--out eval/results/mapping_table.json]
"""

from __future__ import annotations

import argparse
import csv
import io
import subprocess
import sys
import time
from pathlib import Path

from provenance import ROOT, dataset, dataset_text, header, markdown_table, section, write_json
from rich.console import Console

COLUMNS = ("method", "Acc [cm]", "Comp [cm]", "C-L1 [cm]", "C-L2 [cm]", "F [%]", "time [s]", "memory [MiB]")
KEYS = ("acc_cm", "comp_cm", "cl1_cm", "cl2_cm", "fscore_percent", "time_s", "memory_mib")


def compare_mapping(root: Path, output: Path, frames: str | None) -> tuple[list[dict], str]:
    """`nfslam compare --mapping --csv` on `root`: its rows (numbers as floats, None where empty) and the
    command line that ran."""
    args = [sys.executable, "-m", "nfslam", "compare", "--mapping", "--root", str(root), "-o", str(output), "--csv"]
    if frames:
        args += ["--frames", frames]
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


def markdown(doc: dict) -> str:
    """docs/benchmarks.md's section: provenance and the table."""
    about = (
        "`nfslam compare --mapping` on a simulated sequence: nfslam with its own and with ground-truth poses, "
        "TSDF fusion (Open3D) at ground-truth and at KISS-ICP's poses; meshes evaluated by `eval-mesh`'s "
        "protocol against the simulator's exact `gt_mesh.ply`. time: tracking + mapping summed; memory: the "
        "map's largest allocation."
    )
    details = [f"- data: {dataset_text(doc['dataset'])}, frames {doc.get('frames') or 'all'}"]
    return section("Mapping table", about, doc, details, markdown_table(COLUMNS, [cells(r) for r in doc["rows"]]))


def simulated_tiny(work: Path) -> Path:
    """The `tiny` preset simulated into `work` (once)."""
    from nfslam.simulate import PRESETS, simulate

    root = work / "sim_tiny"
    if not (root / "simulation.yaml").is_file():
        simulate(root, PRESETS["tiny"])
    return root


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--root", type=Path, help="a simulated sequence (default: the tiny preset, simulated)")
    parser.add_argument("--frames", help="A:B[:STEP] of the sequence (default: all)")
    parser.add_argument("--work", type=Path, default=Path("/tmp/bench_mapping_table"), help="sequence and runs")
    parser.add_argument("--out", type=Path, default=ROOT / "eval" / "results" / "mapping_table.json")
    args = parser.parse_args(argv)
    doc = header("mapping_table")
    root = args.root or simulated_tiny(args.work)
    t0 = time.perf_counter()
    rows, ran = compare_mapping(root, args.work / "results", args.frames)
    doc.update({"dataset": dataset(root), "frames": args.frames, "compare_command": ran, "rows": rows,
                "wall_s": time.perf_counter() - t0})  # fmt: skip
    console = Console()
    for line in markdown_table(COLUMNS, [cells(r) for r in rows]):
        console.print(line, highlight=False, markup=False)
    write_json(args.out, doc)
    console.print(f"wrote {args.out}", highlight=False)


if __name__ == "__main__":
    main()
