"""Anchors (`nfslam.loops.anchor`): an earlier scan tracked again in the field measures how far the map
has moved under the tracker since, and the pose graph takes that motion out of the trajectory.

While the map is young its shared MLPs train on each new scan and move the surfaces mapped before; the
tracker follows them, and the trajectory tilts with the map as a whole, away from the first scan's frame.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from nfslam.datasets import open_sequence
from nfslam.loops import LoopCloser, LoopOptions
from nfslam.pipeline import Pipeline
from nfslam.runconfig import load_run_config
from nfslam.simulate import simulate
from nfslam.simulate.presets import configure

FRAMES = 41  # anchors at frames 20 and 40, the kitti preset's every 20


def _tilt_deg(pose: np.ndarray, truth: np.ndarray) -> float:
    """Roll and pitch of `pose` against `truth` in the world frame (z up), yaw left out: degrees."""
    error = Rotation.from_matrix(pose[:3, :3] @ truth[:3, :3].T).as_rotvec()
    return float(np.degrees(np.hypot(error[0], error[1])))


@pytest.fixture(scope="module")
def town_start(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The simulated town's first FRAMES scans."""
    out = tmp_path_factory.mktemp("town") / "town"
    simulate(out, configure("town", {}, str(FRAMES)))
    return out


def test_anchors_take_the_young_maps_tilt_out(town_start: Path) -> None:
    cfg = load_run_config("kitti")
    assert cfg.loop_closure.anchor_every == 20
    sequence = open_sequence("kitti", town_start, "00")
    pipeline = Pipeline(cfg, sequence)
    results = [pipeline.step(i) for i in range(FRAMES)]
    assert not any(r.flags for r in results)
    closer = pipeline.loops
    anchors = [(c.place, c.node) for c in closer.checks if c.kind == "anchor" and c.accepted]
    assert anchors == [(0, 20), (20, 40)]
    truth = np.asarray(sequence.gt_poses[FRAMES - 1])
    odometry = _tilt_deg(closer.odometry[-1], truth)
    corrected = _tilt_deg(closer.poses()[-1], truth)
    assert odometry > 0.04  # the cause, measured: the odometry tilts with the young map (0.07°)
    assert corrected < 0.015, (odometry, corrected)  # the anchors take it out (0.003°)


def test_an_anchor_moves_the_trajectory_onto_the_first_scans_frame() -> None:
    """The pose graph alone: odometry that tilts by 0.07° over its first 10 frames, and an anchor at
    frame 30 that measured the tilt, bring the frames after it back to the truth."""
    steps = 40
    truth = np.tile(np.eye(4), (steps, 1, 1))
    truth[:, 0, 3] = np.arange(steps, dtype=float)  # 1 m per frame along x
    tilt = np.eye(4)
    odometry = truth.copy()
    for i in range(steps):
        tilt[:3, :3] = Rotation.from_euler("y", min(i, 10) * 0.007, degrees=True).as_matrix()
        odometry[i] = tilt @ truth[i]  # the field's frame turns, and the poses with it
    closer = LoopCloser(LoopOptions(min_travel=1e9))  # no loop candidates: only the anchor
    for i in range(steps):
        closer.add(odometry[i], np.zeros((0, 3)))
        if i == 30:
            # the first scan tracked again in the field reads the field's tilt as its pose
            check = closer.add_anchor(0, np.linalg.inv(tilt) @ odometry[i], 0.03, 1.0)
            assert check.accepted and check.kind == "anchor"
    corrected = closer.poses()
    assert _tilt_deg(odometry[-1], truth[-1]) > 0.069
    for i in (30, steps - 1):
        assert _tilt_deg(corrected[i], truth[i]) < 0.002
        assert np.linalg.norm(corrected[i][:3, 3] - truth[i][:3, 3]) < 0.003
    assert np.allclose(corrected[0], np.eye(4))


def test_anchor_settings_are_checked() -> None:
    with pytest.raises(ValueError, match="anchor_every"):
        LoopOptions(anchor_every=-1)
    with pytest.raises(ValueError, match="anchor_sigma"):
        LoopOptions(anchor_sigma=[0.01])
