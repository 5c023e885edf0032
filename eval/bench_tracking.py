"""Tracking bias: where the field puts measured surfaces, and where it moves a correctly placed scan.

    python eval/bench_tracking.py --root SIM_TOWN [--presets kitti tiny] [--mapped 40] [--tracked 30]
                                  [--set '{"mapping": {"target": "plane"}}' ...] [--out eval/results/tracking.json]

Maps frames 0:`mapped` of a sequence with ground-truth poses, then tracks each of the next `tracked` scans
(every third one) starting *from its ground-truth pose*, against the field mapped so far (which has not
seen it). An unbiased field and tracker leave such a scan where it is; the mean correction is the bias a
SLAM run accumulates frame after frame (a vertical one, dz, is not cancelled by anything: the road is
the only surface below the sensor). Also printed: the median field value at the mapped scans' own
points at their own poses (0 for a field whose zero level set passes through the measurements).

Each `--set` is a JSON config override run for every preset (and the presets as they are). SIM_TOWN is a
simulated town (`nfslam simulate SIM_TOWN --preset town`); any sequence in the KITTI layout works. The
figures go to `--out` (commit, date, machine, command and how the data was simulated beside them; rendered
into docs/benchmarks.md).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch
from provenance import ROOT, dataset, dataset_text, header, markdown_table, section, write_json
from rich.console import Console
from rich.table import Table

from nfslam.datasets import open_sequence
from nfslam.geometry import transform_points
from nfslam.pipeline import Pipeline
from nfslam.runconfig import load_run_config
from nfslam.tracking import FieldOdometry

console = Console()


def _median_sdf(pipe: Pipeline, points: np.ndarray, pose: np.ndarray) -> float:
    world = transform_points(torch.as_tensor(pose), torch.as_tensor(points, dtype=torch.float64)).float()
    with torch.no_grad():
        sdf, valid = pipe.field.sdf(world)
    near = sdf[valid & (sdf.abs() < 0.3)]
    return float(near.median()) if near.numel() else float("nan")


def bias(root: Path, preset: str, overrides: dict, mapped: int, tracked: int) -> dict[str, float]:
    seq = open_sequence("kitti", root, "00")
    cfg = load_run_config(preset, overrides)
    pipe = Pipeline(cfg, seq, seq.gt_poses)
    odometry = FieldOdometry(pipe.field, cfg.tracking)
    for i in range(mapped):
        pipe.step(i)
    own = [
        _median_sdf(pipe, pipe.preprocess(seq[i].points), np.asarray(seq.gt_poses[i]))
        for i in range(mapped - 3, mapped)
    ]
    corrections, rotations = [], []
    for i in range(mapped, mapped + tracked):
        if (i - mapped) % 3 == 0:
            gt = np.asarray(seq.gt_poses[i], dtype=np.float64)
            points = odometry.tracking_points(pipe.preprocess(seq[i].points), i)
            result = odometry.tracker.track(points, torch.as_tensor(gt))
            delta = np.linalg.inv(gt) @ result.pose.numpy()  # the tracker's correction, sensor frame
            corrections.append(delta[:3, 3])
            R = delta[:3, :3]  # small rotation: R ≈ I + [w]×
            rotations.append(np.degrees([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0]]) / 2)
        pipe.step(i)
    c, r = np.array(corrections), np.array(rotations)
    return {
        "own": float(np.mean(own)),
        "dx": float(c[:, 0].mean()),
        "dy": float(c[:, 1].mean()),
        "dz": float(c[:, 2].mean()),
        "dz_sd": float(c[:, 2].std()),
        "roll": float(r[:, 0].mean()),
        "roll_sd": float(r[:, 0].std()),
        "pitch": float(r[:, 1].mean()),
        "pitch_sd": float(r[:, 1].std()),
        "samples": len(c),
    }


COLUMNS = (
    "preset", "override", "field at own points mm", "dx mm", "dy mm", "dz mm (sd)", "roll ° (sd)", "pitch ° (sd)"
)  # fmt: skip


def _with_sd(r: dict, key: str) -> str:
    """A rotation's mean correction and its spread over the tracked scans."""
    return f"{r[key]:+.4f} ({r[f'{key}_sd']:.4f})"


def rows(doc: dict) -> list[list[str]]:
    return [
        [
            r["preset"], r["override"], f"{r['own'] * 1000:+.1f}", f"{r['dx'] * 1000:+.1f}", f"{r['dy'] * 1000:+.1f}",
            f"{r['dz'] * 1000:+.1f} ({r['dz_sd'] * 1000:.1f})", _with_sd(r, "roll"), _with_sd(r, "pitch"),
        ]
        for r in doc["rows"]
    ]  # fmt: skip


def markdown(doc: dict) -> str:
    """docs/benchmarks.md's section: provenance and the bias of each preset and override."""
    about = (
        f"Frames 0:{doc['mapped']} mapped with ground-truth poses, then every third of the next {doc['tracked']} "
        "scans tracked from its ground-truth pose against the field mapped so far: the mean correction is the "
        "bias a SLAM run accumulates (0 for an unbiased field and tracker), its spread (sd) what it adds as a "
        "random walk, which a rigid tilt of the whole trajectory keeps and loop closure cannot see; the field at "
        "the last mapped scans' own points is 0 where the zero level set passes through the measurements."
    )
    data = f"- data: {dataset_text(doc['data'])}"
    return section("Tracking bias", about, doc, [data], markdown_table(COLUMNS, rows(doc), left=2))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--root", type=Path, required=True)
    parser.add_argument("--presets", nargs="+", default=["kitti", "tiny"])
    parser.add_argument("--mapped", type=int, default=40)
    parser.add_argument("--tracked", type=int, default=30)
    parser.add_argument("--set", dest="sets", action="append", default=[], help="JSON config override")
    parser.add_argument("--out", type=Path, default=ROOT / "eval" / "results" / "tracking.json")
    args = parser.parse_args(argv)
    doc = {**header("tracking"), "data": dataset(args.root), "mapped": args.mapped, "tracked": args.tracked}
    doc["rows"] = [
        {"preset": preset, "override": text, **bias(args.root, preset, json.loads(text), args.mapped, args.tracked)}
        for preset in args.presets
        for text in ["{}", *args.sets]
    ]
    table = Table(title=f"tracking from the true pose after {args.mapped} mapped frames ({args.root.name})")
    for col in COLUMNS:
        table.add_column(col, justify="right")
    for row in rows(doc):
        table.add_row(*row)
    console.print(table)
    write_json(args.out, doc)
    console.print(f"wrote {args.out}", highlight=False)


if __name__ == "__main__":
    main()
