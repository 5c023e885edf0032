"""The map: a sparse multi-level octree of learnable corner features with one tiny MLP per level.

Level 0 is the coarsest (edge `resolution · 2^(K-1)`), level K-1 the finest (edge `resolution`); this
coarse → fine order is used everywhere (config lists, `levels=k` meaning "the k coarsest levels").
A query's input to level k's MLP is the 8 corner features of its voxel, each multiplied by the query's
trilinear weight and concatenated (8·F numbers: the paper's z_j), which the paper found better than
summing them; the level outputs are added, so finer levels learn what the coarser ones miss.

Semantics (paper Sec. 3.B, last paragraph; Fig. 1), when `semantic_dim` > 0: every level gets a second,
wider corner-feature table (`semantic_feature_dim` per corner) and its own semantic MLP, indexed by the same
voxel/corner rows as the geometry. The paper grows the corner features and adds output channels; keeping
the semantic part in separate tables and MLPs is the same model with the geometric block of the weights
fixed to zero, and it buys two guarantees: the SDF path (`forward`, `sdf`, which tracking uses) reads no
semantic parameter, and semantic gradients never reach a geometric one, so geometry and tracking are
bit-identical with semantics on or off.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import torch
from torch import nn

from nfslam.field.grid import SparseGrid
from nfslam.field.recency import CurrentMap, TrainingClock

if TYPE_CHECKING:
    from nfslam.runconfig import FieldOptions, SemanticOptions

CornerInputs = Literal["concat", "sum"]


class Decoder(nn.Module):
    """Per-level MLP: corner inputs → (SDF, extra channels...)."""

    def __init__(self, in_dim: int, hidden_dim: int, hidden_layers: int, out_dim: int) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        dim = in_dim
        for _ in range(hidden_layers):
            layers += [nn.Linear(dim, hidden_dim), nn.ReLU()]
            dim = hidden_dim
        last = nn.Linear(dim, out_dim)
        # A level starts by predicting about 0 (small random features, no output bias): when a finer level
        # joins (coarse to fine), the coarser levels' sum is not shifted by an offset it must unlearn.
        nn.init.zeros_(last.bias)
        layers.append(last)
        self.net = nn.Sequential(*layers)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        return self.net(z)


@dataclass
class FieldOutput:
    """Field values at query points."""

    sdf: torch.Tensor  # (Q,) signed distance, metres (sum of the active levels allocated there)
    valid: torch.Tensor  # (Q,) bool: allocated at the finest active level (all active levels contribute)
    covered: torch.Tensor  # (Q,) bool: allocated at the coarsest level (at least one level contributes)
    extra: torch.Tensor | None  # (Q, E) extra channels (e.g. semantic logits), or None


@dataclass(frozen=True)
class _Growth:
    """A feature table's growth: rows `start`..`capacity` drawn from these generator states."""

    start: int
    capacity: int
    state: torch.Tensor
    sem_state: torch.Tensor | None


class NeuralField(nn.Module):
    """Hierarchical neural feature field: sparse corner features per level + one MLP per level."""

    def __init__(
        self,
        resolution: float,
        levels: int = 3,
        feature_dim: int = 3,
        hidden_dim: int = 32,
        hidden_layers: int = 2,
        extra_channels: int = 0,
        corner_inputs: CornerInputs = "concat",
        feature_std: float = 0.01,
        device: str | torch.device = "cpu",
        seed: int | None = 0,
        semantic_dim: int = 0,
        semantic_feature_dim: int = 8,
        semantic_hidden_dim: int = 32,
        semantic_classes: int = 0,
        semantic_embedding: bool = False,
        forget_after: int = 0,
    ) -> None:
        super().__init__()
        if resolution <= 0 or levels < 1 or feature_dim < 1:
            raise ValueError("resolution must be > 0, levels and feature_dim >= 1")
        if corner_inputs not in ("concat", "sum"):
            raise ValueError(f"corner_inputs must be 'concat' or 'sum', not {corner_inputs!r}")
        self.device = torch.device(device)
        self.resolution = float(resolution)
        self.num_levels = int(levels)
        self.feature_dim = int(feature_dim)
        self.extra_channels = int(extra_channels)
        self.corner_inputs: CornerInputs = corner_inputs
        self.feature_std = float(feature_std)
        self._gen = torch.Generator(device="cpu")
        if seed is not None:
            self._gen.manual_seed(seed)
            torch.manual_seed(seed)  # the decoders' initialisation
        self.voxel_sizes = [self.resolution * 2 ** (levels - 1 - k) for k in range(levels)]
        self.grids = [SparseGrid(size, self.device) for size in self.voxel_sizes]
        in_dim = 8 * feature_dim if corner_inputs == "concat" else feature_dim
        self.decoders = nn.ModuleList(
            Decoder(in_dim, hidden_dim, hidden_layers, 1 + extra_channels) for _ in range(levels)
        )
        self.features = nn.ParameterList(
            nn.Parameter(self._init_rows(0)) for _ in range(levels)
        )  # (capacity, F) per level; rows >= grid.num_corners are not used yet
        self._growths: list[_Growth | None] = [None] * levels  # each table's last growth (checkpoints)
        self.recency = TrainingClock(levels, forget_after, self.device)  # see `nfslam.field.recency`
        self._init_semantics(
            semantic_dim,
            semantic_feature_dim,
            semantic_hidden_dim,
            semantic_classes,
            hidden_layers,
            seed,
            semantic_embedding,
        )
        self.to(self.device)

    def _init_semantics(
        self,
        dim: int,
        feature_dim: int,
        hidden_dim: int,
        classes: int,
        hidden_layers: int,
        seed: int | None,
        embedding: bool,
    ) -> None:
        """Semantic tables and MLPs (see the module docstring). Created after every geometric parameter,
        with their own generator, so that the geometric initialisation is the same with or without them."""
        self.semantic_dim = int(dim)
        self.semantic_feature_dim = int(feature_dim) if dim else 0
        self.semantic_classes = int(classes) if dim else 0
        self.semantic_features = nn.ParameterList()
        self.semantic_decoders = nn.ModuleList()
        self.semantic_codes: nn.Parameter | None = None  # (classes, dim) class embeddings, or None (one-hot)
        if not dim:
            return
        if feature_dim < 1 or classes < 2:
            raise ValueError("semantic_feature_dim must be >= 1 and semantic_classes >= 2")
        if not embedding and dim != classes:
            raise ValueError(f"a one-hot semantic head has one output per class ({classes}), not {dim}")
        seed = 0 if seed is None else int(seed)
        self._sem_gen = torch.Generator(device="cpu")
        self._sem_gen.manual_seed(seed + 7_919)
        in_dim = 8 * feature_dim if self.corner_inputs == "concat" else feature_dim
        with torch.random.fork_rng(devices=[]):  # the global RNG stream stays as without semantics
            torch.manual_seed(seed + 104_729)
            self.semantic_decoders.extend(
                Decoder(in_dim, hidden_dim, hidden_layers, dim) for _ in range(self.num_levels)
            )
            if embedding:  # a learned embedding: one code per class, the head regresses the code
                codes = torch.randn((classes, dim)) / dim**0.5
                self.semantic_codes = nn.Parameter(codes)
        self.semantic_features.extend(nn.Parameter(self._init_semantic_rows(0)) for _ in range(self.num_levels))

    @property
    def has_semantics(self) -> bool:
        return self.semantic_dim > 0

    @classmethod
    def from_options(
        cls, options: FieldOptions, device: str | torch.device = "cpu", semantics: SemanticOptions | None = None
    ) -> NeuralField:
        return cls(
            resolution=options.resolution,
            levels=options.levels,
            feature_dim=options.feature_dim,
            hidden_dim=options.hidden_dim,
            hidden_layers=options.hidden_layers,
            extra_channels=options.extra_channels,
            corner_inputs=options.corner_inputs,
            feature_std=options.feature_std,
            device=device,
            seed=options.seed,
            forget_after=options.forget_after,
            **({} if semantics is None or not semantics.enabled else semantics.field_kwargs()),
        )

    # -- allocation ----------------------------------------------------------------------------------------
    def _init_rows(self, n: int) -> torch.Tensor:
        rows = torch.randn((n, self.feature_dim), generator=self._gen) * self.feature_std
        return rows.to(self.device)

    def _init_semantic_rows(self, n: int) -> torch.Tensor:
        rows = torch.randn((n, self.semantic_feature_dim), generator=self._sem_gen) * self.feature_std
        return rows.to(self.device)

    @torch.no_grad()
    def refresh(self, level: int, rows: torch.Tensor) -> None:
        """Give `rows` of `level` new initial values, as if just allocated: what a stale row holds was fitted
        at a pose the odometry has drifted from since (`nfslam.field.recency`)."""
        if rows.numel() == 0:
            return
        self.features[level][rows] = self._init_rows(rows.numel())
        if self.has_semantics:
            self.semantic_features[level][rows] = self._init_semantic_rows(rows.numel())

    def tracking_view(self) -> NeuralField | CurrentMap:
        """What the tracker reads: the field itself, or with `forget_after` on only its current part."""
        return CurrentMap(self) if self.recency.enabled else self

    def allocate(self, points: torch.Tensor, dilation: int = 0, shape: str = "cube") -> list[int]:
        """Allocate, at every level, the voxels containing `points` (N, 3, world frame), plus `dilation`
        voxels around newly observed ones (see `SparseGrid.allocate`); returns the number of new corner
        rows per level. Cheap when nothing is new (one sorted look-up per level)."""
        points = points.to(self.device, torch.float32)
        added = []
        for k, grid in enumerate(self.grids):
            n_new = grid.allocate(points, dilation, shape)
            if n_new:
                self._ensure_capacity(k, grid.num_corners)
            added.append(n_new)
        return added

    def _ensure_capacity(self, level: int, rows: int) -> None:
        """Grow level `level`'s feature table to at least `rows` rows, doubling so growth is amortised;
        new rows get their random initial values here."""
        old = self.features[level]
        if rows <= old.shape[0]:
            return
        capacity = max(rows, 2 * old.shape[0], 4096)
        self._growths[level] = _Growth(old.shape[0], capacity, self._gen.get_state(), self._sem_state())
        table = torch.cat((old.detach(), self._init_rows(capacity - old.shape[0])), dim=0)
        self.features[level] = nn.Parameter(table, requires_grad=old.requires_grad)
        self.recency.grow(level, capacity)
        if self.has_semantics:
            sem = self.semantic_features[level]
            grown = torch.cat((sem.detach(), self._init_semantic_rows(capacity - sem.shape[0])), dim=0)
            self.semantic_features[level] = nn.Parameter(grown, requires_grad=sem.requires_grad)

    def _sem_state(self) -> torch.Tensor | None:
        return self._sem_gen.get_state() if self.has_semantics else None

    # -- checkpoints ---------------------------------------------------------------------------------------
    def __getstate__(self) -> dict:
        """Pickled (a checkpoint) with the feature rows in use only, so the file follows the map and not
        the tables' doubling headroom. The unused rows hold the random initial values of the table's last
        growth, which `__setstate__` draws again from the generator state recorded before it: a resumed
        run allocates from exactly the values an uninterrupted one would."""
        state = self.__dict__.copy()
        modules = dict(state["_modules"])
        modules["features"] = self._used_rows(self.features)
        if self.has_semantics:
            modules["semantic_features"] = self._used_rows(self.semantic_features)
        state["_modules"] = modules
        state["recency"] = self.recency.trimmed(self.num_corners())
        return state

    def __setstate__(self, state: dict) -> None:
        super().__setstate__(state)
        # An older format has no growth record; `load_checkpoint` rejects it once it is read.
        for k, growth in enumerate(getattr(self, "_growths", ())):
            if growth is None:
                continue
            self.features[k] = self._regrown(self.features[k], growth, growth.state, self.feature_dim)
            if self.has_semantics:
                dim = self.semantic_feature_dim
                self.semantic_features[k] = self._regrown(self.semantic_features[k], growth, growth.sem_state, dim)
        for k, table in enumerate(self.features if hasattr(self, "recency") else ()):  # clock to the capacity
            self.recency.grow(k, table.shape[0])

    def _used_rows(self, tables: nn.ParameterList) -> nn.ParameterList:
        return nn.ParameterList(
            nn.Parameter(t.detach()[: g.num_corners].clone(), requires_grad=t.requires_grad)
            for t, g in zip(tables, self.grids, strict=True)
        )

    def _regrown(self, used: torch.Tensor, growth: _Growth, gen_state: torch.Tensor, dim: int) -> nn.Parameter:
        """`used` rows followed by the unused tail of the last growth's random draw, redrawn."""
        gen = torch.Generator(device="cpu")
        gen.set_state(gen_state)
        drawn = torch.randn((growth.capacity - growth.start, dim), generator=gen) * self.feature_std
        tail = drawn[used.shape[0] - growth.start :].to(used.device)
        return nn.Parameter(torch.cat((used.detach(), tail), dim=0), requires_grad=used.requires_grad)

    # -- evaluation ----------------------------------------------------------------------------------------
    def lookup(self, points: torch.Tensor, level: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Corner rows (Q, 8), trilinear weights (Q, 8) and allocated mask (Q,) at `level`."""
        return self.grids[level].lookup(points)

    def corner_inputs_of(self, corner_features: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
        """MLP input from the corner features (Q, 8, F) and trilinear weights (Q, 8): the weighted
        features concatenated (Q, 8F), or summed (Q, F) = plain trilinear interpolation."""
        return self.combined(corner_features * weights[..., None])

    def combined(self, weighted: torch.Tensor) -> torch.Tensor:
        """MLP input from weighted corner features (Q, 8, F): concatenated (Q, 8F) or summed (Q, F)."""
        if self.corner_inputs == "concat":
            return weighted.reshape(weighted.shape[0], -1)
        return weighted.sum(dim=1)

    def decode(self, level: int, corner_features: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
        """Level `level`'s raw output (Q, 1 + extra) for gathered corner features and weights."""
        return self.decoders[level](self.corner_inputs_of(corner_features, weights))

    def decode_weighted(self, level: int, weighted: torch.Tensor) -> torch.Tensor:
        """`decode` for corner features already weighted, (Q, 8, F) (`nfslam.mapping.columns`)."""
        return self.decoders[level](self.combined(weighted))

    def decode_semantic(self, level: int, corner_features: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
        """Level `level`'s semantic output (Q, semantic_dim) for gathered semantic corner features."""
        return self.semantic_decoders[level](self.corner_inputs_of(corner_features, weights))

    def class_scores(self, head: torch.Tensor) -> torch.Tensor:
        """(Q, classes) scores from the semantic head's output: the output itself for one-hot, its dot
        product with every class code for an embedding (the code it is closest to in angle wins)."""
        if self.semantic_codes is None:
            return head
        return head @ self.semantic_codes.t()

    def semantic_head(self, points: torch.Tensor, levels: int | None = None) -> torch.Tensor:
        """Summed semantic output (Q, semantic_dim) at `points`, levels added where allocated (as the SDF)."""
        if not self.has_semantics:
            raise ValueError("this field has no semantic head (semantics.enabled is off)")
        n = self.active_levels(levels)
        points = points.to(self.device, torch.float32)
        out = points.new_zeros((points.shape[0], self.semantic_dim))
        for k in range(n):
            rows, weights, found = self.grids[k].lookup(points)
            feats = self.semantic_features[k].index_select(0, rows.reshape(-1)).view(*rows.shape, -1)
            out = out + self.decode_semantic(k, feats, weights) * found[:, None].to(out.dtype)
        return out

    @torch.no_grad()
    def classify(self, points: torch.Tensor, batch: int = 262_144) -> torch.Tensor:
        """(Q,) predicted training class at `points`, in batches; class 0 ("unlabeled", never a training
        target) is never predicted."""
        labels = torch.zeros(points.shape[0], dtype=torch.long, device=self.device)
        for start in range(0, points.shape[0], batch):
            scores = self.class_scores(self.semantic_head(points[start : start + batch]))
            labels[start : start + batch] = scores[:, 1:].argmax(dim=1) + 1
        return labels

    def semantic_memory_bytes(self, used: bool = False) -> int:
        """Bytes the semantic part adds: its feature tables (allocated capacity, or only the rows in use
        with `used=True`), MLPs and class codes."""
        if not self.has_semantics:
            return 0
        if used:
            tables = sum(
                g.num_corners * f.shape[1] * f.element_size()
                for f, g in zip(self.semantic_features, self.grids, strict=True)
            )
        else:
            tables = sum(f.numel() * f.element_size() for f in self.semantic_features)
        nets = sum(p.numel() * p.element_size() for p in self.semantic_decoders.parameters())
        if self.semantic_codes is not None:
            nets += self.semantic_codes.numel() * self.semantic_codes.element_size()
        return int(tables + nets)

    def active_levels(self, levels: int | None) -> int:
        n = self.num_levels if levels is None else int(levels)
        if not 1 <= n <= self.num_levels:
            raise ValueError(f"levels must be in 1..{self.num_levels}, not {levels}")
        return n

    def forward(self, points: torch.Tensor, levels: int | None = None, since: int | None = None) -> FieldOutput:
        """Field at `points` (Q, 3) with the `levels` coarsest levels active (None: all); with `since`, only
        voxels whose corner rows were all trained from mapping frame `since` on (or never) count as allocated.

        A level contributes only where its voxel is allocated; `valid` marks queries allocated at the
        finest active level (a finer voxel lies inside an allocated coarser one, so all levels
        contribute there), `covered` those allocated at the coarsest (some level contributes).
        Gradients flow to the points (tracking) and to features and MLPs (mapping).
        """
        n = self.active_levels(levels)
        points = points.to(self.device, torch.float32)
        out = points.new_zeros((points.shape[0], 1 + self.extra_channels))
        found = covered = torch.zeros(points.shape[0], dtype=torch.bool, device=self.device)
        for k in range(n):
            rows, weights, found = self.grids[k].lookup(points)
            if since is not None:
                current = self.recency.current(k, rows, since)
                found = found & current
                weights = weights * current[:, None].to(weights.dtype)
            if k == 0:
                covered = found
            corner_features = self.features[k].index_select(0, rows.reshape(-1)).view(*rows.shape, -1)
            level_out = self.decode(k, corner_features, weights)
            out = out + level_out * found[:, None].to(out.dtype)
        extra = out[:, 1:] if self.extra_channels else None
        return FieldOutput(sdf=out[:, 0], valid=found, covered=covered, extra=extra)

    def sdf(
        self, points: torch.Tensor, levels: int | None = None, since: int | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """(sdf (Q,), valid (Q,)) with only the `levels` coarsest levels active; see `forward`."""
        result = self.forward(points, levels, since)
        return result.sdf, result.valid

    @torch.no_grad()
    def sdf_batched(self, points: torch.Tensor, levels: int | None = None, batch: int = 262_144) -> torch.Tensor:
        """SDF values (as `forward`) without gradients, in batches of `batch` queries (bounded memory)."""
        sdf = torch.empty(points.shape[0], device=self.device)
        for start in range(0, points.shape[0], batch):
            sdf[start : start + batch] = self.forward(points[start : start + batch], levels).sdf
        return sdf

    def contains(self, points: torch.Tensor, level: int = -1) -> torch.Tensor:
        """(Q,) bool: allocated at `level` (default the finest)."""
        return self.grids[level].contains(points.to(self.device, torch.float32))

    # -- bookkeeping ---------------------------------------------------------------------------------------
    def num_voxels(self) -> list[int]:
        return [g.num_voxels for g in self.grids]

    def num_corners(self) -> list[int]:
        return [g.num_corners for g in self.grids]

    def memory_bytes(self) -> int:
        """Bytes held by the map: feature tables (allocated capacity) and voxel/corner index arrays."""
        total = sum(p.numel() * p.element_size() for p in self.parameters())
        return int(total + sum(g.memory_bytes() for g in self.grids) + self.recency.memory_bytes())

    def map_state(self) -> dict:
        """Everything needed to rebuild the field (`load_map_state`): grids, used feature rows, MLPs."""
        state = {
            "grids": [g.state() for g in self.grids],
            "features": [f.detach()[: g.num_corners].clone() for f, g in zip(self.features, self.grids, strict=True)],
            "decoders": self.decoders.state_dict(),
        }
        if self.has_semantics:
            state["semantic_features"] = [
                f.detach()[: g.num_corners].clone() for f, g in zip(self.semantic_features, self.grids, strict=True)
            ]
            state["semantic_decoders"] = self.semantic_decoders.state_dict()
            if self.semantic_codes is not None:
                state["semantic_codes"] = self.semantic_codes.detach().clone()
        return state

    def load_map_state(self, state: dict) -> None:
        for k, grid in enumerate(self.grids):
            grid.load_state(state["grids"][k])
            rows = state["features"][k].to(self.device)
            self._ensure_capacity(k, rows.shape[0])
            with torch.no_grad():
                self.features[k][: rows.shape[0]] = rows
                if self.has_semantics:
                    sem = state["semantic_features"][k].to(self.device)
                    self.semantic_features[k][: sem.shape[0]] = sem
        self.decoders.load_state_dict(state["decoders"])
        if self.has_semantics:
            self.semantic_decoders.load_state_dict(state["semantic_decoders"])
            if self.semantic_codes is not None:
                with torch.no_grad():
                    self.semantic_codes.copy_(state["semantic_codes"].to(self.device))
