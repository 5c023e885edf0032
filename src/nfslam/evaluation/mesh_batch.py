"""`nfslam eval-mesh` as a library call: many predictions (meshes, point clouds, run directories or folders
of them), each paired with its ground truth, evaluated by the mesh protocol (`mesh_metrics`) and, with
semantics, by per-class IoU (`semantic_metrics`), and recorded in its run's metrics.json.

A run directory's ground truth is its dataset's map; where the dataset has none (KITTI) and semantics are
asked for, the run's labelled scans at the ground-truth poses are written as `gt_scans.ply` beside the run
and serve as the geometric reference too. The command only parses and prints; notes and files written go
to the caller's `note` and `wrote`, in the order they happen.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from nfslam.errors import InputError
from nfslam.evaluation.mesh_metrics import MeshEvalOptions, MeshResult, evaluate_geometries, load_geometry
from nfslam.results import MESH, Run, runs_in, write_metrics

if TYPE_CHECKING:
    from nfslam.evaluation.semantic_metrics import LabelledPoints, SemanticEvalOptions, SemanticResult

SCAN_GT = "gt_scans.ply"
Say = Callable[[str], None]
Wrote = Callable[[Path], None]


@dataclass(frozen=True)
class MeshRequest:
    """What to compare with and what to write, as `nfslam eval-mesh` takes it."""

    gt: Path | None = None  # a ground-truth mesh or cloud: needed for files, replaces a run's own
    save: bool = True  # into each run directory's metrics.json
    save_errors: Path | None = None  # the one prediction's points coloured by error (PLY)
    semantics: bool = False  # also per-class IoU of a run's class-labelled mesh
    semantic_plot: Path | None = None  # with semantics: the one run's class-coloured top view (PNG)
    semantic_max_dist: float = 0.5  # ground-truth points farther from the mesh are unmapped (m)


@dataclass
class MeshJob:
    """One prediction file and its ground truth (`run_dir`: the run it belongs to, if any)."""

    pred: Path
    gt: Path
    run_dir: Path | None
    label: str


@dataclass
class MeshEvaluation:
    label: str
    result: MeshResult
    semantics: SemanticResult | None = None


@dataclass
class _Context:
    """What the jobs share: the options, the ground truths already loaded, and the callbacks."""

    options: MeshEvalOptions
    request: MeshRequest
    note: Say
    wrote: Wrote
    semantic: SemanticEvalOptions | None = None
    geometries: dict[Path, Any] = field(default_factory=dict)  # ground-truth file → loaded geometry
    labelled: dict[Path, LabelledPoints] = field(default_factory=dict)  # run directory → labelled ground truth


def evaluate_meshes(
    preds: list[Path],
    options: MeshEvalOptions,
    request: MeshRequest,
    note: Say = lambda _text: None,
    wrote: Wrote = lambda _path: None,
) -> list[MeshEvaluation]:
    """Every prediction in `preds` against its ground truth; all jobs are resolved and checked before the
    first is evaluated, so that a bad input fails before any work."""
    options.check()
    context = _Context(options, request, note, wrote)
    jobs = _mesh_jobs(preds, context)
    context.semantic = _check_jobs(jobs, request)
    return [_evaluate(job, context) for job in jobs]


def _mesh_jobs(preds: list[Path], context: _Context) -> list[MeshJob]:
    """A job per file, and per run directory below each folder (its mesh.ply against its ground truth)."""
    r = context.request
    jobs = []
    for pred in preds:
        if not pred.is_dir():
            if r.gt is None:
                raise InputError(pred, "a mesh or point cloud file needs a ground truth: pass --gt FILE")
            jobs.append(MeshJob(pred, r.gt, None, pred.name))
            continue
        for run_dir in runs_in(pred):
            mesh = run_dir / MESH
            if not mesh.is_file():
                raise InputError(run_dir, f"run directory holds no {MESH}")
            gt = r.gt if r.gt is not None else _run_ground_truth(run_dir, context)
            jobs.append(MeshJob(mesh, gt, run_dir, run_dir.name))
    return jobs


def _run_ground_truth(run_dir: Path, context: _Context) -> Path:
    """A run's default ground truth: its dataset's map, else (with semantics) its labelled scans."""
    seq = Run.load(run_dir).sequence()
    if seq.gt_map is not None:
        return Path(seq.gt_map)
    if context.request.semantics:  # KITTI: the labelled scans at ground-truth poses are the reference
        return _scan_ground_truth(run_dir, context)
    raise InputError(run_dir, f"the run's dataset ({seq.name} at {seq.root}) has no ground-truth map; pass --gt")


def _scan_ground_truth(run_dir: Path, context: _Context) -> Path:
    """For a dataset without a ground-truth map (KITTI): write the run's labelled scans, aggregated at the
    ground-truth poses, as `gt_scans.ply` in the run directory, to be the geometric reference as well."""
    import open3d as o3d

    from nfslam.evaluation.semantic_metrics import SemanticEvalOptions, run_ground_truth

    max_dist = context.request.semantic_max_dist
    labelled = run_ground_truth(Run.load(run_dir), SemanticEvalOptions(max_distance=max_dist))
    context.labelled[run_dir] = labelled
    path = run_dir / SCAN_GT
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(labelled.points))
    if not o3d.io.write_point_cloud(str(path), cloud):
        raise InputError(path, "Open3D could not write the aggregated ground-truth scans")
    context.note(f"{run_dir.name}: no ground-truth map; geometry is compared with the labelled scans ({path.name})")
    return path


def _check_jobs(jobs: list[MeshJob], request: MeshRequest) -> SemanticEvalOptions | None:
    """InputError where the options do not fit the jobs; the semantic options when semantics are on."""
    if request.save_errors is not None and len(jobs) != 1:
        raise InputError(request.save_errors, f"--save-errors takes one prediction, {len(jobs)} were given")
    if not request.semantics:
        if request.semantic_plot is not None:
            raise InputError(request.semantic_plot, "--semantic-plot needs --semantics")
        return None
    from nfslam.evaluation.semantic_metrics import SemanticEvalOptions
    from nfslam.mesh import MESH_LABELS

    options = SemanticEvalOptions(max_distance=request.semantic_max_dist)
    options.check()
    for job in jobs:
        if job.run_dir is None:
            raise InputError(job.pred, "--semantics evaluates run directories (their mesh_labels.npy)")
        if not (job.run_dir / MESH_LABELS).is_file():
            raise InputError(job.run_dir / MESH_LABELS, "missing: the run was made without --semantics --mesh")
    if request.semantic_plot is not None and len(jobs) != 1:
        raise InputError(request.semantic_plot, f"--semantic-plot takes one run, {len(jobs)} were given")
    return options


def _evaluate(job: MeshJob, context: _Context) -> MeshEvaluation:
    """One job: its geometry figures (saved, with errors written if asked) and its semantic IoU."""
    from nfslam.evaluation.mesh_metrics import save_errors

    options, request = context.options, context.request
    key = job.gt.resolve() if job.gt.exists() else job.gt
    if key not in context.geometries:
        context.geometries[key] = load_geometry(job.gt, options)
    pred = load_geometry(job.pred, options, seed_offset=1)
    result = evaluate_geometries(pred, context.geometries[key], options, keep_errors=request.save_errors is not None)
    for text in result.notes:
        context.note(f"{job.label}: {text}")
    if result.ignored:
        context.note(
            f"{job.label}: accuracy ignored {result.ignored} of {result.pred_points} predicted points "
            f"({result.ignored_percent:.2f} %) farther than {options.acc_trunc} m from the ground truth"
        )
    if job.run_dir is not None and request.save:
        write_metrics(job.run_dir, "mesh", result.as_dict())
    if request.save_errors is not None:
        save_errors(result, request.save_errors)
        context.wrote(request.save_errors)
    evaluation = MeshEvaluation(job.label, result)
    if context.semantic is not None and job.run_dir is not None:
        evaluation.semantics = _semantic_eval(job, context)
    return evaluation


def _semantic_eval(job: MeshJob, context: _Context) -> SemanticResult:
    """Per-class IoU of one run's labelled mesh (into metrics.json as "semantics"), and its plot."""
    from nfslam.evaluation.semantic_metrics import read_labelled_mesh, run_ground_truth, semantic_iou
    from nfslam.mesh import MESH_LABELS

    assert job.run_dir is not None and context.semantic is not None
    run_dir, request = job.run_dir, context.request
    pred = read_labelled_mesh(job.pred, run_dir / MESH_LABELS)
    gt = context.labelled.get(run_dir)
    if gt is None:
        gt = run_ground_truth(Run.load(run_dir), context.semantic)
    result = semantic_iou(pred, gt, context.semantic)
    for text in result.notes:
        context.note(f"{run_dir.name}: {text}")
    if request.save:
        write_metrics(run_dir, "semantics", result.as_dict())
    if request.semantic_plot is not None:
        from nfslam.evaluation.semantic_plot import plot_semantic_top_view

        title = f"{job.label}: predicted classes (mean IoU {result.mean_iou:.1f} %)"
        plot_semantic_top_view(pred.points, pred.classes, request.semantic_plot, title)
        context.wrote(request.semantic_plot)
    return result
