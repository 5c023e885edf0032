"""Semantic mapping's memory: bytes the semantic channels add per mapped m², beside the geometry's.

    python eval/bench_semantics.py [--root DIR] [--seq 00] [--config tiny] [--frames 0:10]
                                   [--feature-dims 2 4 8] [--encoding onehot] [--out eval/results/semantics.json]

Maps the frames with ground-truth poses and semantics on (`semantics.feature_dim` = the largest of
`--feature-dims`), meshes the field and divides by the mesh's surface area (the mapped m²). The feature
rows a map holds depend only on where points fell, not on what was learnt, so the semantic bytes of the
other feature dimensions are exact from the same map: corners × F × 4 bytes per level, plus the MLPs.
"Used" counts the rows in use, "capacity" the tables as allocated (they grow by doubling).
Default data: ../shared/data/kitti00_tiny (real KITTI, 64 beams, `kitti` preset). The figures go to
`--out` (commit, date, machine, command beside them; rendered into docs/benchmarks.md).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from bench_mapping import KITTI_TINY  # eval/ is on the path: these run as eval/NAME.py
from provenance import ROOT, dataset, dataset_text, header, markdown_table, section, write_json
from rich.console import Console
from rich.table import Table

from nfslam.datasets import open_sequence
from nfslam.field import NeuralField
from nfslam.pipeline import Pipeline
from nfslam.runconfig import load_run_config


def mlp_bytes(in_dim: int, hidden: int, layers: int, out_dim: int) -> int:
    """float32 bytes of one level's MLP (as `nfslam.field.neural_field.Decoder` builds it)."""
    dims = [in_dim] + [hidden] * layers + [out_dim]
    return 4 * sum(a * b + b for a, b in zip(dims[:-1], dims[1:], strict=True))


def semantic_bytes(field: NeuralField, feature_dim: int, hidden: int, layers: int, used: bool) -> int:
    """Semantic tables + MLPs (+ codes) of `field`'s allocation with `feature_dim` features per corner."""
    rows = [g.num_corners if used else f.shape[0] for g, f in zip(field.grids, field.features, strict=True)]
    in_dim = 8 * feature_dim if field.corner_inputs == "concat" else feature_dim
    codes = 0 if field.semantic_codes is None else field.semantic_codes.numel() * 4
    nets = field.num_levels * mlp_bytes(in_dim, hidden, layers, field.semantic_dim)
    return int(sum(rows) * feature_dim * 4 + nets + codes)


COLUMNS = ("part", "used [B/m²]", "capacity [B/m²]", "used vs geometry")


def title(doc: dict) -> str:
    corners = " / ".join(f"{c:,}" for c in doc["corners_per_level"])
    area = f"mapped (mesh) area {doc['area_m2']:,.0f} m²"
    return f"{doc['sequence']} frames {doc['frames']}, {area}, corners per level {corners}"


def rows(doc: dict) -> list[list[str]]:
    """The table: bytes per mapped m² of the geometry and of each semantic feature dimension."""
    area, geo = doc["area_m2"], doc["geometry"]
    out = [[f"geometry (F={geo['feature_dim']}, index arrays)", f"{geo['used_bytes'] / area:,.0f}",
            f"{geo['capacity_bytes'] / area:,.0f}", "1.00×"]]  # fmt: skip
    for r in doc["semantics"]:
        out.append([f"semantics {doc['encoding']} (F_sem={r['feature_dim']})", f"{r['used_bytes'] / area:,.0f}",
                    f"{r['capacity_bytes'] / area:,.0f}", f"{r['used_bytes'] / geo['used_bytes']:.2f}×"])  # fmt: skip
    return out


def markdown(doc: dict) -> str:
    """docs/benchmarks.md's section: provenance and the bytes-per-m² table."""
    about = (
        "Bytes the semantic channels add per mapped m² (the mesh's surface area), beside the geometry's: the "
        "frames mapped with ground-truth poses, semantics on at the largest feature dimension; the other "
        "dimensions' bytes are exact from the same map. Used: rows in use; capacity: the tables as allocated."
    )
    data = f"- data: {dataset_text(doc['data'])}, sequence {doc['seq']}, preset `{doc['preset']}`"
    body = [f"{title(doc)}:", "", *markdown_table(COLUMNS, rows(doc))]
    return section("Semantic mapping's memory", about, doc, [data], body)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--root", type=Path, default=KITTI_TINY)
    parser.add_argument("--dataset", default="kitti")
    parser.add_argument("--seq", default="00")
    parser.add_argument("--config", default=None, help="preset or YAML (default: the dataset's default preset)")
    parser.add_argument("--frames", default="0:10")
    parser.add_argument("--feature-dims", type=int, nargs="+", default=[2, 4, 8])
    parser.add_argument("--encoding", default="onehot", choices=("onehot", "embedding"))
    parser.add_argument("--out", type=Path, default=ROOT / "eval" / "results" / "semantics.json")
    args = parser.parse_args(argv)

    from nfslam.runner import default_preset

    doc = header("semantics")
    sequence = open_sequence(args.dataset, args.root, args.seq)
    start, stop = (int(v) for v in args.frames.split(":"))
    biggest = max(args.feature_dims)
    overrides = {"semantics": {"enabled": True, "encoding": args.encoding, "feature_dim": biggest}}
    preset = args.config or default_preset(sequence)
    cfg = load_run_config(preset, overrides)
    pipeline = Pipeline(cfg, sequence, poses=np.asarray(sequence.gt_poses))
    for index in range(start, stop):  # no run directory: only the map's memory is measured
        pipeline.step(index)
    field = pipeline.field
    area = float(pipeline.mesh().get_surface_area())
    hidden, layers = cfg.semantics.hidden_dim, cfg.field.hidden_layers
    assert semantic_bytes(field, biggest, hidden, layers, used=False) == field.semantic_memory_bytes()
    assert semantic_bytes(field, biggest, hidden, layers, used=True) == field.semantic_memory_bytes(used=True)

    geo_capacity = field.memory_bytes() - field.semantic_memory_bytes()
    geo_used = sum(g.num_corners * field.feature_dim * 4 for g in field.grids)
    geo_used += sum(p.numel() * 4 for p in field.decoders.parameters())
    geo_used += sum(sum(t.numel() * t.element_size() for t in g.state().values()) for g in field.grids)
    doc.update({
        "data": dataset(args.root), "sequence": sequence.name, "seq": args.seq, "preset": str(preset),
        "frames": f"{start}:{stop}", "encoding": args.encoding, "area_m2": area,
        "corners_per_level": [int(c) for c in field.num_corners()],
        "geometry": {
            "feature_dim": field.feature_dim, "used_bytes": int(geo_used), "capacity_bytes": int(geo_capacity),
        },
        "semantics": [
            {"feature_dim": fd, "used_bytes": semantic_bytes(field, fd, hidden, layers, used=True),
             "capacity_bytes": semantic_bytes(field, fd, hidden, layers, used=False)}
            for fd in sorted(args.feature_dims)
        ],
    })  # fmt: skip
    table = Table(title=title(doc))
    for col in COLUMNS:
        table.add_column(col, justify="left" if col == "part" else "right")
    for row in rows(doc):
        table.add_row(*row)
    Console().print(table)
    write_json(args.out, doc)
    Console().print(f"wrote {args.out}", highlight=False)


if __name__ == "__main__":
    main()
