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


def sequence_mesh(frames: str, own: tuple[float, float], gt: tuple[float, float], command: str) -> dict:
    """A sequence record's mesh pair as `bench_sequences.mesh_pair` writes it, from (C-L1 m, F %) of the
    own- and the gt-pose mesh; the ratios follow from them."""
    return {
        "frames": frames,
        "own": {"chamfer_l1": own[0], "fscore": own[1]},
        "gt": {"chamfer_l1": gt[0], "fscore": gt[1]},
        "c_l1_ratio": own[0] / gt[0], "f_ratio": own[1] / gt[1],
        "command": command,
    }  # fmt: skip


MOTION_MESH = {
    "frames": "0:25:1", "own": {"chamfer_l1": 0.0912, "fscore": 61.23}, "gt": {"chamfer_l1": 0.0876, "fscore": 62.5},
    "c_l1_ratio": 1.0411, "f_ratio": 0.9797,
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
            {**motion_cell("yaw2", "PASS", 0.01, 0.05), "mesh": MOTION_MESH}, motion_cell("speed2", "FAIL", 0.7, 1.2),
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
        "mesh": sequence_mesh(
            "0:200", (0.0456, 87.65), (0.0400, 90.12),
            "python eval/bench_sequences.py --seqs 07 --mesh-only --mesh-frames 0:200",
        ),
    }  # fmt: skip
    sequences = {
        "benchmark": "sequences", "git": {"commit": "0123abcd"}, "date": "2030-01-03T00:00:00+00:00",
        "machine": machine(), "command": "python eval/bench_sequences.py --seqs 07", "preset": "kitti",
        "records": [record],
    }  # fmt: skip
    for name, doc in (("fps", fps), ("motion", motion), ("sequences", sequences)):
        (folder / f"{name}.json").write_text(json.dumps(doc))


def provenance(benchmark: str, **figures) -> dict:
    return {
        "benchmark": benchmark, "git": {"commit": f"{benchmark}-commit"}, "date": "2030-01-04T00:00:00+00:00",
        "machine": machine(threads=1), "command": f"python eval/{benchmark}.py", **figures,
    }  # fmt: skip


TOWN = {"root": "town", "simulated": {"preset": "town", "seed": 0, "frames": None, "trajectory": None}}
EXACT = {"accuracy_cm": 3.21, "completeness_cm": 4.56, "chamfer_l1_cm": 3.885, "precision": 91.2, "recall": 85.4,
         "fscore": 88.2, "area_m2": 12345.6}  # fmt: skip


def write_more_results(folder: Path) -> None:
    """Results files of the benchmarks beyond the headline's, as their scripts write them."""
    stages = ("downsample", "sampling", "allocate", "replay", "lookup", "nn", "setup", "forward_backward",
              "optimizer", "writeback")  # fmt: skip
    ms = {**{s: 1.0 for s in stages}, "total": 250.0, "samples": 40000.0}
    mapping = provenance("mapping", runs={
        "speed": provenance("mapping", data={"root": "kitti00_tiny"}, threads=1, frames=12, warmup=4, repeat=3,
                            presets={"paper": ms, "fast": {**ms, "total": 125.0}}),
        "memory": provenance("mapping", data=TOWN, preset="fast", frames=400, growth=[
            {"frames": 100, "path_m": 75.0, "finest_voxels": 12345, "field_mib": 10.0, "mapper_mib": 5.0,
             "peak_rss_mib": 900.0, "ms_per_frame": 300.0}], voxels_per_level=[1, 2, 3], corners_per_level=[4, 5, 6],
            field_mib=10.0, mapper_mib=5.0, replay_points=1000, peak_rss_mib=950.0, mean_map_ms=310.0, wall_s=99.0),
        "quality": provenance("mapping", data=TOWN, sequence="town-00", preset="synthetic", frames="0:564",
                              resolution_m=0.1, mean_map_ms=500.0, wall_s=300.0, run="run-x", rows=[
            {"mesh": "full", "ground_truth": "gt_mesh", "triangles": 5000, "accuracy": 0.0312, "completeness": 0.05,
             "chamfer_l1": 0.04, "chamfer_l2": 0.06, "precision": 90.0, "recall": 80.0, "fscore": 84.7}]),
        "masks": provenance("mapping", data=TOWN, sequence="town-00", preset="synthetic", set="{}", frames="0:150",
                            samples=1000, rows=[{"mask": "fine:1:surface", "level": -1, "grow": 1,
                                                 "along": "surface", "plane_tolerance": 0.05, "plane_angle": 20.0,
                                                 **EXACT}]),
        "exact": provenance("mapping", gt="/tmp/town/sequences/00/gt_mesh.ply", samples=1000,
                            rows=[{"mesh": "/tmp/results/run-x/mesh.ply", **EXACT}]),
    })  # fmt: skip
    semantics = provenance(
        "semantics", data={"root": "kitti00_tiny"}, sequence="kitti-00", seq="00", preset="kitti", frames="0:10",
        encoding="onehot", area_m2=1000.0, corners_per_level=[10, 20, 30],
        geometry={"feature_dim": 3, "used_bytes": 8_000_000, "capacity_bytes": 9_000_000},
        semantics=[{"feature_dim": 4, "used_bytes": 2_000_000, "capacity_bytes": 3_000_000}],
    )  # fmt: skip
    tracking = provenance("tracking", data=TOWN, mapped=40, tracked=30, rows=[
        {"preset": "kitti", "override": "{}", "own": 0.0012, "dx": -0.0031, "dy": 0.0004, "dz": 0.0025, "dz_sd": 0.001,
         "roll": 0.012, "roll_sd": 0.009, "pitch": -0.034, "pitch_sd": 0.0031, "samples": 47}])  # fmt: skip
    tracking_speed = provenance(
        "tracking_speed", data={"root": "kitti00_tiny"}, preset="kitti", mapped=12, scans=8, rounds=3,
        ms_per_scan={"random (as subsampled)": [120.0, 110.0, 115.0], "voxel-key (the tracker's)": [100.0, 98.0, 99.0]},
        finest_voxels=54321, max_pose_difference_m=1.5e-7,
    )  # fmt: skip
    mesh_eval = provenance(
        "mesh_eval", points=1000, seconds={"load_and_sample": 1.5, "crop_downsample_nn": 2.25, "total": 3.75},
        accuracy_m=0.0301, completeness_m=0.0302, pred_points=900, gt_points=950,
    )  # fmt: skip
    mesh_misses = provenance(
        "mesh_misses", data=TOWN, seq="00", run={"name": "run-x", "frames": [0, 564]}, threshold_m=0.1,
        points=2_000_000, recall=85.04, mean_distance_cm=4.4,
        rows=[{"group": "road", "points": 1_000_000, "recall": 95.5, "share_of_misses": 12.5}],
    )  # fmt: skip
    town_rows = [{"method": "nfslam", "acc_cm": 3.5, "comp_cm": 9.26, "cl1_cm": 6.38, "cl2_cm": 10.49,
                  "fscore_percent": 80.54, "time_s": 211.0, "memory_mib": 219.3},
                 {"method": "TSDF (GT)", "acc_cm": None, "comp_cm": None, "cl1_cm": None, "cl2_cm": None,
                  "fscore_percent": None, "time_s": 44.6, "memory_mib": 62.7}]  # fmt: skip
    kitti_rows = [{"method": "nfslam (GT)", "acc_cm": 4.5, "comp_cm": 7.0, "cl1_cm": 5.75, "cl2_cm": 8.0,
                   "fscore_percent": 70.25, "time_s": 12.0, "memory_mib": 60.0}]  # fmt: skip
    mapping_table = provenance("mapping_table", tables=[
        {"name": "town", "dataset": TOWN, "frames": "0:200", "reference": "the simulated mesh", "rows": town_rows,
         "compare_command": "nfslam compare --mapping --root town", "git": {"commit": "town-commit"},
         "date": "2030-01-05T00:00:00+00:00", "command": "python eval/bench_mapping_table.py --tables town"},
        {"name": "kitti-tiny", "dataset": {"root": "kitti00_tiny"}, "frames": None, "reference": "the 25 scans",
         "rows": kitti_rows, "compare_command": "nfslam compare --mapping --root kitti00_tiny"},
    ])  # fmt: skip
    profile = provenance(
        "profile", preset="kitti", sequences={"kitti-tiny": {
            "data": {"root": "kitti00_tiny"}, "frames": 25, "checkpoint_ms": 0.0, "record_ms": 4.0, "startup_s": 4.5,
            "stage_ms": {"load": 20.0, "preprocess": 10.0, "track_levels3": 280.0, "map_forward_backward": 686.0},
            "frame_ms": 1000.0, "first_frame_ms": 2600.0, "fps": 1.0, "wall_fps": 0.8, "points": 123020.0,
            "map_points": 18484.0, "samples": 51087.0, "voxels": [27392, 91274, 286920], "map_mib": 65.0,
            "flagged": 0, "checkpoints": 2, "checkpoint_mib": 150.0, "peak_rss_mib": 700.0}},
    )  # fmt: skip
    figures = {"ate_odometry_m": 0.3834, "ate_closed_m": 0.3012, "checks": 118, "accepted": 118, "kept": 117,
               "false": 0, "loop_ms_per_frame": 16.5, "run_ms_per_frame": 1100.0, "keyframes": 937,
               "keyframe_mib": 49.0}  # fmt: skip
    loops = provenance(
        "loops",
        false_loop_m=0.5,
        records=[
            {
                "seq": "05",
                "frames": 2761,
                "methods": {"nfslam": figures, "kiss-icp": {**figures, "ate_closed_m": 0.065}},
            }
        ],
    )
    allocation = provenance(
        "allocation", data="sim03", preset="kitti", passes=2, scans=1602,
        ms_per_scan={"two sorted runs": [15.0 + i for i in range(8)],
                     "one sorted array": [20.0 * (i + 1) for i in range(8)]},
        finest_voxels=[400_000 * (i + 1) for i in range(8)],
    )  # fmt: skip
    street = {"acc_cm": 4.3, "comp_cm": 8.61, "cl1_cm": 6.46, "precision_percent": 93.2, "recall_percent": 80.1,
              "fscore_percent": 86.15, "ate_m": 0.0251, "ate_odometry_m": 0.0741}  # fmt: skip
    revisit = provenance(
        "revisit", preset="kitti", street={"revisit": [463, 563], "visited": [0, 90], "lo": [-15.0, -15.0, -5.0],
                                           "hi": [87.0, 15.0, 10.0]},
        passes={"first_pass": {**street, "data": TOWN, "frames": 463, "cl1_cm": 7.56, "ate_odometry_m": None},
                "after": {**street, "data": TOWN, "frames": 564}},
    )  # fmt: skip
    docs = {"mapping": mapping, "semantics": semantics, "tracking": tracking, "tracking_speed": tracking_speed,
            "mesh_eval": mesh_eval, "mesh_misses": mesh_misses, "mapping_table": mapping_table,
            "profile": profile, "loops": loops, "allocation": allocation, "revisit": revisit}  # fmt: skip
    for name, doc in docs.items():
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
    assert "on 1 of them the mesh from nfslam's poses scores C-L1 ×1.04–1.04 and F ×0.98–0.98" in motion
    assert "1101 frames, 694 m" in seq
    assert "nfslam 0.079 m, KISS-ICP 0.543 m, ICP 1.234 m" in seq
    assert "1.75 fps, 2 flagged, peak RSS 1.50 GiB, map 321 MiB (46.3 MiB per 100 m)" in seq
    assert "`python eval/bench_sequences.py --seqs 07`" in seq
    assert "frames 0:200" in mesh and "C-L1 4.6 vs 4.0 cm (×1.14)" in mesh and "F-score 87.7 vs 90.1 % (×0.97)" in mesh
    assert "`python eval/bench_sequences.py --seqs 07 --mesh-only --mesh-frames 0:200`" in mesh
    # the report: the same table, and one section per results file with its provenance
    assert "\n".join(["| benchmark | figures | measured on | command |", "|---|---|---|---|", *rows]) in report
    for text in (
        "eval/results/fps.json",
        "abc123",
        "def456",
        "0123abcd",
        "## Motion robustness",
        "| 0:200 |",
        "| yaw2 | 0:25:1 | 9.1 | 8.8 | 1.04 | 61.2 | 62.5 | 0.98 |",
    ):
        assert text in report
    assert "/tmp" not in report and str(tmp_path) not in report
    assert render_report.render(tmp_path / "results", README) == (readme, report)  # deterministic


def test_every_benchmark_script_renders_its_results_file(tmp_path):
    write_results(tmp_path / "results")
    write_more_results(tmp_path / "results")
    readme, report = render_report.render(tmp_path / "results", README, ROOT / "eval")
    assert "## Benchmarks without a results file" not in report  # every eval/ script has a results file here
    assert "eval/provenance.py" not in report  # a helper, not a benchmark
    sections = (
        "## Mapping",
        "### speed",
        "### memory",
        "### quality",
        "### masks",
        "### exact",
        "## Semantic mapping's memory",
        "## Tracking bias",
        "## Tracking speed: point order",
        "## eval-mesh speed",
        "## Where a mesh misses the observed ground truth",
        "## Mapping table",
        "## Whole-loop profile",
        "## Loop closure on full-length simulated KITTI sequences",
        "## Allocation as the map grows",
        "## Revisited street",
    )
    # fmt: skip
    for text in sections:
        assert f"\n{text}\n" in report, text
    assert "| **track** | 280.0 |" in report and "| 27392 / 91274 / 286920 |" in report
    assert "| checkpoints written / MiB of the last | 2 / 150 (0.0 % of the time) |" in report
    assert "| peak resident memory MiB (process, so far) | 700 |" in report
    headline = (
        "kitti-tiny (25 frames): 1000 ms per frame, 1.00 fps (0.80 with the run's start-up; track 280 ms, map 686 ms; "
        "2 checkpoints, 0.0 % of the time, the last 150 MiB; peak RSS 700 MiB)"
    )
    assert headline in readme
    assert "(No renderer for this results file" not in report
    benchmarks = ("mapping", "semantics", "tracking", "tracking_speed", "mesh_eval", "mesh_misses", "mapping_table",
                  "profile", "loops", "allocation", "revisit")  # fmt: skip
    for benchmark in benchmarks:
        assert f"- results file: `eval/results/{benchmark}.json`" in report
        assert f"- commit: `{benchmark}-commit`, 2030-01-04T00:00:00+00:00" in report
    figures = (
        "| total map ms | 250.0 | 125.0 |", "| fps | 4.00 | 8.00 |",  # mapping speed, one column per preset
        "| 100 | 75 | 12,345 | 10.0 | 5.0 | 900 | 300 |", "| full | gt_mesh | 3.12 | 5.00 | 4.00 | 6.00 | 90.0 |",
        "| -1 | 1 | surface 0.05, 20° | 3.21 | 4.56 | 3.88 | 91.2 | 85.4 | 88.2 | 12,346 |",
        "| `run-x/mesh.ply` | 3.21 |", "`town` (nfslam simulate --preset town, seed 0)",
        "| semantics onehot (F_sem=4) | 2,000 | 3,000 | 0.25× |", "| geometry (F=3, index arrays) | 8,000 | 9,000 |",
        "| kitti | {} | +1.2 | -3.1 | +0.4 | +2.5 (1.0) | +0.0120 (0.0090) | -0.0340 (0.0031) |",
        "| voxel-key (the tracker's) | 100.0 / 98.0 / 99.0 | 99.0 |", "| total | 3.75 |",
        "exact recall@0.1 m 85.0 %", "| road | 1,000,000 | 95.5 | 12.5 |", "run: `run-x`, frames 0:564",
        "| nfslam | 3.50 | 9.26 | 6.38 | 10.49 | 80.54 | 211.0 | 219.3 |",
        "| TSDF (GT) | – | – | – | – | – | 44.6 | 62.7 |",
        "on the simulated `town` preset, frames 0:200 | C-L1 / F-score: nfslam 6.4 cm / 80.5 % |",  # headline rows
        "on `kitti00_tiny`, frames all | C-L1 / F-score: nfslam (GT) 5.8 cm / 70.2 % |",
        "| nfslam (GT) | 4.50 | 7.00 | 5.75 | 8.00 | 70.25 | 12.0 | 60.0 |", "reference: the 25 scans",
        "measured at commit `town-commit`, 2030-01-05T00:00:00+00:00, by "
        "`python eval/bench_mapping_table.py --tables town`",
        "| 05 | 2761 | nfslam | 0.383 | 0.301 | 118 | 118 | 117 | 0 | 16.5 | 1100 | 49 |",
        "| scans | 0-200 | 200-400 |", "| finest voxels (end of the part) | 0.40 M | 0.80 M |",
        "| one sorted array | 20.0 | 40.0 |",
    )  # fmt: skip
    assert "nfslam 0.383 → 0.301 m (118 loops, 0 false), KISS-ICP 0.383 → 0.065 m" in readme
    assert "loop closer 16.5 ms per frame (1.5 % of nfslam's frame time)" in readme
    assert "before the revisit C-L1 7.56 cm, F 86.2 %; after it (loop closure, followed mesh) C-L1 6.46 cm" in readme
    assert "| before the revisit (frames 0:463) | 4.30 | 8.61 | 7.56 | 86.2 | 0.025 | – |" in report
    for text in figures:
        assert text in report, text
    assert "/tmp" not in report


def test_scripts_without_results_file_are_listed(tmp_path):
    write_results(tmp_path / "results")
    _, report = render_report.render(tmp_path / "results", README, ROOT / "eval")
    listed = report.split("## Benchmarks without a results file")[1]
    for script in ("bench_mapping.py", "bench_semantics.py", "bench_tracking.py", "bench_tracking_speed.py",
                   "bench_mesh_eval.py", "mesh_misses.py"):  # fmt: skip
        assert f"### `eval/{script}`" in listed
    for helper in ("provenance.py", "render_report.py", "bench_fps.py"):  # helpers, and a script with a file here
        assert f"### `eval/{helper}`" not in listed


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


def test_a_baseline_variant_is_a_ratio_in_the_headline_not_the_preset(tmp_path):
    write_results(tmp_path / "results")
    path = tmp_path / "results" / "fps.json"
    doc = json.loads(path.read_text())
    base = [{"frames": 25, "fps": f, "wall_fps": f - 0.1, "ate_m": 0.0127, "flagged": 0} for f in (2.0, 1.9, 2.1)]
    doc["results"]["kitti at 1a2b3c4"] = {"fps_median": 2.0, "wall_fps_median": 1.9, "runs": base}
    doc["baseline"] = {"variant": "kitti at 1a2b3c4", "commit": "1a2b3c4", "fps_ratio": 1.25}
    path.write_text(json.dumps(doc))
    readme, report = render_report.render(tmp_path / "results", README)
    kitti = headline_rows(readme)[0]
    assert "nfslam 2.50 fps" in kitti and "1.25× the fps of 1a2b3c4 in the same runs" in kitti
    assert "| kitti at 1a2b3c4 | 3 | 2.00 |" in report


def test_mesh_rows_say_which_figures_are_means_over_seeds():
    one = {"c_l1_ratio": 1.05, "f_ratio": 0.97}
    mean = {**one, "seeds": [dict(one, seed=s) for s in range(3)]}
    assert render_report.seeds_note([one, one]) == ""
    assert render_report.seeds_note([mean, mean]) == ", means of 3 mapping seeds"
    assert render_report.seeds_note([mean, one]) == " (1 of the 2 means of 3 mapping seeds, the others one draw)"


def test_a_whole_sequence_mesh_pair_gets_its_own_entry_beside_the_cut(tmp_path):
    write_results(tmp_path / "results")
    path = tmp_path / "results" / "sequences.json"
    doc = json.loads(path.read_text())
    doc["records"][0]["mesh_full"] = sequence_mesh(
        "0:1101", (0.2136, 35.01), (0.0738, 79.27), "python eval/bench_sequences.py --seqs 07 --mesh-only --mesh-full"
    )
    path.write_text(json.dumps(doc))
    readme, report = render_report.render(tmp_path / "results", README)
    mesh = headline_rows(readme)[3]
    cut, full = mesh.split(" | ")[1].split("<br>")
    assert cut.startswith("07 frames 0:200: C-L1 4.6 vs 4.0 cm (×1.14)")
    assert full.startswith("07 frames 0:1101 (the whole sequence): C-L1 21.4 vs 7.4 cm (×2.89)")
    assert "F-score 35.0 vs 79.3 % (×0.44)" in full
    assert "`python eval/bench_sequences.py --seqs 07 --mesh-only --mesh-full`" in mesh
    assert "| 07 | 0:200 |" in report and "| 07 | 0:1101 | 21.4 | 7.4 | 2.89 | 35.0 | 79.3 | 0.44 |" in report
