"""The simulator against its own promises, with real ray casts and real files (nothing mocked).

Ground truth is read back from the written files with plain numpy, never from the simulator's internals, so
these tests check exactly what a SLAM system or evaluator will see.
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import open3d as o3d
import pytest

from nfslam.errors import InputError
from nfslam.simulate import PRESETS, SimConfig, simulate

SIGMA = PRESETS["tiny"].range_noise_m
SEMANTIC_IDS = {10, 40, 50, 70, 71, 80}


# --- reading the KITTI layout back, independently of the simulator --------------------------------------


def read_tr(root: Path) -> np.ndarray:
    for line in (root / "sequences/00/calib.txt").read_text().splitlines():
        key, *values = line.split()
        if key == "Tr:":
            tr = np.eye(4)
            tr[:3, :4] = np.array(values, float).reshape(3, 4)
            return tr
    raise AssertionError("calib.txt has no Tr line")


def read_lidar_poses(root: Path) -> np.ndarray:
    """T_lidar = inv(Tr) @ T_cam @ Tr, the inverse of what KITTI's poses file holds."""
    cam = np.loadtxt(root / "poses/00.txt").reshape(-1, 3, 4)
    cam4 = np.tile(np.eye(4), (len(cam), 1, 1))
    cam4[:, :3] = cam
    tr = read_tr(root)
    return np.linalg.inv(tr)[None] @ cam4 @ tr[None]


def read_scan(root: Path, i: int) -> np.ndarray:
    return np.fromfile(root / f"sequences/00/velodyne/{i:06d}.bin", dtype=np.float32).reshape(-1, 4)


def transform(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    return points[:, :3].astype(np.float64) @ T[:3, :3].T + T[:3, 3]


def mesh_distances(root: Path, points_first_frame: np.ndarray) -> np.ndarray:
    mesh = o3d.io.read_triangle_mesh(str(root / "sequences/00/gt_mesh.ply"))
    assert len(mesh.triangles) > 0
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
    return scene.compute_distance(o3d.core.Tensor(points_first_frame.astype(np.float32))).numpy()


def all_files(root: Path) -> dict[str, bytes]:
    """Every output file's bytes, but for the run-cost record (wall time and memory vary run to run)."""
    return {
        str(p.relative_to(root)): p.read_bytes()
        for p in sorted(root.rglob("*"))
        if p.is_file() and p.name != "simulation_cost.yaml"
    }


# --- fixtures: a handful of tiny runs shared by the whole module -----------------------------------------


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    base = tmp_path_factory.mktemp("sim")
    tiny = PRESETS["tiny"]
    configs = {
        "a": tiny,
        "a_again": tiny,
        "seed1": dataclasses.replace(tiny, seed=1),
        "distorted": dataclasses.replace(tiny, motion_distortion=True),
    }
    out = {}
    for name, cfg in configs.items():
        simulate(base / name, cfg)
        out[name] = base / name
    return out


# --- tests -----------------------------------------------------------------------------------------------


def test_layout_and_calibration(runs: dict[str, Path]) -> None:
    root = runs["a"]
    seq = root / "sequences/00"
    n = PRESETS["tiny"].frames
    assert (root / "simulation.yaml").is_file() and (root / "simulation_cost.yaml").is_file()
    assert len(list((seq / "velodyne").glob("*.bin"))) == n
    assert len(list((seq / "labels").glob("*.label"))) == n
    assert not (seq / "point_times").exists()  # only written with motion distortion
    times = np.loadtxt(seq / "times.txt")
    np.testing.assert_allclose(times, 0.1 * np.arange(n), atol=1e-9)

    calib = (seq / "calib.txt").read_text().splitlines()
    assert [line.split()[0] for line in calib] == ["P0:", "P1:", "P2:", "P3:", "Tr:"]
    assert all(len(line.split()) == 13 for line in calib)
    tr = read_tr(root)
    assert np.abs(tr - np.eye(4)).max() > 0.5
    np.testing.assert_allclose(tr[:3, :3] @ tr[:3, :3].T, np.eye(3), atol=1e-12)

    cam = np.loadtxt(root / "poses/00.txt")
    assert cam.shape == (n, 12)
    np.testing.assert_array_equal(cam[0], np.eye(4)[:3].ravel())
    poses = read_lidar_poses(root)
    np.testing.assert_allclose(
        poses[:, :3, :3] @ poses[:, :3, :3].transpose(0, 2, 1), np.tile(np.eye(3), (n, 1, 1)), atol=1e-9
    )
    steps = np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1)
    assert steps.min() > 0.4 and steps.max() < 0.9  # ~5.5-8 m/s at 10 Hz
    # Terrain makes it 6-DoF: the sensor pitches, rolls and changes height.
    assert np.ptp(poses[:, 2, 3]) > 0.01 and np.abs(poses[:, 2, :2]).max() > 1e-3
    heading = np.degrees(np.arctan2(poses[-1, 1, 0], poses[-1, 0, 0]))
    assert heading > 60.0, f"tiny should contain a turn (final heading {heading:.1f} deg)"

    for i in range(n):
        scan = read_scan(root, i)
        labels = np.fromfile(seq / f"labels/{i:06d}.label", dtype=np.uint32)
        assert len(labels) == len(scan) > 10_000
        assert set(np.unique(labels & 0xFFFF)) <= SEMANTIC_IDS
        assert scan[:, 3].min() >= 0.0 and scan[:, 3].max() <= 1.0
        r = np.linalg.norm(scan[:, :3], axis=1)
        assert r.min() >= PRESETS["tiny"].min_range_m and r.max() <= PRESETS["tiny"].max_range_m
    assert {40, 50, 10} <= set(np.unique(labels & 0xFFFF))


def test_same_seed_same_bytes_other_seed_differs(runs: dict[str, Path]) -> None:
    a, b = all_files(runs["a"]), all_files(runs["a_again"])
    assert a.keys() == b.keys()
    differing = [name for name in a if a[name] != b[name]]
    assert not differing, f"same seed but different bytes in {differing[:5]}"
    c = all_files(runs["seed1"])
    assert a["sequences/00/velodyne/000000.bin"] != c["sequences/00/velodyne/000000.bin"]
    assert a["sequences/00/gt_mesh.ply"] != c["sequences/00/gt_mesh.ply"]


def test_points_lie_on_the_mesh(runs: dict[str, Path]) -> None:
    root = runs["a"]
    poses = read_lidar_poses(root)
    pts = np.concatenate([transform(poses[i], read_scan(root, i)) for i in range(0, len(poses), 3)])
    d = mesh_distances(root, pts)
    within = float(np.mean(d <= 5 * SIGMA))
    print(f"\nmesh distance: median {np.median(d):.4f} m, p99.9 {np.quantile(d, 0.999):.4f} m, within 5σ {within:.5f}")
    assert within >= 0.999
    assert np.median(d) < SIGMA


def test_ground_truth_consistent_with_scans(runs: dict[str, Path]) -> None:
    """Consecutive scans overlap where the ground-truth relative pose puts them.

    The nearest-neighbour residual is reported and bounded, but on its own it cannot tell a right pose from
    a wrong one: the ground rings of two scans taken from the same sensor pose coincide, so even "no motion"
    scores a small median. The sharp check is that point-to-plane ICP, started from the ground truth, from a
    perturbed pose and from identity, lands on the ground truth each time.
    """
    reg = o3d.pipelines.registration
    root = runs["a"]
    poses = read_lidar_poses(root)
    medians, errors = [], []
    perturb = np.eye(4)
    perturb[:3, :3] = o3d.geometry.get_rotation_matrix_from_xyz((0.0, 0.0, np.radians(1.5)))
    perturb[:3, 3] = (0.3, -0.2, 0.1)
    for i in range(0, len(poses) - 1, 4):
        target = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(read_scan(root, i)[:, :3].astype(np.float64)))
        rel = np.linalg.inv(poses[i]) @ poses[i + 1]
        source = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(read_scan(root, i + 1)[:, :3].astype(np.float64)))
        moved = o3d.geometry.PointCloud(source).transform(rel)
        medians.append(np.median(np.asarray(moved.compute_point_cloud_distance(target))))

        src, tgt = source.voxel_down_sample(0.2), target.voxel_down_sample(0.2)
        tgt.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=0.8, max_nn=20))
        for init in (rel, perturb @ rel, np.eye(4)):
            fit = reg.registration_icp(
                src,
                tgt,
                0.5,
                init,
                reg.TransformationEstimationPointToPlane(),
                reg.ICPConvergenceCriteria(max_iteration=60),
            )
            err = np.linalg.inv(rel) @ fit.transformation
            angle = np.degrees(np.arccos(np.clip((np.trace(err[:3, :3]) - 1.0) / 2.0, -1.0, 1.0)))
            errors.append((np.linalg.norm(err[:3, 3]), angle))
    errors_arr = np.array(errors)
    print(
        f"\nconsecutive-scan NN residual: median {np.median(medians):.4f} m (max {np.max(medians):.4f});"
        f" ICP vs ground truth: max {errors_arr[:, 0].max():.4f} m, {errors_arr[:, 1].max():.3f} deg"
    )
    assert np.median(medians) < 0.08
    assert errors_arr[:, 0].max() < 0.04 and errors_arr[:, 1].max() < 0.15


def _slerp_pose(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Poses between a and b at fractions w (per point): rotation by axis-angle scaling, translation linear."""
    from scipy.spatial.transform import Rotation

    delta = Rotation.from_matrix(a[:3, :3].T @ b[:3, :3]).as_rotvec()
    out = np.tile(np.eye(4), (len(w), 1, 1))
    out[:, :3, :3] = a[:3, :3] @ Rotation.from_rotvec(w[:, None] * delta).as_matrix()
    out[:, :3, 3] = a[:3, 3] + w[:, None] * (b[:3, 3] - a[:3, 3])
    return out


def test_motion_distortion_is_undone_by_ground_truth_deskew(runs: dict[str, Path]) -> None:
    root = runs["distorted"]
    seq = root / "sequences/00"
    poses = read_lidar_poses(root)
    raw_d, deskewed_d = [], []
    for i in range(1, len(poses) - 1, 4):
        scan = read_scan(root, i)
        t = np.fromfile(seq / f"point_times/{i:06d}.bin", dtype=np.float32).astype(np.float64)
        assert len(t) == len(scan) and t.min() >= 0.0 and t.max() < 1.0
        # The frame pose is the pose at t = 0.5; interpolate towards the neighbouring frame.
        early = t < 0.5
        per_point = np.empty((len(t), 4, 4))
        per_point[early] = _slerp_pose(poses[i], poses[i - 1], 0.5 - t[early])
        per_point[~early] = _slerp_pose(poses[i], poses[i + 1], t[~early] - 0.5)
        world = np.einsum("nij,nj->ni", per_point[:, :3, :3], scan[:, :3].astype(np.float64)) + per_point[:, :3, 3]
        deskewed_d.append(mesh_distances(root, world))
        raw_d.append(mesh_distances(root, transform(poses[i], scan)))
    raw, deskewed = np.concatenate(raw_d), np.concatenate(deskewed_d)
    print(f"\ndistorted: within 5σ raw {np.mean(raw <= 5 * SIGMA):.4f}, deskewed {np.mean(deskewed <= 5 * SIGMA):.5f}")
    assert np.mean(deskewed <= 5 * SIGMA) >= 0.995
    assert np.mean(raw <= 5 * SIGMA) < 0.9


def test_refuses_to_overwrite_and_bad_config(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("x")
    with pytest.raises(InputError) as err:
        simulate(out, dataclasses.replace(PRESETS["tiny"], frames=2))
    assert err.value.path == out
    assert (out / "keep.txt").read_text() == "x"
    with pytest.raises(InputError):
        simulate(tmp_path / "o2", dataclasses.replace(PRESETS["tiny"], frames=100_000))
    with pytest.raises(InputError):
        simulate(tmp_path / "o3", dataclasses.replace(PRESETS["tiny"], dropout=1.5))
    assert not (tmp_path / "o2").exists() and not (tmp_path / "o3").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no staging leftovers
    summary = simulate(out, dataclasses.replace(PRESETS["tiny"], frames=2), force=True)
    assert summary.frames == 2 and not (out / "keep.txt").exists()
    assert SimConfig.from_dict(SimConfig().to_dict()) == SimConfig()


def test_cli(tmp_path: Path) -> None:
    out = tmp_path / "cli_out"
    cmd = [sys.executable, "-m", "nfslam", "simulate", str(out), "--preset", "tiny", "--frames", "3"]
    env = {**os.environ, "COLUMNS": "200"}
    first = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=120)
    assert first.returncode == 0, first.stderr
    assert len(list((out / "sequences/00/velodyne").glob("*.bin"))) == 3
    assert (out / "poses/00.txt").is_file() and (out / "sequences/00/gt_mesh.ply").is_file()
    assert "gt mesh triangles" in first.stdout
    again = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=120)
    assert again.returncode == 2
    message = again.stderr.strip()
    assert "\n" not in message and str(out) in message, message


def test_kitti_loader_reads_simulated_sequence(runs: dict[str, Path]) -> None:
    datasets = pytest.importorskip("nfslam.datasets")
    if not hasattr(datasets, "open_sequence"):
        pytest.skip("nfslam.datasets.open_sequence not available yet")
    root = runs["a"]
    seq = datasets.open_sequence("kitti", root=root, sequence="00")
    assert len(seq) == PRESETS["tiny"].frames
    np.testing.assert_allclose(seq.gt_poses, read_lidar_poses(root), atol=1e-6)
    frame = seq[5]
    np.testing.assert_array_equal(frame.points, read_scan(root, 5)[:, :3])  # no KITTI angle correction
