"""`nfslam eval-ate` against evo's own CLI, the KITTI drift against constructed trajectories and against
KISS-ICP's C++ port of the devkit, run directories end to end, and every bad input as a user meets it."""

from __future__ import annotations

import csv
import io
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from nfslam.datasets import open_sequence
from nfslam.evaluation.drift import kitti_drift
from nfslam.results import RunWriter, run_dir_name
from tests.conftest import run_cli


def _csv_rows(stdout: str) -> list[dict]:
    return list(csv.DictReader(io.StringIO(stdout)))


def _evo_ape_rmse(gt: Path, est: Path, flag: str, out: Path) -> float:
    """evo's own `evo_ape kitti GT EST FLAG`, its result read back from the zip it saves."""
    from evo.tools import file_interface

    evo_ape = Path(sys.executable).with_name("evo_ape")
    cmd = [str(evo_ape), "kitti", str(gt), str(est), flag, "--save_results", str(out), "--no_warnings"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return float(file_interface.load_res_file(str(out)).stats["rmse"])


@pytest.mark.parametrize(("align", "flag"), [("se3", "-a"), ("sim3", "-as")])
def test_ate_matches_evo_ape(kitti_trajectories: Path, tmp_path: Path, align: str, flag: str) -> None:
    gt, est = kitti_trajectories / "KITTI_00_gt.txt", kitti_trajectories / "KITTI_00_ORB.txt"
    reference = _evo_ape_rmse(gt, est, flag, tmp_path / "evo.zip")
    proc = run_cli("eval-ate", "--gt", gt, est, "--align", align, "--csv")
    assert proc.returncode == 0, proc.stderr
    (row,) = _csv_rows(proc.stdout)
    assert abs(float(row["ate_m"]) - reference) < 1e-6
    assert row["frames"] == "4541"
    path_length = 3724.186990597451  # evo's path length of KITTI_00_gt.txt
    assert float(row["ate_percent"]) == pytest.approx(reference / path_length * 100.0, rel=1e-9)
    if align == "se3":
        assert reference == pytest.approx(1.303449714565045, abs=1e-9)  # the figure evo_ape prints
        assert float(row["drift_t_percent"]) == pytest.approx(0.69973, abs=1e-4)


def test_drift_matches_kiss_icp_devkit_port(kitti_trajectories: Path) -> None:
    """KISS-ICP ships a C++ port of the KITTI devkit (float32): an independent implementation."""
    from kiss_icp.pybind import kiss_icp_pybind

    from nfslam.datasets.posefile import read_poses

    gt, _ = read_poses(kitti_trajectories / "KITTI_00_gt.txt")
    for name in ("KITTI_00_ORB.txt", "KITTI_00_SPTAM.txt"):
        est, _ = read_poses(kitti_trajectories / name)
        ours = kitti_drift(gt, est)
        t_ref, r_ref_deg_per_m = kiss_icp_pybind._kitti_seq_error(list(gt), list(est))
        assert ours.t_err_percent == pytest.approx(t_ref, rel=1e-5)
        assert ours.r_err_deg_per_100m == pytest.approx(r_ref_deg_per_m * 100.0, rel=2e-3)  # float32 acos


def _planar(steps: np.ndarray, yaw_per_step: np.ndarray) -> np.ndarray:
    """Poses driven forward by `steps` metres, turning `yaw_per_step` radians after each step."""
    heading = np.concatenate([[0.0], np.cumsum(yaw_per_step)])
    moves = np.stack([np.cos(heading[:-1]), np.sin(heading[:-1]), np.zeros(len(steps))], axis=1) * steps[:, None]
    xyz = np.concatenate([np.zeros((1, 3)), np.cumsum(moves, axis=0)])
    poses = np.tile(np.eye(4), (len(xyz), 1, 1))
    c, s = np.cos(heading), np.sin(heading)
    poses[:, 0, 0], poses[:, 0, 1], poses[:, 1, 0], poses[:, 1, 1] = c, -s, s, c
    poses[:, :3, 3] = xyz
    return poses


def _drive_1000m(step: float = 0.2) -> np.ndarray:
    """400 m straight, a 30° left curve of 1 km radius (524 m), then straight again: 1100 m in all."""
    n_straight, n_curve = int(400 / step), int(1000 * np.radians(30) / step)
    yaw = np.concatenate([np.zeros(n_straight), np.full(n_curve, step / 1000.0), np.zeros(int(176 / step))])
    return _planar(np.full(len(yaw), step), yaw)


def test_drift_of_perfect_and_scaled_estimates() -> None:
    gt = _drive_1000m()
    perfect = kitti_drift(gt, gt.copy())
    assert perfect.t_err_percent < 1e-9 and perfect.r_err_deg_per_100m < 1e-4 and perfect.segments > 0

    scaled = gt.copy()
    scaled[:, :3, 3] *= 1.01  # a 1 % scale error
    drift = kitti_drift(gt, scaled)
    # 1 % of each segment's chord; chords of a 1 km-radius curve are < 0.5 % shorter than their arcs.
    assert drift.t_err_percent == pytest.approx(1.0, abs=0.01)
    assert drift.r_err_deg_per_100m < 1e-4
    assert set(drift.per_length) == {100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0}


def test_drift_of_constant_yaw_rate_error() -> None:
    step, rate_deg_per_100m = 0.1, 0.5
    n = int(1000 / step)
    gt = _planar(np.full(n, step), np.zeros(n))
    est = _planar(np.full(n, step), np.full(n, np.radians(rate_deg_per_100m) / 100.0 * step))
    drift = kitti_drift(gt, est)
    # A segment of L m spans L/step + 1 steps in the devkit (its end is the first frame beyond L).
    assert drift.r_err_deg_per_100m == pytest.approx(rate_deg_per_100m, rel=1e-3)
    assert drift.t_err_percent > 0


def test_no_drift_below_100m() -> None:
    gt = _planar(np.full(50, 1.0), np.zeros(50))
    assert kitti_drift(gt, gt) is None


def _gt_run(results: Path, root: Path, pose_source: str) -> Path:
    seq = open_sequence("kitti", root, "00", pose_source=pose_source)
    run_dir = results / run_dir_name(seq, "gt", pose_source)
    with RunWriter(run_dir, seq, "gt", {"pose_source": pose_source}) as w:
        for i, pose in enumerate(seq.gt_poses):
            w.add_frame(i, pose, track_ms=20.0, map_ms=30.0, points=100)
    return run_dir


def test_run_directories_end_to_end(kitti_tiny: Path, tmp_path: Path) -> None:
    official = _gt_run(tmp_path / "results", kitti_tiny, "official")
    semantic = _gt_run(tmp_path / "results", kitti_tiny, "semantickitti")

    proc = run_cli("eval-ate", tmp_path / "results", "--csv", "--plot")
    assert proc.returncode == 0, proc.stderr
    rows = _csv_rows(proc.stdout)
    assert [r["method"] for r in rows] == ["gt", "gt"] and {r["dataset"] for r in rows} == {"kitti"}
    assert all(float(r["ate_m"]) < 1e-6 for r in rows)  # each run against its own ground truth file
    assert all(float(r["fps"]) == pytest.approx(20.0) for r in rows)
    assert all(r["drift_t_percent"] == "" for r in rows)  # 21 m: no 100 m segment fits
    assert (official / "ate.png").stat().st_size > 10_000 and (semantic / "ate.png").is_file()
    metrics = json.loads((official / "metrics.json").read_text())["ate"]
    assert metrics["frames"] == 25 and metrics["align"] == "se3"
    assert metrics["path_length_m"] == pytest.approx(21.0, abs=0.1)  # the official path, data/README.md

    # The SemanticKITTI poses against the official file: about 0.3 m whatever the odometry (README).
    proc = run_cli("eval-ate", semantic, "--gt", kitti_tiny / "poses" / "00.txt", "--csv", "--markdown")
    assert proc.returncode == 2 and "not both" in proc.stderr
    proc = run_cli("eval-ate", semantic, "--gt", kitti_tiny / "poses" / "00.txt", "--csv")
    assert proc.returncode == 0, proc.stderr
    (row,) = _csv_rows(proc.stdout)
    assert 0.3 < float(row["ate_m"]) < 0.4  # measured 0.363 m
    proc = run_cli("eval-ate", semantic, "--gt", kitti_tiny / "poses" / "00.txt", "--markdown", "--no-save")
    assert proc.returncode == 0 and proc.stdout.startswith("| method |")
    assert "0.363" in proc.stdout


# -- bad input: one line on stderr naming the file, exit code 2 -------------------------------------------------


def _fake_run(tmp_path: Path, kitti_tiny: Path, with_gt: bool = True) -> Path:
    """A run directory of 3 identity poses on a KITTI layout (of symlinks) with or without ground truth."""
    root = tmp_path / ("kitti" if with_gt else "kitti-nogt")
    seq_dir = root / "sequences" / "00"
    seq_dir.mkdir(parents=True)
    for name in ("velodyne", "calib.txt", "times.txt"):
        (seq_dir / name).symlink_to(kitti_tiny / "sequences" / "00" / name)
    if with_gt:
        (root / "poses").mkdir()
        (root / "poses" / "00.txt").symlink_to(kitti_tiny / "poses" / "00.txt")
    seq = open_sequence("kitti", root, "00")
    run_dir = tmp_path / "results" / run_dir_name(seq, "x", "nogt" if not with_gt else None)
    with RunWriter(run_dir, seq, "x", {}, frames=(0, 3)) as w:
        for i in range(3):
            w.add_frame(i, np.eye(4))
    return run_dir


def _assert_one_line(proc: subprocess.CompletedProcess, *names: str | Path) -> None:
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    for name in names:
        assert str(name) in lines[0], lines[0]


def test_bad_inputs(kitti_trajectories: Path, kitti_tiny: Path, tmp_path: Path) -> None:
    gt = kitti_trajectories / "KITTI_00_gt.txt"
    empty = tmp_path / "empty.txt"
    empty.write_text("")
    _assert_one_line(run_cli("eval-ate", "--gt", gt, empty), empty, "empty")
    _assert_one_line(run_cli("eval-ate", "--gt", tmp_path / "missing.txt", empty), "missing.txt")

    short = tmp_path / "short.txt"
    short.write_text("".join((kitti_trajectories / "KITTI_00_ORB.txt").read_text().splitlines(True)[:100]))
    _assert_one_line(run_cli("eval-ate", "--gt", gt, short), short, "100 poses", "4541")

    tum = tmp_path / "est.tum"
    tum.write_text("0.0 0 0 0 0 0 0 1\n0.1 1 0 0 0 0 0 1\n0.2 2 0 0 0 0 0 1\n")
    _assert_one_line(run_cli("eval-ate", "--gt", gt, tum), tum, "TUM", "KITTI")
    _assert_one_line(run_cli("eval-ate", "--gt", gt, "--format", "tum", short), "TUM")

    run_dir = _fake_run(tmp_path, kitti_tiny)
    (run_dir / "poses_kitti.txt").unlink()
    _assert_one_line(run_cli("eval-ate", run_dir), run_dir, "no poses")

    nogt = _fake_run(tmp_path, kitti_tiny, with_gt=False)
    _assert_one_line(run_cli("eval-ate", nogt), nogt, "--gt")
    _assert_one_line(run_cli("eval-ate", tmp_path / "nowhere"), "nowhere")
