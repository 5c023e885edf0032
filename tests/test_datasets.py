"""Loaders read real files: KITTI 00 frames from ../shared/data, and MaiCity/folder layouts built from them."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import open3d as o3d
import pytest

from nfslam.datasets import open_sequence
from nfslam.datasets.calibration import lidar_to_pose_frame
from nfslam.datasets.kitti import correct_vertical_angle
from nfslam.datasets.posefile import read_poses, write_kitti, write_tum
from nfslam.datasets.scanfile import instance_id, read_scan, semantic_id
from nfslam.errors import InputError


def test_kitti_tiny_frames_points_and_labels(kitti_tiny: Path) -> None:
    seq = open_sequence("kitti", kitti_tiny, "00")
    assert len(seq) == 25
    assert seq.name == "kitti-00"
    for frame in seq:
        assert frame.points.dtype == np.float32 and frame.points.shape[1] == 3
        assert len(frame.points) > 100_000
        assert frame.intensity is not None and len(frame.intensity) == len(frame.points)
        assert frame.labels is not None and len(frame.labels) == len(frame.points)
    # SemanticKITTI ids of an urban scan: road (40), building (50), car (10), vegetation (70) all present
    sem = set(np.unique(semantic_id(seq[0].labels)).tolist())
    assert {10, 40, 50, 70} <= sem
    assert max(sem) <= 259
    # cars are instances: some car points carry a non-zero instance id in the high 16 bits
    cars = semantic_id(seq[0].labels) == 10
    assert (instance_id(seq[0].labels)[cars] > 0).any()


def test_kitti_ground_truth_in_lidar_frame(kitti_tiny: Path) -> None:
    seq = open_sequence("kitti", kitti_tiny, "00")
    np.testing.assert_allclose(seq.gt_poses[0], np.eye(4), atol=1e-9)
    # Tr round trip: back to the camera frame reproduces the official file exactly
    cam, _ = read_poses(kitti_tiny / "poses" / "00.txt")
    np.testing.assert_allclose(seq.to_gt_file_frame(seq.gt_poses), cam, atol=1e-9)
    np.testing.assert_allclose(seq.from_gt_file_frame(cam), seq.gt_poses, atol=1e-9)
    # In the LiDAR frame the car drives along +x (forward) and stays near z = 0; in the camera frame along +z.
    last = seq.gt_poses[-1, :3, 3]
    assert last[0] > 15 and abs(last[2]) < 1.5
    Tr = lidar_to_pose_frame(kitti_tiny / "sequences" / "00" / "calib.txt")
    np.testing.assert_allclose(Tr[:3, :3] @ Tr[:3, :3].T, np.eye(3), atol=1e-5)


def test_kitti_pose_sources_differ_as_documented(kitti_tiny: Path) -> None:
    official = open_sequence("kitti", kitti_tiny, "00")
    semantic = open_sequence("kitti", kitti_tiny, "00", pose_source="semantickitti")
    assert official.path_length() == pytest.approx(21.0, abs=0.05)
    assert semantic.path_length() == pytest.approx(19.7, abs=0.05)
    assert semantic.gt_pose_file.name == "poses.txt"


def test_kitti_vertical_angle_correction(kitti_tiny: Path) -> None:
    raw, _, _ = read_scan(kitti_tiny / "sequences" / "00" / "velodyne" / "000000.bin")
    corrected = correct_vertical_angle(raw)
    elevation = lambda p: np.degrees(np.arctan2(p[:, 2], np.linalg.norm(p[:, :2], axis=1)))  # noqa: E731
    delta = elevation(corrected.astype(np.float64)) - elevation(raw.astype(np.float64))
    assert np.median(delta) == pytest.approx(0.205, abs=0.01)
    np.testing.assert_allclose(np.linalg.norm(corrected, axis=1), np.linalg.norm(raw, axis=1), rtol=1e-5)
    # the loader applies it by default on real KITTI, and not when asked not to
    on = open_sequence("kitti", kitti_tiny, "00")[0].points
    off = open_sequence("kitti", kitti_tiny, "00", vertical_correction=False)[0].points
    np.testing.assert_array_equal(off, raw)
    np.testing.assert_allclose(on, corrected, atol=1e-6)


def test_vertical_angle_correction_equals_kiss_icp(kitti_tiny: Path) -> None:
    """The closed form returns KISS-ICP's own correction, value for value, on real scans."""
    from kiss_icp.pybind import kiss_icp_pybind

    for path in sorted((kitti_tiny / "sequences" / "00" / "velodyne").glob("*.bin"))[:5]:
        raw, _, _ = read_scan(path)
        raw = np.vstack((raw, [[0.0, 0.0, 1.5]]))  # a point on the vertical axis, which has no rotation axis
        kiss = kiss_icp_pybind._correct_kitti_scan(kiss_icp_pybind._Vector3dVector(raw.astype(np.float64)))
        np.testing.assert_array_equal(correct_vertical_angle(raw), np.asarray(kiss, dtype=np.float32))


def _real_scans(kitti_tiny: Path, n: int) -> list[np.ndarray]:
    files = sorted((kitti_tiny / "sequences" / "00" / "velodyne").glob("*.bin"))[:n]
    return [np.fromfile(f, dtype=np.float32).reshape(-1, 4) for f in files]


def _write_ply(path: Path, scan: np.ndarray) -> None:
    cloud = o3d.t.geometry.PointCloud()
    cloud.point.positions = o3d.core.Tensor(scan[:, :3])
    cloud.point.intensity = o3d.core.Tensor(scan[:, 3:4])
    assert o3d.t.io.write_point_cloud(str(path), cloud)


def test_maicity_layout(kitti_tiny: Path, tmp_path: Path) -> None:
    scans = _real_scans(kitti_tiny, 3)
    seq_dir = tmp_path / "mai_city" / "ply" / "sequences" / "01"
    (seq_dir / "velodyne").mkdir(parents=True)
    for i, scan in enumerate(scans):
        _write_ply(seq_dir / "velodyne" / f"{i:05d}.ply", scan)
    gt = open_sequence("kitti", kitti_tiny, "00").gt_poses[:3]
    write_kitti(seq_dir / "poses.txt", gt)
    (seq_dir / "calib.txt").write_text("Tr: 1 0 0 0 0 1 0 0 0 0 1 0\n")
    shutil.copy(seq_dir / "velodyne" / "00000.ply", tmp_path / "mai_city" / "gt_map_pc_mai.ply")

    for root in (tmp_path, tmp_path / "mai_city"):  # the folder itself or the one holding it
        seq = open_sequence("maicity", root, "01")
        assert len(seq) == 3 and seq.name == "maicity-01"
        assert seq.gt_map.name == "gt_map_pc_mai.ply"
        np.testing.assert_allclose(seq.gt_poses, gt, atol=1e-9)
        frame = seq[1]
        np.testing.assert_array_equal(frame.points, scans[1][:, :3])
        np.testing.assert_array_equal(frame.intensity, scans[1][:, 3])


def test_folder_natural_order_and_pose_formats(kitti_tiny: Path, tmp_path: Path) -> None:
    scans = _real_scans(kitti_tiny, 3)
    for i, scan in zip((2, 10, 1), scans, strict=True):  # natural order: 1, 2, 10
        scan.tofile(tmp_path / f"scan_{i}.bin")
    seq = open_sequence("folder", tmp_path)
    assert [p.name for p in seq.scan_files] == ["scan_1.bin", "scan_2.bin", "scan_10.bin"]
    assert seq.gt_poses is None
    np.testing.assert_array_equal(seq[0].points, scans[2][:, :3])

    gt = open_sequence("kitti", kitti_tiny, "00").gt_poses[:3]
    write_tum(tmp_path / "poses_tum.txt", np.array([0.0, 0.1, 0.2]), gt)
    seq = open_sequence("folder", tmp_path)
    np.testing.assert_allclose(seq.gt_poses, gt, atol=1e-6)
    np.testing.assert_allclose(seq.times, [0.0, 0.1, 0.2])

    # a KITTI camera-frame file given explicitly with its calibration: converted like KITTI's own
    lines = (kitti_tiny / "poses" / "00.txt").read_text().splitlines()[:3]
    (tmp_path / "cam.txt").write_text("\n".join(lines) + "\n")
    calib = kitti_tiny / "sequences" / "00" / "calib.txt"
    seq = open_sequence("folder", tmp_path, pose_file=tmp_path / "cam.txt", calib_file=calib)
    np.testing.assert_allclose(seq.gt_poses, gt, atol=1e-9)

    # 25 poses for 3 scans is an error caught when the sequence is opened
    with pytest.raises(InputError, match="has 25 poses but the sequence has 3 scans"):
        open_sequence("folder", tmp_path, pose_file=kitti_tiny / "poses" / "00.txt")
