"""Rows' training clock (`field.forget_after`): stale parts of the map are left out of tracking and refitted
to the scans that see them again, instead of held to what a drifted pose made of them long ago."""

from __future__ import annotations

import copy
import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from nfslam.datasets import open_sequence
from nfslam.field import NeuralField
from nfslam.field.recency import NEVER, TrainingClock
from nfslam.mapping import Mapper
from nfslam.pipeline import Pipeline
from nfslam.runconfig import load_run_config
from tests.conftest import saved_and_loaded, small_scene_mapping_options
from tests.test_mapping import STREET_B, _probe, _scan, world  # noqa: F401  (the two-street scene fixture)


def test_a_row_is_stale_once_no_frame_has_trained_it_for_forget_after_frames() -> None:
    clock = TrainingClock(1, forget_after=2, device=torch.device("cpu"))
    clock.grow(0, 4)
    rows = torch.tensor([0, 1, 2, 3])
    clock.mark(0, rows[:2])  # frame 0 trains rows 0 and 1
    clock.tick()
    clock.mark(0, rows[1:2])  # frame 1 trains row 1 again
    clock.tick()
    assert clock.since() is None and not clock.stale(0, rows).any()  # frame 2: too young for stale rows
    clock.tick()  # frame 3: since 1, row 0 (frame 0) is stale, row 1 (frame 1) is not
    assert clock.stale(0, rows).tolist() == [True, False, False, False]  # rows 2, 3: never trained
    corners = torch.tensor([[1, 2, 3, 1, 2, 3, 1, 2], [0, 1, 2, 3, 1, 2, 3, 1]])
    assert clock.current(0, corners, clock.since()).tolist() == [True, False]  # one stale corner is enough
    assert clock.trained_at[0][2] == NEVER
    off = TrainingClock(1, forget_after=0, device=torch.device("cpu"))
    off.grow(0, 4)
    off.mark(0, rows)
    assert off.since() is None and not off.stale(0, rows).any() and off.trained_at[0].numel() == 0  # off: no table


def _map_a_then_b(forget_after: int, world) -> tuple[NeuralField, Mapper]:  # noqa: F811
    field = NeuralField(0.1, 3, forget_after=forget_after)
    mapper = Mapper(field, small_scene_mapping_options())
    mapper.update(*_scan(world, 0.0))  # frame 0: street A
    for x in (STREET_B - 1.0, STREET_B, STREET_B + 1.0):  # frames 1-3: street B, 200 m away
        mapper.update(*_scan(world, x))
    return field, mapper


@pytest.fixture(scope="module")
def mapped(world) -> dict[int, tuple[NeuralField, Mapper]]:  # noqa: F811
    """Street A then street B mapped with the clock off (0) and with `forget_after` 2, once per module."""
    return {n: _map_a_then_b(n, world) for n in (0, 2)}


def test_tracking_leaves_a_stale_street_out_and_the_map_keeps_it(world, mapped) -> None:  # noqa: F811
    field, _ = mapped[2]
    scan_a, pose_a = _scan(world, 0.0)
    probe_a = _probe(scan_a, pose_a)
    probe_b = probe_a + torch.tensor([STREET_B, 0.0, 0.0])
    view = field.tracking_view()
    assert view is not field and view.num_levels == field.num_levels
    _, valid_a = view.sdf(probe_a)
    _, valid_b = view.sdf(probe_b)
    assert not valid_a.any()  # last trained at frame 0, the clock is at 4: A is stale
    assert valid_b.float().mean() > 0.9
    sdf_full, valid_full = field.sdf(probe_a)  # meshing and the loop closer still see all of it
    assert valid_full.float().mean() > 0.9 and float(sdf_full.detach().abs().mean()) < 0.1
    plain, _ = mapped[0]
    assert plain.tracking_view() is plain


def test_a_revisited_stale_street_is_rebuilt_from_the_new_scan_not_blended(world, mapped) -> None:  # noqa: F811
    """Street A scanned again from a pose 0.3 m too high (the odometry drifted on the way round): with the
    clock the field there follows the new scan, from new values or from its kept ones without their
    importance; without it, the new scan is blended into the old fit."""
    scan_a, pose_a = _scan(world, 0.0)
    drifted = pose_a.copy()
    drifted[2, 3] += 0.3
    errors = {}
    for forget_after, stale_rows in ((0, "reset"), (2, "reset"), (2, "keep")):
        field, mapper = copy.deepcopy(mapped[forget_after])
        mapper.options = dataclasses.replace(mapper.options, stale_rows=stale_rows)
        stats = mapper.update(scan_a, drifted)
        assert (sum(stats.refreshed) > 0) == (forget_after > 0)
        errors[forget_after, stale_rows] = float(field.sdf(_probe(scan_a, drifted))[0].detach().abs().mean())
    assert errors[2, "reset"] < 0.75 * errors[0, "reset"]  # measured: 0.028 m against 0.041 m
    assert errors[2, "keep"] < 0.9 * errors[0, "reset"]  # kept values, no importance: 0.035 m after one frame


def test_the_clock_is_checkpointed_with_the_rows_in_use_only(mapped) -> None:
    field, _ = mapped[2]
    saved = field.__getstate__()["recency"]
    assert [len(t) for t in saved.trained_at] == field.num_corners()  # not the tables' doubling headroom
    loaded, _ = saved_and_loaded(field)
    for k in range(field.num_levels):
        assert loaded.recency.trained_at[k].shape == field.recency.trained_at[k].shape
        assert torch.equal(loaded.recency.trained_at[k], field.recency.trained_at[k])
    assert loaded.recency.frame == field.recency.frame == 4 and loaded.recency.forget_after == 2


def test_the_clock_runs_only_where_a_loop_closer_takes_the_revisits(sim_tiny: Path) -> None:
    """Without a loop closer (loop closure off, or mapping given poses) the tracker reads the whole map:
    registering a scan to the old pass is then the only correction a revisit gets."""
    seq = open_sequence("kitti", sim_tiny, "00")
    closing = load_run_config("kitti", {"field": {"forget_after": 2}})
    open_loop = load_run_config("kitti", {"field": {"forget_after": 2}, "loop_closure": {"enabled": False}})
    assert load_run_config("kitti").field.forget_after > 0  # the preset tracks against the recent map
    with_loops = Pipeline(closing, seq)
    assert with_loops.field.recency.enabled and with_loops.odometry.tracker.field is not with_loops.field
    without = Pipeline(open_loop, seq)
    assert not without.field.recency.enabled and without.odometry.tracker.field is without.field
    assert not Pipeline(closing, seq, seq.gt_poses).field.recency.enabled


def test_the_mesh_follows_each_streets_correction_through_the_frame_that_trained_it(mapped) -> None:
    """Street A mapped at frame 0, street B (200 m away) at frames 1-3, and a fifth pose 1 m into A that
    trained nothing; then a loop correction that lifts frame 0 by 0.3 m, turns frames 1-3 by 2° about the
    vertical through the origin and lifts the fifth pose by 1 m. With the training clock every vertex of A
    moves by frame 0's lift, though half of them lie nearer the fifth pose, and every vertex of B by the
    turn; with the clock off each vertex takes the correction of the nearest pose instead."""
    from nfslam.loops.meshfollow import follow_corrections, vertex_frames
    from nfslam.mesh import extract_mesh

    odometry = np.stack([np.eye(4)] * 5)
    odometry[1:, 0, 3] = (STREET_B - 1.0, STREET_B, STREET_B + 1.0, 1.0)
    lift, lift_more, turn = np.eye(4), np.eye(4), np.eye(4)
    lift[2, 3], lift_more[2, 3] = 0.3, 1.0
    turn[:3, :3] = Rotation.from_euler("z", 2.0, degrees=True).as_matrix()
    corrected = np.stack([lift @ odometry[0], *(turn @ p for p in odometry[1:4]), lift_more @ odometry[4]])
    for forget_after in (2, 0):
        field, _ = mapped[forget_after]
        mesh = extract_mesh(field)
        before = np.asarray(mesh.vertices).copy()
        frames = vertex_frames(field, before)
        after = np.asarray(follow_corrections(mesh, field, odometry, corrected).vertices)
        on_b = before[:, 0] > STREET_B / 2
        if forget_after:  # a few vertices lie in rows no frame trained: they take the nearest pose's
            trained = frames != NEVER
            assert trained.mean() > 0.99 and set(frames[~on_b & trained]) == {0}
            assert set(frames[on_b & trained]) <= {1, 2, 3}
            near_fifth = np.zeros(len(before), dtype=bool)
        else:
            assert (frames == NEVER).all()
            trained = np.ones(len(before), dtype=bool)
            near_fifth = ~on_b & (before[:, 0] > 0.5)
        on_a = ~on_b & ~near_fifth & trained
        assert on_b.any() and on_a.any() and (forget_after or near_fifth.any())
        np.testing.assert_allclose(after[on_b & trained], before[on_b & trained] @ turn[:3, :3].T, atol=1e-6)
        np.testing.assert_allclose(after[on_a], before[on_a] + (0.0, 0.0, 0.3), atol=1e-9)
        np.testing.assert_allclose(after[near_fifth], before[near_fifth] + (0.0, 0.0, 1.0), atol=1e-9)
