"""CI regression: `nfslam run` (SLAM) on the simulated tiny sequence (`tiny` preset) and the real KITTI frames
(`kitti` preset, what KITTI users run), evaluated with the harness, must stay under the bounds of
eval/regression.yaml (measured, with margin)."""

from __future__ import annotations

from pathlib import Path

import yaml

from nfslam.evaluation.ate import evaluate_pair, pair_from_run
from nfslam.evaluation.mesh_metrics import MeshEvalOptions, evaluate_mesh
from nfslam.results import Run
from tests.conftest import run_cli

BOUNDS = yaml.safe_load((Path(__file__).resolve().parents[1] / "eval" / "regression.yaml").read_text())


def _slam(root: Path, out: Path, bound: dict, *extra: str) -> Run:
    args = ("--seq", "00", "-c", bound["preset"], "--frames", bound["frames"], "-o", out, *extra)
    result = run_cli("run", "--root", root, *args)
    assert result.returncode == 0, result.stderr
    (run_dir,) = [p for p in out.iterdir() if p.is_dir()]
    return Run.load(run_dir)


def test_slam_on_simulated_tiny(sim_tiny: Path, tmp_path: Path) -> None:
    bound = BOUNDS["sim_tiny"]
    run = _slam(sim_tiny, tmp_path, bound, "--mesh")
    ate = evaluate_pair(pair_from_run(run)).ate["rmse"]
    print(f"sim tiny: ATE {ate:.4f} m, fps {run.fps():.2f}")
    assert ate < bound["ate_m"], f"ATE {ate:.3f} m over the bound {bound['ate_m']} m"
    mesh = evaluate_mesh(run.run_dir / "mesh.ply", run.sequence().gt_map, MeshEvalOptions(sample_density=400.0))
    print(f"sim tiny mesh: C-L1 {mesh.chamfer_l1:.4f} m, F {mesh.fscore:.1f} %")
    assert mesh.chamfer_l1 < bound["chamfer_l1_m"], f"Chamfer-L1 {mesh.chamfer_l1:.3f} m"


def test_slam_on_kitti_tiny(kitti_tiny: Path, tmp_path: Path) -> None:
    bound = BOUNDS["kitti_tiny"]
    run = _slam(kitti_tiny, tmp_path, bound, "--pose-source", bound["pose_source"])
    assert len(run.poses) == 25
    ate = evaluate_pair(pair_from_run(run)).ate["rmse"]
    print(f"kitti tiny: ATE {ate:.4f} m, fps {run.fps():.2f}")
    assert ate < bound["ate_m"], f"ATE {ate:.3f} m over the bound {bound['ate_m']} m"
