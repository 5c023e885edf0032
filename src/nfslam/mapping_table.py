"""What `nfslam compare --mapping` computes: the paper's Table II on one sequence.

Four rows, each a run directory with a mesh.ply in the output folder (made, or reused when a finished run
of the same frames and configuration is there):

- nfslam with its own poses (`nfslam run --mesh`; the directory `compare` makes for Table I);
- nfslam with the ground-truth poses (`nfslam run --poses gt --mesh`, method `nfslam-map`);
- TSDF fusion (`baselines.tsdf`) at the ground-truth poses, and at KISS-ICP's (the kiss-icp run that
  `compare` makes): the paper's "SHINE (GT)" / "SHINE (ICP)" rows, with TSDF fusion standing in for the
  mapper that has no package.

Every mesh is evaluated by `eval-mesh`'s protocol (`evaluation.mesh_batch`) against the dataset's
ground-truth map; a sequence without one (KITTI) keeps its quality cells empty rather than compared with
anything less. Time and memory are what the run directories record per frame.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from nfslam.comparison import Selection, is_complete, run_or_reuse
from nfslam.datasets import Sequence
from nfslam.errors import InputError
from nfslam.evaluation.tables import MESH_COLUMNS, Column, emphasise_best
from nfslam.results import MESH, Run, run_dir_name, to_plain

if TYPE_CHECKING:
    from nfslam.baselines import BaselineSettings
    from nfslam.evaluation.mesh_metrics import MeshEvalOptions
    from nfslam.runconfig import RunConfig

Start = Callable[[str, int], Callable[[int], None]]  # a progress task per run: (label, frames) → per frame
QUALITY = ("acc_cm", "comp_cm", "cl1_cm", "cl2_cm", "fscore_percent")


@dataclass(frozen=True)
class MappingRow:
    """One row: its label, the run directory's method and tag, and where its poses come from."""

    label: str
    method: str
    tag: str | None
    poses: str  # "own" (the method's tracking), "gt" or "kiss-icp"


ROWS = (
    MappingRow("nfslam", "nfslam", None, "own"),
    MappingRow("nfslam (GT)", "nfslam-map", None, "gt"),
    MappingRow("TSDF (GT)", "tsdf", "gt", "gt"),
    MappingRow("TSDF (KISS-ICP)", "tsdf", "kiss-icp", "kiss-icp"),
)

COLUMNS = [
    Column("method", "Method", numeric=False),
    *(c for c in MESH_COLUMNS if c.key in QUALITY),
    Column("time_s", "time [s]", "{:.1f}"),
    Column("memory_mib", "memory [MiB]", "{:.1f}"),
]

NOTE_COSTS = (
    "time: tracking + mapping per frame, summed (TSDF (KISS-ICP): KISS-ICP's registration + fusion), mesh "
    "extraction not counted; memory: the map's largest allocation (nfslam: field + mapper state; TSDF: voxel blocks)"
)


@dataclass(frozen=True)
class MappingRequest:
    """Where the runs go and what they are made with (as `compare` takes them)."""

    output: Path = Path("results")
    rerun: bool = False
    baseline_config: Path | None = None  # the baselines' and the TSDF's parameters
    config: str | None = None  # nfslam's preset; None: the dataset's default


@dataclass
class MappingRuns:
    """The run directory of each row label, and what was done to get it."""

    runs: dict[str, Path] = field(default_factory=dict)
    ran: list[str] = field(default_factory=list)
    reused: list[str] = field(default_factory=list)
    failed: dict[str, str] = field(default_factory=dict)  # label: why it could not run


@dataclass
class _Plan:
    """What the rows of one table share: the selection, the request, the configurations, the progress."""

    sequence: Sequence
    span: tuple[int, int]
    request: MappingRequest
    slam: RunConfig
    settings: BaselineSettings
    start: Start


def check_mapping_input(sequence: Sequence, gt_map: Path | None = None) -> None:
    """InputError, before any work, where the table cannot be made: no ground-truth poses (the GT rows and
    the placement of every row in the reference's world need them), or a --gt-map that is not a file."""
    if sequence.gt_poses is None:
        problem = f"--mapping: sequence {sequence.name} has no ground-truth poses (the GT rows need them)"
        raise InputError(Path(sequence.root), problem)
    if gt_map is not None and not Path(gt_map).is_file():
        raise InputError(gt_map, "--gt-map: not a file (a ground-truth mesh or point cloud)")


def mapping_runs(selection: Selection, request: MappingRequest, start: Start | None = None) -> MappingRuns:
    """Each row's run on `selection` in `request.output`, made or reused; `start(label, frames)` gives
    the per-frame callback of each run started (a progress bar's task)."""
    from nfslam.baselines import load_baseline_settings
    from nfslam.runconfig import load_run_config
    from nfslam.runner import default_preset

    sequence, span = selection
    slam = load_run_config(request.config or default_preset(sequence))
    settings = load_baseline_settings(request.baseline_config)
    plan = _Plan(sequence, span, request, slam, settings, start or (lambda _label, _n: lambda _i: None))
    out = MappingRuns()
    for row in ROWS:
        _row_run(row, plan, out)
    return out


def _row_run(row: MappingRow, plan: _Plan, out: MappingRuns) -> None:
    """Reuse `row`'s finished run with a mesh, or make it; a row that cannot be made says why."""
    run_dir = plan.request.output / run_dir_name(plan.sequence, row.method, row.tag)
    label = f"{row.label} on {plan.sequence.name}"
    source = _kiss_source(plan, out) if row.poses == "kiss-icp" else None
    if isinstance(source, str):
        out.failed[label] = source
        return
    wanted = to_plain(_config(row, plan, source))
    if not plan.request.rerun and has_mesh_run(run_dir, plan.sequence, plan.span, wanted, row.poses == "gt"):
        out.reused.append(label)
    else:
        _make(row, run_dir, plan, source, plan.start(label, plan.span[1] - plan.span[0]))
        out.ran.append(label)
    out.runs[row.label] = run_dir


def has_mesh_run(run_dir: Path, sequence: Sequence, span: tuple[int, int], config: dict, gt: bool) -> bool:
    """A finished run with a mesh over these frames, made with `config` (`comparison.is_complete`); with
    `gt`, its poses are the ground truth's too (`nfslam run --poses FILE` writes the same directory)."""
    if not is_complete(run_dir, sequence, span, config) or not (run_dir / MESH).is_file():
        return False
    if not gt:
        return True
    expected = sequence.to_gt_file_frame(np.asarray(sequence.gt_poses)[span[0] : span[1]])
    return bool(np.allclose(Run.load(run_dir).poses, expected, atol=1e-5))


def _config(row: MappingRow, plan: _Plan, source: dict | None) -> dict:
    """The configuration `row`'s run records in run.yaml (what a reused run must have been made with)."""
    from nfslam.baselines.tsdf import METHOD
    from nfslam.runconfig import config_dict

    if row.method != METHOD:
        return config_dict(plan.slam)
    return {"baseline": METHOD, "settings": plan.settings.tsdf, "poses": source or {"name": "gt"}}


def _kiss_source(plan: _Plan, out: MappingRuns) -> dict | str:
    """The kiss-icp run that TSDF (KISS-ICP) fuses at (made or reused as `compare` does), as the pose
    source its run.yaml records; the reason when it cannot run."""
    got = run_or_reuse(
        [(plan.sequence, plan.span)], ["kiss-icp"], plan.request.output, plan.request.rerun,
        plan.request.baseline_config, None, plan.start,
    )  # fmt: skip
    out.ran += got.ran
    out.reused += got.reused
    if got.failed:
        return f"kiss-icp: {next(iter(got.failed.values()))}"
    run = got.runs[("kiss-icp", plan.sequence.name)]
    return {"name": "kiss-icp", "run": run.run_dir.name, "finished": run.info.get("finished")}


def _make(row: MappingRow, run_dir: Path, plan: _Plan, source: dict | None, on_frame: Callable[[int], None]) -> None:
    """Run `row` into `run_dir` (replacing what is there), its mesh included."""
    from nfslam.baselines.tsdf import METHOD, run_tsdf
    from nfslam.pipeline import given_poses
    from nfslam.runner import run_pipeline

    sequence, span = plan.sequence, plan.span
    if row.method != METHOD:
        known = given_poses(sequence, "gt") if row.poses == "gt" else None
        run_pipeline(
            plan.slam, sequence, run_dir, span, row.method, poses=known, overwrite=True, mesh=True,
            on_frame=lambda r: on_frame(r.index),
        )  # fmt: skip
        return
    poses, track_ms = _tsdf_poses(plan, source)
    run_tsdf(sequence, run_dir, plan.settings.tsdf, poses, span, source or {"name": "gt"}, track_ms, on_frame)


def _tsdf_poses(plan: _Plan, source: dict | None) -> tuple[np.ndarray, np.ndarray | None]:
    """The poses TSDF fusion runs at (`T_world_lidar` per frame of the span) and the time they took: the
    ground truth's (no time), or those of the odometry run `source` names, converted from its pose file's
    frame (the ground-truth file's) to nfslam's LiDAR world, with its registration times."""
    start, stop = plan.span
    if source is None:
        return np.asarray(plan.sequence.gt_poses)[start:stop], None
    run = Run.load(plan.request.output / source["run"])
    return plan.sequence.from_gt_file_frame(run.poses), run.timings.get("track_ms")


def mapping_table(
    runs: MappingRuns,
    sequence: Sequence,
    options: MeshEvalOptions,
    gt_map: Path | None = None,
    note: Callable[[str], None] = lambda _text: None,
) -> tuple[list[dict], list[Column]]:
    """The rows (every row of `ROWS`, '–' where a run or a reference is missing) and columns of the
    table, best values emphasised; each mesh is evaluated against `gt_map` or the dataset's map (its
    figures also go into the run's metrics.json, as `eval-mesh` writes them)."""
    quality = _quality(runs, sequence, options, gt_map, note)
    rows = []
    for row in ROWS:
        run_dir = runs.runs.get(row.label)
        cells: dict = {"method": row.label, **quality.get(row.label, {})}
        if run_dir is not None:
            cells.update(run_costs(Run.load(run_dir)))
        rows.append({c.key: cells.get(c.key) for c in COLUMNS})
    emphasise_best(rows, [c.key for c in COLUMNS[1:]], higher={"fscore_percent"})
    note(NOTE_COSTS)
    return rows, COLUMNS


def _quality(
    runs: MappingRuns, sequence: Sequence, options: MeshEvalOptions, gt_map: Path | None, note: Callable[[str], None]
) -> dict[str, dict]:
    """Each run's quality cells (`QUALITY`) by row label, through eval-mesh's batch (one ground truth
    loaded for all); none, and a note saying so, where there is no reference."""
    from nfslam.evaluation.mesh_batch import MeshRequest, evaluate_meshes
    from nfslam.evaluation.tables import mesh_row

    if gt_map is None and sequence.gt_map is None:
        note(
            f"{sequence.name} has no ground-truth map, so Acc, Comp, C-L1, C-L2 and F are left empty (–); "
            "give one with --gt-map FILE (a mesh or cloud in the LiDAR frame of the sequence's first scan)"
        )
        return {}
    labels = list(runs.runs)
    evaluated = evaluate_meshes([runs.runs[label] for label in labels], options, MeshRequest(gt=gt_map), note)
    return {label: mesh_row(label, e.result) for label, e in zip(labels, evaluated, strict=True)}


def run_costs(run: Run) -> dict[str, float | None]:
    """Total time (s, tracking + mapping per frame) and the map's largest memory (MiB) a run recorded;
    None where it recorded none."""
    t = run.timings
    if not t or not len(t["track_ms"]):
        return {"time_s": None, "memory_mib": None}
    memory = float(np.max(t["map_mib"]))
    return {"time_s": float(np.sum(t["track_ms"]) + np.sum(t["map_ms"])) / 1000.0, "memory_mib": memory or None}
