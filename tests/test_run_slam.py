"""The SLAM loop: resume after a kill equals an uninterrupted run; the CLI runs end to end."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from nfslam.datasets import open_sequence
from nfslam.results import Run
from nfslam.runconfig import load_run_config
from nfslam.runner import CheckpointClock, run_pipeline
from tests.conftest import run_cli

# A deliberately small configuration: this file checks the loop's mechanics, not its accuracy.
SMALL = {
    "field": {"resolution": 0.4, "forget_after": 2},  # rows go stale within the run: their clock resumes too
    "mapping": {"iters": 4, "batch_size": 4096, "voxel_size": 0.4, "replay": {"enabled": True}},
    "tracking": {"schedule": [1, 1, 3], "voxel_size": 1.0, "max_points": 2000},
}


@pytest.mark.parametrize(
    "device",
    [
        "cpu",
        pytest.param(
            "cuda", marks=pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device on this machine")
        ),
    ],
)
def test_resume_after_interrupt_gives_the_same_poses(sim_tiny: Path, tmp_path: Path, device: str) -> None:
    seq = open_sequence("kitti", sim_tiny, "00")
    cfg = load_run_config("synthetic", {**SMALL, "device": device})
    whole = run_pipeline(cfg, seq, tmp_path / "whole", (0, 6), "nfslam", checkpoint_every=3)
    assert whole.frames_done == 6

    def kill_at_frame_4(result) -> None:
        if result.index == 4:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_pipeline(cfg, seq, tmp_path / "killed", (0, 6), "nfslam", checkpoint_every=3, on_frame=kill_at_frame_4)
    killed = Run.load(tmp_path / "killed")
    assert killed.info["status"] == "interrupted" and len(killed.poses) == 5
    assert (tmp_path / "killed" / "checkpoint.pt").is_file()

    resumed = run_pipeline(cfg, seq, tmp_path / "killed", (0, 6), "nfslam", checkpoint_every=3, resume=True)
    assert resumed.resumed_at == 3 and resumed.frames_done == 3
    a, b = Run.load(tmp_path / "whole"), Run.load(tmp_path / "killed")
    assert b.info["status"] == "complete" and not (tmp_path / "killed" / "checkpoint.pt").exists()
    # CUDA's atomic scatter-adds sum in no fixed order, so the two runs differ by rounding there
    np.testing.assert_allclose(b.poses, a.poses, atol=1e-6 if device == "cpu" else 1e-3)
    assert list(b.timings["frame"]) == list(range(6))


def test_checkpoints_wait_until_their_write_time_is_a_small_share() -> None:
    clock = CheckpointClock(every=2, share=0.25, first=0)
    assert not clock.due(1) and clock.due(2)  # the first one: `every` frames in
    clock.written(2, write_s=0.05)  # so the next waits 0.2 s of run time, however many frames pass
    assert not clock.due(4) and not clock.due(40)
    time.sleep(0.25)
    assert not clock.due(3) and clock.due(4)
    assert not CheckpointClock(every=0, share=0.25, first=0).due(50)


def test_run_cli_slam_and_bad_resume(sim_tiny: Path, tmp_path: Path) -> None:
    config = tmp_path / "small.yaml"
    config.write_text(
        "base: synthetic\nfield: {resolution: 0.4}\nmapping: {iters: 3, voxel_size: 0.4}\n"
        "tracking: {schedule: [1, 1, 2], voxel_size: 1.0, max_points: 1500}\n"
    )
    out = tmp_path / "results"
    result = run_cli("run", "--root", sim_tiny, "--frames", "0:4", "-c", config, "-o", out)
    assert result.returncode == 0, result.stderr
    run = Run.load(out / "sim-tiny-00-nfslam")
    assert run.method == "nfslam" and len(run.poses) == 4 and run.info["config"]["tracking"]["schedule"] == [1, 1, 2]
    again = run_cli("run", "--root", sim_tiny, "--frames", "0:4", "-c", config, "-o", out)
    assert again.returncode == 2 and "already holds a run" in again.stderr
    resume = run_cli("run", "--root", sim_tiny, "--frames", "0:4", "-c", config, "-o", out, "--resume")
    assert resume.returncode == 2 and "checkpoint" in resume.stderr  # a finished run has none


def test_simulated_streets_run_the_street_preset_by_default(sim_tiny: Path, kitti_tiny: Path) -> None:
    """A simulated sequence is a street seen by KITTI's sensor, in KITTI's layout: without `--config` it
    gets the preset the tracking benchmarks cover (`kitti`), as real KITTI does, not the 0.1 m `synthetic`,
    whose coarse level lost the simulated town's height."""
    from nfslam.runner import default_preset

    simulated = open_sequence("kitti", sim_tiny, "00")
    real = open_sequence("kitti", kitti_tiny, "00")
    assert simulated.options["simulated"] and not real.options["simulated"]
    assert default_preset(simulated) == default_preset(real) == "kitti"


def test_a_kitti_run_without_a_mesh_does_not_import_open3d(kitti_tiny: Path, tmp_path: Path) -> None:
    """`nfslam run` on real KITTI with the kitti preset (loop closure on, keyframes from the first frame)
    never loads Open3D unless a loop is verified or a mesh is asked for: its import (0.4–0.6 s here) would
    be a tenth of a 25-frame run's wall time."""
    code = (
        "import sys\n"
        "from nfslam.cli import main\n"
        f"sys.argv = ['nfslam', 'run', '--root', {str(kitti_tiny)!r}, '--frames', '0:3', '-o', {str(tmp_path)!r}]\n"
        "try:\n"
        "    main()\n"
        "except SystemExit as e:\n"
        "    assert e.code == 0, e.code\n"
        "print('open3d' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "False"
    assert len(Run.load(tmp_path / "kitti-00-nfslam").poses) == 3
