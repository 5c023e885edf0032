"""Loop closure: the pose graph on a known answer, and the loop closer on real ray-cast scans of routes
that return (a lap), that only come near (a U-turn onto a parallel street), and that only pass places
looking exactly like earlier ones (a U-turn around one block of a grid of identical blocks), with
drifting odometry."""

from __future__ import annotations

import csv
import io
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from nfslam.datasets import open_sequence
from nfslam.evaluation.ate import TrajectoryPair, evaluate_pair
from nfslam.geometry.crop import range_mask
from nfslam.loops import LoopCloser, LoopConstraint, LoopOptions
from nfslam.loops.keyframes import downsampled
from nfslam.loops.posegraph import optimise
from nfslam.loops.registration import register
from nfslam.results import Run
from tests.conftest import run_cli
from tests.loop_routes import block_u_turn_xy, drifting, lap_xy, u_turn_xy, write_route

BLOCK_M = 40.0  # the repeated-blocks scene: its period, the grid's block side and the U-turn's street gap


def _simulated(root: Path, xy: np.ndarray, *extra: str) -> Path:
    route = write_route(root / "route.txt", xy)
    out = root / "sim"
    result = run_cli("simulate", out, "--trajectory", route, "--seed", "3", *extra)
    assert result.returncode == 0, result.stderr
    return out


@pytest.fixture(scope="module")
def lap(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _simulated(tmp_path_factory.mktemp("lap"), lap_xy())


@pytest.fixture(scope="module")
def u_turn(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _simulated(tmp_path_factory.mktemp("uturn"), u_turn_xy())


@pytest.fixture(scope="module")
def blocks(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("blocks")
    return _simulated(root, block_u_turn_xy(block=BLOCK_M), "--repeat-period", str(BLOCK_M))


def _close(root: Path, odometry: np.ndarray, options: LoopOptions) -> LoopCloser:
    seq = open_sequence("kitti", root, "00")
    closer = LoopCloser(options)
    for i in range(len(seq)):
        points = seq[i].points
        closer.add(odometry[i], points[range_mask(points, 1.5, 80.0)])
    return closer


def _ate(est: np.ndarray, gt: np.ndarray) -> float:
    """ATE (SE(3)-aligned RMSE, evo's metric through nfslam's evaluation)."""
    return evaluate_pair(TrajectoryPair(gt=gt, est=est, name="lap", method="odometry")).ate["rmse"]


def _square(sides: int = 4, per_side: int = 10, step: float = 2.0) -> np.ndarray:
    """Poses around a square, `per_side` steps of `step` metres per side."""
    poses = []
    position = np.zeros(2)
    for i in range(sides * per_side):
        yaw = np.pi / 2 * (i // per_side)
        T = np.eye(4)
        T[:2, :2] = [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]
        T[:2, 3] = position
        poses.append(T)
        position = position + T[:2, 0] * step
    return np.stack(poses)


def _end_error(poses: np.ndarray, truth: np.ndarray) -> float:
    return float(np.linalg.norm(poses[-1, :3, 3] - truth[-1, :3, 3]))


def test_a_keyframe_holds_open3ds_voxel_means_of_a_real_scan(kitti_tiny: Path) -> None:
    """The keyframe's down-sampling (`voxel_downsample` on Open3D's grid) gives what Open3D's
    `voxel_down_sample` gives on a real KITTI scan (its grid from the cloud's minimum, float64 means),
    point for point up to order, so that loop verification registers the same clouds without importing
    Open3D for every keyframe."""
    import open3d as o3d

    scan = np.fromfile(kitti_tiny / "sequences" / "00" / "velodyne" / "000003.bin", np.float32).reshape(-1, 4)[:, :3]
    ours = downsampled(scan, 0.5, 50.0)
    near = scan.astype(np.float64)[range_mask(scan, 0.0, 50.0)]
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(near)).voxel_down_sample(0.5)
    theirs = np.asarray(cloud.points, np.float32)
    assert 5000 < len(ours) < len(near) / 5
    assert ours.shape == theirs.shape
    np.testing.assert_array_equal(ours[np.lexsort(ours.T)], theirs[np.lexsort(theirs.T)])


def test_the_pose_graph_closes_a_square_and_drops_a_wrong_loop() -> None:
    """A 40-pose square whose odometry turns 0.05° too much and moves 1 % too far per step: exact loop
    constraints from the last poses to the first take back nearly half of the last pose's drift (the
    loops' and the odometry's sigmas share it); a wrong constraint (5 m off) among them is given weight 0
    and changes nothing."""
    truth = _square()
    odometry = drifting(truth, 0.05, 1.01)
    options = LoopOptions()
    good = [LoopConstraint(place=k, node=39 - k, relative=np.linalg.inv(truth[k]) @ truth[39 - k]) for k in (0, 1)]
    corrected, weights = optimise(odometry, good, odometry, options)
    assert weights.tolist() == [1.0, 1.0]
    assert _end_error(odometry, truth) > 0.3
    assert _end_error(corrected, truth) < 0.6 * _end_error(odometry, truth)
    wrong_rel = np.linalg.inv(truth[2]) @ truth[37]
    wrong_rel[:3, 3] += [5.0, 0.0, 0.0]
    with_wrong, weights = optimise(odometry, [*good, LoopConstraint(2, 37, wrong_rel)], odometry, options)
    assert weights.tolist() == [1.0, 1.0, 0.0]
    np.testing.assert_allclose(with_wrong, corrected, atol=1e-3)


def test_the_first_pose_stays_where_it_is_after_a_loop_closes() -> None:
    """The square again, its odometry also pitching 0.1° and rolling 0.05° too much per step (the attitude
    drift that shows as height): after the loops close, the first pose is exactly the odometry's, as the
    map's world frame is the first scan's, and the last pose's height error is mostly gone. Under GNC's
    Levenberg–Marquardt the prior on the first node alone let it move 0.2 m on simulated KITTI 07."""
    from scipy.spatial.transform import Rotation

    truth = _square()
    bias = np.eye(4)
    bias[:3, :3] = Rotation.from_euler("xyz", [0.05, 0.1, 0.05], degrees=True).as_matrix()
    steps = np.linalg.inv(truth[:-1]) @ truth[1:]
    odometry = [np.eye(4)]
    for step in steps:
        odometry.append(odometry[-1] @ step @ bias)
    odometry = np.stack(odometry)
    loops = [LoopConstraint(place=k, node=39 - k, relative=np.linalg.inv(truth[k]) @ truth[39 - k]) for k in (0, 1)]
    corrected, weights = optimise(odometry, loops, odometry, LoopOptions())
    assert weights.tolist() == [1.0, 1.0]
    np.testing.assert_allclose(corrected[0], odometry[0], atol=1e-9)
    height = np.abs(odometry[:, 2, 3] - truth[:, 2, 3])
    assert height[-1] > 0.25  # the drift the loops correct
    assert abs(corrected[-1, 2, 3] - truth[-1, 2, 3]) < 0.2 * height[-1]


def test_a_lap_closes_its_loop_and_the_trajectory_follows(lap: Path) -> None:
    seq = open_sequence("kitti", lap, "00")
    gt = np.asarray(seq.gt_poses)
    odometry = drifting(gt, 0.05, 1.01)
    closer = _close(lap, odometry, LoopOptions())
    accepted = [c for c in closer.checks if c.accepted]
    assert accepted, [vars(c) for c in closer.checks]
    assert not _wrong(closer, gt, 0.2)  # each constraint is right: the true relative pose within 0.2 m
    before, after = _ate(odometry, gt), _ate(closer.poses(), gt)
    assert after < before / 3, (before, after)


def _wrong(closer: LoopCloser, gt: np.ndarray, tolerance: float = 0.3) -> list[int]:
    """Nodes of accepted constraints farther than `tolerance` (m) from the true relative pose."""
    out = []
    for loop in closer.loops:
        truth = np.linalg.inv(gt[loop.place]) @ gt[loop.node]
        if np.linalg.norm(loop.relative[:3, 3] - truth[:3, 3]) > tolerance:
            out.append(loop.node)
    return out


def test_places_proposed_beside_the_route_give_no_wrong_loop(u_turn: Path) -> None:
    """The way back runs 32 m beside the way out, and the odometry drifts so far (12 %) that it puts the
    way back onto the way out, where the street beside looks alike. With a search radius wide enough to
    propose places at every check, registration accepts no wrong constraint."""
    seq = open_sequence("kitti", u_turn, "00")
    gt = np.asarray(seq.gt_poses)
    closer = _close(u_turn, drifting(gt, 0.1, 1.03), LoopOptions(search_radius=40.0, max_radius=40.0))
    assert len(closer.checks) >= 10  # places were proposed, some 4 m from where they are ...
    assert not _wrong(closer, gt), [vars(c) for c in closer.checks if c.accepted]  # ... none accepted wrongly


@pytest.fixture(scope="module")
def lap_run(lap: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """SLAM on the lap with loop closure (on by default): the kitti preset, with a third of its mapping
    iterations (this checks the run's loop closure, not the tracker's accuracy)."""
    out = tmp_path_factory.mktemp("laprun")
    args = ("run", "--dataset", "kitti", "--root", lap, "--seq", "00", "-c", "kitti", "--iters", "10", "--mesh")
    result = run_cli(*args, "--output", out)
    assert result.returncode == 0, result.stderr
    (run_dir,) = out.iterdir()
    return run_dir


def test_slam_on_the_lap_writes_both_trajectories_and_its_loops(lap_run: Path) -> None:
    run = Run.load(lap_run)
    with open(lap_run / "loops.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    loops = [r for r in rows if r["kind"] == "loop"]
    assert loops and any(r["accepted"] == "1" for r in loops), rows
    assert all(int(r["node"]) - int(r["place"]) > 30 for r in loops)  # places travelled 40 m ago, 1 m per frame
    anchors = [r for r in rows if r["kind"] == "anchor"]  # the kitti preset's, every 20 frames
    assert anchors and all(int(r["node"]) - int(r["place"]) == 20 for r in anchors)
    assert "loop_ms" in run.timings and run.timings["loop_ms"].sum() > 0
    graph = run.timings["loop_graph_ms"]  # the pose graph's share: solved on the frames that accept a loop
    assert 0 < graph.sum() < run.timings["loop_ms"].sum()
    assert (graph > 0).sum() <= sum(r["accepted"] == "1" for r in rows)
    result = run_cli("eval-ate", lap_run, "--csv")
    assert result.returncode == 0, result.stderr
    table = {r["method"]: float(r["ate_m"]) for r in csv.DictReader(io.StringIO(result.stdout))}
    closed, odometry_ate = table["nfslam"], table["nfslam (odometry)"]
    assert closed <= odometry_ate + 1e-3, table
    metrics = json.loads((lap_run / "metrics.json").read_text())
    assert {"ate", "ate_odometry"} <= set(metrics)
    import open3d as o3d  # the mesh, moved onto the corrected poses (loops.meshfollow), is whole

    mesh = o3d.io.read_triangle_mesh(str(lap_run / "mesh.ply"))
    assert len(mesh.triangles) > 1000 and np.isfinite(np.asarray(mesh.vertices)).all()


def test_close_loops_on_a_finished_run_replays_what_the_run_did(lap_run: Path, tmp_path: Path) -> None:
    """`nfslam close-loops` starts from the odometry kept beside the poses; on a run whose scans need no
    deskew it reproduces the run's own loops and corrected poses."""
    copy = tmp_path / "copy"
    shutil.copytree(lap_run, copy)
    online = Run.load(copy).poses
    result = run_cli("close-loops", copy)
    assert result.returncode == 0, result.stderr
    np.testing.assert_allclose(Run.load(copy).poses, online, atol=1e-6)
    assert (copy / "loops.csv").read_text() == (lap_run / "loops.csv").read_text()


def _one_block_off(closer: LoopCloser, root: Path, gt: np.ndarray, node: int) -> float:
    """ICP fitness of `node`'s scan (on the way back) registered to the way out's keyframes from the guess
    that the node is one block over, where it would be were the odometry wrong by exactly one period."""
    o = closer.options
    alias = gt[node].copy()
    alias[1, 3] -= BLOCK_M
    nodes, travelled = closer.keyframes.node_array(), np.asarray(closer.travelled)
    place = int(nodes[np.argmin(np.linalg.norm(gt[nodes, :2, 3] - alias[:2, 3], axis=1))])
    near = np.flatnonzero(np.abs(travelled[nodes] - travelled[place]) <= o.local_map_distance)
    local_map = closer.keyframes.local_map(near, gt, place)
    points = open_sequence("kitti", root, "00")[node].points
    scan = downsampled(points[range_mask(points, 1.5, 80.0)], o.voxel_size, o.max_range)
    return register(scan, local_map, np.linalg.inv(gt[place]) @ alias, o).fitness


def test_identical_blocks_beside_the_route_give_no_loop(blocks: Path) -> None:
    """The scene repeats every block (40 m) and the way back runs one block beside the way out, so it sees
    the very façades of the way out: from a guess exactly one block off, ICP reads a true revisit's
    fitness. With the U-turn test's drift and search radius, places are proposed at every check of the
    way back; none is accepted by ICP, and the pose graph keeps no loop."""
    seq = open_sequence("kitti", blocks, "00")
    gt = np.asarray(seq.gt_poses)
    closer = _close(blocks, drifting(gt, 0.1, 1.03), LoopOptions(search_radius=40.0, max_radius=40.0))
    alias = _one_block_off(closer, blocks, gt, len(gt) - 60)
    assert alias >= 0.95  # the trap is real: one block over is an exact look-alike
    fitness = [c.fitness for c in closer.checks]
    accepted = [c for c in closer.checks if c.accepted]
    kept = [loop.node for loop, w in zip(closer.loops, closer.weights, strict=True) if w > 0]
    print(f"blocks: {len(fitness)} registered, {len(accepted)} accepted by ICP, {len(kept)} kept by the graph; "
          f"fitness {min(fitness):.2f}-{max(fitness):.2f}; one block off {alias:.3f}")  # fmt: skip
    assert len(closer.checks) >= 20  # places were proposed and registered along the way back ...
    assert not kept, [vars(c) for c in accepted]  # ... and no loop constraint bends the graph
    assert not accepted, [vars(c) for c in accepted]
