"""`nfslam simulate`: write a simulated LiDAR sequence in the KITTI layout.

The command parses its options into a `SimConfig` (`simulate.presets.configure`), runs the simulator and
prints its summary.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from nfslam.cli import app
from nfslam.cli.console import console, err_console
from nfslam.cli.options import (
    AzimuthStepsOpt,
    DropoutOpt,
    ForceOpt,
    GradeOpt,
    MotionDistortionOpt,
    NoiseOpt,
    PoseSweepTimeOpt,
    RepeatPeriodOpt,
    SimCalibOpt,
    SimFramesOpt,
    SimMaxRangeOpt,
    SimOutArg,
    SimPresetOpt,
    SimSeedOpt,
    SpeedOpt,
    StartSpeedOpt,
    TrajectoryOpt,
    TurnRadiusOpt,
    TurnSpeedOpt,
    VibrationOpt,
)

if TYPE_CHECKING:
    from nfslam.simulate import SimulationSummary


@app.command("simulate")
def simulate_command(
    out: SimOutArg,
    preset: SimPresetOpt = "tiny",
    seed: SimSeedOpt = None,
    frames: SimFramesOpt = None,
    azimuth_steps: AzimuthStepsOpt = None,
    max_range: SimMaxRangeOpt = None,
    noise: NoiseOpt = None,
    dropout: DropoutOpt = None,
    motion_distortion: MotionDistortionOpt = None,
    pose_sweep_time: PoseSweepTimeOpt = None,
    speed: SpeedOpt = None,
    turn_speed: TurnSpeedOpt = None,
    turn_radius: TurnRadiusOpt = None,
    start_speed: StartSpeedOpt = None,
    vibration: VibrationOpt = None,
    grade: GradeOpt = None,
    trajectory: TrajectoryOpt = None,
    calib: SimCalibOpt = None,
    repeat_period: RepeatPeriodOpt = None,
    force: ForceOpt = False,
) -> None:
    """Simulate a spinning 64-beam LiDAR driving through a procedural town, with exact ground truth."""
    from nfslam.simulate import check_inputs, simulate
    from nfslam.simulate.presets import configure

    overrides = {
        "seed": seed, "azimuth_steps": azimuth_steps, "max_range_m": max_range, "range_noise_m": noise,
        "dropout": dropout, "motion_distortion": motion_distortion, "pose_sweep_time": pose_sweep_time,
        "speed_mps": speed, "turn_speed_mps": turn_speed, "turn_radius_m": turn_radius,
        "start_speed_mps": start_speed, "vibration_deg": vibration, "grade": grade,
        "trajectory": None if trajectory is None else str(trajectory), "calib": None if calib is None else str(calib),
        "repeat_period": repeat_period,
    }  # fmt: skip
    config = configure(preset, overrides, frames)
    check_inputs(out, config, force)
    with _progress() as progress:
        summary = simulate(out, config, force=force, progress=progress)
    driven = f"'{config.preset}'" if trajectory is None else f"'{trajectory.name}' with '{config.preset}'"
    console.print(_summary(summary, f"simulated {driven} (seed {config.seed})"))


@contextlib.contextmanager
def _progress() -> Iterator[Callable[[str, int, int], None]]:
    """A transient progress bar on stderr with a task per stage; yields the simulator's progress callback."""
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

        yield progress


def _summary(summary: SimulationSummary, title: str) -> Table:
    """What was written: frames, points, path, ground truth, files, time and memory."""
    table = Table(title=title, show_header=False)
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
    return table
