"""Baselines on real KITTI frames: 25 poses, bounded ATE (evo's own metric), identical on a rerun."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from evo.core import metrics
from evo.core.trajectory import PosePath3D

from nfslam.baselines import load_baseline_settings, run_baseline
from nfslam.datasets import open_sequence
from nfslam.results import Run

# Measured on this machine, ATE RMSE after SE(3) alignment, 25 frames (kiss-icp 1.3.0, open3d 0.20, genz-icp 0.3.2):
#   kiss-icp: 0.339 m vs official, 0.031 m vs SemanticKITTI;  icp: 0.269 m vs official, 0.132 m vs SemanticKITTI.
#   genz-icp (its defaults): 0.347 m vs official, 0.021 m vs SemanticKITTI.
# The official file is ~0.3 m off the scans over these frames (../shared/data/README.md), hence its bounds.
BOUNDS = {
    ("kiss-icp", "official"): 0.45,
    ("kiss-icp", "semantickitti"): 0.06,
    ("icp", "official"): 0.40,
    ("icp", "semantickitti"): 0.25,
    ("genz-icp", "official"): 0.45,
    ("genz-icp", "semantickitti"): 0.04,
}


def ate_rmse(estimate: np.ndarray, reference: np.ndarray) -> float:
    est, ref = PosePath3D(poses_se3=list(estimate)), PosePath3D(poses_se3=list(reference))
    est.align(ref)
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((ref, est))
    return float(ape.get_statistic(metrics.StatisticsType.rmse))


@pytest.mark.parametrize("method", ["kiss-icp", "icp", "genz-icp"])
def test_baseline_on_kitti_tiny(method: str, kitti_tiny: Path, tmp_path: Path) -> None:
    settings = load_baseline_settings()
    runs = {}
    for source in ("official", "semantickitti"):
        seq = open_sequence("kitti", kitti_tiny, "00", pose_source=source)
        run_dir = run_baseline(method, seq, tmp_path / f"{source}-{method}", settings)
        run = Run.load(run_dir)
        assert len(run.poses) == 25 and run.info["status"] == "complete"
        assert run.fps() is not None and run.fps() > 0
        gt = run.sequence().to_gt_file_frame(run.sequence().gt_poses)  # poses_kitti.txt is in the GT file frame
        error = ate_rmse(run.poses, gt)
        assert error < BOUNDS[(method, source)], f"{method} vs {source}: ATE {error:.3f} m"
        runs[source] = run
    # the same scans give the same poses (in the LiDAR frame both runs are the same odometry). For genz-icp
    # this needs a process per run (nfslam.genz_worker: a C++ static carried 5 cm from one run to the next);
    # what is left is TBB's parallel sums, measured 5e-13 m.
    a = runs["official"].sequence().from_gt_file_frame(runs["official"].poses)
    b = runs["semantickitti"].sequence().from_gt_file_frame(runs["semantickitti"].poses)
    np.testing.assert_allclose(np.linalg.inv(a[0]) @ a, np.linalg.inv(b[0]) @ b, atol=1e-9)


# Simulated tiny preset (seed 0, clean scans, exact ground truth); measured: kiss-icp 0.079 m, icp 0.034 m,
# genz-icp 0.012 m.
SIM_BOUNDS = {"kiss-icp": 0.15, "icp": 0.08, "genz-icp": 0.025}


@pytest.mark.parametrize("method", ["kiss-icp", "icp", "genz-icp"])
def test_baseline_on_simulated_tiny(method: str, sim_tiny: Path, tmp_path: Path) -> None:
    seq = open_sequence("kitti", sim_tiny, "00")
    assert seq.name == "sim-tiny-00" and not seq.options["vertical_correction"]
    run = Run.load(run_baseline(method, seq, tmp_path / method, load_baseline_settings()))
    assert len(run.poses) == len(seq) == 40
    error = ate_rmse(run.poses, seq.to_gt_file_frame(seq.gt_poses))
    assert error < SIM_BOUNDS[method], f"{method}: ATE {error:.3f} m"
