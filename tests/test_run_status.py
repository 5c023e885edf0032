"""How `nfslam run` starts and ends, as a user meets it: a conflict with an existing run directory fails
before any work, and a run stopped by SIGTERM, by Ctrl-C (SIGINT) or by a crash says so in run.yaml; a
baseline's run (`nfslam compare`) ends the same three ways."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from nfslam.datasets import open_sequence
from nfslam.results import RunWriter
from tests.conftest import run_cli

# Small enough that a frame takes well under a second: these tests check how a run ends, not its accuracy.
SMALL_CONFIG = """\
base: kitti
field: {resolution: 0.5}
mapping: {iters: 2, voxel_size: 0.5, max_samples: 8192}
tracking: {schedule: [1, 1, 2], voxel_size: 1.0, max_points: 1000, search: false}
"""


@pytest.fixture
def small_config(tmp_path: Path) -> Path:
    path = tmp_path / "small.yaml"
    path.write_text(SMALL_CONFIG)
    return path


def _snapshot(folder: Path) -> dict[str, tuple[bytes, int]]:
    """Every file below `folder` with its bytes and modification time: equal snapshots, nothing touched."""
    files = (p for p in folder.rglob("*") if p.is_file())
    return {str(p.relative_to(folder)): (p.read_bytes(), p.stat().st_mtime_ns) for p in files}


def _existing_run(kitti_tiny: Path, out: Path, status: str, checkpoint: bool) -> Path:
    """The run directory `nfslam run --frames 0:3` would write, already holding a 3-frame run."""
    sequence = open_sequence("kitti", kitti_tiny, "00")
    run_dir = out / "kitti-00-nfslam"
    writer = RunWriter(run_dir, sequence, "nfslam", {}, frames=(0, 3))
    for i in range(3):
        writer.add_frame(i, sequence.gt_poses[i])
    writer.close(status)
    if checkpoint:  # an interrupted run leaves one for --resume
        (run_dir / "checkpoint.pt").write_bytes(b"not read: the conflict is found before any checkpoint is")
    return run_dir


@pytest.mark.parametrize(
    ("status", "checkpoint", "advice"),
    [
        ("complete", False, "pass --overwrite to replace it (--resume continues only an unfinished run)"),
        ("interrupted", True, "pass --resume to continue it or --overwrite to replace it"),
    ],
    ids=["complete", "interrupted"],
)
def test_conflict_is_found_before_any_work(
    kitti_tiny: Path, tmp_path: Path, status: str, checkpoint: bool, advice: str
) -> None:
    out = tmp_path / "results"
    run_dir = _existing_run(kitti_tiny, out, status, checkpoint)
    before = _snapshot(out)
    result = run_cli("run", "--root", kitti_tiny, "--frames", "0:3", "-o", out)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr  # one line: no progress bar was started before the error
    assert str(run_dir) in lines[0] and f"status {status}" in lines[0] and advice in lines[0], lines[0]
    assert "--overwrite" in lines[0] and "--resume" in lines[0]
    assert _snapshot(out) == before


def test_overwrite_and_resume_together_is_an_error(kitti_tiny: Path, tmp_path: Path) -> None:
    out = tmp_path / "results"
    _existing_run(kitti_tiny, out, "interrupted", checkpoint=True)
    before = _snapshot(out)
    result = run_cli("run", "--root", kitti_tiny, "--frames", "0:3", "-o", out, "--overwrite", "--resume")
    assert result.returncode == 2 and result.stderr.strip().endswith("not both"), result.stderr
    assert _snapshot(out) == before


def _start_run(root: Path, config: Path, out: Path) -> subprocess.Popen:
    """`nfslam run` on 10 frames of KITTI tiny in the background."""
    return _start(["run", "--root", str(root), "--frames", "0:10", "-c", str(config), "-o", str(out)])


def _start(args: list[str]) -> subprocess.Popen:
    """`nfslam ARGS` in the background, as a user's shell or scheduler starts it."""
    return subprocess.Popen(
        [sys.executable, "-m", "nfslam", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "COLUMNS": "200"},
        # as a foreground run gets Ctrl-C: a suite started in the background (`make test &`) ignores SIGINT,
        # and its children inherit that, which would leave nothing to test
        preexec_fn=_default_sigint,
    )


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _wait_for_frames(process: subprocess.Popen, poses: Path, frames: int = 1, timeout: float = 120.0) -> None:
    """Until `poses` holds `frames` lines; fails the test when the run ends or stalls before."""
    deadline = time.monotonic() + timeout
    while not (poses.is_file() and poses.read_text().count("\n") >= frames):
        if process.poll() is not None:
            pytest.fail(f"the run ended before frame {frames}: {process.communicate()[1]}")
        if time.monotonic() > deadline:
            process.kill()
            pytest.fail(f"{frames} frames not written within {timeout} s")
        time.sleep(0.05)


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_a_stopped_run_is_interrupted(kitti_tiny: Path, tmp_path: Path, small_config: Path, signum: int) -> None:
    run_dir = tmp_path / "results" / "kitti-00-nfslam"
    process = _start_run(kitti_tiny, small_config, tmp_path / "results")
    _wait_for_frames(process, run_dir / "poses_kitti.txt")
    process.send_signal(signum)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 130, stderr  # typer's exit code for an interrupt
    assert "Traceback" not in stderr
    info = yaml.safe_load((run_dir / "run.yaml").read_text())
    assert info["status"] == "interrupted" and info["finished"] is not None
    assert 1 <= info["frames_done"] < 10


def _scan_copies(kitti_tiny: Path, folder: Path, n: int) -> list[Path]:
    """The first `n` scans of KITTI tiny as a folder of scans (the folder loader reads each scan only when
    the run reaches it)."""
    folder.mkdir()
    for f in sorted((kitti_tiny / "sequences" / "00" / "velodyne").glob("*.bin"))[:n]:
        shutil.copy(f, folder / f.name)
    return sorted(folder.glob("*.bin"))


# nfslam and a baseline (through `nfslam compare`) end their runs through the same frame loop
COMMANDS = {"nfslam": ("run",), "icp": ("compare", "-b", "icp")}


@pytest.mark.parametrize("method", list(COMMANDS))
def test_a_crashed_run_is_failed(kitti_tiny: Path, tmp_path: Path, small_config: Path, method: str) -> None:
    """A scan that turns out unreadable mid-run (scans are read as the run reaches them) ends it `failed`."""
    scans = tmp_path / "scans"
    broken = _scan_copies(kitti_tiny, scans, 4)[2]
    broken.write_bytes(broken.read_bytes()[:-6])
    out = tmp_path / "results"
    result = run_cli(*COMMANDS[method], "--dataset", "folder", "--root", scans, "-c", small_config, "-o", out)
    assert result.returncode == 2, result.stderr
    assert "not a multiple of 16" in result.stderr and str(broken) in result.stderr
    assert "Traceback" not in result.stderr
    info = yaml.safe_load((out / f"folder-scans-{method}" / "run.yaml").read_text())
    assert info["status"] == "failed" and info["frames_done"] == 2


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_a_stopped_baseline_run_is_interrupted(kitti_tiny: Path, tmp_path: Path, signum: int) -> None:
    """A baseline is too fast to stop at a chosen frame by timing, so its fourth scan is a named pipe that
    no one writes: the run blocks there, after three recorded frames, until the signal stops it."""
    scans = tmp_path / "scans"
    _scan_copies(kitti_tiny, scans, 3)
    os.mkfifo(scans / "999999.bin")
    out = tmp_path / "results"
    args = ["compare", "-b", "icp", "--dataset", "folder", "--root", str(scans), "-o", str(out)]
    process = _start(args)
    try:
        _wait_for_frames(process, out / "folder-scans-icp" / "poses_kitti.txt", 3)
        process.send_signal(signum)
        _, stderr = process.communicate(timeout=60)
    finally:
        process.kill()
    assert process.returncode == 130, stderr
    assert "Traceback" not in stderr
    info = yaml.safe_load((out / "folder-scans-icp" / "run.yaml").read_text())
    assert info["status"] == "interrupted" and info["finished"] is not None and info["frames_done"] == 3
