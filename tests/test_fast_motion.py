"""CI regression for motion outside the constant-velocity guess: a sharp turn (6° per frame, with roll/pitch
vibration) on the simulator, with and without motion distortion, real KITTI scans taken every third (2.5 m
per frame), and a curve taken at 2 m per frame through the street built around its path. `nfslam run` must
stay under the ATE bounds of eval/regression.yaml, no frame may be lost without a flag, and on the curve the
trajectory must keep its length: a bias in every step (a residual on points the map fits) shortens a path
without any bad frame."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from nfslam.evaluation.ate import evaluate_pair, pair_from_run
from nfslam.results import Run
from nfslam.simulate import simulate
from tests.conftest import run_cli

EVAL = Path(__file__).resolve().parents[1] / "eval"
BOUNDS = yaml.safe_load((EVAL / "regression.yaml").read_text())["fast_motion"]
sys.path.insert(0, str(EVAL))
import bench_motion  # noqa: E402  (its curve cells' drives, rebuilt exactly)


@pytest.fixture(scope="module")
def sim_sharp_turn(tmp_path_factory: pytest.TempPathFactory) -> Path:
    spec = BOUNDS["sharp_turn"]
    out = tmp_path_factory.mktemp("sim") / "sharp"
    result = run_cli("simulate", out, *spec["simulate"].split())
    assert result.returncode == 0, result.stderr
    return out


@pytest.fixture(scope="module")
def sim_sharp_turn_distorted(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("sim") / "sharp-distorted"
    result = run_cli("simulate", out, *BOUNDS["sharp_turn_distorted"]["simulate"].split())
    assert result.returncode == 0, result.stderr
    return out


@pytest.fixture(scope="module")
def sim_curve(tmp_path_factory: pytest.TempPathFactory) -> Path:
    work = tmp_path_factory.mktemp("curve")
    drive = bench_motion.DRIVES[BOUNDS["curve_at_speed"]["drive"]]
    simulate(work / "sim", bench_motion.drive_config(drive, None, work))
    return work / "sim"


def _run(root: Path, out: Path, frames: str, *extra: str) -> Run:
    result = run_cli("run", "--root", root, "--seq", "00", "-c", "kitti", "--frames", frames, "-o", out, *extra)
    assert result.returncode == 0, result.stderr
    (run_dir,) = [p for p in out.iterdir() if p.is_dir()]
    return Run.load(run_dir)


def silently_lost(run: Run, max_step_error_m: float = 0.25, max_step_error_deg: float = 1.0) -> list[int]:
    """Frames whose motion from the previous frame is off the ground truth's by more than the bounds and
    that the run did not flag."""
    sequence = run.sequence()
    start, stop = run.frames
    gt = sequence.gt_poses[start:stop]
    est = sequence.from_gt_file_frame(run.poses)
    flags = run.timings["flags"]
    lost = []
    for k in range(1, len(est)):
        d = np.linalg.inv(np.linalg.inv(gt[k - 1]) @ gt[k]) @ (np.linalg.inv(est[k - 1]) @ est[k])
        angle = np.degrees(np.arccos(np.clip((np.trace(d[:3, :3]) - 1) / 2, -1.0, 1.0)))
        if (np.linalg.norm(d[:3, 3]) > max_step_error_m or angle > max_step_error_deg) and not flags[k]:
            lost.append(k)
    return lost


def test_sharp_turn_with_vibration(sim_sharp_turn: Path, tmp_path: Path) -> None:
    spec = BOUNDS["sharp_turn"]
    run = _run(sim_sharp_turn, tmp_path, spec["frames"])
    ate = evaluate_pair(pair_from_run(run)).ate["rmse"]
    flagged = int(np.sum(run.timings["flags"] != ""))
    print(f"sharp turn: ATE {ate:.4f} m, {flagged} flagged, fps {run.fps():.2f}")
    assert not silently_lost(run)
    assert ate < spec["ate_m"], f"ATE {ate:.3f} m over the bound {spec['ate_m']} m"


def test_a_smeared_sharp_turn_is_deskewed_with_the_motion_found(sim_sharp_turn_distorted: Path, tmp_path: Path) -> None:
    """Deskewing with the predicted motion bends a scan wherever the motion changes (a turn begins or
    ends, the ground shakes the car); the retracks deskew it with the motion tracking found."""
    spec = BOUNDS["sharp_turn_distorted"]
    run = _run(sim_sharp_turn_distorted, tmp_path, spec["frames"])
    ate = evaluate_pair(pair_from_run(run)).ate["rmse"]
    print(f"sharp turn, distorted: ATE {ate:.4f} m, fps {run.fps():.2f}")
    assert not silently_lost(run)
    assert ate < spec["ate_m"], f"ATE {ate:.3f} m over the bound {spec['ate_m']} m"


def test_kitti_every_third_scan(kitti_tiny: Path, tmp_path: Path) -> None:
    spec = BOUNDS["kitti_every_third"]
    run = _run(kitti_tiny, tmp_path, spec["frames"], "--pose-source", "semantickitti")
    assert len(run.poses) == 9
    ate = evaluate_pair(pair_from_run(run)).ate["rmse"]
    print(f"kitti every 3rd: ATE {ate:.4f} m, fps {run.fps():.2f}")
    assert not silently_lost(run)
    assert ate < spec["ate_m"], f"ATE {ate:.3f} m over the bound {spec['ate_m']} m"


def _length(positions: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(positions, axis=0), axis=1).sum())


def path_length_error(run: Run) -> float:
    """The estimated path's length over the ground truth's, minus 1."""
    sequence = run.sequence()
    start, stop = run.frames
    gt = sequence.gt_poses[start:stop][:, :3, 3]
    return _length(sequence.from_gt_file_frame(run.poses)[:, :3, 3]) / _length(gt) - 1.0


def test_a_curve_at_speed_keeps_its_length(sim_curve: Path, tmp_path: Path) -> None:
    spec = BOUNDS["curve_at_speed"]
    run = _run(sim_curve, tmp_path, "0:", "--no-loop-closure")
    ate = evaluate_pair(pair_from_run(run)).ate["rmse"]
    scale = path_length_error(run)
    print(f"curve at speed: ATE {ate:.4f} m, path length {100 * scale:+.3f} %, fps {run.fps():.2f}")
    assert not silently_lost(run)
    assert abs(scale) < spec["length_error"], f"path length {100 * scale:+.3f} % off"
    assert ate < spec["ate_m"], f"ATE {ate:.3f} m over the bound {spec['ate_m']} m"


def test_the_second_scan_is_mapped_deskewed(sim_sharp_turn_distorted: Path) -> None:
    """The second scan has no prediction to deskew with (one pose is no motion); it is deskewed with the
    motion tracking finds, like every later scan, before it is mapped, rather than mapped smeared."""
    from nfslam.datasets import open_sequence
    from nfslam.geometry.deskew import deskew, sweep_motion
    from nfslam.pipeline import Pipeline
    from nfslam.runconfig import load_run_config

    config = load_run_config("kitti")
    seq = open_sequence("kitti", sim_sharp_turn_distorted, "00")
    pipe = Pipeline(config, seq)
    pipe.step(0)
    frame = seq[1]
    raw, sweep = pipe.preprocess(frame.points), pipe.sweep_times(frame)
    _, flags, mapped = pipe.track(1, raw, sweep, frame.time)
    pre = config.preprocess
    true_motion = sweep_motion(seq.gt_poses[0], seq.gt_poses[1], float(seq.times[1] - seq.times[0]), pre.sweep_period)
    truth = deskew(raw, sweep, true_motion, pre.deskew_reference)
    off = np.linalg.norm(mapped - truth, axis=1)
    smeared = np.linalg.norm(raw - truth, axis=1)
    print(f"second scan: {np.median(off) * 100:.2f} cm from the true deskew (raw {np.median(smeared) * 100:.1f} cm)")
    assert flags == ""
    assert np.median(smeared) > 0.1  # the scan is smeared enough for the test to see the deskew
    assert np.median(off) < 0.02 and np.percentile(off, 99) < 0.05
