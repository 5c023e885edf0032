"""`--frames a:b:step`: a strided view of real KITTI scans (fast motion on real data), run and evaluated
against the ground-truth rows it stands for, not the file's first rows."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from nfslam.datasets import open_sequence
from nfslam.datasets.posefile import read_poses
from nfslam.errors import InputError
from nfslam.results import Run, RunWriter, run_dir_name
from tests.conftest import run_cli

ROWS = range(0, 25, 3)  # scans 0, 3, ..., 24


@pytest.fixture(scope="module")
def parent(kitti_tiny: Path):
    return open_sequence("kitti", kitti_tiny, "00", pose_source="semantickitti")


def _evo_ate(gt: np.ndarray, est: np.ndarray) -> float:
    """ATE (SE(3)-aligned RMSE) straight from evo's API, as `evo_ape kitti -a` computes it."""
    from evo.core import metrics
    from evo.core.trajectory import PosePath3D

    ref, aligned = PosePath3D(poses_se3=list(gt)), PosePath3D(poses_se3=list(est))
    aligned.align(ref)
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((ref, aligned))
    return float(ape.get_statistic(metrics.StatisticsType.rmse))


def test_view_holds_the_parents_scans_and_rows(parent) -> None:
    view = parent.strided(0, 25, 3)
    assert len(view) == 9 and view.rows == ROWS
    assert view.name == "kitti-00-every3" and view.options["frames"] == "0:25:3"
    for i, row in enumerate(ROWS):
        frame, original = view[i], parent[row]
        np.testing.assert_array_equal(frame.points, original.points)
        np.testing.assert_array_equal(frame.labels, original.labels)
        assert frame.index == row and frame.path == original.path  # Frame.index stays the scan's number
        assert frame.time == parent.times[row]  # the real time gaps, for motion prediction
    np.testing.assert_array_equal(view.gt_poses, parent.gt_poses[list(ROWS)])  # not re-based
    np.testing.assert_array_equal(view.T_gt_lidar, parent.T_gt_lidar)
    np.testing.assert_array_equal(view.gt_origin, parent.gt_origin)
    assert view.gt_pose_file == parent.gt_pose_file


def test_open_sequence_reopens_the_view(parent, kitti_tiny: Path) -> None:
    again = open_sequence("kitti", kitti_tiny, "00", pose_source="semantickitti", frames="0:25:3")
    assert again.name == "kitti-00-every3" and again.rows == ROWS
    assert open_sequence("kitti", kitti_tiny, "00", frames="0:24:3").options["frames"] == "0:22:3"  # normalised
    assert parent.strided(0, 25, 3).strided(1, 9, 2).rows == range(3, 22, 6)  # a view of a view
    with pytest.raises(InputError, match="step must be a positive integer"):
        open_sequence("kitti", kitti_tiny, "00", frames="0:25:0")


def test_ground_truth_written_on_the_view_is_the_files_rows(parent, tmp_path: Path) -> None:
    """The frame contract on a view: its ground truth as an "estimate" reproduces rows 0, 3, ... of the
    dataset's own file, and `Run.rows` / `Run.sequence()` come back from run.yaml."""
    view = parent.strided(0, 25, 3)
    run_dir = tmp_path / run_dir_name(view, "gt")
    assert run_dir.name == "kitti-00-every3-gt"
    with RunWriter(run_dir, view, "gt", {}) as writer:
        for i in range(len(view)):
            writer.add_frame(i, view.gt_poses[i])
    official, _ = read_poses(parent.gt_pose_file)
    written, _ = read_poses(run_dir / "poses_kitti.txt")
    np.testing.assert_allclose(written, official[list(ROWS)], atol=1e-6)
    _, stamps = read_poses(run_dir / "poses_tum.txt", "tum")
    np.testing.assert_allclose(stamps, parent.times[list(ROWS)])
    run = Run.load(run_dir)
    assert run.frames == (0, 9) and run.rows == ROWS
    assert run.sequence().name == "kitti-00-every3" and run.sequence().rows == ROWS
    with pytest.raises(InputError, match="cannot resume: it was run on the strided frames 0:25:3"):
        RunWriter(run_dir, parent.strided(0, 17, 2), "gt", {}, resume_frames=3)  # 9 frames, other scans


def test_semantic_ground_truth_of_a_strided_run_is_its_scans(parent, tmp_path: Path) -> None:
    from nfslam.evaluation.semantic_metrics import SemanticEvalOptions, run_ground_truth

    view = parent.strided(0, 25, 12)
    with RunWriter(tmp_path / "run", view, "gt", {}) as writer:
        for i in range(len(view)):
            writer.add_frame(i, view.gt_poses[i])
    gt = run_ground_truth(Run.load(tmp_path / "run"), SemanticEvalOptions(gt_voxel=0.5))
    assert gt.source.startswith("3 labelled scans (0:25:12)") and len(gt.points) > 0


def test_strided_icp_run_is_evaluated_against_its_rows(parent, kitti_tiny: Path, tmp_path: Path) -> None:
    out = tmp_path / "results"
    args = ["compare", "--root", kitti_tiny, "-b", "icp", "--frames", "0:25:3", "-o", out]
    done = run_cli(*args, "--pose-source", "semantickitti", "--csv")
    assert done.returncode == 0, done.stderr
    run_dir = out / "kitti-00-every3-icp"
    info = yaml.safe_load((run_dir / "run.yaml").read_text())
    assert info["frames"] == [0, 9] and info["options"]["frames"] == "0:25:3"
    assert info["name"] == "kitti-00-every3" and info["status"] == "complete"

    evaluated = run_cli("eval-ate", run_dir, "--csv")
    assert evaluated.returncode == 0, evaluated.stderr
    row = dict(zip(*[line.split(",") for line in evaluated.stdout.strip().splitlines()[:2]], strict=True))
    assert row["frames"] == "9" and row["sequence"] == "00 (0:25:3)"

    # the same figure as evo against a hand-made ground truth of rows 0, 3, ..., 24
    file_rows, _ = read_poses(parent.gt_pose_file)
    handmade = tmp_path / "gt_every3.txt"
    np.savetxt(handmade, file_rows[list(ROWS)][:, :3, :].reshape(-1, 12))
    est, _ = read_poses(run_dir / "poses_kitti.txt")
    reference = _evo_ate(read_poses(handmade)[0], est)
    assert float(row["ate_m"]) == pytest.approx(reference, abs=1e-9)
    contiguous = _evo_ate(file_rows[:9], est)  # what matching the file's first rows would give
    print(f"every 3rd scan, icp: ATE {reference:.3f} m; against rows 0..8 {contiguous:.3f} m")
    assert reference < 0.5 < contiguous

    again = run_cli(*args, "--pose-source", "semantickitti", "--csv")  # same stride: reused
    assert again.returncode == 0 and "reused existing runs" in again.stderr, again.stderr


def test_another_stride_of_the_same_length_is_not_reused(kitti_tiny: Path, tmp_path: Path) -> None:
    """0:24:3 and 3:25:3 both give 8 frames of `kitti-00-every3`: the second must run, not reuse."""
    base = ["compare", "--root", kitti_tiny, "-b", "icp", "-o", tmp_path, "--csv"]
    first = run_cli(*base, "--frames", "0:24:3")
    assert first.returncode == 0 and "ran: icp on kitti-00-every3" in first.stderr, first.stderr
    second = run_cli(*base, "--frames", "3:25:3")
    assert second.returncode == 0 and "ran: icp on kitti-00-every3" in second.stderr, second.stderr
    assert Run.load(tmp_path / "kitti-00-every3-icp").rows == range(3, 25, 3)


def test_mapping_with_a_pose_file_takes_the_views_rows(kitti_tiny: Path, tmp_path: Path) -> None:
    """`nfslam run --poses FILE` reads one pose per scan of the whole sequence; on a view each frame
    gets its own scan's pose."""
    gt_file = kitti_tiny / "poses" / "00.txt"
    done = run_cli(
        "run", "--root", kitti_tiny, "--poses", gt_file, "--config", "tiny", "--iters", "1", "--frames", "0:25:12",
        "--no-mesh", "--output", tmp_path,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    written, _ = read_poses(tmp_path / "kitti-00-every12-nfslam-map" / "poses_kitti.txt")
    np.testing.assert_allclose(written, read_poses(gt_file)[0][[0, 12, 24]], atol=1e-6)


@pytest.mark.parametrize("frames", ["0:25:0", "0:25:-2", "0:25:1.5"])
@pytest.mark.parametrize("command", ["run", "compare"])
def test_a_bad_step_is_one_line_and_exit_2(kitti_tiny: Path, tmp_path: Path, command: str, frames: str) -> None:
    extra = ["--poses", "gt"] if command == "run" else ["-b", "icp"]
    done = run_cli(command, "--root", kitti_tiny, *extra, "--frames", frames, "-o", tmp_path)
    assert done.returncode == 2, done.stderr
    assert f"--frames '{frames}'" in done.stderr and "step must be a positive integer" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1 and "Traceback" not in done.stderr
    assert not any(tmp_path.iterdir())


def test_step_one_is_the_contiguous_range(parent, tmp_path: Path) -> None:
    """`a:b:1` is `a:b`: the sequence itself and its frame range, so names and run.yaml stay as before."""
    from nfslam.datasets.selection import select_frames

    for text in ("2:9:1", "2:9"):
        sequence, span = select_frames(parent, text)
        assert sequence is parent and span == (2, 9)
    assert run_dir_name(parent, "icp") == "kitti-00-icp"
