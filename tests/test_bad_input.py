"""Each kind of broken dataset, through the CLI as a user meets it: one line naming the file, exit code 2."""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import run_cli


def _small_kitti(src: Path, dst: Path, n: int = 3) -> Path:
    """A 3-frame copy of the real KITTI layout, to break in one way per test."""
    seq_src, seq_dst = src / "sequences" / "00", dst / "sequences" / "00"
    (seq_dst / "velodyne").mkdir(parents=True)
    (dst / "poses").mkdir()
    for f in sorted((seq_src / "velodyne").glob("*.bin"))[:n]:
        shutil.copy(f, seq_dst / "velodyne" / f.name)
    shutil.copy(seq_src / "calib.txt", seq_dst / "calib.txt")
    (seq_dst / "times.txt").write_text("\n".join((seq_src / "times.txt").read_text().splitlines()[:n]) + "\n")
    (dst / "poses" / "00.txt").write_text("\n".join((src / "poses" / "00.txt").read_text().splitlines()[:n]) + "\n")
    return dst


def _truncate(root: Path) -> Path:
    f = root / "sequences" / "00" / "velodyne" / "000001.bin"
    f.write_bytes(f.read_bytes()[:-6])
    return f


def _nan(root: Path) -> Path:
    f = root / "sequences" / "00" / "velodyne" / "000001.bin"
    scan = np.fromfile(f, dtype=np.float32).reshape(-1, 4)
    scan[::1000, 1] = np.nan
    scan[5, 0] = np.inf
    scan.tofile(f)
    return f


def _empty(root: Path) -> Path:
    f = root / "sequences" / "00" / "velodyne" / "000002.bin"
    f.write_bytes(b"")
    return f


def _pose_count(root: Path) -> Path:
    f = root / "poses" / "00.txt"
    f.write_text("\n".join(f.read_text().splitlines()[:2]) + "\n")
    return f


def _calib(root: Path) -> Path:
    f = root / "sequences" / "00" / "calib.txt"
    f.write_text("P0: 1 2 3\nTr: not numbers at all\n")
    return f


def _times(root: Path) -> Path:
    f = root / "sequences" / "00" / "times.txt"
    f.write_text("0.0\n0.1\n")
    return f


def _labels(root: Path) -> Path:
    d = root / "sequences" / "00" / "labels"
    d.mkdir()
    for i in range(3):
        np.zeros(10, dtype=np.uint32).tofile(d / f"{i:06d}.label")
    return d / "000000.label"


CASES: dict[str, tuple[Callable[[Path], Path], str]] = {
    "truncated bin": (_truncate, "not a multiple of 16"),
    "NaN points": (_nan, "are NaN or infinite"),
    "empty scan": (_empty, "scan is empty"),
    "pose count": (_pose_count, "has 2 poses but the sequence has 3 scans"),
    "bad calibration": (_calib, "not a number"),
    "times count": (_times, "has 2 timestamps but the sequence has 3 scans"),
    "label count": (_labels, "has 10 labels but the scan has"),
}


def _assert_one_line_error(result, path: Path, problem: str) -> None:
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert "Traceback" not in result.stderr
    assert str(path) in lines[0] and problem in lines[0], lines[0]


@pytest.mark.parametrize("case", list(CASES))
def test_broken_kitti_layout(case: str, kitti_tiny: Path, tmp_path: Path) -> None:
    root = _small_kitti(kitti_tiny, tmp_path / "kitti")
    assert run_cli("info", "--root", root, "--seq", "00").returncode == 0
    breaker, problem = CASES[case]
    broken = breaker(root)
    _assert_one_line_error(run_cli("info", "--root", root, "--seq", "00"), broken, problem)


def test_missing_root_and_sequence(kitti_tiny: Path, tmp_path: Path) -> None:
    missing = tmp_path / "nowhere"
    _assert_one_line_error(run_cli("info", "--root", missing), missing, "does not exist")
    velodyne = kitti_tiny / "sequences" / "07" / "velodyne"
    _assert_one_line_error(run_cli("info", "--root", kitti_tiny, "--seq", "07"), velodyne, "sequence '07' not found")


def test_root_from_environment(kitti_tiny: Path) -> None:
    result = run_cli("info", "--seq", "00", env={"NFSLAM_KITTI_ROOT": str(kitti_tiny)})
    assert result.returncode == 0, result.stderr
    assert "25" in result.stdout and "21.0 m" in result.stdout
    result = run_cli("info", "--seq", "00", env={"NFSLAM_KITTI_ROOT": ""})
    assert result.returncode == 2 and "NFSLAM_KITTI_ROOT" in result.stderr
