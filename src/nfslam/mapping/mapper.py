"""Training the field from one scan with a known pose: the per-frame optimisation schedule.

One `Mapper.update(scan, pose)`:

1. down-sample the scan, move it to the world frame, draw samples along its rays (`sampler`);
2. allocate the voxels the points and their surface samples touch, at every level;
3. add replay samples from the buffer of reconstructed nearby surface points (`replay`);
4. look every sample up once per level (corner rows and trilinear weights do not change during the frame,
   since mapping does not move the samples) and compute its target distance with a KD-tree;
5. gather the feature rows this frame touches into small frame-local tables and optimise those with the
   MLPs for `iters` Adam iterations, coarse to fine: only the coarsest level for the first iters/K, then
   each finer level joins and its prediction is added. Only touched rows are ever read or written, so an
   iteration costs O(batch), not O(map): no dense gradient or Adam state over the whole feature table;
   a fresh Adam per frame (as SHINE-Mapping's incremental mode) needs no global optimiser state;
6. write the rows back; update the importance weights and the replay buffer.

Forgetting (paper Sec. 3.B): far from the sensor, SHINE-Mapping's regulariser γ_k Σ Ω (w - w_prev)²
with Ω the accumulated |∂L/∂w| of earlier frames and w_prev the features as the previous frame left them;
γ_k is per level, larger for coarse ones. Close to the sensor, replay (see `replay`).

Semantics (optional, `SemanticOptions`): the scan's labels ride along. Each down-sampled point takes its
voxel's most frequent class, surface and behind samples take their point's class (free-space and replay
samples none), and the field's semantic tables and MLPs are optimised in the same iterations on a batch
of the labelled samples. They share no parameter with the geometry and draw from their own generator, so
the geometric optimisation is bit-identical with semantics on or off. The forgetting regulariser is not
applied to the semantic features (only touched rows change, as for the geometry, but a class is not
worth protecting against a newer observation of the same place).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch
import torch.nn.functional as F

from nfslam.field import NeuralField
from nfslam.geometry import transform_points, voxel_downsample, voxel_keys
from nfslam.geometry.transforms import motion_size
from nfslam.mapping.columns import weighted_corners
from nfslam.mapping.frame_adam import FrameAdam
from nfslam.mapping.replay import ReplayBuffer
from nfslam.mapping.sampler import (
    BEHIND,
    KIND_NAMES,
    REPLAY,
    SURFACE,
    NearestPoints,
    sample_rays,
    signed_targets,
)
from nfslam.runconfig import MappingOptions, SemanticOptions
from nfslam.semantics.training import IGNORE, sample_labels, semantic_loss, voxel_mode_labels
from nfslam.stageclock import StageClock


@dataclass
class MapStats:
    """What one `update` did: sizes, final loss and milliseconds per stage."""

    points: int = 0  # down-sampled scan points
    samples: int = 0  # training samples inside the map
    samples_by_kind: dict[str, int] = field(default_factory=dict)
    replayed: int = 0  # replay points added this frame
    refreshed: list[int] = field(default_factory=list)  # stale rows freed (`_refresh_stale`), per level
    new_corners: list[int] = field(default_factory=list)
    loss: float = float("nan")  # map loss of the last iteration
    labelled: int = 0  # samples with a class (semantics on)
    semantic_loss: float = float("nan")  # semantic loss of the last iteration
    stage_ms: dict[str, float] = field(default_factory=dict)
    skipped: bool = False  # not mapped: too close to the last frame mapped (`mapping.min_motion`)

    @property
    def total_ms(self) -> float:
        return float(sum(self.stage_ms.values()))


@dataclass
class _LevelData:
    """One level's view of the frame's samples, precomputed once per frame."""

    rows: torch.Tensor  # (U,) global feature rows the frame touches
    local: torch.Tensor  # (S, 8) index into `rows` per sample corner
    weights: torch.Tensor  # (S, 8) trilinear weights (0 where unallocated)
    found: torch.Tensor  # (S,) float mask: allocated at this level


def _needs_normals(options: MappingOptions) -> bool:
    """Whether the frame's KD-tree estimates normals: for tangent-plane targets or normal samples."""
    return options.target == "plane" or bool(options.normal_samples)


def _warm_up(options: MappingOptions) -> None:
    """Pay the process' one-time cost of mapping when the mapper is built, not in the first frame.

    The first KD-tree imports SciPy's spatial module, and Open3D where the samples need normals (0.4–0.9 s
    on this machine, as its speed varies): most of the first frame's mapping time on KITTI otherwise,
    which then read as a slow frame in `timings.csv` and the fps. (`FrameAdam` is the reason no compiler
    stack is imported: see `nfslam.mapping.frame_adam`.) Python caches the imports, so a second mapper
    pays nothing.
    """
    import scipy.spatial  # noqa: F401  (the nearest-point targets' KD-tree)

    if _needs_normals(options):
        import open3d  # noqa: F401  (the normals' estimation)


class Mapper:
    """Trains a `NeuralField` scan by scan with known poses."""

    def __init__(
        self,
        field: NeuralField,
        options: MappingOptions,
        profile: bool = False,
        semantics: SemanticOptions | None = None,
    ) -> None:
        self.field = field
        self.options = options
        self.semantics = semantics if semantics is not None and semantics.enabled else None
        if self.semantics is not None and not field.has_semantics:
            raise ValueError("semantics.enabled needs a field built with a semantic head")
        self.device = field.device
        self.profile = profile
        n = field.num_levels
        if len(options.reg_weights) not in (1, n):
            raise ValueError(f"mapping.reg_weights needs 1 or {n} values (one per level, coarse → fine)")
        self.reg_weights = list(options.reg_weights) * (n if len(options.reg_weights) == 1 else 1)
        self.importance = [torch.zeros((0, field.feature_dim), device=self.device) for _ in range(n)]
        replay = options.replay
        self.replay = ReplayBuffer(replay.capacity, replay.radius, replay.voxel_size or field.resolution, self.device)
        self.frames = 0
        self.offered = 0  # frames `update` was called with, mapped or not
        # Per frame mapped, its place among the frames offered: the training clock counts mapped frames
        # (`nfslam.field.recency`), and what reads the clock against a trajectory maps its counts through this.
        self.mapped_frames: list[int] = []
        self.last_mapped_pose: np.ndarray | None = None
        self._gen = torch.Generator(device=self.device)
        self._gen.manual_seed(options.seed)
        self._cpu_gen = torch.Generator()
        self._cpu_gen.manual_seed(options.seed + 1)
        self._sem_gen = torch.Generator()  # semantic batches: the geometry's random stream stays untouched
        self._sem_gen.manual_seed(options.seed + 2)
        _warm_up(options)

    # -- the per-frame step --------------------------------------------------------------------------------
    def update(
        self,
        scan: np.ndarray | torch.Tensor,
        pose: np.ndarray | torch.Tensor,
        labels: np.ndarray | torch.Tensor | None = None,
    ) -> MapStats:
        """Train the field on `scan` (N, 3, LiDAR frame, already range-cropped) taken at `pose` (4×4
        T_world_lidar); with semantics on, `labels` (N,) are the points' training classes (0..19).
        Returns sizes, the final loss and ms per stage."""
        opt = self.options
        clock = StageClock(self.device, self.profile)
        stats = MapStats()
        self.offered += 1
        if self.too_close(pose):
            stats.skipped = True
            return stats
        self.mapped_frames.append(self.offered - 1)
        self.last_mapped_pose = np.array(pose, dtype=np.float64)
        scan_t = torch.as_tensor(np.asarray(scan, dtype=np.float32), device=self.device)
        pose_t = torch.as_tensor(np.asarray(pose, dtype=np.float64), device=self.device)
        origin = pose_t[:3, 3].float()

        hits = transform_points(pose_t, voxel_downsample(scan_t, opt.voxel_size).double()).float()
        cloud = transform_points(pose_t, voxel_downsample(scan_t, opt.target_voxel_size).double()).float()
        stats.points = int(hits.shape[0])
        hit_labels = None
        if self.semantics is not None and labels is not None:
            labels_t = torch.as_tensor(np.asarray(labels), device=self.device)
            if labels_t.shape[0] != scan_t.shape[0]:
                raise ValueError(f"{labels_t.shape[0]} labels for {scan_t.shape[0]} points")
            hit_labels = voxel_mode_labels(scan_t, labels_t, opt.voxel_size)
        clock.lap("downsample")
        if hits.shape[0] == 0:
            stats.stage_ms = dict(clock.ms)
            return stats

        per_point = opt.surface_samples + opt.free_samples + opt.behind_samples + opt.normal_samples
        sampled = hits
        if opt.max_samples and hits.shape[0] * per_point > opt.max_samples:
            keep = max(1, opt.max_samples // max(per_point, 1))
            pick = torch.randperm(hits.shape[0], generator=self._cpu_gen)[:keep].to(self.device)
            sampled = hits[pick]
            if hit_labels is not None:
                hit_labels = hit_labels[pick]
        clock.lap("sampling")
        # The KD-tree over the scan gives the targets and, for normal samples, the hits' normals.
        nearest = NearestPoints(
            cloud.cpu().numpy(),
            normals_k=opt.normal_neighbors if _needs_normals(opt) else 0,
            disc_radius=opt.disc_radius,
            plane=opt.target == "plane",
        )
        normals = None
        if opt.normal_samples:
            normals = torch.from_numpy(nearest.normals_at(sampled.cpu().numpy(), origin.cpu().numpy()))
            normals = normals.to(self.device)
        clock.lap("nn")
        rays = sample_rays(
            sampled,
            origin,
            opt.surface_samples,
            opt.surface_std,
            opt.free_samples,
            opt.free_range,
            opt.behind_samples,
            opt.behind_range,
            self._gen,
            normals,
            opt.normal_samples,
            opt.normal_range,
        )
        clock.lap("sampling")
        stats.new_corners = self.field.allocate(hits, opt.dilation, opt.dilation_shape)
        self._grow_state()
        clock.lap("allocate")

        # Replay points in voxels this scan does not observe, with targets along their field normals.
        replay_pts = hits[:0]
        replay_target = hits.new_zeros(0)
        if opt.replay.enabled and len(self.replay):
            fine = self.field.voxel_sizes[-1]
            observed = torch.unique(voxel_keys(hits, fine)[0])
            pts, normals = self.replay.select(origin, observed, fine, opt.replay.points_per_frame, self._cpu_gen)
            if len(pts):
                k = opt.replay.samples_per_point
                delta = torch.randn((len(pts), k), generator=self._gen, device=self.device) * opt.surface_std
                replay_pts = (pts[:, None, :] + delta[..., None] * normals[:, None, :]).reshape(-1, 3)
                replay_target = delta.reshape(-1).clamp(-opt.truncation, opt.truncation)
                stats.replayed = int(len(pts))
        clock.lap("replay")

        # Keep samples inside the coarsest level's allocated voxels; the rest cannot be trained.
        samples = torch.cat((rays.points, replay_pts))
        kinds = torch.cat((rays.kind, torch.full((len(replay_pts),), REPLAY, dtype=torch.uint8, device=self.device)))
        coarse = self.field.lookup(samples, 0)
        inside = coarse[2]
        n_rays = len(rays)
        ray_pts, ray_sign = rays.points[inside[:n_rays]], rays.sign[inside[:n_rays]]
        replay_target = replay_target[inside[n_rays:]]
        samples, kinds = samples[inside], kinds[inside]
        levels = self._lookup(samples, tuple(t[inside] for t in coarse))
        semantic = None
        if hit_labels is not None:
            ray_labels = sample_labels(hit_labels, rays.kind, per_point, (SURFACE, BEHIND))[inside[:n_rays]]
            n_replay = len(samples) - len(ray_labels)
            all_labels = torch.cat((ray_labels, ray_labels.new_full((n_replay,), IGNORE)))
            labelled = torch.nonzero(all_labels >= 0).squeeze(1)
            stats.labelled = int(len(labelled))
            if len(labelled):
                semantic = (self._lookup(samples[labelled]), all_labels[labelled])
        clock.lap("lookup")

        target = torch.cat((signed_targets(ray_pts, ray_sign, nearest, opt.truncation), replay_target))
        clock.lap("nn")

        stats.refreshed = self._refresh_stale(levels)
        stats.samples = int(len(samples))
        counts = torch.bincount(kinds.long(), minlength=len(KIND_NAMES)).tolist()
        stats.samples_by_kind = {name: int(c) for name, c in zip(KIND_NAMES, counts, strict=True)}
        if len(samples):
            stats.loss, stats.semantic_loss = self._optimise(levels, target, clock, semantic)
        for k, lv in enumerate(levels):
            self.field.recency.mark(k, lv.rows)
        self.field.recency.tick()
        self.frames += 1

        if opt.replay.enabled:
            self._reconstruct_for_replay(hits, origin)
            clock.lap("replay")
        stats.stage_ms = dict(clock.ms)
        return stats

    # -- pieces --------------------------------------------------------------------------------------------
    def too_close(self, pose: np.ndarray | torch.Tensor) -> bool:
        """Whether `pose` has moved less than `min_motion` from the last frame mapped (never for the first).

        Why: mapping a scan trains the field to agree with its pose, errors included, and the next scan is
        tracked against that field. While the vehicle moves, new geometry keeps the two apart; standing
        still, every scan is the same view, and the map and the pose walk together. Simulated KITTI 07's
        stop (frames 620-780): the pose sank 10 cm and pitched 0.07° mapping every frame, 3 cm (all of it
        before the stop) and 0.02° with the stop's scans only tracked, in 56 % of the time."""
        metres, degrees = self.options.min_motion
        if self.last_mapped_pose is None or (metres <= 0 and degrees <= 0):
            return False
        moved, angle = motion_size(self.last_mapped_pose, np.asarray(pose, dtype=np.float64))
        return moved < metres and np.degrees(angle) < degrees

    def _grow_state(self) -> None:
        """Extend the importance weights (zeros) to newly allocated rows.

        They follow the feature table's capacity (which doubles), so growing them is amortised O(1) per
        new row instead of a copy of the whole table every frame. The forgetting regulariser's anchor
        needs no table of its own: it is each row's value when the frame starts, which the frame-local
        copy in `_optimise` already holds."""
        for k in range(self.field.num_levels):
            capacity = self.field.features[k].shape[0]
            if self.importance[k].shape[0] < capacity:
                grown = self.importance[k].new_zeros((capacity, self.field.feature_dim))
                grown[: self.importance[k].shape[0]] = self.importance[k]
                self.importance[k] = grown

    def _refresh_stale(self, levels: list[_LevelData]) -> list[int]:
        """Free the rows this frame trains that no frame has trained for `field.forget_after` frames: they
        were fitted at a pose the odometry has drifted from since, so their importance goes, and the scans
        that see the place now refit them (`nfslam.field.recency`); with `stale_rows: reset` their values
        start afresh too. Returns the count per level."""
        if not self.field.recency.enabled:
            return []
        counts = []
        for k, lv in enumerate(levels):
            rows = lv.rows[self.field.recency.stale(k, lv.rows)]
            if self.options.stale_rows == "reset":
                self.field.refresh(k, rows)
            self.importance[k][rows] = 0.0
            counts.append(int(rows.numel()))
        return counts

    def _lookup(
        self, samples: torch.Tensor, coarsest: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None = None
    ) -> list[_LevelData]:
        """Per level: the frame's touched rows and each sample's corners as indices into them (the
        coarsest level's look-up may be passed in when the caller already made it)."""
        out = []
        for k in range(self.field.num_levels):
            if k == 0 and coarsest is not None:
                rows, weights, found = coarsest
            else:
                rows, weights, found = self.field.lookup(samples, k)
            # Compact the touched rows without sorting: mark them in a table as long as the level's row
            # count, number the marks by a prefix sum. O(rows + S·8), several times faster than unique.
            # Unallocated samples point at a sentinel slot past the last row instead of being masked out
            # (a boolean gather and a masked scatter cost twice the plain ones); the sentinel is unmarked
            # again, so it maps to the last touched row, which their zero weights never read.
            sentinel = self.field.grids[k].num_corners
            flat = torch.where(found[:, None], rows, sentinel).reshape(-1).long()
            mark = torch.zeros(sentinel + 1, dtype=torch.int32, device=self.device)
            mark.index_fill_(0, flat, 1)
            mark[sentinel] = 0
            unique = torch.nonzero(mark).squeeze(1)
            remap = (torch.cumsum(mark, 0, dtype=torch.int32) - 1).clamp_(min=0)
            local = remap.index_select(0, flat).view(rows.shape)
            out.append(_LevelData(rows=unique, local=local, weights=weights, found=found.float()))
        return out

    def frame_iters(self) -> int:
        """Optimisation iterations for the frame being mapped: `first_frame_iters` for the first one."""
        opt = self.options
        return opt.first_frame_iters if self.frames == 0 and opt.first_frame_iters > 0 else opt.iters

    def active_levels(self, iteration: int, iters: int) -> int:
        """Coarse to fine: level k joins at iteration k · iters / K (equal intervals, paper Sec. 3.B)."""
        n = self.field.num_levels
        return min(n, 1 + (iteration * n) // max(iters, 1))

    def _map_loss(self, pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        if self.options.loss == "bce":
            scale = self.options.bce_scale
            return F.binary_cross_entropy_with_logits(pred / scale, torch.sigmoid(target / scale))
        return F.mse_loss(pred, target)

    def _optimise(
        self,
        levels: list[_LevelData],
        target: torch.Tensor,
        clock: StageClock,
        semantic: tuple[list[_LevelData], torch.Tensor] | None = None,
    ) -> tuple[float, float]:
        """`iters` Adam steps on the frame-local rows (and, with `semantic` = (its labelled samples' level
        data, their classes), on the semantic rows too); returns the last (SDF, semantic) losses."""
        opt, field_ = self.options, self.field
        n_levels = field_.num_levels
        train_decoders = not (opt.freeze_decoders_after and self.frames >= opt.freeze_decoders_after)
        # Frame-local tables are (F, U): column-major, for the fast backward of `weighted_corners`.
        local = [
            field_.features[k].detach()[lv.rows].T.contiguous().requires_grad_(True) for k, lv in enumerate(levels)
        ]
        anchor = [t.detach().clone() for t in local]  # w_prev of the regulariser: the rows at frame start
        omega = [self.importance[k][lv.rows].T.contiguous() for k, lv in enumerate(levels)]
        grad_sum = [torch.zeros_like(t) for t in local]
        active_iters = [0] * n_levels
        for p in field_.decoders.parameters():
            p.requires_grad_(train_decoders)
        groups = [{"params": local, "lr": opt.lr_features}]
        if train_decoders:
            groups.append({"params": list(field_.decoders.parameters()), "lr": opt.lr_decoders})
        sem = _SemanticBatch(self, semantic, train_decoders, groups) if semantic is not None else None
        # Fused Adam: one kernel per parameter instead of ~10 elementwise passes over each frame-local
        # table (2.4 → 0.4 ms per step on KITTI's ~170 k touched rows, 2 CPU cores); same update rule.
        adam = FrameAdam(groups)
        # The regulariser's gradient 2 γ_k Ω (w - w_prev), with its per-frame constant factor 2 γ_k Ω.
        reg = [omega[k] * (2.0 * self.reg_weights[k]) if self.reg_weights[k] > 0 else None for k in range(n_levels)]

        n = target.shape[0]
        batch = n if opt.batch_size <= 0 else min(opt.batch_size, n)
        cursor = n  # forces a fresh permutation at the first iteration
        last_loss: torch.Tensor | None = None
        clock.lap("setup")
        iters = self.frame_iters()
        for it in range(iters):
            if cursor + batch > n:
                # One gather per pass over the samples, then every batch is a contiguous slice (a view):
                # the same batches as indexing with perm[cursor:cursor + batch] at every iteration, at a
                # fraction of the cost (advanced indexing of four arrays per level per iteration was
                # ~15 % of a mapping step on the CPU).
                # A level's arrays are shuffled when it is first active in the pass: the coarse-to-fine
                # schedule leaves the finer levels out of the first passes.
                perm = torch.randperm(n, generator=self._cpu_gen).to(self.device)
                shuffled: dict[int, tuple[torch.Tensor, ...]] = {}
                shuffled_target = target.index_select(0, perm)
                cursor = 0
            window = slice(cursor, cursor + batch)
            cursor += batch
            active = self.active_levels(it, iters)
            pred: torch.Tensor | None = None
            for k in range(active):
                if k not in shuffled:
                    lv = levels[k]
                    shuffled[k] = tuple(t.index_select(0, perm) for t in (lv.local, lv.weights, lv.found))
                corners, weights, found = (t[window] for t in shuffled[k])
                out = field_.decode_weighted(k, weighted_corners(local[k], corners, weights))[:, 0]
                pred = out * found if pred is None else pred + out * found
            loss = self._map_loss(pred, shuffled_target[window])
            total = loss if sem is None else loss + sem.loss(active)
            total.backward()
            clock.lap("forward_backward")
            for k in range(active):
                g = local[k].grad
                if g is None:
                    continue
                # Importance: magnitude of the gradient of the summed (not averaged) loss, so it does not
                # depend on the batch size; the regulariser's gradient is added analytically.
                grad_sum[k].add_(g.abs(), alpha=batch)
                active_iters[k] += 1
                if reg[k] is not None:
                    g.addcmul_(reg[k], local[k].detach() - anchor[k])
            adam.step()
            adam.zero_grad()
            last_loss = loss.detach()  # read once after the loop: a read per iteration waits for a GPU
            clock.lap("optimizer")
        loss_value = float("nan") if last_loss is None else float(last_loss)
        with torch.no_grad():
            for k, lv in enumerate(levels):
                field_.features[k][lv.rows] = local[k].detach().T
                if active_iters[k]:
                    kept = self.importance[k][lv.rows] * opt.importance_decay
                    self.importance[k][lv.rows] = kept + grad_sum[k].T / active_iters[k]
        for p in field_.decoders.parameters():
            p.requires_grad_(True)
        semantic_value = float("nan")
        if sem is not None:
            semantic_value = sem.finish()
        clock.lap("writeback")
        return loss_value, semantic_value

    def _reconstruct_for_replay(self, hits: torch.Tensor, origin: torch.Tensor) -> None:
        """Project this scan's points onto the field's zero level set and keep the well-formed ones (inside
        the finest level, a clear gradient, a short step)."""
        near = torch.linalg.vector_norm(hits - origin, dim=1) <= self.replay.radius
        pts = hits[near]
        cap = 2 * self.options.replay.points_per_frame
        if len(pts) > cap:
            pick = torch.randperm(len(pts), generator=self._cpu_gen)[:cap].to(self.device)
            pts = pts[pick]
        if len(pts) == 0:
            return
        pts = pts.clone().requires_grad_(True)
        for p in self.field.parameters():
            p.requires_grad_(False)
        try:
            with torch.enable_grad():
                sdf, valid = self.field.sdf(pts)
                (grad,) = torch.autograd.grad(sdf.sum(), pts)
        finally:
            for p in self.field.parameters():
                p.requires_grad_(True)
        sdf, grad = sdf.detach(), grad.detach()
        norm = torch.linalg.vector_norm(grad, dim=1)
        # One Newton step onto the zero level set (x - sdf ∇/|∇|²): the learnt field's slope is not exactly
        # 1 (truncated, nearest-point targets), so the step is scaled by it rather than assumed unit.
        step = sdf / norm.clamp_min(1e-6)
        ok = valid & (norm > 0.1) & (step.abs() < 2.0 * self.options.surface_std)
        normals = grad[ok] / norm[ok, None]
        projected = pts.detach()[ok] - step[ok, None] * normals
        self.replay.add(projected, normals, origin)

    # -- bookkeeping ---------------------------------------------------------------------------------------
    def memory_bytes(self) -> int:
        """Bytes of the mapper's own state (importance weights, replay buffer), besides the field's."""
        total = sum(t.numel() * t.element_size() for t in self.importance)  # allocated capacity
        return int(total + self.replay.memory_bytes())

    # -- checkpoints ---------------------------------------------------------------------------------------
    def __getstate__(self) -> dict:
        """Pickled (a checkpoint) with the importance weights of the rows in use only, so the file follows
        the map and not its doubling headroom. The rest of each table is zeros, which `_grow_state` puts
        back at the next update, before anything reads them."""
        state = self.__dict__.copy()
        used = self.field.num_corners()
        state["importance"] = [t[:n].clone() for t, n in zip(self.importance, used, strict=True)]
        return state


class _SemanticBatch:
    """The semantic half of one frame's optimisation: frame-local semantic rows, batches of labelled
    samples drawn from the mapper's own generator, the loss, and the write-back."""

    def __init__(
        self,
        mapper: Mapper,
        semantic: tuple[list[_LevelData], torch.Tensor],
        train_decoders: bool,
        groups: list[dict],
    ) -> None:
        self.mapper = mapper
        self.field = mapper.field
        self.levels, self.target = semantic
        assert mapper.semantics is not None
        self.options = mapper.semantics
        self.local = [
            self.field.semantic_features[k].detach()[lv.rows].clone().requires_grad_(True)
            for k, lv in enumerate(self.levels)
        ]
        nets = list(self.field.semantic_decoders.parameters())
        if self.field.semantic_codes is not None:
            nets.append(self.field.semantic_codes)
        self.nets = nets
        for p in nets:
            p.requires_grad_(train_decoders)
        groups.append({"params": self.local, "lr": mapper.options.lr_features})
        if train_decoders:
            groups.append({"params": nets, "lr": mapper.options.lr_decoders})
        n = self.target.shape[0]
        size = self.options.batch_size or mapper.options.batch_size
        self.batch = n if size <= 0 else min(size, n)
        self.perm = torch.randperm(n, generator=mapper._sem_gen).to(mapper.device)
        self.cursor = 0
        self.value: torch.Tensor | None = None  # kept as a tensor: no device sync per iteration

    def loss(self, active: int) -> torch.Tensor:
        """The semantic loss of the next batch with the `active` coarsest levels (as the SDF's schedule)."""
        n, batch = self.target.shape[0], self.batch
        if self.cursor + batch > n:
            self.perm = torch.randperm(n, generator=self.mapper._sem_gen).to(self.mapper.device)
            self.cursor = 0
        idx = self.perm[self.cursor : self.cursor + batch]
        self.cursor += batch
        head = self.target.new_zeros((batch, self.field.semantic_dim), dtype=torch.float32)
        for k in range(active):
            lv = self.levels[k]
            feats = self.local[k].index_select(0, lv.local[idx].reshape(-1)).view(batch, 8, -1)
            head = head + self.field.decode_semantic(k, feats, lv.weights[idx]) * lv.found[idx][:, None]
        loss = semantic_loss(self.field, head, self.target[idx], self.options.loss)
        self.value = loss.detach()
        return loss

    def finish(self) -> float:
        """Write the optimised rows back; returns the last semantic loss."""
        with torch.no_grad():
            for k, lv in enumerate(self.levels):
                self.field.semantic_features[k][lv.rows] = self.local[k].detach()
        for p in self.nets:
            p.requires_grad_(True)
        return float("nan") if self.value is None else float(self.value)
