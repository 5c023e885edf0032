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
    frames: str | None = typer.Option(
        None,
        "--frames",
        help="N scans, or a cut A:B (A: to the end) of the route's or trajectory's frames, re-based so frame A "
        "is the identity (default: the preset's count, or the whole trajectory file).",
    ),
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
    speed: float | None = typer.Option(None, "--speed", metavar="M/S", help="Cruising speed on straights."),
    turn_speed: float | None = typer.Option(None, "--turn-speed", metavar="M/S", help="Speed through turns."),
    turn_radius: float | None = typer.Option(
        None, "--turn-radius", metavar="M", help="Corner radius (yaw rate = turn speed / radius)."
    ),
    start_speed: float | None = typer.Option(None, "--start-speed", metavar="M/S", help="Speed at the first scan."),
    vibration: float | None = typer.Option(
        None, "--vibration", metavar="DEG", help="Per-frame roll/pitch jitter of the sensor (std, degrees)."
    ),
    grade: float | None = typer.Option(
        None, "--grade", metavar="FRACTION", help="Road grade along the route's first leg (0.08 = 8 %)."
    ),
    trajectory: Path | None = typer.Option(
        None,
        "--trajectory",
        metavar="FILE",
        help="Drive this KITTI (3x4, camera frame) or TUM pose file instead of the street grid: one scan per "
        "pose, a procedural street built around the path.",
    ),
    calib: Path | None = typer.Option(
        None,
        "--calib",
        metavar="FILE",
        help="KITTI calib.txt whose Tr takes a KITTI trajectory's camera poses to the LiDAR "
        "(default: the simulator's own Tr).",
    ),
    force: bool = typer.Option(False, "--force", help="Replace OUT if it exists."),
) -> None:
    """Simulate a spinning 64-beam LiDAR driving through a procedural town, with exact ground truth."""
    from nfslam.simulate import PRESETS, check_inputs, simulate

    if preset not in PRESETS:
        raise InputError(None, f"unknown preset '{preset}' (choose from {', '.join(PRESETS)})")
    route_options = {"--speed": speed, "--turn-speed": turn_speed, "--turn-radius": turn_radius}
    route_options |= {"--start-speed": start_speed, "--grade": grade}
    given = [name for name, value in route_options.items() if value is not None]
    if trajectory is not None and given:
        problem = f"{', '.join(given)} shape the street-grid route; a trajectory file is driven as it is"
        raise InputError(trajectory, problem)
    overrides = {
        "seed": seed,
        "azimuth_steps": azimuth_steps,
        "max_range_m": max_range,
        "range_noise_m": noise,
        "dropout": dropout,
        "motion_distortion": motion_distortion,
        "pose_sweep_time": pose_sweep_time,
        "speed_mps": speed,
        "turn_speed_mps": turn_speed,
        "turn_radius_m": turn_radius,
        "start_speed_mps": start_speed,
        "vibration_deg": vibration,
        "grade": grade,
        "trajectory": None if trajectory is None else str(trajectory),
        "calib": None if calib is None else str(calib),
    }
    config = dataclasses.replace(PRESETS[preset], **{k: v for k, v in overrides.items() if v is not None})
    cut = parse_frames(frames)
    if cut is not None:
        config = dataclasses.replace(config, first_frame=cut[0], frames=cut[1])
    elif trajectory is not None:
        config = dataclasses.replace(config, frames=None)  # the whole file, not the preset's count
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

    driven = f"'{config.preset}'" if trajectory is None else f"'{trajectory.name}' with '{config.preset}'"
    table = Table(title=f"simulated {driven} (seed {config.seed})", show_header=False)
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
    table.add_row("scene triangles", f"{summary.scene_triangles:,}")
    table.add_row("wall time", f"{summary.wall_s:,.1f} s")
    table.add_row("peak memory (RSS)", f"{summary.peak_rss_mb:,.0f} MiB")
    console.print(table)


def parse_frames(text: str | None) -> tuple[int, int | None] | None:
    """`--frames` as (first frame, count): 'N' -> (0, N), 'A:B' -> (A, B - A), 'A:' -> (A, None: to the
    end), ':B' -> (0, B); None when not given."""
    if text is None:
        return None
    value = text.strip()
    try:
        if ":" not in value:
            return 0, int(value)
        a, b = (part.strip() for part in value.split(":", 1))
        first = int(a) if a else 0
        last = int(b) if b else None
    except ValueError:
        raise InputError(None, f"--frames must be a count N or a cut A:B of frame indices (got '{text}')") from None
    if first < 0 or (last is not None and last <= first):
        raise InputError(None, f"--frames {text}: a cut A:B needs 0 <= A < B")
    return first, None if last is None else last - first
