"""A standing vehicle: the same real KITTI scan again and again, each with its own 1 cm sensor noise.

Mapping every such scan lets the map and the pose creep together (each tracker error is trained into the
map the next scan is tracked against); with `mapping.min_motion` the kitti preset maps the first scan only
and tracks the others against it, so the pose stays where the vehicle stands.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

import numpy as np
import pytest

from nfslam.datasets import open_sequence
from nfslam.geometry.transforms import motion_size
from nfslam.pipeline import Pipeline
from nfslam.runconfig import load_run_config

FRAMES = 12


@pytest.fixture(scope="module")
def standing(kitti_tiny: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder of FRAMES noisy copies of KITTI 00's first scan."""
    scan = np.fromfile(kitti_tiny / "sequences" / "00" / "velodyne" / "000000.bin", dtype=np.float32).reshape(-1, 4)
    folder = tmp_path_factory.mktemp("standing")
    rng = np.random.default_rng(0)
    for i in range(FRAMES):
        noisy = scan.copy()
        noisy[:, :3] += rng.normal(0.0, 0.01, (len(scan), 3)).astype(np.float32)
        noisy.tofile(folder / f"{i:06d}.bin")
    return folder


@cache  # both tests need the preset's run: it is made once
def _last_pose_moved(folder: Path, min_motion: tuple[float, float]) -> tuple[float, float, Pipeline]:
    cfg = load_run_config("kitti", {"mapping": {"min_motion": list(min_motion)}})
    pipeline = Pipeline(cfg, open_sequence("folder", folder))
    results = [pipeline.step(i) for i in range(FRAMES)]
    assert not any(r.flags for r in results)
    metres, radians = motion_size(np.eye(4), results[-1].pose)
    return metres, np.degrees(radians), pipeline


def test_a_standing_vehicle_stays_put(standing: Path) -> None:
    metres, degrees, pipeline = _last_pose_moved(standing, (0.2, 1.0))  # the kitti preset's
    assert pipeline.mapper.frames == 1 and pipeline.mapper.mapped_frames == [0]
    assert metres < 0.015 and degrees < 0.03


def test_mapping_every_standing_scan_lets_the_pose_creep(standing: Path) -> None:
    """The cause, measured: the same scans, each mapped, move the pose more than twice as far as the
    preset's `min_motion` lets them (12 scans: 1.7 cm against 0.7; with 3000 tracking points instead of
    the preset's 8000, 3.4 against 0.5: the creep is the tracker's noise, mapped in frame after frame)."""
    metres, _, pipeline = _last_pose_moved(standing, (0.0, 0.0))
    kept, _, _ = _last_pose_moved(standing, (0.2, 1.0))
    assert pipeline.mapper.frames == FRAMES and metres > 2 * kept
