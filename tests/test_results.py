"""The run directory contract: RunWriter writes what evo and the evaluators read, Run reads it back.

Uses the real KITTI frames (only their ground truth and timestamps: no scan is read), so the frame
contract is checked against the official file itself: writing the ground truth as an "estimate" must
reproduce `poses/00.txt`.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from nfslam.datasets import open_sequence
from nfslam.datasets.posefile import read_poses
from nfslam.errors import InputError
from nfslam.results import Run, RunWriter, find_runs, read_metrics, run_dir_name, write_metrics


@pytest.fixture()
def seq(kitti_tiny: Path):
    return open_sequence("kitti", kitti_tiny, "00")


def _write_gt_run(run_dir: Path, seq, frames=None, **kwargs) -> Path:
    start, stop = frames or (0, len(seq))
    with RunWriter(run_dir, seq, "gt", {"mapping": {"iters": 50}, "path": Path("/x")}, frames=frames, **kwargs) as w:
        for i in range(start, stop):
            w.add_frame(
                i, seq.gt_poses[i], track_ms=10.0, map_ms=25.0, points=1000 + i, flags="ok", map_mib=0.5 * i,
                loop_ms=5.0, loop_graph_ms=2.0 * (i % 2),
            )  # fmt: skip
    return run_dir


def test_run_dir_name(seq) -> None:
    assert run_dir_name(seq, "nfslam") == "kitti-00-nfslam"
    assert run_dir_name(seq, "kiss-icp", "fast") == "kitti-00-kiss-icp-fast"
    assert run_dir_name(seq, "a/b", "x y") == "kitti-00-a_b-x_y"  # a tag never escapes results/


def test_frame_contract_and_files(tmp_path: Path, seq, kitti_tiny: Path) -> None:
    run_dir = _write_gt_run(tmp_path / run_dir_name(seq, "gt"), seq)
    official, _ = read_poses(kitti_tiny / "poses" / "00.txt")
    written, _ = read_poses(run_dir / "poses_kitti.txt", "kitti")
    np.testing.assert_allclose(written, official, atol=1e-6)  # same frame as the dataset's GT file

    tum, stamps = read_poses(run_dir / "poses_tum.txt", "tum")
    np.testing.assert_allclose(stamps, seq.times)
    np.testing.assert_allclose(tum, official, atol=1e-6)

    header = (run_dir / "timings.csv").read_text().splitlines()[0]
    assert header == "frame,track_ms,map_ms,points,flags,map_mib,loop_ms,loop_graph_ms"
    assert Run.load(run_dir).timings["loop_graph_ms"].tolist()[:3] == [0.0, 2.0, 0.0]

    info = yaml.safe_load((run_dir / "run.yaml").read_text())
    assert info["status"] == "complete" and info["frames_done"] == len(seq)
    assert info["dataset"] == "kitti" and info["sequence"] == "00" and info["frames"] == [0, len(seq)]
    assert Path(info["root"]).is_absolute()
    assert info["options"]["pose_source"] == "official"
    assert info["config"] == {"mapping": {"iters": 50}, "path": "/x"}
    assert set(info["versions"]) == {"nfslam", "torch", "open3d", "kiss-icp", "genz-icp", "evo", "numpy"}
    assert info["created"] and info["method"] == "gt"

    run = Run.load(run_dir)
    assert run.method == "gt" and run.poses.shape == (len(seq), 4, 4)
    assert run.timings["points"][3] == 1003 and run.timings["flags"][0] == "ok"
    assert run.fps() == pytest.approx(25.0)  # 40 ms per frame: track, map and loop closure
    assert run.timings["map_mib"][4] == pytest.approx(2.0)
    reopened = run.sequence()
    assert reopened.name == seq.name and reopened.gt_pose_file == seq.gt_pose_file
    assert not list(run_dir.glob(".*"))  # no temporary file left behind


def test_killed_and_interrupted_runs_stay_readable(tmp_path: Path, seq) -> None:
    writer = RunWriter(tmp_path / "killed", seq, "x", {})
    for i in range(3):
        writer.add_frame(i, seq.gt_poses[i])
    # Not closed (as if killed): every finished frame is on disk already, and run.yaml says so.
    run = Run.load(tmp_path / "killed")
    assert len(run.poses) == 3 and run.info["status"] == "running"
    writer.close()

    # how the `with` block ends is the status: Ctrl-C (and SIGTERM, a KeyboardInterrupt) or a crash
    for name, error, status in (("interrupted", KeyboardInterrupt, "interrupted"), ("crashed", RuntimeError, "failed")):
        with pytest.raises(error), RunWriter(tmp_path / name, seq, "x", {}) as w:
            w.add_frame(0, seq.gt_poses[0])
            w.add_frame(1, seq.gt_poses[1])
            raise error("tracking lost")
        run = Run.load(tmp_path / name)
        assert run.info["status"] == status and run.info["frames_done"] == 2 and len(run.poses) == 2


def test_writer_refuses_bad_use(tmp_path: Path, seq) -> None:
    run_dir = _write_gt_run(tmp_path / "r", seq, frames=(0, 3))
    with pytest.raises(InputError, match="already holds a run"):
        RunWriter(run_dir, seq, "other", {})
    write_metrics(run_dir, "ate", {"x": 1})
    with RunWriter(run_dir, seq, "other", {}, overwrite=True) as w:
        w.add_frame(0, np.eye(4))
    assert Run.load(run_dir).method == "other" and read_metrics(run_dir) == {}  # old metrics gone

    with RunWriter(tmp_path / "s", seq, "x", {}) as w, pytest.raises(ValueError, match="out of order"):
        w.add_frame(1, np.eye(4))
    with RunWriter(tmp_path / "t", seq, "x", {}) as w, pytest.raises(ValueError, match="4×4"):
        w.add_frame(0, np.full((4, 4), np.nan))
    with pytest.raises(InputError, match="frame range"):
        RunWriter(tmp_path / "u", seq, "x", {}, frames=(5, 100))


def test_frame_range(tmp_path: Path, seq) -> None:
    from nfslam.evaluation.ate import evaluate_pair, pair_from_run

    run_dir = _write_gt_run(tmp_path / "r", seq, frames=(5, 15))
    run = Run.load(run_dir)
    assert run.frames == (5, 15) and len(run.poses) == 10
    pair = pair_from_run(run)  # ground truth restricted to the run's frames
    assert len(pair.gt) == 10
    assert evaluate_pair(pair, "none").ate["rmse"] < 1e-6


def test_metrics_merge_and_find_runs(tmp_path: Path, seq) -> None:
    a = _write_gt_run(tmp_path / "results" / "a", seq, frames=(0, 3))
    b = _write_gt_run(tmp_path / "results" / "deeper" / "b", seq, frames=(0, 3))
    write_metrics(a, "ate", {"rmse": np.float64(0.5), "n": np.int64(3)})
    write_metrics(a, "mesh", {"acc": float("nan")})
    write_metrics(a, "ate", {"rmse": 0.25})
    assert json.loads((a / "metrics.json").read_text()) == {"ate": {"rmse": 0.25}, "mesh": {"acc": None}}
    assert find_runs(tmp_path / "results") == [a, b]
    assert find_runs(a) == [a]
    assert find_runs(tmp_path / "nothing") == []


def test_write_mesh(tmp_path: Path, seq) -> None:
    import open3d as o3d

    with RunWriter(tmp_path / "m", seq, "x", {}) as w:
        w.add_frame(0, np.eye(4))
        path = w.write_mesh(o3d.geometry.TriangleMesh.create_box())
    assert path == tmp_path / "m" / "mesh.ply"
    assert len(o3d.io.read_triangle_mesh(str(path)).triangles) == 12
    assert sorted(p.name for p in (tmp_path / "m").iterdir()) == [
        "mesh.ply",
        "poses_kitti.txt",
        "poses_tum.txt",
        "run.yaml",
        "timings.csv",
    ]


def test_run_load_errors(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no run.yaml"):
        Run.load(tmp_path)
    (tmp_path / "run.yaml").write_text("dataset: kitti\nroot: /x\nmethod: m\n")
    with pytest.raises(InputError, match="holds no poses"):
        Run.load(tmp_path)
    (tmp_path / "poses_kitti.txt").write_text("")
    with pytest.raises(InputError, match="holds no poses"):
        Run.load(tmp_path)
    (tmp_path / "run.yaml").write_text("- not\n- a mapping\n")
    with pytest.raises(InputError, match="mapping"):
        Run.load(tmp_path)


def test_timings_without_map_memory_still_read(tmp_path: Path, seq) -> None:
    """Run directories written before timings.csv had its map_mib, loop_ms or loop_graph_ms column read,
    the missing columns as zeros."""
    for columns in (5, 6, 7):
        run_dir = _write_gt_run(tmp_path / f"old{columns}", seq)
        path = run_dir / "timings.csv"
        rows = [",".join(line.split(",")[:columns]) for line in path.read_text().splitlines()]
        path.write_text("\n".join(rows) + "\n")
        run = Run.load(run_dir)
        assert run.timings["points"][3] == 1003 and not run.timings["loop_graph_ms"].any()
        assert run.timings["map_mib"].any() == (columns >= 6)
        assert run.timings["loop_ms"].any() == (columns == 7)
