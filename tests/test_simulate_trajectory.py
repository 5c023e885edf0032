"""The simulator driven along a real trajectory file, and its motion options (vibration, grade, speeds).

Real files and real ray casts; expectations come from the input file and from the written files read back
(through nfslam's KITTI loader where that is the contract), not from the simulator's internals.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation
from typer.testing import CliRunner

from nfslam.cli import app
from nfslam.datasets import open_sequence
from nfslam.datasets.posefile import read_poses
from nfslam.errors import InputError
from nfslam.simulate import PRESETS, simulate
from nfslam.simulate.scene import build_scene
from nfslam.simulate.vibration import angles_at, frame_angles
from nfslam.simulate.writer import velodyne_to_camera
from tests.conftest import run_cli

CUT = (3490, 3500)
ROAD, BUILDING, CAR, POLE, TRUNK = 40, 50, 10, 80, 71
COST_FILE = "simulation_cost.yaml"
# A cheap sensor for tests that only look at poses: 8 beams x 32 columns.
CHEAP = {"beams": 8, "azimuth_steps": 32, "gt_cloud_max_points": 20_000}


def kitti00(trajectories: Path) -> Path:
    return trajectories / "KITTI_00_gt.txt"


def lidar_path(file: Path) -> np.ndarray:
    """The file's LiDAR-frame poses, T_lidar = inv(Tr) T_cam Tr with the simulator's default Tr."""
    cam, _ = read_poses(file)
    tr = velodyne_to_camera()
    return np.linalg.inv(tr)[None] @ cam @ tr[None]


def files(root: Path) -> dict[str, bytes]:
    """Every output file's bytes, except the run-cost record (wall time and memory differ run to run)."""
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()} | {COST_FILE: b""}


def invoke(*args: str | Path) -> object:
    return CliRunner().invoke(app, ["simulate", *map(str, args)], catch_exceptions=True)


@pytest.fixture(scope="module")
def cut_run(kitti_trajectories: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("traj") / "cut"
    result = invoke(out, "--trajectory", kitti00(kitti_trajectories), "--frames", f"{CUT[0]}:{CUT[1]}")
    assert result.exit_code == 0, result.output
    return out


def test_cut_follows_the_file_exactly(cut_run: Path, kitti_trajectories: Path) -> None:
    seq = open_sequence("kitti", cut_run, "00")
    assert len(seq) == CUT[1] - CUT[0]
    expected = lidar_path(kitti00(kitti_trajectories))[CUT[0] : CUT[1]]
    expected = np.linalg.inv(expected[0])[None] @ expected
    np.testing.assert_allclose(seq.gt_poses, expected, atol=1e-6)
    np.testing.assert_allclose(seq.times, 0.1 * np.arange(len(seq)), atol=1e-9)
    manifest = yaml.safe_load((cut_run / "simulation.yaml").read_text())
    record = manifest["trajectory"]
    assert record["cut"] == list(CUT) and record["poses_in_file"] == 4541 and record["format"] == "kitti"
    assert len(record["md5"]) == 32 and record["file"].endswith("KITTI_00_gt.txt")
    cost = yaml.safe_load((cut_run / COST_FILE).read_text())
    assert cost["wall_s"] > 0 and cost["peak_rss_mb"] > 100


def test_scans_see_a_street_built_clear_of_the_whole_path(cut_run: Path, kitti_trajectories: Path) -> None:
    """Road and façades in every scan; no building within the road + sidewalk of any part of the path and
    no parked car on the driven path, counting the parts of the file outside the cut (junctions)."""
    path = lidar_path(kitti00(kitti_trajectories))
    xy = path[:, :2, 3]
    dense = xy[:-1, None] + np.linspace(0.0, 1.0, 20, endpoint=False)[None, :, None] * np.diff(xy, axis=0)[:, None]
    dense = dense.reshape(-1, 2)
    tree = cKDTree(dense)
    seq = open_sequence("kitti", cut_run, "00")
    cfg = PRESETS["tiny"]
    kerb = cfg.road_half_width_m + cfg.sidewalk_width_m
    for i in range(len(seq)):
        frame = seq[i]
        classes = frame.labels & 0xFFFF
        assert len(frame.points) > 20_000
        assert np.mean(classes == ROAD) > 0.3 and np.mean(classes == BUILDING) > 0.05
        world = path[CUT[0]] @ seq.gt_poses[i]
        xyz = frame.points.astype(np.float64) @ world[:3, :3].T + world[:3, 3]
        d = tree.query(xyz[:, :2])[0]
        assert d[classes == BUILDING].min() >= kerb - 0.1
        if np.any(classes == CAR):
            assert d[classes == CAR].min() >= 1.5
    assert len(set(np.unique(seq[0].labels & 0xFFFF)) & {CAR, POLE, TRUNK}) >= 2


def test_same_bytes_and_a_cut_is_a_window_of_a_longer_cut(
    cut_run: Path, kitti_trajectories: Path, tmp_path: Path
) -> None:
    again = tmp_path / "again"
    cfg = dataclasses.replace(PRESETS["tiny"], trajectory=str(kitti00(kitti_trajectories)), first_frame=CUT[0])
    simulate(again, dataclasses.replace(cfg, frames=CUT[1] - CUT[0]))
    a, b = files(cut_run), files(again)
    assert a.keys() == b.keys()
    assert not [name for name in a if a[name] != b[name]]
    # The world is fixed, not built per run: a shorter cut's scans are the longer cut's same frames.
    late = tmp_path / "late"
    simulate(late, dataclasses.replace(cfg, first_frame=CUT[1] - 3, frames=3))
    long, short = open_sequence("kitti", cut_run, "00"), open_sequence("kitti", late, "00")
    for k in range(3):
        a_frame, b_frame = long[CUT[1] - CUT[0] - 3 + k], short[k]
        np.testing.assert_array_equal(a_frame.labels, b_frame.labels)
        np.testing.assert_allclose(a_frame.points, b_frame.points, atol=1e-4)


def test_vibration_spread_and_zero_changes_nothing(tmp_path: Path) -> None:
    base = dataclasses.replace(PRESETS["tiny"], **CHEAP)
    runs = {}
    for name, deg in (("still", 0.0), ("shaken", 1.0)):
        simulate(tmp_path / name, dataclasses.replace(base, vibration_deg=deg))
        runs[name] = open_sequence("kitti", tmp_path / name, "00").gt_poses
    # Relative motion between consecutive frames: the vibration's roll and pitch change by v_{k+1} - v_k,
    # whose spread is sqrt(2) * 1 degree; yaw is untouched.
    still, shaken = runs["still"], runs["shaken"]
    rel_still = np.linalg.inv(still[:-1]) @ still[1:]
    rel_shaken = np.linalg.inv(shaken[:-1]) @ shaken[1:]
    diff = Rotation.from_matrix((np.linalg.inv(rel_still) @ rel_shaken)[:, :3, :3]).as_rotvec()
    spread = np.degrees(diff.std(axis=0)) / np.sqrt(2.0)
    assert 0.75 < spread[0] < 1.25 and 0.75 < spread[1] < 1.25, spread
    assert np.degrees(np.abs(diff[:, 2])).max() < 0.2
    np.testing.assert_allclose((np.linalg.inv(rel_still) @ rel_shaken)[:, :3, 3], 0.0, atol=0.15)
    # 0 is the old behaviour: the manifest does not even mention the newer fields.
    text = (tmp_path / "still" / "simulation.yaml").read_text()
    assert "vibration_deg" not in text and "grade" not in text and "first_frame" not in text


def test_vibration_is_per_frame_and_linear_between_frames() -> None:
    frames = frame_angles(7, np.array([3, 4]), 2.0)
    np.testing.assert_array_equal(angles_at(7, np.array([3.0, 4.0]), 2.0), frames)
    np.testing.assert_allclose(angles_at(7, np.array([3.25]), 2.0)[0], 0.75 * frames[0] + 0.25 * frames[1])


def _ground_slope_along_heading(root: Path) -> float:
    """Rise per metre of the road ahead, measured against the vertical that the walls and poles give
    (the first frame, which the files are in, is pitched by the slope itself)."""
    import open3d as o3d

    cloud = o3d.io.read_point_cloud(str(root / "sequences/00/gt_cloud.ply"))
    points, normals = np.asarray(cloud.points), np.asarray(cloud.normals)
    classes = np.fromfile(root / "sequences/00/gt_cloud.label", np.uint32) & 0xFFFF
    upright = np.isin(classes, [BUILDING, POLE, TRUNK]) & (np.abs(normals[:, 2]) < 0.5)
    up = np.linalg.svd(normals[upright], full_matrices=False)[2][-1]
    up *= np.sign(up[2])
    ahead = np.array([1.0, 0.0, 0.0]) - up[0] * up
    ahead /= np.linalg.norm(ahead)
    side = np.cross(up, ahead)
    h, d, s = points @ up, points @ ahead, points @ side
    strip = (classes == ROAD) & (np.abs(s) < 4.0) & (d > -5.0) & (d < 25.0)
    design = np.stack([np.ones(strip.sum()), d[strip], s[strip]], 1)
    return float(np.linalg.lstsq(design, h[strip], rcond=None)[0][1])


def test_grade_tilts_the_ground_along_the_first_leg(tmp_path: Path) -> None:
    base = dataclasses.replace(PRESETS["tiny"], frames=8)
    graded = dataclasses.replace(base, grade=0.08)
    # The model: the terrain (everything stands on it) rises 8 % along the first leg (+x here).
    x = np.linspace(20.0, 60.0, 9)
    rise = build_scene(graded).terrain.height(x, np.full(9, 3.0)) - build_scene(base).terrain.height(x, np.full(9, 3.0))
    np.testing.assert_allclose(rise, 0.08 * (x - base.route[0][0]), atol=1e-9)
    # The files: against the vertical of walls and poles, the road ahead rises 8 % more than without grade.
    simulate(tmp_path / "flat", base)
    simulate(tmp_path / "graded", graded)
    slope = _ground_slope_along_heading(tmp_path / "graded") - _ground_slope_along_heading(tmp_path / "flat")
    assert abs(slope - 0.08) < 0.01, slope


def test_speed_options_and_a_cut_of_the_route(tmp_path: Path) -> None:
    fast = invoke(tmp_path / "fast", "--speed", 12, "--start-speed", 12, "--frames", 6, "--azimuth-steps", 32)
    assert fast.exit_code == 0, fast.output
    poses = open_sequence("kitti", tmp_path / "fast", "00").gt_poses
    steps = np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1)
    # 12 m/s at 10 Hz; the sensor, 1.73 m up, also swings a few cm as the car pitches over the bumps.
    assert abs(steps.mean() - 1.2) < 0.03 and np.abs(steps - 1.2).max() < 0.06, steps
    for name, frames in (("whole", "8"), ("cut", "5:8")):
        result = invoke(tmp_path / name, "--frames", frames, "--azimuth-steps", 32)
        assert result.exit_code == 0, result.output
    whole = open_sequence("kitti", tmp_path / "whole", "00").gt_poses
    cut = open_sequence("kitti", tmp_path / "cut", "00").gt_poses
    np.testing.assert_allclose(cut, np.linalg.inv(whole[5])[None] @ whole[5:], atol=1e-6)
    assert (tmp_path / "cut/sequences/00/velodyne/000000.bin").read_bytes() == (
        tmp_path / "whole/sequences/00/velodyne/000005.bin"
    ).read_bytes()


def test_bad_trajectory_input_is_one_line_naming_the_file(tmp_path: Path, kitti_trajectories: Path) -> None:
    out = tmp_path / "out"
    bad_rows = tmp_path / "five_columns.txt"
    bad_rows.write_text("1 2 3 4 5\n" * 4)
    skewed = tmp_path / "not_rigid.txt"
    skewed.write_text("2 0 0 0 0 1 0 0 0 0 1 0\n" * 3)
    short = tmp_path / "three_poses.txt"
    short.write_text("".join(f"1 0 0 0 0 1 0 0 0 0 1 {z}\n" for z in (0, 1, 2)))  # 2 m forward
    still = tmp_path / "standing_still.txt"
    still.write_text("1 0 0 0 0 1 0 0 0 0 1 0\n" * 3)
    cases = [
        (["--trajectory", tmp_path / "missing.txt"], "missing.txt"),
        (["--trajectory", bad_rows], "five_columns.txt"),
        (["--trajectory", skewed], "not_rigid.txt"),
        (["--trajectory", short, "--frames", "1:5"], "three_poses.txt"),
        (["--trajectory", still], "standing_still.txt"),
        (["--trajectory", short, "--calib", tmp_path / "no_calib.txt"], "no_calib.txt"),
        (["--trajectory", short, "--speed", 3], "three_poses.txt"),
        (["--frames", "3:x"], "--frames"),
        (["--frames", "5:2"], "--frames"),
    ]
    for args, named in cases:
        result = invoke(out, *args)
        assert isinstance(result.exception, InputError), (args, result.output)
        assert named in str(result.exception) and "\n" not in str(result.exception), str(result.exception)
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == sorted(
        ["five_columns.txt", "not_rigid.txt", "standing_still.txt", "three_poses.txt"]
    )
    # As a user sees it: exit code 2 and one line naming the file.
    done = run_cli("simulate", out, "--trajectory", bad_rows)
    assert done.returncode == 2 and "five_columns.txt" in done.stderr and "\n" not in done.stderr.strip()


def test_the_street_goes_on_behind_the_first_pose_and_past_the_last(tmp_path: Path) -> None:
    """A log starts mid-street: the first scan of a straight file sees façades behind the sensor as well
    as ahead (without the leads it saw a world that begins at the sensor, and a scan taken 2 m on could
    not tell how far it had moved), and the last scan sees them ahead."""
    from nfslam.datasets.posefile import write_tum

    n = 10
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, 0, 3] = 2.0 * np.arange(n)  # 20 m/s along x
    tum = tmp_path / "straight.tum"
    write_tum(tum, 0.1 * np.arange(n), poses)
    simulate(tmp_path / "out", dataclasses.replace(PRESETS["tiny"], trajectory=str(tum), frames=None))
    seq = open_sequence("kitti", tmp_path / "out", "00")
    for k, sign in ((0, -1.0), (n - 1, 1.0)):
        frame = seq[k]
        building = frame.points[(frame.labels & 0xFFFF) == BUILDING]
        beyond = building[sign * building[:, 0] > 15.0]  # behind the first pose, ahead of the last
        # 9-10 % with the leads (the near façades hide most of the far ones); none without them
        assert len(beyond) > 0.05 * len(building), (k, len(beyond), len(building))


def test_tum_file_sets_the_clock(tmp_path: Path, kitti_trajectories: Path) -> None:
    """TUM rows are the sensor's poses with their own timestamps: times.txt and the poses follow them."""
    from nfslam.datasets.posefile import write_tum

    stamps = np.loadtxt(kitti_trajectories / "KITTI_00_gt_times.txt")[CUT[0] : CUT[0] + 12]
    poses = lidar_path(kitti00(kitti_trajectories))[CUT[0] : CUT[0] + 12]
    tum = tmp_path / "sensor.tum"
    write_tum(tum, stamps, poses)
    simulate(tmp_path / "out", dataclasses.replace(PRESETS["tiny"], **CHEAP, trajectory=str(tum), frames=None))
    seq = open_sequence("kitti", tmp_path / "out", "00")
    np.testing.assert_allclose(seq.times, stamps - stamps[0], atol=2e-6)
    np.testing.assert_allclose(seq.gt_poses, np.linalg.inv(poses[0])[None] @ poses, atol=1e-6)


def _slerp(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> np.ndarray:
    delta = Rotation.from_matrix(a[:3, :3].T @ b[:3, :3]).as_rotvec()
    out = np.tile(np.eye(4), (len(w), 1, 1))
    out[:, :3, :3] = a[:3, :3] @ Rotation.from_rotvec(w[:, None] * delta).as_matrix()
    out[:, :3, 3] = a[:3, 3] + w[:, None] * (b[:3, 3] - a[:3, 3])
    return out


def test_motion_distortion_along_the_file_is_undone_by_its_poses(tmp_path: Path, kitti_trajectories: Path) -> None:
    """Columns fire from the file's motion between poses: deskewing with the written poses puts the points
    back on the ground-truth mesh; without deskewing many are off it (3490-3496 turns at ~3°/frame)."""
    import open3d as o3d

    cfg = dataclasses.replace(PRESETS["tiny"], trajectory=str(kitti00(kitti_trajectories)), motion_distortion=True)
    out = tmp_path / "distorted"
    simulate(out, dataclasses.replace(cfg, first_frame=CUT[0], frames=6))
    seq = open_sequence("kitti", out, "00")
    mesh = o3d.io.read_triangle_mesh(str(out / "sequences/00/gt_mesh.ply"))
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
    raw, fixed = [], []
    for i in range(1, len(seq) - 1):
        frame, poses = seq[i], seq.gt_poses
        t = frame.timestamps
        early = t < 0.5
        per_point = np.empty((len(t), 4, 4))
        per_point[early] = _slerp(poses[i], poses[i - 1], 0.5 - t[early])
        per_point[~early] = _slerp(poses[i], poses[i + 1], t[~early] - 0.5)
        p = frame.points.astype(np.float64)
        world = np.einsum("nij,nj->ni", per_point[:, :3, :3], p) + per_point[:, :3, 3]
        flat = p @ poses[i][:3, :3].T + poses[i][:3, 3]
        for store, pts in ((fixed, world), (raw, flat)):
            store.append(scene.compute_distance(o3d.core.Tensor(pts.astype(np.float32))).numpy())
    raw_d, fixed_d = np.concatenate(raw), np.concatenate(fixed)
    sigma = cfg.range_noise_m
    on_raw, on_fixed = np.mean(raw_d <= 5 * sigma), np.mean(fixed_d <= 5 * sigma)
    print(f"\nwithin 5 sigma of the mesh: raw {on_raw:.4f}, deskewed {on_fixed:.5f}")
    assert on_fixed >= 0.995 and on_raw < 0.95


def test_calib_tr_converts_the_camera_trajectory(tmp_path: Path, kitti_trajectories: Path, kitti_tiny: Path) -> None:
    """With --calib the file's camera poses go to the LiDAR through that Tr, which calib.txt then holds: the
    written poses/00.txt is the input's camera trajectory itself, re-based."""
    calib = kitti_tiny / "sequences/00/calib.txt"
    out = tmp_path / "calib"
    args = ["--trajectory", kitti00(kitti_trajectories), "--calib", calib, "--frames", f"{CUT[0]}:{CUT[0] + 3}"]
    result = invoke(out, *args, "--azimuth-steps", 32)
    assert result.exit_code == 0, result.output
    cam, _ = read_poses(kitti00(kitti_trajectories))
    cam = np.linalg.inv(cam[CUT[0]])[None] @ cam[CUT[0] : CUT[0] + 3]
    written, _ = read_poses(out / "poses/00.txt")
    np.testing.assert_allclose(written, cam, atol=1e-6)
    manifest = yaml.safe_load((out / "simulation.yaml").read_text())["trajectory"]
    assert manifest["calib"] == str(calib) and len(manifest["calib_md5"]) == 32
