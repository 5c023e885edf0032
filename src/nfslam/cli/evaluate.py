"""`nfslam eval-ate` and `nfslam eval-mesh`: parse, call `nfslam.evaluation`, print.

Tables go to stdout (so `--csv > table.csv` stays clean); notes and "wrote …" lines go to stderr. Heavy
imports (evo, Open3D, matplotlib) happen inside the commands, so other commands do not pay for them.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from nfslam.cli import app
from nfslam.cli.console import console, err_console
from nfslam.cli.options import CsvOpt, MarkdownOpt, table_style
from nfslam.errors import InputError


def _note(text: str) -> None:
    err_console.print(f"[dim]note:[/] {text}", highlight=False, soft_wrap=True)


SaveOpt = Annotated[
    bool, typer.Option("--save/--no-save", help="Write the figures into each run directory's metrics.json.")
]


@app.command("eval-ate")
def eval_ate(
    paths: Annotated[
        list[Path],
        typer.Argument(
            help="Run directories, folders of them (searched recursively), or pose files (these need --gt).",
            show_default=False,
        ),
    ],
    gt: Annotated[
        Path | None,
        typer.Option(
            "--gt",
            help="Ground-truth pose file (KITTI 3×4 or TUM). Required for pose files; for run directories it "
            "replaces the dataset's own ground truth (sliced to the run's frame range when longer).",
        ),
    ] = None,
    fmt: Annotated[str, typer.Option("--format", help="Pose file format: auto (detected), kitti or tum.")] = "auto",
    align: Annotated[
        str,
        typer.Option(
            "--align",
            help="Alignment before ATE: se3 (Umeyama, as evo_ape -a), sim3 (with scale, as -as), origin "
            "(first poses), none.",
        ),
    ] = "se3",
    allow_partial: Annotated[
        bool,
        typer.Option("--allow-partial", help="Evaluate the common prefix when pose counts differ."),
    ] = False,
    max_diff: Annotated[
        float, typer.Option("--t-max-diff", help="TUM files: largest timestamp difference to associate (s).")
    ] = 0.01,
    markdown: MarkdownOpt = False,
    csv: CsvOpt = False,
    plot: Annotated[
        bool, typer.Option("--plot", help="Write ate.png per run: top view coloured by error, error over distance.")
    ] = False,
    plot_dir: Annotated[
        Path | None,
        typer.Option(
            "--plot-dir",
            help="Folder for the plots (default: each run directory; for pose files the current folder).",
        ),
    ] = None,
    save: SaveOpt = True,
) -> None:
    """Trajectory accuracy: ATE (after alignment), per-frame RPE and KITTI drift, via evo's metrics."""
    from nfslam.evaluation.ate import ALIGNMENTS, evaluate_pair, pair_from_files, pair_from_run
    from nfslam.evaluation.tables import ATE_COLUMNS, ate_row, render
    from nfslam.results import Run, runs_in, write_metrics

    style = table_style(markdown, csv)
    if align not in ALIGNMENTS:
        raise InputError(None, f"--align '{align}' unknown (use one of {', '.join(ALIGNMENTS)})")
    if fmt not in ("auto", "kitti", "tum"):
        raise InputError(None, f"--format '{fmt}' unknown (use auto, kitti or tum)")
    if plot_dir is not None and not plot_dir.is_dir():
        raise InputError(plot_dir, "plot folder does not exist")

    pairs = []
    for path in paths:
        if path.is_file():
            if gt is None:
                raise InputError(path, "a pose file needs a ground truth: pass --gt FILE")
            pairs.append(pair_from_files(path, gt, fmt, allow_partial, max_diff))
            continue
        if not path.exists():
            raise InputError(path, "does not exist")
        for run_dir in runs_in(path):
            pairs.append(pair_from_run(Run.load(run_dir), gt, fmt, allow_partial, max_diff))

    rows = []
    for pair in pairs:
        result = evaluate_pair(pair, align)
        rows.append(ate_row(result))
        for note in pair.notes:
            _note(f"{pair.name}: {note}")
        if pair.run_dir is not None and save:
            write_metrics(pair.run_dir, "ate", result.as_dict())
        if plot:
            from nfslam.evaluation.plots import plot_ate

            if pair.run_dir is not None:
                target = (plot_dir / f"{pair.name}_ate.png") if plot_dir else pair.run_dir / "ate.png"
            else:
                target = (plot_dir or Path.cwd()) / f"{Path(pair.name).stem}_ate.png"
            plot_ate(result, target)
            err_console.print(f"wrote {target}", highlight=False, soft_wrap=True)
    render(rows, ATE_COLUMNS, style, console, title=f"ATE ({align} alignment)")


@app.command("eval-mesh")
def eval_mesh(
    preds: Annotated[
        list[Path],
        typer.Argument(
            help="Predicted meshes or point clouds (PLY), or run directories holding mesh.ply (or folders of them).",
            show_default=False,
        ),
    ],
    gt: Annotated[
        Path | None,
        typer.Option(
            "--gt",
            help="Ground-truth mesh or point cloud. Default for run directories: the dataset's map "
            "(simulator gt_cloud.ply / gt_mesh.ply, MaiCity gt_map_pc_mai.ply), assumed in the run's LiDAR "
            "world frame.",
        ),
    ] = None,
    voxel: Annotated[float, typer.Option("--voxel", help="Voxel down-sampling of both sides (m); 0: off.")] = 0.02,
    acc_trunc: Annotated[
        float, typer.Option("--acc-trunc", help="Accuracy ignores predicted points farther than this (m).")
    ] = 0.2,
    comp_trunc: Annotated[
        float, typer.Option("--comp-trunc", help="Completeness clamps ground-truth distances at this (m).")
    ] = 2.0,
    threshold: Annotated[
        float, typer.Option("--threshold", help="Precision / recall / F-score distance threshold (m).")
    ] = 0.1,
    crop: Annotated[
        bool, typer.Option("--crop/--no-crop", help="Crop the prediction to the ground truth's bounding box.")
    ] = True,
    crop_margin: Annotated[
        float, typer.Option("--crop-margin", help="Enlarge the crop box by this on every axis (m).")
    ] = 0.02,
    sample_density: Annotated[
        float, typer.Option("--sample-density", help="Mesh sampling density (points per m²).")
    ] = 10_000.0,
    sample_points: Annotated[
        int | None, typer.Option("--sample-points", help="Sample exactly this many points per mesh instead.")
    ] = None,
    max_points: Annotated[
        int,
        typer.Option("--max-points", help="Most points sampled at once (larger meshes: in down-sampled pieces)."),
    ] = 10_000_000,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the uniform mesh sampler.")] = 0,
    markdown: MarkdownOpt = False,
    csv: CsvOpt = False,
    save_errors: Annotated[
        Path | None,
        typer.Option("--save-errors", help="Write the evaluated predicted points coloured by error (PLY)."),
    ] = None,
    semantics: Annotated[
        bool,
        typer.Option(
            "--semantics",
            help="Also per-class and mean IoU of the class-labelled mesh (a run made with --semantics --mesh) "
            "against labelled ground truth (simulator gt_cloud.label, else the run's labelled scans at "
            "ground-truth poses), by nearest-neighbour transfer.",
        ),
    ] = False,
    semantic_plot: Annotated[
        Path | None,
        typer.Option("--semantic-plot", help="With --semantics: write a top view of the class-coloured mesh (PNG)."),
    ] = None,
    semantic_max_dist: Annotated[
        float,
        typer.Option("--semantic-max-dist", help="Ground-truth points farther from the mesh are unmapped (m)."),
    ] = 0.5,
    save: SaveOpt = True,
) -> None:
    """Map quality (SHINE-Mapping / PIN-SLAM protocol): accuracy, completeness, Chamfer-L1/L2, P/R/F;
    with --semantics also per-class IoU."""
    from nfslam.evaluation.mesh_metrics import (
        MeshEvalOptions,
        evaluate_geometries,
        load_geometry,
    )
    from nfslam.evaluation.mesh_metrics import save_errors as write_errors
    from nfslam.evaluation.tables import MESH_COLUMNS, mesh_row, render
    from nfslam.results import MESH, Run, runs_in, write_metrics

    style = table_style(markdown, csv)
    options = MeshEvalOptions(
        voxel=voxel,
        acc_trunc=acc_trunc,
        comp_trunc=comp_trunc,
        threshold=threshold,
        crop=crop,
        crop_margin=crop_margin,
        sample_density=sample_density,
        sample_points=sample_points,
        max_points=max_points,
        seed=seed,
    )
    options.check()

    labelled_gt: dict[Path, Any] = {}  # run directory → its labelled ground truth, when already built
    # (prediction file, ground-truth file, run directory or None, label)
    jobs: list[tuple[Path, Path, Path | None, str]] = []
    for pred in preds:
        if pred.is_dir():
            for run_dir in runs_in(pred):
                mesh = run_dir / MESH
                if not mesh.is_file():
                    raise InputError(run_dir, f"run directory holds no {MESH}")
                gt_file = gt
                if gt_file is None:
                    seq = Run.load(run_dir).sequence()
                    if seq.gt_map is not None:
                        gt_file = Path(seq.gt_map)
                    elif semantics:  # KITTI: the labelled scans at ground-truth poses are the reference
                        gt_file = _scan_ground_truth(run_dir, semantic_max_dist, labelled_gt)
                    else:
                        raise InputError(
                            run_dir, f"the run's dataset ({seq.name} at {seq.root}) has no ground-truth map; pass --gt"
                        )
                jobs.append((mesh, gt_file, run_dir, run_dir.name))
        else:
            if gt is None:
                raise InputError(pred, "a mesh or point cloud file needs a ground truth: pass --gt FILE")
            jobs.append((pred, gt, None, pred.name))
    if save_errors is not None and len(jobs) != 1:
        raise InputError(save_errors, f"--save-errors takes one prediction, {len(jobs)} were given")
    sem_options = None
    if semantics:
        from nfslam.evaluation.semantic_metrics import SemanticEvalOptions
        from nfslam.mesh import MESH_LABELS

        sem_options = SemanticEvalOptions(max_distance=semantic_max_dist)
        sem_options.check()
        for pred_file, _, run_dir, _ in jobs:
            if run_dir is None:
                raise InputError(pred_file, "--semantics evaluates run directories (their mesh_labels.npy)")
            if not (run_dir / MESH_LABELS).is_file():
                raise InputError(run_dir / MESH_LABELS, "missing: the run was made without --semantics --mesh")
        if semantic_plot is not None and len(jobs) != 1:
            raise InputError(semantic_plot, f"--semantic-plot takes one run, {len(jobs)} were given")
    elif semantic_plot is not None:
        raise InputError(semantic_plot, "--semantic-plot needs --semantics")
    semantic_results = []

    gt_cache: dict[Path, object] = {}
    rows = []
    for pred_file, gt_file, run_dir, label in jobs:
        key = gt_file.resolve() if gt_file.exists() else gt_file
        if key not in gt_cache:
            gt_cache[key] = load_geometry(gt_file, options)
        result = evaluate_geometries(load_geometry(pred_file, options, seed_offset=1), gt_cache[key], options)  # type: ignore[arg-type]
        rows.append(mesh_row(label, result))
        for note in result.notes:
            _note(f"{label}: {note}")
        if result.ignored:
            _note(
                f"{label}: accuracy ignored {result.ignored} of {result.pred_points} predicted points "
                f"({result.ignored_percent:.2f} %) farther than {acc_trunc} m from the ground truth"
            )
        if run_dir is not None and save:
            write_metrics(run_dir, "mesh", result.as_dict())
        if save_errors is not None:
            write_errors(result, save_errors)
            err_console.print(f"wrote {save_errors}", highlight=False, soft_wrap=True)
        if sem_options is not None and run_dir is not None:
            semantic_results.append(
                (label, _semantic_eval(run_dir, pred_file, sem_options, save, labelled_gt.get(run_dir)))
            )
            if semantic_plot is not None:
                from nfslam.evaluation.semantic_metrics import read_labelled_mesh
                from nfslam.evaluation.semantic_plot import plot_semantic_top_view

                mesh_pts = read_labelled_mesh(pred_file, run_dir / MESH_LABELS)
                title = f"{label}: predicted classes (mean IoU {semantic_results[-1][1].mean_iou:.1f} %)"
                plot_semantic_top_view(mesh_pts.points, mesh_pts.classes, semantic_plot, title)
                err_console.print(f"wrote {semantic_plot}", highlight=False, soft_wrap=True)
    render(rows, MESH_COLUMNS, style, console, title="Mesh quality")
    for label, sem in semantic_results:
        _render_semantics(label, sem, style)


SCAN_GT = "gt_scans.ply"


def _scan_ground_truth(run_dir: Path, max_dist: float, cache: dict[Path, Any]) -> Path:
    """For a dataset without a ground-truth map (KITTI): write the run's labelled scans, aggregated at the
    ground-truth poses, as `gt_scans.ply` in the run directory, to be the geometric reference as well."""
    import open3d as o3d

    from nfslam.evaluation.semantic_metrics import SemanticEvalOptions, run_ground_truth
    from nfslam.results import Run

    labelled = run_ground_truth(Run.load(run_dir), SemanticEvalOptions(max_distance=max_dist))
    cache[run_dir] = labelled
    path = run_dir / SCAN_GT
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(labelled.points))
    if not o3d.io.write_point_cloud(str(path), cloud):
        raise InputError(path, "Open3D could not write the aggregated ground-truth scans")
    _note(f"{run_dir.name}: no ground-truth map; geometry is compared with the labelled scans ({path.name})")
    return path


def _semantic_eval(run_dir: Path, mesh_file: Path, options: Any, save: bool, gt: Any = None) -> Any:
    """Per-class IoU of one run's labelled mesh (into metrics.json as "semantics")."""
    from nfslam.evaluation.semantic_metrics import read_labelled_mesh, run_ground_truth, semantic_iou
    from nfslam.mesh import MESH_LABELS
    from nfslam.results import Run, write_metrics

    pred = read_labelled_mesh(mesh_file, run_dir / MESH_LABELS)
    result = semantic_iou(pred, gt if gt is not None else run_ground_truth(Run.load(run_dir), options), options)
    for note in result.notes:
        _note(f"{run_dir.name}: {note}")
    if save:
        write_metrics(run_dir, "semantics", result.as_dict())
    return result


def _render_semantics(label: str, result: Any, style: str) -> None:
    from nfslam.evaluation.semantic_metrics import semantic_rows
    from nfslam.evaluation.tables import Column, render

    columns = [
        Column("class", "class", numeric=False),
        Column("gt_points", "GT pts"),
        Column("iou", "IoU [%]", "{:.1f}"),
    ]
    r: Any = result  # a SemanticResult
    render(semantic_rows(r), columns, style, console, title=f"Semantic IoU: {label}")
    if style == "rich":
        console.print(
            f"mean IoU {r.mean_iou:.1f} %, point accuracy {r.accuracy:.1f} %; {r.coverage:.1f} % of "
            f"{r.total} labelled GT points lie within {r.options.max_distance} m of the mesh",
            highlight=False,
        )
    _note(f"{label}: semantic ground truth: {r.gt_source}")
