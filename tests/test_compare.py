"""`nfslam compare` end to end: runs the baselines, evaluates them, prints a table that parses."""

from __future__ import annotations

import shutil
from pathlib import Path

from tests.conftest import run_cli


def parse_markdown_table(text: str) -> list[dict[str, str]]:
    """A GitHub Markdown table → rows as dicts (asserting its shape on the way)."""
    lines = [ln.strip() for ln in text.strip().splitlines() if ln.strip().startswith("|")]
    assert len(lines) >= 3, text
    split = lambda ln: [c.strip() for c in ln.strip("|").split("|")]  # noqa: E731
    header, rule, body = split(lines[0]), split(lines[1]), [split(ln) for ln in lines[2:]]
    assert all(set(c) <= set("-:") and "-" in c for c in rule), lines[1]
    assert len(rule) == len(header) and all(len(r) == len(header) for r in body)
    return [dict(zip(header, r, strict=True)) for r in body]


def test_compare_on_kitti_tiny(kitti_tiny: Path, tmp_path: Path) -> None:
    out = tmp_path / "results"
    args = ["compare", "--root", kitti_tiny, "--seq", "00", "--baselines", "kiss-icp,icp,genz-icp", "-o", out]
    result = run_cli(*args, "--pose-source", "semantickitti", "--markdown")
    assert result.returncode == 0, result.stderr
    rows = {r["Method"]: r for r in parse_markdown_table(result.stdout)}
    assert set(rows) == {"kiss-icp", "icp", "genz-icp"}
    ate = {m: float(r["kitti-00 ATE [m]"].strip("*")) for m, r in rows.items()}
    # measured 0.031 / 0.132 / 0.021 (see test_baselines)
    assert ate["kiss-icp"] < 0.06 and ate["icp"] < 0.25 and ate["genz-icp"] < 0.04, ate
    best = min(ate, key=ate.get)
    assert all(r["kitti-00 ATE [m]"].startswith("**") == (m == best) for m, r in rows.items())  # best in bold
    for method in ("kiss-icp", "icp", "genz-icp"):
        assert (out / f"kitti-00-{method}" / "metrics.json").is_file()

    # a second call reuses the runs and, against the official file, shows the ~0.3 m offset of that file
    again = run_cli(*args)
    assert again.returncode == 0, again.stderr
    assert "reused existing runs" in again.stderr
    assert all(m in again.stdout for m in ("kiss-icp", "icp", "genz-icp")) and "ATE" in again.stdout
    assert "0.339" in again.stdout or "0.34" in again.stdout


def test_compare_rejects_unknown_method(kitti_tiny: Path, tmp_path: Path) -> None:
    result = run_cli("compare", "--root", kitti_tiny, "--baselines", "kiss-icp,loam", "-o", tmp_path)
    assert result.returncode == 2 and "unknown method 'loam'" in result.stderr


def test_compare_reruns_nfslam_made_with_another_preset(kitti_tiny: Path, tmp_path: Path) -> None:
    import yaml

    out = tmp_path / "results"
    args = ["compare", "--root", kitti_tiny, "-b", "nfslam", "--frames", "0:3", "-o", out]
    iters = lambda: yaml.safe_load((out / "kitti-00-nfslam" / "run.yaml").read_text())["config"]["mapping"]["iters"]  # noqa: E731
    first = run_cli(*args, "-c", "fast")
    assert first.returncode == 0, first.stderr
    assert "ran: nfslam on kitti-00" in first.stderr and iters() == 15  # configs/fast.yaml
    same = run_cli(*args, "-c", "fast")
    assert same.returncode == 0 and "reused existing runs" in same.stderr, same.stderr
    default = run_cli(*args)  # KITTI's default preset, kitti: 45 iterations
    assert default.returncode == 0 and "ran: nfslam on kitti-00" in default.stderr, default.stderr
    assert iters() == 45


def _scan_folder(kitti_tiny: Path, folder: Path, n: int = 5) -> Path:
    """KITTI tiny's first `n` scans as a user's own recording: a folder of .bin files with the poses and
    calibration beside them, and no sequence ids."""
    seq = kitti_tiny / "sequences" / "00"
    folder.mkdir()
    for scan in sorted((seq / "velodyne").glob("*.bin"))[:n]:
        shutil.copy(scan, folder / scan.name)
    shutil.copy(seq / "calib.txt", folder / "calib.txt")
    poses = (kitti_tiny / "poses" / "00.txt").read_text().splitlines()[:n]
    (folder / "poses.txt").write_text("\n".join(poses) + "\n")
    return folder


def test_compare_on_a_folder_of_scans(kitti_tiny: Path, tmp_path: Path) -> None:
    scans = _scan_folder(kitti_tiny, tmp_path / "drive")
    out = tmp_path / "results"
    result = run_cli("compare", "--dataset", "folder", "--root", scans, "-b", "icp", "-o", out, "--markdown")
    assert result.returncode == 0, result.stderr
    (row,) = parse_markdown_table(result.stdout)
    # measured 0.190 m against the official poses (the reference test_compare_on_kitti_tiny finds ~0.3 m off)
    assert row["Method"] == "icp" and float(row["folder-drive ATE [m]"].strip("*")) < 0.25, row
    assert "ran: icp on folder-drive" in result.stderr
    assert (out / "folder-drive-icp" / "metrics.json").is_file()


def test_compare_that_would_run_nothing_is_an_error(kitti_tiny: Path, tmp_path: Path) -> None:
    scans = _scan_folder(kitti_tiny, tmp_path / "drive", n=2)
    out = tmp_path / "results"
    for option, problem in (("--seq", "names no sequence"), ("--baselines", "names no method")):
        result = run_cli("compare", "--dataset", "folder", "--root", scans, option, " , ", "-o", out)
        assert result.returncode == 2, result.stderr
        assert len(result.stderr.strip().splitlines()) == 1 and problem in result.stderr, result.stderr
    assert not out.exists()
