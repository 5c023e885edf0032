"""Shared fixtures: the real data in ../shared/data, and a runner for the `nfslam` CLI as users call it."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

SHARED_DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"
KITTI_TINY = SHARED_DATA / "kitti00_tiny"
KITTI_TRAJECTORIES = SHARED_DATA / "kitti00_trajectories"


@pytest.fixture(scope="session")
def kitti_tiny() -> Path:
    if not (KITTI_TINY / "sequences" / "00").is_dir():
        pytest.skip(f"real KITTI frames not found at {KITTI_TINY} (../shared/data is not beside the repo)")
    return KITTI_TINY.resolve()


@pytest.fixture(scope="session")
def kitti_trajectories() -> Path:
    if not (KITTI_TRAJECTORIES / "KITTI_00_gt.txt").is_file():
        pytest.skip(f"KITTI 00 trajectories not found at {KITTI_TRAJECTORIES}")
    return KITTI_TRAJECTORIES.resolve()


def run_cli(*args: str | Path, cwd: Path | None = None, env: dict | None = None) -> subprocess.CompletedProcess:
    """Run `python -m nfslam ARGS` in a subprocess: exit codes and stderr exactly as a user sees them."""
    full_env = {**os.environ, "COLUMNS": "200", **(env or {})}
    return subprocess.run(
        [sys.executable, "-m", "nfslam", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=full_env,
        timeout=600,
    )


@pytest.fixture(scope="session")
def sim_tiny(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The simulator's `tiny` preset (seed 0), written once per test session in the KITTI layout."""
    from nfslam.simulate import PRESETS, simulate

    out = tmp_path_factory.mktemp("sim") / "tiny"
    simulate(out, PRESETS["tiny"])
    return out


def small_scene_mapping_options(**overrides):
    """Mapping options for the tests' small ray-cast scenes (7 m scans, 0.1 m voxels), without replay:
    one place for the values the field and mapping tests share."""
    from nfslam.runconfig import MappingOptions, ReplayOptions

    base = dict(
        iters=30,
        batch_size=4096,
        voxel_size=0.1,
        target_voxel_size=0.02,
        surface_std=0.05,
        free_range=(0.1, 0.8),
        behind_range=(0.05, 0.2),
        truncation=0.3,
        replay=ReplayOptions(enabled=False),
    )
    base.update(overrides)
    return MappingOptions(**base)


def saved_and_loaded(obj):
    """`obj` through torch.save and torch.load, a checkpoint's path, and the bytes the file took."""
    import io

    import torch

    buffer = io.BytesIO()
    torch.save(obj, buffer)
    size = buffer.tell()
    buffer.seek(0)
    return torch.load(buffer, weights_only=False), size
