"""Mesh metrics on geometry whose answer is known analytically, the CLI on files and run directories, and
the bad inputs of `nfslam eval-mesh`."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import open3d as o3d
import pytest

from nfslam.datasets import open_sequence
from nfslam.evaluation.mesh_metrics import MeshEvalOptions, evaluate_mesh
from nfslam.results import RunWriter, write_metrics
from tests.conftest import run_cli


def _rect(path: Path, x1: float, y1: float, z: float = 0.0) -> Path:
    """A flat rectangle [0, x1] × [0, y1] at height z, two triangles."""
    vertices = [[0, 0, z], [x1, 0, z], [x1, y1, z], [0, y1, z]]
    mesh = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(vertices), o3d.utility.Vector3iVector([[0, 1, 2], [0, 2, 3]])
    )
    assert o3d.io.write_triangle_mesh(str(path), mesh)
    return path


def _write(path: Path, mesh: o3d.geometry.TriangleMesh) -> Path:
    assert o3d.io.write_triangle_mesh(str(path), mesh)
    return path


def test_parallel_planes_through_the_cli(tmp_path: Path) -> None:
    gt, pred = _rect(tmp_path / "gt.ply", 4, 4), _rect(tmp_path / "pred.ply", 4, 4, z=0.05)
    # The ground truth is flat: its bounding box must be enlarged to keep a plane 5 cm above it.
    proc = run_cli("eval-mesh", pred, "--gt", gt, "--crop-margin", "0.1", "--csv")
    assert proc.returncode == 0, proc.stderr
    header, row = proc.stdout.strip().splitlines()
    figures = dict(zip(header.split(","), row.split(","), strict=True))
    assert float(figures["acc_cm"]) == pytest.approx(5.0, abs=0.3)
    assert float(figures["comp_cm"]) == pytest.approx(5.0, abs=0.3)
    assert float(figures["cl2_cm"]) == pytest.approx(5.0, abs=0.3)
    assert float(figures["fscore_percent"]) == 100.0 and figures["ignored"] == "0"

    proc = run_cli("eval-mesh", pred, "--gt", gt)  # default 2 cm margin: the plane is cropped away
    assert proc.returncode == 2 and "bounding box" in proc.stderr


def test_concentric_spheres(tmp_path: Path) -> None:
    r, d = 1.0, 0.05
    gt = _write(tmp_path / "gt.ply", o3d.geometry.TriangleMesh.create_sphere(r, resolution=100))
    pred = _write(tmp_path / "pred.ply", o3d.geometry.TriangleMesh.create_sphere(r + d, resolution=100))
    res = evaluate_mesh(pred, gt, MeshEvalOptions(crop_margin=0.1))
    assert res.accuracy == pytest.approx(d, abs=0.003)
    assert res.completeness == pytest.approx(d, abs=0.003)
    assert res.chamfer_l1 == pytest.approx(d, abs=0.003)
    assert res.fscore == 100.0 and res.cropped == 0


def _grid(path: Path, size: float, step: float, z: float) -> Path:
    """A flat square [0, size]² at height z, triangulated on a `step` grid (many triangles to split)."""
    n = round(size / step) + 1
    x, y = np.meshgrid(np.linspace(0, size, n), np.linspace(0, size, n), indexing="ij")
    vertices = np.stack((x.ravel(), y.ravel(), np.full(n * n, z)), axis=1)
    i = np.arange(n - 1)[:, None] * n + np.arange(n - 1)[None, :]
    quads = np.stack((i, i + n, i + n + 1, i + 1), axis=-1).reshape(-1, 4)
    triangles = np.concatenate((quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]))
    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(vertices), o3d.utility.Vector3iVector(triangles))
    return _write(path, mesh)


def test_large_mesh_is_sampled_in_pieces_at_full_density(tmp_path: Path) -> None:
    """Two planes 3 cm apart, 100 m² each, with a sampling budget of 20,000 points at once: sampled in
    pieces, the figures are the analytic 3 cm, as with one sample of all 1 M points. One capped sample of
    20,000 (200 per m², points ~3.5 cm apart) read 4.8 cm here: its spacing adds to every distance."""
    gt, pred = _grid(tmp_path / "gt.ply", 10, 0.5, 0.0), _grid(tmp_path / "pred.ply", 10, 0.5, 0.03)
    pieces = evaluate_mesh(pred, gt, MeshEvalOptions(crop_margin=0.1, max_points=20_000))
    whole = evaluate_mesh(pred, gt, MeshEvalOptions(crop_margin=0.1))
    for res in (pieces, whole):
        assert res.accuracy == pytest.approx(0.03, abs=0.002)
        assert res.completeness == pytest.approx(0.03, abs=0.002)
        assert res.fscore == 100.0
    # About one point per 2 cm voxel, the same count either way: all pieces share one voxel grid.
    assert pieces.gt_points == pytest.approx(whole.gt_points, rel=0.01)
    assert any("pieces" in note for note in pieces.notes) and not whole.notes


def test_tiled_scoring_gives_the_figures_of_the_whole_map(tmp_path: Path) -> None:
    """A 3 m box on a 6 m floor against a prediction tilted, shifted, missing a corner of the floor and with
    an outlier cluster, scored once in memory and once in 0.5 m tiles (a halo of 0.3 m): every figure and
    every point count agrees, so no voxel is split or doubled at a tile face and no distance near one is
    lost. Without the halo the floor's points along each face would find their match only on their side."""
    from nfslam.evaluation.mesh_metrics import evaluate_points, evaluate_tiled, load_geometry

    floor = o3d.geometry.TriangleMesh.create_box(6.0, 6.0, 0.01).translate((-3.0, -3.0, -0.01))
    box = o3d.geometry.TriangleMesh.create_box(3.0, 3.0, 3.0).translate((-1.5, -1.5, 0.0))
    gt = _write(tmp_path / "gt.ply", floor + box)
    rng = np.random.default_rng(3)
    o3d.utility.random.seed(5)
    points = np.asarray((floor + box).sample_points_uniformly(400_000).points)
    points = points[~((points[:, 0] > 1.6) & (points[:, 1] > 1.6))]  # a corner of the floor is missing
    tilt = o3d.geometry.get_rotation_matrix_from_xyz((0.01, -0.02, 0.03))
    points = points @ tilt.T + (0.02, -0.01, 0.03) + rng.normal(0.0, 0.01, points.shape)
    outliers = rng.uniform(-0.1, 0.1, (500, 3)) + (2.2, -2.2, 1.5)  # 0.6 m and more from the box and floor
    points = np.vstack((points, outliers, outliers + (0.0, 0.0, 3.5)))  # the second cluster is cropped
    pred = tmp_path / "pred.ply"
    o3d.io.write_point_cloud(str(pred), o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points)))

    options = MeshEvalOptions(comp_trunc=0.3, crop_margin=0.5, tile_size=0.5, sample_points=300_000)
    g_gt, g_pred = load_geometry(gt, options), load_geometry(pred, options, seed_offset=1)
    whole, d_whole, _ = evaluate_points(g_pred.points, g_gt, options)
    tiled, d_tiled, xyz = evaluate_tiled(g_pred, g_gt, options)
    assert int(tiled.pop("tiles").split()[0]) > 400 and len(d_tiled) == len(xyz) == tiled["pred_points"]
    assert whole["ignored"] >= 300 and whole["cropped"] == 500 and 0 < whole["recall"] < 100  # all figures work
    for name, value in whole.items():
        assert tiled[name] == pytest.approx(value, rel=1e-6, abs=1e-6), name
    assert np.sort(d_tiled[d_tiled <= 0.3]) == pytest.approx(np.sort(d_whole[d_whole <= 0.3]), abs=1e-5)


def test_prediction_missing_half(tmp_path: Path) -> None:
    """GT 10 m × 2 m, prediction only its first 5 m: GT points beyond lie (x − 5) m away, clamped at 2 m, so
    completeness ≈ ½·0 + ½·(∫₀² x dx + 3·2)/5 = 0.8 m and recall ≈ ½ + ½·0.1/5 = 51 %."""
    res = evaluate_mesh(_rect(tmp_path / "pred.ply", 5, 2), _rect(tmp_path / "gt.ply", 10, 2))
    assert res.completeness == pytest.approx(0.8, abs=0.01)
    assert res.recall == pytest.approx(51.0, abs=0.5)
    assert res.accuracy < 0.01 and res.precision == 100.0
    assert res.fscore == pytest.approx(2 * 100 * res.recall / (100 + res.recall))


def test_outlier_cluster_is_ignored_and_counted(tmp_path: Path) -> None:
    cube = o3d.geometry.TriangleMesh.create_box(2.0, 2.0, 2.0)
    gt = _write(tmp_path / "gt.ply", cube)
    o3d.utility.random.seed(7)
    surface = np.asarray(cube.sample_points_uniformly(240_000).points)
    # 27 points 5 cm apart around the cube's centre, 1 m from every face: one voxel each.
    grid = np.stack(np.meshgrid(*[np.array([-0.05, 0.0, 0.05])] * 3), axis=-1).reshape(-1, 3) + 1.0
    clean = tmp_path / "clean.ply"
    noisy = tmp_path / "noisy.ply"
    o3d.io.write_point_cloud(str(clean), o3d.geometry.PointCloud(o3d.utility.Vector3dVector(surface)))
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.vstack([surface, grid])))
    o3d.io.write_point_cloud(str(noisy), cloud)
    ref = evaluate_mesh(clean, gt)
    res = evaluate_mesh(noisy, gt)
    assert ref.ignored == 0 and res.ignored == 27
    assert res.ignored_percent == pytest.approx(27 / res.pred_points * 100)
    assert res.accuracy == pytest.approx(ref.accuracy, abs=1e-9)  # the cluster is not in the mean
    assert res.precision == ref.precision  # SHINE's precision: over the accuracy inliers
    assert res.precision_all < ref.precision_all  # the outliers do count against precision_all
    assert res.completeness == pytest.approx(ref.completeness, abs=1e-4)


def _kitti_layout(tmp_path: Path, kitti_tiny: Path, gt_map: bool) -> Path:
    """A KITTI layout of symlinks to the real frames, optionally with a ground-truth map beside them."""
    root = tmp_path / ("with-map" if gt_map else "no-map")
    seq_dir = root / "sequences" / "00"
    seq_dir.mkdir(parents=True)
    for name in ("velodyne", "calib.txt", "times.txt"):
        (seq_dir / name).symlink_to(kitti_tiny / "sequences" / "00" / name)
    if gt_map:
        _write(seq_dir / "gt_mesh.ply", o3d.geometry.TriangleMesh.create_sphere(1.0, resolution=60))
    return root


def _mesh_run(tmp_path: Path, root: Path, mesh: o3d.geometry.TriangleMesh | None) -> Path:
    seq = open_sequence("kitti", root, "00")
    run_dir = tmp_path / "results" / f"{root.name}-run"
    with RunWriter(run_dir, seq, "x", {}, frames=(0, 3)) as w:
        for i in range(3):
            w.add_frame(i, np.eye(4))
        if mesh is not None:
            w.write_mesh(mesh)
    return run_dir


def test_run_directory(tmp_path: Path, kitti_tiny: Path) -> None:
    root = _kitti_layout(tmp_path, kitti_tiny, gt_map=True)
    run_dir = _mesh_run(tmp_path, root, o3d.geometry.TriangleMesh.create_sphere(1.03, resolution=60))
    write_metrics(run_dir, "ate", {"rmse": 0.1})
    errors = tmp_path / "errors.ply"
    proc = run_cli("eval-mesh", run_dir, "--crop-margin", "0.1", "--save-errors", errors, "--markdown")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("| prediction |") and run_dir.name in proc.stdout
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert metrics["ate"] == {"rmse": 0.1}  # eval-mesh merges, it does not erase eval-ate's figures
    mesh = metrics["mesh"]
    assert mesh["accuracy"] == pytest.approx(0.03, abs=0.003)
    assert mesh["gt_file"].endswith("gt_mesh.ply") and mesh["options"]["acc_trunc"] == 0.2

    saved = o3d.t.io.read_point_cloud(str(errors))
    assert len(saved.point.positions) == mesh["pred_points"]
    assert "colors" in saved.point and "error" in saved.point
    assert saved.point["error"].numpy().mean() == pytest.approx(mesh["accuracy"], abs=1e-4)


def _assert_one_line(proc: subprocess.CompletedProcess, *names: str | Path) -> None:
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    for name in names:
        assert str(name) in lines[0], lines[0]


def test_bad_inputs(tmp_path: Path, kitti_tiny: Path) -> None:
    gt = _rect(tmp_path / "gt.ply", 1, 1)
    empty = tmp_path / "empty.ply"
    empty.write_bytes(b"")
    _assert_one_line(run_cli("eval-mesh", empty, "--gt", gt), empty, "empty")
    garbage = tmp_path / "garbage.ply"
    garbage.write_bytes(b"this is not a ply file\n" * 10)
    _assert_one_line(run_cli("eval-mesh", gt, "--gt", garbage), garbage)
    _assert_one_line(run_cli("eval-mesh", gt, "--gt", tmp_path / "missing.ply"), "missing.ply", "does not exist")
    _assert_one_line(run_cli("eval-mesh", gt), gt, "--gt")

    no_mesh = _mesh_run(tmp_path, _kitti_layout(tmp_path, kitti_tiny, gt_map=True), None)
    _assert_one_line(run_cli("eval-mesh", no_mesh), no_mesh, "mesh.ply")
    no_map = _mesh_run(
        tmp_path, _kitti_layout(tmp_path, kitti_tiny, gt_map=False), o3d.geometry.TriangleMesh.create_box()
    )
    _assert_one_line(run_cli("eval-mesh", no_map), no_map, "--gt")
