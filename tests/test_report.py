"""The benchmark report: committed docs/benchmarks.md and README figures match the results files; the
renderer puts the results files' numbers into the headline table."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "eval"))

import render_report  # noqa: E402

README = "# x\n\nintro\n\n<!-- figures:begin -->\nold table\n<!-- figures:end -->\n\n## after\n"


def test_committed_report_is_up_to_date(capsys):
    code = render_report.main(["--check"])
    stale = capsys.readouterr().out
    assert code == 0, f"{stale}re-render with: python eval/render_report.py"


def machine(**extra) -> dict:
    return {"cpu_cores": 4, "torch": "9.9.9+cpu", "device": "cpu", **extra}


def motion_cell(name: str, verdict: str, nf: float, kiss: float) -> dict:
    return {
        "cell": name, "frames": 25, "peak_yaw_deg_per_frame": 0.3, "max_step_m": 0.9, "nfslam_ate_m": nf,
        "kiss_ate_m": kiss, "kiss_deskewed": False, "nfslam_flagged": 0, "nfslam_silently_lost": 0,
        "kiss_bad": 0, "nfslam_fps": 1.5, "verdict": verdict,
    }  # fmt: skip


def write_results(folder: Path) -> None:
    folder.mkdir(parents=True)
    runs = [{"frames": 25, "fps": f, "wall_fps": f - 0.1, "ate_m": 0.0123, "flagged": 0} for f in (2.5, 2.25, 2.75)]
    off = [{"frames": 25, "fps": 3.125, "wall_fps": 3.0, "ate_m": 0.05, "flagged": 1}]
    fps = {
        "benchmark": "fps", "commit": "abc123", "date": "2030-01-02T03:04:05+00:00",
        "machine": {"cores": 4, "torch": "9.9.9+cpu", "threads": 4, "device": "cpu"},
        "command": "python eval/bench_fps.py --rounds 3",
        "results": {
            "kitti": {"fps_median": 2.5, "wall_fps_median": 2.4, "runs": runs},
            "kitti, search off": {"fps_median": 3.125, "wall_fps_median": 3.0, "runs": off},
        },
    }  # fmt: skip
    motion = {
        "benchmark": "motion", "git": {"commit": "def456"}, "date": "2030-01-02T00:00:00+00:00",
        "machine": machine(threads=1), "command": "python eval/bench_motion.py --cells yaw2 --update",
        "preset": "kitti", "wall_s": 60.0,
        "cells": [
            motion_cell("yaw2", "PASS", 0.01, 0.05), motion_cell("speed2", "FAIL", 0.7, 1.2),
            motion_cell("vib03", "FLAGGED", 0.3, 0.2), motion_cell("kitti1", "PASS", 0.0123, 0.0314),
            {"cell": "kitti3", "skipped": "no data"},
        ],
    }  # fmt: skip
    record = {
        "seq": "07", "frames": 1101,
        "ate_m": {"kiss-icp": 0.5432, "icp": 1.2345, "nfslam": 0.0789},
        "nfslam": {
            "fps": 1.75, "flagged": 2, "peak_rss_mib": 1536.0, "distance_m": 694.5, "map_mib_final": 321.4,
            "map_mib_per_100m": 46.28,
        },
        "revisits": [],
        "mesh": {
            "frames": "0:200",
            "own": {"chamfer_l1": 0.0456, "fscore": 87.65},
            "gt": {"chamfer_l1": 0.0400, "fscore": 90.12},
            "c_l1_ratio": 1.14, "f_ratio": 0.9726,
        },
    }  # fmt: skip
    sequences = {
        "benchmark": "sequences", "git": {"commit": "0123abcd"}, "date": "2030-01-03T00:00:00+00:00",
        "machine": machine(), "command": "python eval/bench_sequences.py --seqs 07", "preset": "kitti",
        "records": [record],
    }  # fmt: skip
    for name, doc in (("fps", fps), ("motion", motion), ("sequences", sequences)):
        (folder / f"{name}.json").write_text(json.dumps(doc))


def headline_rows(readme: str) -> list[str]:
    block = readme.split("<!-- figures:begin -->\n")[1].split("<!-- figures:end -->")[0]
    return [line for line in block.splitlines() if line.startswith("| ") and not line.startswith("| benchmark")]


def test_render_puts_the_results_numbers_in_the_headline_table(tmp_path):
    write_results(tmp_path / "results")
    readme, report = render_report.render(tmp_path / "results", README)
    assert readme.startswith("# x\n\nintro\n\n<!-- figures:begin -->\n") and readme.endswith("\n## after\n")
    assert "old table" not in readme
    rows = headline_rows(readme)
    assert len(rows) == 4
    kitti, motion, seq, mesh = rows
    assert "nfslam ATE 0.012 m" in kitti and "KISS-ICP ATE 0.031 m" in kitti
    assert "nfslam 2.50 fps" in kitti and "3.12 with the pose search off" in kitti
    assert "CPU only, 4 cores, 4 threads, torch 9.9.9+cpu" in kitti
    assert "`python eval/bench_fps.py --rounds 3`" in kitti and "`python eval/bench_motion.py --cells kitti1`" in kitti
    assert "2 of 4 cells pass" in motion and "flagged: vib03" in motion and "fail: speed2" in motion
    assert "1 skipped" in motion and "`python eval/bench_motion.py` |" in motion  # --cells/--update dropped
    assert "1101 frames, 694 m" in seq
    assert "nfslam 0.079 m, KISS-ICP 0.543 m, ICP 1.234 m" in seq
    assert "1.75 fps, 2 flagged, peak RSS 1.50 GiB, map 321 MiB (46.3 MiB per 100 m)" in seq
    assert "`python eval/bench_sequences.py --seqs 07`" in seq
    assert "frames 0:200" in mesh and "C-L1 4.6 vs 4.0 cm (×1.14)" in mesh and "F-score 87.7 vs 90.1 % (×0.97)" in mesh
    # the report: the same table, and one section per results file with its provenance
    assert "\n".join(["| benchmark | figures | measured on | command |", "|---|---|---|---|", *rows]) in report
    for text in ("eval/results/fps.json", "abc123", "def456", "0123abcd", "## Motion robustness", "| 0:200 |"):
        assert text in report
    assert "/tmp" not in report and str(tmp_path) not in report
    assert render_report.render(tmp_path / "results", README) == (readme, report)  # deterministic


def test_missing_results_files_leave_their_rows_out(tmp_path):
    write_results(tmp_path / "results")
    (tmp_path / "results" / "sequences.json").unlink()
    (tmp_path / "results" / "motion.json").unlink()
    readme, report = render_report.render(tmp_path / "results", README)
    (kitti,) = headline_rows(readme)
    assert "KISS-ICP" not in kitti and "nfslam 2.50 fps" in kitti
    assert "simulated KITTI" not in report and "Motion robustness" not in report


def test_check_names_the_stale_file(tmp_path, monkeypatch, capsys):
    write_results(tmp_path / "eval" / "results")
    (tmp_path / "README.md").write_text(README)
    paths = {
        "ROOT": tmp_path,
        "RESULTS": tmp_path / "eval" / "results",
        "README": tmp_path / "README.md",
        "REPORT": tmp_path / "docs" / "benchmarks.md",
    }
    for name, value in paths.items():
        monkeypatch.setattr(render_report, name, value)
    assert render_report.main(["--check"]) == 1
    out = capsys.readouterr().out
    assert "stale: README.md" in out and "stale: docs/benchmarks.md" in out
    assert render_report.main([]) == 0
    assert render_report.main(["--check"]) == 0
    assert "nfslam 2.50 fps" in (tmp_path / "README.md").read_text()


def test_readme_without_markers_is_an_error(tmp_path):
    write_results(tmp_path / "results")
    with pytest.raises(ValueError, match="figures:begin"):
        render_report.render(tmp_path / "results", "# no markers\n")
