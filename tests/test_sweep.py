"""`nfslam compare --workers N` and `--scheduler ADDRESS`: the same runs and the same table as a serial
compare, on Dask worker processes; a task that raises is reported and the others complete."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.conftest import run_cli
from tests.test_compare import parse_markdown_table

METHODS = "kiss-icp,icp,genz-icp,nfslam"


def table_without_fps(stdout: str) -> list[dict[str, str]]:
    """The printed (--markdown) table's rows as a user reads them, without fps (timings differ run to run)."""
    return [{k: v for k, v in r.items() if k != "fps"} for r in parse_markdown_table(stdout)]


@pytest.mark.parametrize("which", ["kitti_tiny", "sim_tiny"])
def test_workers_give_the_serial_table(which: str, request: pytest.FixtureRequest, tmp_path: Path) -> None:
    root = request.getfixturevalue(which)
    extra = ["--pose-source", "semantickitti"] if which == "kitti_tiny" else []
    args = ["compare", "--root", root, "--seq", "00", "-b", METHODS, "--frames", "0:6", "--markdown", *extra]
    # Two workers run torch on half the cores each; nfslam's poses depend on the thread count in their
    # last bits (sums split differently), so the serial run gets as many threads as one worker.
    threads = str(max(1, (os.cpu_count() or 1) // 2))
    serial = run_cli(*args, "-o", tmp_path / "serial", env={"OMP_NUM_THREADS": threads})
    assert serial.returncode == 0, serial.stderr
    swept = run_cli(*args, "-o", tmp_path / "swept", "--workers", "2")
    assert swept.returncode == 0, swept.stderr
    assert table_without_fps(swept.stdout) == table_without_fps(serial.stdout)
    assert len(table_without_fps(swept.stdout)) == 4
    assert "ran: " in swept.stderr and all(m in swept.stderr for m in METHODS.split(","))
    # complete runs are skipped, not made again
    again = run_cli(*args, "-o", tmp_path / "swept", "--workers", "2")
    assert again.returncode == 0 and "reused existing runs" in again.stderr and "ran: " not in again.stderr
    assert table_without_fps(again.stdout) == table_without_fps(serial.stdout)


@pytest.fixture()
def dask_scheduler(tmp_path: Path) -> Iterator[str]:
    """A Dask scheduler and one worker process on localhost, as a user starts them; torn down at the end."""
    file = tmp_path / "scheduler.json"
    bin_dir = Path(sys.executable).parent
    scheduler = subprocess.Popen(
        [bin_dir / "dask", "scheduler", "--scheduler-file", file, "--port", "0", "--no-dashboard"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    worker = None
    try:
        deadline = time.monotonic() + 60
        while not file.is_file() and time.monotonic() < deadline:
            time.sleep(0.2)
        assert file.is_file(), "the Dask scheduler did not start"
        worker = subprocess.Popen(
            [
                bin_dir / "dask",
                "worker",
                "--scheduler-file",
                file,
                "--nworkers",
                "1",
                "--nthreads",
                "2",
                "--no-dashboard",
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        yield json.loads(file.read_text())["address"]
    finally:
        for process in (worker, scheduler):
            if process is not None:
                process.terminate()
                process.wait(timeout=30)


def test_scheduler_runs_tasks_and_reports_the_one_that_raises(
    sim_tiny: Path, tmp_path: Path, dask_scheduler: str
) -> None:
    out = tmp_path / "results"
    out.mkdir()
    (out / "sim-tiny-00-icp").write_text("a file where the icp run's directory should go\n")
    args = ["compare", "--root", sim_tiny, "-b", "kiss-icp,icp", "--frames", "0:5", "-o", out, "--markdown"]
    result = run_cli(*args, "--scheduler", dask_scheduler)
    assert result.returncode == 0, result.stderr
    assert "could not run icp on sim-tiny-00" in result.stderr, result.stderr
    assert (out / "sim-tiny-00-kiss-icp" / "poses_kitti.txt").is_file()
    rows = {r["Method"]: r for r in table_without_fps(result.stdout)}
    assert set(rows) == {"kiss-icp"}
    assert float(rows["kiss-icp"]["sim-tiny-00 ATE [m]"].strip("*")) < 0.3  # measured 0.129 on frames 0:5


def test_workers_and_scheduler_exclude_each_other(sim_tiny: Path, tmp_path: Path) -> None:
    both = ("--workers", "2", "--scheduler", "tcp://127.0.0.1:1")
    result = run_cli("compare", "--root", sim_tiny, *both, "-o", tmp_path / "results")
    assert result.returncode == 2 and "--workers" in result.stderr and "--scheduler" in result.stderr
    assert not (tmp_path / "results").exists()  # refused before anything ran
