"""CI regression for motion outside the constant-velocity guess: a sharp turn (6° per frame, with roll/pitch
vibration) on the simulator, and real KITTI scans taken every third (2.5 m per frame). `nfslam run` must
stay under the ATE bounds of eval/regression.yaml, and no frame may be lost without a flag."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from nfslam.evaluation.ate import evaluate_pair, pair_from_run
from nfslam.results import Run
from tests.conftest import run_cli

BOUNDS = yaml.safe_load((Path(__file__).resolve().parents[1] / "eval" / "regression.yaml").read_text())["fast_motion"]


@pytest.fixture(scope="module")
def sim_sharp_turn(tmp_path_factory: pytest.TempPathFactory) -> Path:
    spec = BOUNDS["sharp_turn"]
    out = tmp_path_factory.mktemp("sim") / "sharp"
    result = run_cli("simulate", out, *spec["simulate"].split())
    assert result.returncode == 0, result.stderr
    return out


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


def test_kitti_every_third_scan(kitti_tiny: Path, tmp_path: Path) -> None:
    spec = BOUNDS["kitti_every_third"]
    run = _run(kitti_tiny, tmp_path, spec["frames"], "--pose-source", "semantickitti")
    assert len(run.poses) == 9
    ate = evaluate_pair(pair_from_run(run)).ate["rmse"]
    print(f"kitti every 3rd: ATE {ate:.4f} m, fps {run.fps():.2f}")
    assert not silently_lost(run)
    assert ate < spec["ate_m"], f"ATE {ate:.3f} m over the bound {spec['ate_m']} m"
