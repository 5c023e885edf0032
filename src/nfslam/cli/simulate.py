"""`nfslam simulate`: write a simulated LiDAR sequence in the KITTI layout."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from nfslam.cli import app
from nfslam.cli.console import console, err_console
from nfslam.errors import InputError


@app.command("simulate")
def simulate_command(
    out: Path = typer.Argument(..., help="Root folder to create (KITTI layout: sequences/00, poses/00.txt)."),
    preset: str = typer.Option("tiny", "--preset", help="tiny (seconds, for tests) or town (a loop, ~560 scans)."),
    seed: int | None = typer.Option(None, "--seed", help="Random seed for the scene and the sensor noise."),
    frames: int | None = typer.Option(None, "--frames", help="Number of scans (default: the preset's)."),
    azimuth_steps: int | None = typer.Option(None, "--azimuth-steps", help="Columns per revolution."),
    max_range: float | None = typer.Option(None, "--max-range", help="Maximum range in metres."),
    noise: float | None = typer.Option(None, "--noise", help="Range noise sigma in metres."),
    dropout: float | None = typer.Option(None, "--dropout", help="Fraction of returns randomly dropped."),
    motion_distortion: bool | None = typer.Option(
        None,
        "--motion-distortion/--no-motion-distortion",
        help="Cast each column from the pose at its own time (and write point_times/).",
    ),
    pose_sweep_time: float | None = typer.Option(
        None,
        "--pose-sweep-time",
        help="With motion distortion: where in the sweep (0-1) the frame pose is taken; KISS-ICP 1.3 uses 1.",
    ),
    force: bool = typer.Option(False, "--force", help="Replace OUT if it exists."),
) -> None:
    """Simulate a spinning 64-beam LiDAR driving through a procedural town, with exact ground truth."""
    from nfslam.simulate import PRESETS, check_inputs, simulate

    if preset not in PRESETS:
        raise InputError(None, f"unknown preset '{preset}' (choose from {', '.join(PRESETS)})")
    overrides = {
        "seed": seed,
        "frames": frames,
        "azimuth_steps": azimuth_steps,
        "max_range_m": max_range,
        "range_noise_m": noise,
        "dropout": dropout,
        "motion_distortion": motion_distortion,
        "pose_sweep_time": pose_sweep_time,
    }
    config = dataclasses.replace(PRESETS[preset], **{k: v for k, v in overrides.items() if v is not None})
    check_inputs(out, config, force)

    with Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=err_console,
        transient=True,
    ) as bar:
        tasks: dict[str, int] = {}

        def progress(stage: str, done: int, total: int) -> None:
            if stage not in tasks:
                tasks[stage] = bar.add_task(stage, total=total)
            bar.update(tasks[stage], completed=done, total=total)

        summary = simulate(out, config, force=force, progress=progress)

    table = Table(title=f"simulated '{config.preset}' (seed {config.seed})", show_header=False)
    table.add_column("what", style="bold")
    table.add_column("value", justify="right")
    table.add_row("path", str(summary.out))
    table.add_row("frames", str(summary.frames))
    table.add_row("mean points per scan", f"{summary.points_per_scan_mean:,.0f}")
    table.add_row("path length", f"{summary.path_length_m:.1f} m")
    table.add_row("gt mesh triangles", f"{summary.gt_mesh_triangles:,}")
    table.add_row("gt cloud points", f"{summary.gt_cloud_points:,}")
    table.add_row("gt surface area", f"{summary.gt_surface_area_m2:,.0f} m²")
    table.add_row("files written", f"{summary.files_written:,}")
    console.print(table)
