"""`nfslam eval-ate` and `nfslam eval-mesh`: parse, call `nfslam.evaluation`, print.

Tables go to stdout (so `--csv > table.csv` stays clean); notes and "wrote …" lines go to stderr. Heavy
imports (evo, Open3D, matplotlib) happen inside the commands, so other commands do not pay for them.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from nfslam.cli import app
from nfslam.cli.console import console, err_console
from nfslam.cli.options import (
    AccTruncOpt,
    AlignOpt,
    AllowPartialOpt,
    AteGtOpt,
    AtePathsArg,
    CompTruncOpt,
    CropMarginOpt,
    CropOpt,
    CsvOpt,
    MarkdownOpt,
    MaxDiffOpt,
    MaxPointsOpt,
    MeshGtOpt,
    MeshPredsArg,
    PlotDirOpt,
    PlotOpt,
    PoseFormatOpt,
    SampleDensityOpt,
    SamplePointsOpt,
    SaveErrorsOpt,
    SaveOpt,
    SeedOpt,
    SemanticEvalOpt,
    SemanticMaxDistOpt,
    SemanticPlotOpt,
    ThresholdOpt,
    VoxelOpt,
    table_style,
)


def _note(text: str) -> None:
    err_console.print(f"[dim]note:[/] {text}", highlight=False, soft_wrap=True)


def _wrote(path: Path) -> None:
    err_console.print(f"wrote {path}", highlight=False, soft_wrap=True)


@app.command("eval-ate")
def eval_ate(
    paths: AtePathsArg,
    gt: AteGtOpt = None,
    fmt: PoseFormatOpt = "auto",
    align: AlignOpt = "se3",
    allow_partial: AllowPartialOpt = False,
    max_diff: MaxDiffOpt = 0.01,
    markdown: MarkdownOpt = False,
    csv: CsvOpt = False,
    plot: PlotOpt = False,
    plot_dir: PlotDirOpt = None,
    save: SaveOpt = True,
) -> None:
    """Trajectory accuracy: ATE (after alignment), per-frame RPE and KITTI drift, via evo's metrics."""
    from nfslam.evaluation.ate_batch import AteRequest, evaluate_trajectories
    from nfslam.evaluation.tables import ATE_COLUMNS, ate_row, render

    style = table_style(markdown, csv)
    request = AteRequest(
        gt=gt, fmt=fmt, align=align, allow_partial=allow_partial, max_diff=max_diff, save=save, plot=plot,
        plot_dir=plot_dir,
    )  # fmt: skip
    results = evaluate_trajectories(paths, request, note=_note, wrote=_wrote)
    render([ate_row(result) for result in results], ATE_COLUMNS, style, console, title=f"ATE ({align} alignment)")


@app.command("eval-mesh")
def eval_mesh(
    preds: MeshPredsArg,
    gt: MeshGtOpt = None,
    voxel: VoxelOpt = 0.02,
    acc_trunc: AccTruncOpt = 0.2,
    comp_trunc: CompTruncOpt = 2.0,
    threshold: ThresholdOpt = 0.1,
    crop: CropOpt = True,
    crop_margin: CropMarginOpt = 0.02,
    sample_density: SampleDensityOpt = 10_000.0,
    sample_points: SamplePointsOpt = None,
    max_points: MaxPointsOpt = 10_000_000,
    seed: SeedOpt = 0,
    markdown: MarkdownOpt = False,
    csv: CsvOpt = False,
    save_errors: SaveErrorsOpt = None,
    semantics: SemanticEvalOpt = False,
    semantic_plot: SemanticPlotOpt = None,
    semantic_max_dist: SemanticMaxDistOpt = 0.5,
    save: SaveOpt = True,
) -> None:
    """Map quality (SHINE-Mapping / PIN-SLAM protocol): accuracy, completeness, Chamfer-L1/L2, P/R/F;
    with --semantics also per-class IoU."""
    from nfslam.evaluation.mesh_batch import MeshRequest, evaluate_meshes
    from nfslam.evaluation.mesh_metrics import MeshEvalOptions
    from nfslam.evaluation.tables import MESH_COLUMNS, mesh_row, render

    style = table_style(markdown, csv)
    options = MeshEvalOptions(
        voxel=voxel, acc_trunc=acc_trunc, comp_trunc=comp_trunc, threshold=threshold, crop=crop,
        crop_margin=crop_margin, sample_density=sample_density, sample_points=sample_points,
        max_points=max_points, seed=seed,
    )  # fmt: skip
    request = MeshRequest(
        gt=gt, save=save, save_errors=save_errors, semantics=semantics, semantic_plot=semantic_plot,
        semantic_max_dist=semantic_max_dist,
    )  # fmt: skip
    evaluated = evaluate_meshes(preds, options, request, note=_note, wrote=_wrote)
    render([mesh_row(e.label, e.result) for e in evaluated], MESH_COLUMNS, style, console, title="Mesh quality")
    for e in evaluated:
        if e.semantics is not None:
            _render_semantics(e.label, e.semantics, style)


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
