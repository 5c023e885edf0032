"""The sparse multi-level feature field: look-up, allocation, coarse-to-fine gradients, fitting an SDF."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from nfslam.field import CORNER_OFFSETS, NeuralField
from nfslam.geometry import decode_keys, encode_keys, merge_sorted, se3_exp, so3_exp, voxel_downsample
from tests.conftest import saved_and_loaded


def _field(resolution: float = 0.5, levels: int = 2, **kw) -> NeuralField:
    return NeuralField(resolution, levels, feature_dim=3, hidden_dim=16, **kw)


def test_keys_round_trip_and_sorted_merge() -> None:
    coords = torch.randint(-(1 << 19), 1 << 19, (1000, 3))
    assert torch.equal(decode_keys(encode_keys(coords)), coords)
    a = torch.unique(torch.randint(0, 10_000, (500,)))
    b = torch.unique(torch.cat((torch.randint(10_000, 20_000, (300,)), torch.tensor([-5, 5_000_000]))))
    keys, vals = merge_sorted(a, a * 2, b, b * 2)
    assert torch.equal(keys, torch.sort(torch.cat((a, b))).values)
    assert torch.equal(vals, keys * 2)


def test_sorted_keys_answer_alike_however_their_runs_are_split() -> None:
    """Keys inserted scan by scan land in a small recent run that merges into the base only now and
    then; look-ups, values and the merged array must be those of one sorted array all along."""
    from nfslam.geometry.sortedkeys import SortedKeys

    g = torch.Generator().manual_seed(0)
    store = SortedKeys(torch.device("cpu"), with_values=True)
    every = torch.zeros(0, dtype=torch.long)
    merges = 0
    for _ in range(40):
        batch = torch.unique(torch.randint(0, 1 << 30, (3000,), generator=g))
        batch = batch[~torch.isin(batch, every)]
        base_before = store.runs[0][0].numel()
        store.insert(batch, (batch % 1000).int())
        merges += store.runs[0][0].numel() != base_before
        every = torch.cat((every, batch))
        queries = torch.cat((every[torch.randint(0, len(every), (500,), generator=g)], batch + 1))
        values, found = store.lookup(queries)
        expected = torch.isin(queries, every)
        assert torch.equal(found, expected)
        assert torch.equal(values[found], (queries[found] % 1000).int())
    assert 1 < merges < 40 and store.runs[1][0].numel() > 0  # both runs in use, the base merged a few times
    assert store.nbytes() == len(every) * (8 + 4)
    keys, values = store.compact()
    assert torch.equal(keys, torch.sort(every).values) and torch.equal(values, (keys % 1000).int())
    assert store.runs[1][0].numel() == 0 and len(store) == len(every)


def test_point_at_a_corner_gets_exactly_that_corners_features() -> None:
    field = _field(resolution=0.5, levels=1)
    field.allocate(torch.tensor([[0.2, 0.3, 0.1]]), dilation=1)  # voxel (0,0,0) and its 26 neighbours
    grid = field.grids[0]
    slots, _ = grid.voxel_slots.lookup(encode_keys(torch.zeros(1, 3, dtype=torch.long)))
    rows_of_voxel = grid.corners[slots[0]].long()  # the 8 corner rows of voxel (0,0,0)
    features = field.features[0].detach()
    corners = CORNER_OFFSETS.float() * 0.5  # the voxel's corner positions (exact in binary)
    rows, weights, found = field.lookup(corners, 0)
    assert found.all()
    # Each corner is slot 0 of the voxel it starts, with weight exactly 1 and the others exactly 0 ...
    assert torch.equal(weights, torch.nn.functional.one_hot(torch.zeros(8, dtype=torch.long), 8).float())
    # ... and that voxel shares the corner's feature row with voxel (0,0,0).
    assert torch.equal(rows[:, 0], rows_of_voxel)
    z = field.corner_inputs_of(features[rows], weights)  # (8, 8F): weighted corner features, concatenated
    assert torch.equal(z[:, :3], features[rows_of_voxel])
    assert torch.count_nonzero(z[:, 3:]) == 0


def test_trilinear_weights_sum_to_one_and_unallocated_queries_are_masked() -> None:
    field = _field(resolution=0.25, levels=3)
    pts = torch.rand(2000, 3) * 4.0
    field.allocate(pts)
    for level in range(3):
        rows, weights, found = field.lookup(pts, level)
        assert found.all()
        assert torch.allclose(weights.sum(1), torch.ones(len(pts)), atol=1e-6)
        assert (weights >= 0).all() and (weights <= 1).all()
    far = torch.tensor([[100.0, 0.0, 0.0], [-3.0, -3.0, -3.0]])
    out = field(far)
    assert not out.valid.any() and not out.covered.any()
    assert torch.equal(out.sdf, torch.zeros(2))  # no level contributes where nothing is allocated
    _, weights, found = field.lookup(far, 2)
    assert not found.any() and torch.count_nonzero(weights) == 0


def test_corners_are_shared_and_growth_keeps_existing_features() -> None:
    field = _field(resolution=1.0, levels=1)
    centres = torch.tensor([[x + 0.5, y + 0.5, z + 0.5] for x in (0, 1) for y in (0, 1) for z in (0, 1)])
    field.allocate(centres)
    assert field.num_voxels() == [8] and field.num_corners() == [27]  # a 2×2×2 block shares corners
    probe = torch.rand(100, 3) * 2.0
    before = field(probe).sdf.detach().clone()
    rows_before = field.features[0].detach()[:27].clone()
    field.allocate(torch.rand(20_000, 3) * 50.0 + 10.0)  # far away: the table grows (reallocates)
    assert field.num_corners()[0] > 4096
    assert torch.equal(field.features[0].detach()[:27], rows_before)
    assert torch.equal(field(probe).sdf.detach(), before)


def _tables_equal(a: NeuralField, b: NeuralField) -> bool:
    tables = zip([*a.features, *a.semantic_features], [*b.features, *b.semantic_features], strict=True)
    return all(torch.equal(x, y) for x, y in tables)


def test_a_saved_field_holds_only_its_rows_in_use_and_grows_on_as_before() -> None:
    field = _field(resolution=0.5, levels=2, semantic_dim=4, semantic_classes=4)
    field.allocate(torch.rand(200, 3) * 8.0)  # under 2048 corners per level: the first 4096 rows half empty
    used, capacity = field.num_corners(), [t.shape[0] for t in field.features]
    assert all(2 * u < c for u, c in zip(used, capacity, strict=True))  # mostly headroom: worth trimming
    fresh = _field(resolution=0.5, levels=2, semantic_dim=4, semantic_classes=4)
    empty = saved_and_loaded(fresh)[1]  # MLPs, generators
    copy, size = saved_and_loaded(field)
    row = (field.feature_dim + field.semantic_feature_dim) * 4  # bytes per corner: geometry and semantics
    index = sum(g.num_voxels * 12 + g.num_corners * 12 for g in field.grids)  # sorted keys, slots and rows
    headroom = sum(c - u for u, c in zip(used, capacity, strict=True)) * row
    slack = 32 * 1024  # the growth records (generator states) and pickling overhead
    assert headroom > 4 * slack and size < empty + sum(used) * row + index + slack
    # The copy's tables are the original's, unused rows (their random initial values) included, so a
    # resumed run allocates, grows and draws exactly as the uninterrupted one.
    assert _tables_equal(field, copy)
    more = torch.rand(20_000, 3) * 60.0 + 25.0
    field.allocate(more)
    copy.allocate(more)
    assert _tables_equal(field, copy)
    probe = torch.rand(500, 3) * 80.0
    assert torch.equal(field(probe).sdf, copy(probe).sdf)


def test_allocation_is_idempotent_and_dilation_surrounds_observed_voxels() -> None:
    field = _field(resolution=0.5, levels=2)
    p = torch.tensor([[0.1, 0.1, 0.1]])
    assert field.allocate(p, dilation=1) == [64, 64]  # 3×3×3 voxels → 4×4×4 corners per level
    assert field.allocate(p, dilation=1) == [0, 0]
    assert field.num_voxels() == [27, 27]
    assert field.grids[1].observed_contains(p).all()
    assert not field.grids[1].observed_contains(p + 0.5).any()  # a dilated neighbour, not observed
    assert field.contains(p + 0.5).all()


def test_coarse_only_gives_finer_levels_no_gradient() -> None:
    field = _field(resolution=0.25, levels=3)
    pts = torch.rand(500, 3) * 2.0
    field.allocate(pts)
    field.sdf(pts, levels=1)[0].square().sum().backward()
    assert field.features[0].grad is not None and field.features[0].grad.abs().sum() > 0
    for k in (1, 2):
        assert field.features[k].grad is None
        assert all(p.grad is None for p in field.decoders[k].parameters())
    assert any(p.grad is not None for p in field.decoders[0].parameters())


def test_points_get_gradients_for_tracking() -> None:
    field = _field(resolution=0.25, levels=2)
    pts = torch.rand(50, 3) * 2.0
    field.allocate(pts)
    q = pts.clone().requires_grad_(True)
    field.sdf(q)[0].sum().backward()
    assert q.grad is not None and torch.isfinite(q.grad).all()


def _plane_and_sphere_scans() -> tuple[list[np.ndarray], list[np.ndarray], callable]:
    """Scans of a ground plane (z = -1.5) and a sphere (radius 1, centre (3, 0, -0.5)), ray cast with
    Open3D from three sensor positions; returns scans (sensor frame), poses and the true SDF."""
    import open3d as o3d

    ground = o3d.geometry.TriangleMesh.create_box(16, 16, 0.2).translate((-8, -8, -1.7))
    sphere = o3d.geometry.TriangleMesh.create_sphere(1.0, 40).translate((3, 0, -0.5))
    scene = o3d.t.geometry.RaycastingScene()
    for m in (ground, sphere):
        scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(m))
    el, az = np.meshgrid(np.deg2rad(np.linspace(-40, 5, 40)), np.linspace(0, 2 * np.pi, 360, endpoint=False))
    dirs = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], -1).reshape(-1, 3)
    scans, poses = [], []
    for x in (-1.0, 0.0, 1.0):
        pose = np.eye(4)
        pose[:3, 3] = (x, 0.5 * x, 0.0)
        rays = np.concatenate([np.broadcast_to(pose[:3, 3], dirs.shape), dirs], 1).astype(np.float32)
        t = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
        ok = np.isfinite(t) & (t < 7.0)
        scans.append((dirs[ok] * t[ok, None]).astype(np.float32))
        poses.append(pose)

    def true_sdf(p: np.ndarray) -> np.ndarray:
        return np.minimum(p[:, 2] + 1.5, np.linalg.norm(p - [3, 0, -0.5], axis=1) - 1.0)

    return scans, poses, true_sdf


def test_field_fits_a_plane_and_a_sphere() -> None:
    from nfslam.mapping import Mapper
    from tests.conftest import small_scene_mapping_options

    torch.manual_seed(0)
    scans, poses, true_sdf = _plane_and_sphere_scans()
    field = NeuralField(0.1, 3, corner_inputs="concat")
    options = small_scene_mapping_options(iters=40, batch_size=2048, reg_weights=[0.0])
    mapper = Mapper(field, options)
    for scan, pose in zip(scans, poses, strict=True):
        mapper.update(scan, pose)
    # Probe near the measured surfaces (the map's band), at known heights above/below them.
    pts = np.concatenate([s @ p[:3, :3].T + p[:3, 3] for s, p in zip(scans, poses, strict=True)])
    pts = pts[np.random.default_rng(0).choice(len(pts), 3000, replace=False)]
    truth_on = true_sdf(pts)
    sdf, valid = field.sdf(torch.from_numpy(pts))
    sdf = sdf.detach().numpy()
    assert valid.float().mean() > 0.99
    err = np.abs(sdf - truth_on)
    # Measured 3.8 cm median, 4.1 cm mean (AMD EPYC, torch 2.13 CPU; under 3 and 5 cm on another CPU of the
    # same kind): the same code rounds differently from one CPU's kernels to another's over 120 Adam steps.
    assert np.median(err) < 0.045, np.median(err)
    assert np.mean(err) < 0.055, np.mean(err)
    on_sphere = np.abs(np.linalg.norm(pts - [3, 0, -0.5], axis=1) - 1.0) < 0.02
    assert on_sphere.sum() > 100 and np.median(np.abs(sdf[on_sphere])) < 0.04
    # Signs just off the surface: 5 cm above the ground is outside, 5 cm below inside.
    ground = pts[np.abs(pts[:, 2] + 1.5) < 0.01][:500]
    up, _ = field.sdf(torch.from_numpy(ground + [0, 0, 0.08]).float())
    down, _ = field.sdf(torch.from_numpy(ground - [0, 0, 0.08]).float())
    assert (up > 0).float().mean() > 0.95 and (down < 0).float().mean() > 0.95


def test_voxel_downsample_and_exponential_maps() -> None:
    pts = torch.tensor([[0.01, 0.01, 0.01], [0.03, 0.03, 0.03], [1.01, 0.0, 0.0]])
    mean = voxel_downsample(pts, 0.1)
    first = voxel_downsample(pts, 0.1, reduce="first")
    assert len(mean) == 2 and torch.allclose(mean[0], torch.full((3,), 0.02))
    assert torch.equal(first, pts[[0, 2]])
    from scipy.spatial.transform import Rotation

    w = torch.tensor([[0.3, -0.2, 0.5], [1e-9, 0.0, 0.0]], dtype=torch.float64)
    R = so3_exp(w)
    assert np.allclose(R[0].numpy(), Rotation.from_rotvec(w[0].numpy()).as_matrix(), atol=1e-12)
    assert torch.allclose(R[1], torch.eye(3, dtype=torch.float64))
    T = se3_exp(torch.tensor([1.0, 2.0, 3.0, 0.0, 0.0, 0.0], dtype=torch.float64))
    assert torch.allclose(T[:3, 3], torch.tensor([1.0, 2.0, 3.0], dtype=torch.float64))


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device on this machine")
def test_same_code_on_cuda() -> None:
    cpu = _field(resolution=0.25, levels=2)
    gpu = _field(resolution=0.25, levels=2, device="cuda")
    pts = torch.rand(1000, 3) * 3.0
    cpu.allocate(pts)
    gpu.allocate(pts)
    assert cpu.num_corners() == gpu.num_corners()
    assert torch.allclose(cpu(pts).sdf, gpu(pts).sdf.cpu(), atol=1e-5)
