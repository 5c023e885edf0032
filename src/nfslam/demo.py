"""The built-in demo of `nfslam run` with no dataset: the simulator's tiny preset (made once, in a cache
folder), SLAM on it with the tiny preset and a mesh, and the run's evaluation.

It lives apart from the CLI so that what the demo computes (its data, its figures, their metrics.json
entries) is a library call a test or a script can make as well; the CLI only prints the figures.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from nfslam.errors import InputError

if TYPE_CHECKING:  # evo and Open3D are heavy; only evaluate_demo needs them
    from nfslam.evaluation.ate import AteResult
    from nfslam.evaluation.mesh_metrics import MeshResult

DEMO_CACHE = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "nfslam"
DEMO_PRESET = "tiny"  # both the simulator's preset and the SLAM preset the demo runs with
DEMO_MESH_DENSITY = 2500.0  # samples per m² for the demo's mesh evaluation: seconds, not a minute


def is_demo(dataset: str, root: Path | None, seq: str | None) -> bool:
    """`nfslam run` names no data at all (no --root, --seq or $NFSLAM_KITTI_ROOT): it runs the demo."""
    return root is None and seq is None and dataset == "kitti" and not os.environ.get("NFSLAM_KITTI_ROOT")


def demo_data(announce: Callable[[str], None] | None = None) -> Path:
    """The simulator's tiny preset, written once into the cache folder; `announce` hears when it is made."""
    from nfslam.simulate import PRESETS, simulate

    out = DEMO_CACHE / "sim-tiny"
    if not (out / "simulation.yaml").is_file():
        if announce is not None:
            announce(f"simulating the tiny preset into {out} (once) ...")
        simulate(out, PRESETS[DEMO_PRESET], force=True)
    return out


@dataclass
class DemoFigures:
    """The demo run's evaluation; `mesh` is None when the mesh was not evaluated (`mesh_problem`: why,
    when its evaluation failed, e.g. a mesh off the ground truth after a tracking failure)."""

    ate: AteResult
    mesh: MeshResult | None
    mesh_problem: str | None
    fps: float | None


def evaluate_demo(run_dir: Path) -> DemoFigures:
    """ATE and mesh quality of the demo run, through the evaluation harness (also into metrics.json)."""
    from nfslam.evaluation.ate import evaluate_pair, pair_from_run
    from nfslam.evaluation.mesh_metrics import MeshEvalOptions, evaluate_mesh
    from nfslam.results import MESH, Run, write_metrics

    run = Run.load(run_dir)
    ate = evaluate_pair(pair_from_run(run))
    write_metrics(run_dir, "ate", ate.as_dict())
    mesh, problem = None, None
    if (run_dir / MESH).is_file() and run.sequence().gt_map is not None:
        try:
            options = MeshEvalOptions(sample_density=DEMO_MESH_DENSITY)
            mesh = evaluate_mesh(run_dir / MESH, run.sequence().gt_map, options)
        except InputError as exc:
            problem = exc.problem
        else:
            write_metrics(run_dir, "mesh", mesh.as_dict())
    return DemoFigures(ate=ate, mesh=mesh, mesh_problem=problem, fps=run.fps())
