"""Semantic mapping's memory: bytes the semantic channels add per mapped m², beside the geometry's.

    python eval/bench_semantics.py [--root DIR] [--seq 00] [--config tiny] [--frames 0:10]
                                   [--feature-dims 2 4 8] [--encoding onehot]

Maps the frames with ground-truth poses and semantics on (`semantics.feature_dim` = the largest of
`--feature-dims`), meshes the field and divides by the mesh's surface area (the mapped m²). The feature
rows a map holds depend only on where points fell, not on what was learnt, so the semantic bytes of the
other feature dimensions are exact from the same map: corners × F × 4 bytes per level, plus the MLPs.
"Used" counts the rows in use, "capacity" the tables as allocated (they grow by doubling).
Default data: ../shared/data/kitti00_tiny (real KITTI, 64 beams, `kitti` preset).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from bench_mapping import KITTI_TINY  # eval/ is on the path: these run as eval/NAME.py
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--root", type=Path, default=KITTI_TINY)
    parser.add_argument("--dataset", default="kitti")
    parser.add_argument("--seq", default="00")
    parser.add_argument("--config", default=None, help="preset or YAML (default: the dataset's default preset)")
    parser.add_argument("--frames", default="0:10")
    parser.add_argument("--feature-dims", type=int, nargs="+", default=[2, 4, 8])
    parser.add_argument("--encoding", default="onehot", choices=("onehot", "embedding"))
    args = parser.parse_args()

    from nfslam.runner import default_preset

    sequence = open_sequence(args.dataset, args.root, args.seq)
    start, stop = (int(v) for v in args.frames.split(":"))
    biggest = max(args.feature_dims)
    overrides = {"semantics": {"enabled": True, "encoding": args.encoding, "feature_dim": biggest}}
    cfg = load_run_config(args.config or default_preset(sequence), overrides)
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
    table = Table(
        title=f"{sequence.name} frames {start}:{stop}, mapped (mesh) area {area:,.0f} m², "
        f"corners per level {' / '.join(f'{c:,}' for c in field.num_corners())}"
    )
    for col in ("part", "used [B/m²]", "capacity [B/m²]", "used vs geometry"):
        table.add_column(col, justify="left" if col == "part" else "right")
    table.add_row(f"geometry (F={field.feature_dim}, index arrays)", f"{geo_used / area:,.0f}",
                  f"{geo_capacity / area:,.0f}", "1.00×")  # fmt: skip
    for fd in sorted(args.feature_dims):
        used = semantic_bytes(field, fd, hidden, layers, used=True)
        cap = semantic_bytes(field, fd, hidden, layers, used=False)
        table.add_row(f"semantics {args.encoding} (F_sem={fd})", f"{used / area:,.0f}", f"{cap / area:,.0f}",
                      f"{used / geo_used:.2f}×")  # fmt: skip
    Console().print(table)


if __name__ == "__main__":
    main()
