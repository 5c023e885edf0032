"""Mapping with known poses: samples and targets, the coarse-to-fine schedule, forgetting, replay, meshing."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import pytest
import torch

from nfslam.field import NeuralField
from nfslam.mapping import Mapper, NearestPoints, ReplayBuffer, sample_rays, signed_targets
from nfslam.mapping.sampler import BEHIND, FREE, SURFACE
from nfslam.mesh import extract_mesh
from nfslam.runconfig import MappingOptions, ReplayOptions
from tests.conftest import saved_and_loaded, small_scene_mapping_options

# Two copies of a small street (ground, a box, a sphere) 200 m apart: "street A" and "street B".
STREET_B = 200.0


def _street(offset: float) -> list[o3d.geometry.TriangleMesh]:
    ground = o3d.geometry.TriangleMesh.create_box(16, 16, 0.2).translate((-8 + offset, -8, -1.7))
    box = o3d.geometry.TriangleMesh.create_box(1.5, 1.5, 2.0).translate((2 + offset, -3, -1.5))
    sphere = o3d.geometry.TriangleMesh.create_sphere(1.0, 40).translate((3 + offset, 2, -0.5))
    return [ground, box, sphere]


@pytest.fixture(scope="module")
def world() -> o3d.t.geometry.RaycastingScene:
    scene = o3d.t.geometry.RaycastingScene()
    for mesh in _street(0.0) + _street(STREET_B):
        scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
    return scene


def _scan(scene: o3d.t.geometry.RaycastingScene, x: float) -> tuple[np.ndarray, np.ndarray]:
    """A 32-beam, 360-column spinning scan (7 m range) from (x, 0, 0): sensor-frame points and pose."""
    el, az = np.meshgrid(np.deg2rad(np.linspace(-40, 5, 32)), np.linspace(0, 2 * np.pi, 360, endpoint=False))
    dirs = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], -1).reshape(-1, 3)
    pose = np.eye(4)
    pose[:3, 3] = (x, 0.0, 0.0)
    rays = np.concatenate([np.broadcast_to(pose[:3, 3], dirs.shape), dirs], 1).astype(np.float32)
    t = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
    ok = np.isfinite(t) & (t < 7.0)
    return (dirs[ok] * t[ok, None]).astype(np.float32), pose


def _options(**kw) -> MappingOptions:
    return small_scene_mapping_options(**kw)


def test_samples_lie_on_their_rays_with_the_right_sign() -> None:
    hits = torch.tensor([[10.0, 0.0, 0.0], [0.0, 5.0, 0.0]])
    origin = torch.zeros(3)
    s = sample_rays(hits, origin, 4, 0.1, 3, (0.5, 2.0), 2, (0.1, 0.3), torch.Generator().manual_seed(0))
    assert len(s) == 2 * (4 + 3 + 2)
    rng = torch.linalg.vector_norm(s.points, dim=1)
    per_point = s.points.view(2, 9, 3)
    assert torch.allclose(per_point[0, :, 1:], torch.zeros(9, 2))  # still on the x axis
    dist = rng.view(2, 9) - torch.tensor([10.0, 5.0])[:, None]  # offset along the ray from the hit
    kind = s.kind.view(2, 9)
    assert ((dist[kind == FREE] <= -0.5 + 1e-5) & (dist[kind == FREE] >= -2.0 - 1e-5)).all()
    assert ((dist[kind == BEHIND] >= 0.1 - 1e-5) & (dist[kind == BEHIND] <= 0.3 + 1e-5)).all()
    assert torch.equal(s.sign.view(2, 9), torch.where(dist > 0, -1.0, 1.0))
    assert (kind == SURFACE).sum() == 8


def test_normal_samples_leave_the_surface_along_its_normal_on_both_sides() -> None:
    # A road seen at 3° from 20 m: ray samples 0.3 m past the hit stay within 2 cm of the road.
    hits = torch.tensor([[20.0, 0.0, -1.05], [20.0, 3.0, -1.05]])
    origin = torch.zeros(3)
    g = np.stack(np.meshgrid(np.arange(15, 25, 0.05), np.arange(-5, 5, 0.05)), -1).reshape(-1, 2)
    road = np.concatenate([g, np.full((len(g), 1), -1.05)], 1).astype(np.float32)
    nearest = NearestPoints(road, normals_k=12, disc_radius=0.5)
    normals = torch.from_numpy(nearest.normals_at(hits.numpy(), origin.numpy()))
    assert torch.allclose(normals, torch.tensor([[0.0, 0.0, 1.0]] * 2), atol=1e-4)  # turned to the sensor
    s = sample_rays(
        hits, origin, 1, 0.05, 0, (0.1, 1.0), 1, (0.05, 0.3), torch.Generator().manual_seed(0), normals, 40, (0.05, 0.3)
    )
    per_hit = s.points.view(2, 42, 3)
    along = per_hit[:, 2:]
    height = along[..., 2] + 1.05
    assert torch.allclose(along[..., :2], hits[:, None, :2].expand(-1, 40, -1))  # straight up or down
    assert ((height.abs() >= 0.05 - 1e-5) & (height.abs() <= 0.3 + 1e-5)).all()
    assert (height > 0).any() and (height < 0).any()
    sign, kind = s.sign.view(2, 42)[:, 2:], s.kind.view(2, 42)[:, 2:]
    assert torch.equal(sign, torch.where(height > 0, 1.0, -1.0))
    assert torch.equal(kind, torch.where(height > 0, FREE, BEHIND).to(torch.uint8))
    assert (per_hit[:, 1, 2] + 1.05).abs().max() < 0.02  # the ray's behind sample hardly leaves the road
    target = signed_targets(s.points, s.sign, nearest, 0.3).view(2, 42)[:, 2:]
    assert torch.allclose(target, height, atol=1e-3)


def test_targets_are_truncated_signed_distances_to_the_measured_points() -> None:
    g = np.stack(np.meshgrid(np.arange(-2, 2, 0.02), np.arange(-2, 2, 0.02)), -1).reshape(-1, 2)
    cloud = np.concatenate([g, np.zeros((len(g), 1))], 1).astype(np.float32)  # dense plane z = 0
    nearest = NearestPoints(cloud)
    q = torch.tensor([[0.011, 0.0, 0.05], [0.0, 0.0, -0.1], [0.0, 0.0, 2.0]])
    sign = torch.tensor([1.0, -1.0, 1.0])
    target = signed_targets(q, sign, nearest, truncation=0.3)
    assert torch.allclose(target, torch.tensor([0.05, -0.1, 0.3]), atol=2e-3)
    # The tangent-plane variant measures height above a sparse cloud, not the gap to its next point.
    sparse = cloud[(np.round(cloud[:, 0] / 0.02) % 25 == 0)]  # lines 0.5 m apart
    q2 = torch.tensor([[0.25, 0.0, 0.05]])
    point = signed_targets(q2, torch.ones(1), NearestPoints(sparse), 0.3)
    plane = signed_targets(q2, torch.ones(1), NearestPoints(sparse, normals_k=12, disc_radius=0.5), 0.3)
    assert point.item() > 0.2 and abs(plane.item() - 0.05) < 0.01


def test_only_the_coarsest_level_learns_in_the_first_iterations(world) -> None:
    field = NeuralField(0.1, 3)
    mapper = Mapper(field, _options(iters=1))  # one iteration: the second level would join at iteration 1/3
    scan, pose = _scan(world, 0.0)
    field.allocate(torch.from_numpy(scan), dilation=1)
    before = [f.detach().clone() for f in field.features]
    decoders = [[p.detach().clone() for p in d.parameters()] for d in field.decoders]
    mapper.update(scan, pose)
    n = field.num_corners()
    assert not torch.equal(field.features[0].detach()[: n[0]], before[0][: n[0]])
    for k in (1, 2):
        assert torch.equal(field.features[k].detach()[: n[k]], before[k][: n[k]])
        assert all(torch.equal(p, q) for p, q in zip(field.decoders[k].parameters(), decoders[k], strict=True))
        three = Mapper(field, _options(iters=50))
    assert [three.active_levels(i, three.options.iters) for i in (0, 16, 17, 33, 34, 49)] == [1, 1, 2, 2, 3, 3]


def _surface_error(field: NeuralField, probe: torch.Tensor) -> float:
    return float(field.sdf(probe)[0].detach().abs().mean())


def _probe(scan: np.ndarray, pose: np.ndarray) -> torch.Tensor:
    """Every 10th point of the scan in the world frame: where the mapped surface should be."""
    return torch.from_numpy(scan[::10] + pose[:3, 3]).float()


def _moved_by_a_shifted_scan(field: NeuralField, mapper: Mapper, scan: np.ndarray, pose: np.ndarray) -> float:
    """Mean change of the SDF on the mapped surface when `scan` is mapped once more from 0.3 m above
    `pose` (as a bad pose would give): how far the map gives way to it."""
    shifted = pose.copy()
    shifted[2, 3] += 0.3
    probe = _probe(scan, pose)
    before = field.sdf(probe)[0].detach()
    mapper.update(scan, shifted)
    return float((field.sdf(probe)[0].detach() - before).abs().mean())


def test_the_first_scan_gets_its_own_iteration_budget(world) -> None:
    """The first scan alone is the map the second is tracked against: `first_frame_iters` fits it closer,
    and the frames after it are back to `iters`."""
    scan, pose = _scan(world, 0.0)
    probe = _probe(scan, pose)
    errors = []
    for first in (0, 60):
        field = NeuralField(0.1, 3)
        mapper = Mapper(field, _options(iters=6, first_frame_iters=first))
        assert mapper.frame_iters() == (first or 6)
        mapper.update(scan, pose)
        assert mapper.frame_iters() == 6
        errors.append(_surface_error(field, probe))
    assert errors[1] < 0.5 * errors[0]


def test_mapping_street_b_leaves_street_a_nearly_unchanged(world) -> None:
    field = NeuralField(0.1, 3)
    # Decoders freeze once street A is mapped (SHINE-Mapping's incremental set-up); the features of A
    # are then never touched again, and the importance weights guard them where B overlaps A's voxels.
    mapper = Mapper(field, _options(freeze_decoders_after=3, reg_weights=[0.01, 0.003, 0.001]))
    street_a = [_scan(world, x) for x in (-1.0, 0.0, 1.0)]
    for scan, pose in street_a:
        mapper.update(scan, pose)
    probe = torch.from_numpy(np.concatenate([s + p[:3, 3] for s, p in street_a])[::10]).float()
    error_a = _surface_error(field, probe)
    assert error_a < 0.06
    for x in (STREET_B - 1.0, STREET_B, STREET_B + 1.0):
        mapper.update(*_scan(world, x))
    assert abs(_surface_error(field, probe) - error_a) < 0.002
    probe_b = probe + torch.tensor([STREET_B, 0.0, 0.0])
    assert _surface_error(field, probe_b) < 0.08  # B was learnt with the frozen decoders


def test_a_saved_mapper_holds_only_its_rows_in_use_and_maps_on_identically(world) -> None:
    field = NeuralField(0.1, 3)
    mapper = Mapper(field, _options(iters=8, reg_weights=[0.01, 0.003, 0.001]))
    for x in (-1.0, 0.0):
        mapper.update(*_scan(world, x))
    copy, size = saved_and_loaded(mapper)  # the mapper holds the field: both are in the file once
    used = field.num_corners()
    capacity = [t.shape[0] for t in field.features]
    in_use = sum(n * field.feature_dim * 4 * 2 for n in used)  # features and importance
    headroom = sum((c - n) * field.feature_dim * 4 * 2 for n, c in zip(used, capacity, strict=True))
    # Sorted voxel keys and their slots, sorted corner keys and their rows, observed voxels' keys: the
    # (V, 8) corner table is rebuilt from them, not saved.
    index = sum(g.num_voxels * 12 + g.num_corners * 12 + g.observed.numel() * 8 for g in field.grids)
    slack = 128 * 1024  # generators and their recorded states, MLPs, options, pickling overhead
    assert headroom > 10 * slack and size < in_use + index + slack
    for x in (1.0, 2.0):
        scan, pose = _scan(world, x)
        mapper.update(scan, pose)
        copy.update(scan, pose)
    for a, b in zip([*field.features, *mapper.importance], [*copy.field.features, *copy.importance], strict=True):
        assert torch.equal(a, b)


def test_importance_regularisation_resists_rewriting_a_mapped_area(world) -> None:
    """A scan of A shifted by 0.3 m (as a bad pose would give) moves the protected map far less."""
    scan, pose = _scan(world, 0.0)
    moved = []
    for gamma in (0.0, 0.01):
        field = NeuralField(0.1, 3)
        mapper = Mapper(field, _options(reg_weights=[gamma, gamma, gamma], freeze_decoders_after=2))
        for _ in range(2):
            mapper.update(scan, pose)
        moved.append(_moved_by_a_shifted_scan(field, mapper, scan, pose))
        assert mapper.importance[0].abs().sum() > 0
    assert moved[0] > 0.1 and moved[1] < 0.2 * moved[0], moved


def test_importance_decay_bounds_the_stiffness_of_a_street_kept_in_view(world) -> None:
    """A street in view for many frames: summed importance grows with every frame and holds the map
    against a scan 0.3 m off; kept at a fraction per frame it stays near a few frames' worth, and the
    map still follows."""
    scan, pose = _scan(world, 0.0)
    moved, peak = [], []
    for decay in (1.0, 0.5):
        field = NeuralField(0.1, 3)
        mapper = Mapper(field, _options(reg_weights=[0.01], importance_decay=decay, freeze_decoders_after=2))
        mapper.update(scan, pose)
        first = float(mapper.importance[0].max())
        for _ in range(7):
            mapper.update(scan, pose)
        peak.append(float(mapper.importance[0].max()) / first)
        moved.append(_moved_by_a_shifted_scan(field, mapper, scan, pose))
    assert peak[0] > 6.0 and peak[1] < 3.0, peak  # summed: 13 frames' worth; kept at 0.5: 1/(1 - 0.5) = 2
    assert moved[1] > 1.5 * moved[0], moved


def test_replay_buffer_is_bounded_by_capacity_and_radius() -> None:
    buf = ReplayBuffer(capacity=1000, radius=20.0, voxel_size=0.1, device=torch.device("cpu"))
    pts = torch.rand(5000, 3) * 60.0 - 30.0
    normals = torch.nn.functional.normalize(torch.randn(5000, 3), dim=1)
    buf.add(pts, normals, torch.zeros(3))
    inside = int((torch.linalg.vector_norm(pts, dim=1) <= 20.0).sum())
    assert len(buf) == inside < 1000  # the radius bounds it
    assert torch.linalg.vector_norm(buf.points, dim=1).max() <= 20.0
    buf.add(torch.rand(5000, 3) * 20.0 - 10.0, normals, torch.zeros(3))
    assert len(buf) == 1000  # and the capacity
    assert torch.linalg.vector_norm(buf.points, dim=1).max() <= 20.0
    buf.add(pts[:10] * 0 + 0.01, normals[:10], torch.zeros(3))  # ten points in one voxel: one kept
    assert len(buf) == 1000
    observed = torch.unique(torch.tensor([0], dtype=torch.long))
    far = buf.select(torch.tensor([100.0, 0.0, 0.0]), observed, 0.1, 500)
    assert len(far[0]) == 0 and len(buf) == 0  # moved away: everything is out of the radius


def test_replay_adds_reconstructed_points_near_the_sensor(world) -> None:
    field = NeuralField(0.1, 3)
    mapper = Mapper(field, _options(replay=ReplayOptions(enabled=True, radius=5.0, points_per_frame=2000)))
    scan, pose = _scan(world, 0.0)
    mapper.update(scan, pose)
    assert 0 < len(mapper.replay) <= 2 * 2000
    assert torch.linalg.vector_norm(mapper.replay.points - torch.from_numpy(pose[:3, 3]).float(), dim=1).max() <= 5.0
    stats = mapper.update(*_scan(world, 1.0))
    assert stats.samples_by_kind["replay"] > 0


def test_mesh_of_a_fitted_street(world) -> None:
    field = NeuralField(0.1, 3)
    mapper = Mapper(field, _options(iters=40))
    scans = [_scan(world, x) for x in (-1.0, 0.0, 1.0)]
    for scan, pose in scans:
        mapper.update(scan, pose)
    mesh = extract_mesh(field, block=16)
    assert len(mesh.triangles) > 1000
    truth = o3d.geometry.TriangleMesh()
    for m in _street(0.0):
        truth += m
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(truth))
    verts = np.asarray(mesh.vertices, dtype=np.float32)
    dist = scene.compute_distance(o3d.core.Tensor(verts)).numpy()
    assert np.median(dist) < 0.03 and np.mean(dist < 0.1) > 0.85
    # The rim of the 7 m scans is seen only at grazing angles; inside it the surface is tight.
    inner = np.linalg.norm(verts[:, :2], axis=1) < 5.0
    assert inner.sum() > 0.5 * len(verts) and np.mean(dist[inner] < 0.1) > 0.97
    # Chunking does not change the surface: other block sizes give the same vertices.
    other = extract_mesh(field, block=7)
    assert abs(len(other.vertices) - len(mesh.vertices)) <= 0.01 * len(mesh.vertices)
    assert mesh.is_edge_manifold()
    # Coarse level alone, over the same region; the colouring by level contribution.
    coarse = extract_mesh(field, block=16, levels=1)
    assert len(coarse.triangles) > 0
    coloured = extract_mesh(field, block=16, color_by_level=True)
    assert coloured.has_vertex_colors() and len(coloured.vertex_colors) == len(coloured.vertices)
    # A grown mask adds surface next to the observed strips and keeps all of the observed one.
    grown = extract_mesh(field, block=16, grow=1, grow_along="cube")
    assert grown.get_surface_area() > 1.02 * mesh.get_surface_area()
    gscene = o3d.t.geometry.RaycastingScene()
    gscene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(grown))
    assert np.quantile(gscene.compute_distance(o3d.core.Tensor(verts)).numpy(), 0.99) < 1e-4
    # Growing along the observed surface's tangent plane adds less than the cube, keeps the observed
    # surface, and what it meshes lies on the street at least as often as the cube's.
    along = extract_mesh(field, block=16, grow=1)  # grows along the surface by default
    assert mesh.get_surface_area() < along.get_surface_area() <= grown.get_surface_area()
    ascene = o3d.t.geometry.RaycastingScene()
    ascene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(along))
    assert np.quantile(ascene.compute_distance(o3d.core.Tensor(verts)).numpy(), 0.99) < 1e-4
    on_street = {}
    for name, m in (("surface", along), ("cube", grown)):
        d = scene.compute_distance(o3d.core.Tensor(np.asarray(m.vertices, dtype=np.float32))).numpy()
        on_street[name] = float(np.mean(d < 0.1))
    assert on_street["surface"] >= on_street["cube"]


def test_a_frame_within_min_motion_of_the_last_mapped_one_is_only_counted(world) -> None:
    """0.2 m or 1° since the last mapped frame: closer frames leave the field as it is, and the frames
    mapped are recorded by their place among all frames (what the training clock's counts map to)."""
    field = NeuralField(0.1, 3)
    mapper = Mapper(field, _options(iters=2, min_motion=(0.2, 1.0)))
    skipped = []
    for x in (0.0, 0.05, 0.15, 0.25, 0.3):
        scan, pose = _scan(world, x)
        before = [t.detach().clone() for t in field.features]
        stats = mapper.update(scan, pose)
        skipped.append(stats.skipped)
        if stats.skipped:
            assert all(torch.equal(a, b) for a, b in zip(before, field.features, strict=True))
    scan, pose = _scan(world, 0.3)
    turned = pose.copy()
    turned[:3, :3] = o3d.geometry.get_rotation_matrix_from_xyz((0.0, 0.0, np.radians(1.5)))
    skipped.append(mapper.update(scan, turned).skipped)
    assert skipped == [False, True, True, False, True, False]
    assert mapper.mapped_frames == [0, 3, 5] and mapper.frames == 3 and field.recency.frame == 3
