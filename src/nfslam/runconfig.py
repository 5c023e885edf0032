"""The run configuration: one typed tree, loaded from a YAML preset (`configs/`) plus CLI overrides.

Sections: `dataset` (loader options), `preprocess` (what every method, ours and the baselines, does to a
scan before using it), `field` (the neural map) and `mapping` (its training), and `device`. Later sections
(`tracking`, `loop_closure`) hang off the same tree so that `run.yaml` records everything a run depended on.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Literal

from nfslam.config import from_dict, load_yaml, merge, to_dict
from nfslam.errors import InputError
from nfslam.loops.options import LoopOptions
from nfslam.tracking.options import TrackingOptions

# The presets' package: the build maps the repository's top-level `configs/` onto it (pyproject.toml), so
# a wheel carries them as `nfslam/configs/` and an editable install reads the checkout's `configs/`.
PRESET_PACKAGE = "nfslam.configs"


def preset_dir() -> Path:
    """The folder holding the shipped presets, wherever this package is installed.

    Found through `importlib.resources` rather than beside the source tree, which a wheel does not have.
    It must be a folder on disk: presets are read (and recorded, and extended with `base:`) by path."""
    found = resources.files(PRESET_PACKAGE)
    if not isinstance(found, Path) or not found.is_dir():
        raise InputError(None, f"the installed presets ({found}) are not a folder on disk")
    return found


@dataclass
class DatasetOptions:
    # Which ground-truth file is the reference for KITTI: the official poses/NN.txt or SemanticKITTI's
    # sequences/NN/poses.txt (they differ by ~0.3 m ATE on the first frames of 00).
    pose_source: Literal["official", "semantickitti"] = "official"
    # KITTI's HDL-64E vertical-angle correction (0.205°, as KISS-ICP/PIN-SLAM apply it). None: on for real
    # KITTI, off for the simulator's output (which has no such error).
    vertical_correction: bool | None = None


@dataclass
class PreprocessOptions:
    min_range: float = 1.5  # m; drops the ego vehicle's own returns
    max_range: float = 80.0  # m; the far, sparse, noisy returns add little and cost a lot
    # Motion compensation of each sweep with the estimated motion (geometry/deskew.py): "auto" where the
    # scans carry per-point times (a spinning sensor turning 6° per frame smears a scan by 6°), "off" never.
    deskew: Literal["auto", "off"] = "auto"
    # sweep time (0: first column, 1: last) that a scan's pose refers to; 0.5, the simulator's default
    deskew_reference: float = 0.5
    sweep_period: float = 0.1  # s; one revolution of the sensor (10 Hz, as KITTI's HDL-64E)
    # A scan is deskewed with the predicted motion, tracked, and where the motion found differs from the
    # prediction by more than (m, degrees) over a sweep — a turn begins or ends, a frame was dropped — it
    # is deskewed with the motion found and tracked again, at most `deskew_retracks` times. 0.2°: the
    # seam of a scan deskewed 0.2° wrong is 0.1° off, 5 cm at 30 m, the tracker's own noise.
    retrack_tolerance: tuple[float, float] = (0.02, 0.2)
    deskew_retracks: int = 2


@dataclass
class FieldOptions:
    """The neural field (`nfslam.field.NeuralField`); lists elsewhere run coarse → fine over its levels."""

    resolution: float = 0.25  # m; edge of the finest learnable level (paper: 0.25 KITTI, 0.05 small scenes)
    levels: int = 3  # learnable levels K, at resolution · (1, 2, 4, ...)
    feature_dim: int = 3  # F, features per corner
    hidden_dim: int = 32  # neurons per hidden layer of each level's MLP
    hidden_layers: int = 2
    # MLP input: the 8 trilinear-weighted corner features concatenated (paper) or summed (interpolation).
    corner_inputs: Literal["concat", "sum"] = "concat"
    extra_channels: int = 0  # outputs besides the SDF (e.g. semantic logits)
    feature_std: float = 0.01  # std of the random initial features
    seed: int = 0  # initial features and MLP weights
    # Frames after which a feature row no scan has trained again is stale: tracking leaves its voxels out,
    # and a scan that trains it again refits it (`mapping.stale_rows`), so revisits are reconciled
    # by the loop closer, not by the tracker jumping onto the old pass. 0: the whole map is always current
    # (the kitti preset: 150). Only while loop closure runs (`pipeline.field_options`): without a loop
    # closer the jump onto the old pass is the only correction a revisit gets.
    forget_after: int = 0


@dataclass
class ReplayOptions:
    """Replay of surface points reconstructed from the field near the sensor (paper 3.B)."""

    enabled: bool = True
    capacity: int = 200_000  # points kept at most
    radius: float = 30.0  # m around the sensor; points farther away are dropped
    voxel_size: float = 0.0  # m; one point per voxel in the buffer; 0 = the field's finest resolution
    points_per_frame: int = 4096  # replayed points added to one frame's training data, at most
    samples_per_point: int = 2  # samples along the field normal around each replayed point


@dataclass
class MappingOptions:
    """Training the field from one scan with a known pose (`nfslam.mapping.Mapper`)."""

    iters: int = 50  # optimisation iterations per frame (paper: 50)
    # Iterations for the first frame (0: `iters`). The next scans are tracked against a map made from
    # this one scan alone; a field fitted with the per-frame budget is too rough there, and the pitch and
    # height errors of those first steps stay in the whole trajectory.
    first_frame_iters: int = 0
    batch_size: int = 16384  # samples per iteration; 0 = all of the frame's samples
    # A frame is mapped only once the sensor has moved `min_motion[0]` m or turned `min_motion[1]` degrees
    # since the last frame mapped ([0, 0]: every frame, the paper). A standing vehicle's scans add nothing
    # to the map, but training on each of them again lets the map and the pose creep together: each
    # tracker error is mapped in, and the next scan is tracked against it (see `nfslam.mapping.Mapper`).
    min_motion: tuple[float, float] = (0.0, 0.0)
    voxel_size: float = 0.2  # m; scan down-sampling before sampling
    dilation: int = 1  # voxels allocated around each newly observed voxel, at every level
    dilation_shape: Literal["cube", "cross"] = "cube"  # all (2d+1)³ neighbours, or along the axes only
    # Samples per frame at most (0: all): points are drawn at random so that sampling, nearest neighbours
    # and the frame-local tables cost no more than the iterations use (about iters · batch_size).
    max_samples: int = 0
    # m; cloud the target distances are measured to: the cropped scan down-sampled at this size (0: as is)
    target_voxel_size: float = 0.05
    surface_samples: int = 3  # per point, along the ray with Gaussian offsets
    surface_std: float = 0.1  # m, std of those offsets
    free_samples: int = 2  # per point, between the sensor and the hit
    free_range: tuple[float, float] = (0.3, 3.0)  # m before the hit where free-space samples fall
    behind_samples: int = 1  # per point, beyond the hit
    behind_range: tuple[float, float] = (0.1, 0.4)  # m behind the hit
    # Per point, off the hit along the scan's surface normal (from `normal_neighbors` neighbours), a
    # random side each, |offset| uniform in `normal_range`: they constrain the field behind and in front of
    # surfaces seen at grazing angles, where ray samples hardly leave the surface.
    normal_samples: int = 0
    normal_range: tuple[float, float] = (0.05, 0.3)  # m from the hit along the normal
    truncation: float = 0.5  # m; targets are clamped to ±truncation
    # Target distance: to the closest measured point (paper), or to that point's tangent plane ("plane",
    # normals from `normal_neighbors` neighbours, within `disc_radius` of the point): far less biased where
    # scan lines are sparse and seen at grazing angles (roads).
    target: Literal["point", "plane"] = "point"
    normal_neighbors: int = 12
    disc_radius: float = 0.5  # m
    loss: Literal["mse", "bce"] = "mse"  # paper eq. 3; "bce": SHINE-Mapping's sigmoid/BCE
    bce_scale: float = 0.1  # m; sigmoid scale of the BCE loss
    # Adam is re-created per frame (SHINE-Mapping's incremental mode): with 50 or fewer iterations per
    # frame, smaller rates leave the field far from converged (a flat, biased SDF).
    lr_features: float = 0.05
    lr_decoders: float = 0.01
    # γ_k per level, coarse → fine: importance-weighted feature regularisation (forgetting), larger for
    # coarse levels so the whole geometry stays while details may still update.
    reg_weights: list[float] = field(default_factory=lambda: [0.01, 0.003, 0.001])
    # Fraction of a row's importance kept each time a frame trains it, before that frame's gradient is
    # added (1: the paper's plain sum). A sum grows with every frame that sees a row, so the streets in
    # view stiffen the longer they stay in view, and new scans cannot correct them; a fraction below 1
    # bounds a row's importance at about 1/(1 - fraction) frames' worth while the rows no frame trains
    # (the streets left behind) keep theirs whole.
    importance_decay: float = 1.0
    # Frames after which the MLPs stop training (0: never). The MLPs are shared by the whole map: if they
    # keep adapting to new streets, streets mapped long ago drift (catastrophic forgetting that no feature
    # regulariser can stop); SHINE-Mapping freezes its decoder the same way.
    freeze_decoders_after: int = 10
    # What a scan that trains a stale row again (`field.forget_after`) does with it: "keep" keeps its
    # values and drops its importance, so the scans that see the place now refit it freely, starting from
    # the old pass; "reset" gives it new initial values. A reset row also changes every voxel that shares
    # its corner, and the untouched voxels beside a revisited strip lose their surface: simulated town (564
    # frames, kitti preset) mesh C-L1 7.31 -> 6.97 cm (6.29 with ground-truth poses), ATE 0.013 -> 0.010 m;
    # simulated 05 (2761 frames) ATE 0.024 -> 0.020 m. Single draws: with mapping seed 1 the town's mesh
    # reads 7.89 cm, about as with "reset" (8.00).
    stale_rows: Literal["reset", "keep"] = "keep"
    replay: ReplayOptions = field(default_factory=ReplayOptions)
    seed: int = 0  # sampling randomness

    def __post_init__(self) -> None:
        if len(self.min_motion) != 2 or min(self.min_motion) < 0:
            raise ValueError(f"mapping.min_motion must be [metres, degrees] >= 0, not {list(self.min_motion)}")


@dataclass
class SemanticOptions:
    """Semantic mapping (paper Sec. 3.B, last paragraph): SemanticKITTI classes learnt with the SDF.

    Off by default; when off, nothing semantic is allocated and every result is bit-identical to a run
    without this section."""

    enabled: bool = False
    # How a sample's class is encoded as the semantic head's target: "onehot" (20 channels, the paper) or
    # "embedding" (a learned code of `embedding_dim` numbers per class; fewer MLP outputs).
    encoding: Literal["onehot", "embedding"] = "onehot"
    embedding_dim: int = 8
    feature_dim: int = 8  # semantic features per corner, per level (the geometry keeps field.feature_dim)
    hidden_dim: int = 32  # neurons per hidden layer of each level's semantic MLP
    # "ce": cross-entropy over the class scores (the default: 8 mIoU points above "mse" on KITTI 00 0:5, 1.5
    # on the simulator); "mse": the paper's loss, MSE to the encoded label (one-hot / class code).
    # No loss weight: the semantic tables and MLPs share no parameter with the geometry, and Adam normalises
    # each parameter's step, so a weight beside the SDF loss would change nothing.
    loss: Literal["mse", "ce"] = "ce"
    batch_size: int = 0  # labelled samples per iteration; 0 = mapping.batch_size

    def field_kwargs(self) -> dict[str, int | bool]:
        """The `NeuralField` constructor arguments this section sets."""
        from nfslam.semantics import NUM_CLASSES

        dim = NUM_CLASSES if self.encoding == "onehot" else int(self.embedding_dim)
        return {
            "semantic_dim": dim,
            "semantic_feature_dim": int(self.feature_dim),
            "semantic_hidden_dim": int(self.hidden_dim),
            "semantic_classes": NUM_CLASSES,
            "semantic_embedding": self.encoding == "embedding",
        }


@dataclass
class MeshOptions:
    """Which cells marching cubes may mesh (`nfslam.mesh.extract_mesh`)."""

    # Level whose voxels that held a measurement form the mask (-1: the finest).
    mask_level: int = -1
    # Voxels of that level by which the mask grows in every direction: far scan lines leave strips one
    # voxel wide; growing by one fills the gaps between them where the field was trained on both sides.
    grow: int = 0
    # "cube": every neighbour; "surface": only the neighbours the observed surface's tangent plane (from the
    # field at the voxel's centre) passes through, keeping the triangles there that continue that plane.
    # The field can be wrong a voxel off a surface seen at grazing angles; the cube meshes those sheets.
    grow_along: str = "surface"
    plane_tolerance: float = 0.3  # voxel edges between a kept triangle's centroid and the plane
    plane_angle: float = 37.0  # degrees between a kept triangle's normal and the plane's

    def __post_init__(self) -> None:
        if self.grow < 0:
            raise ValueError(f"mesh.grow must be >= 0 voxels, not {self.grow}")
        if self.grow_along not in ("cube", "surface"):
            raise ValueError(f"mesh.grow_along must be 'cube' or 'surface', not {self.grow_along!r}")
        if self.plane_tolerance < 0 or not 0 <= self.plane_angle <= 90:
            raise ValueError("mesh.plane_tolerance must be >= 0 and mesh.plane_angle within 0..90 degrees")


@dataclass
class RunConfig:
    dataset: DatasetOptions = field(default_factory=DatasetOptions)
    preprocess: PreprocessOptions = field(default_factory=PreprocessOptions)
    # `dataclasses.field` by its full name from here on: this attribute shadows the bare name `field`.
    field: FieldOptions = dataclasses.field(default_factory=FieldOptions)
    mapping: MappingOptions = dataclasses.field(default_factory=MappingOptions)
    tracking: TrackingOptions = dataclasses.field(default_factory=TrackingOptions)
    loop_closure: LoopOptions = dataclasses.field(default_factory=LoopOptions)
    semantics: SemanticOptions = dataclasses.field(default_factory=SemanticOptions)
    mesh: MeshOptions = dataclasses.field(default_factory=MeshOptions)
    device: str = "cpu"  # torch device for the field and the mapper: cpu, cuda, cuda:1, ...


def resolve_config_path(name_or_path: str | Path) -> Path:
    """A path to a YAML file, or the name of a shipped preset (`kitti` → configs/kitti.yaml)."""
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml") or path.exists():
        if not path.is_file():
            raise InputError(path, "config file does not exist")
        return path
    presets = preset_dir()
    preset = presets / f"{name_or_path}.yaml"
    if not preset.is_file():
        known = ", ".join(sorted(p.stem for p in presets.glob("*.yaml")))
        raise InputError(preset, f"no preset named '{name_or_path}' (presets: {known})")
    return preset


def load_run_config(name_or_path: str | Path | None = None, overrides: dict[str, Any] | None = None) -> RunConfig:
    """Defaults, then the preset/file (which may name a `base:` preset it extends), then CLI overrides."""
    data: dict[str, Any] = {}
    source: Path | None = None
    if name_or_path is not None:
        source = resolve_config_path(name_or_path)
        data = _load_with_base(source, seen=set())
    if overrides:
        data = merge(data, overrides)
    return from_dict(RunConfig, data, source)


def _load_with_base(path: Path, seen: set[Path]) -> dict[str, Any]:
    if path.resolve() in seen:
        raise InputError(path, "config 'base' chain loops back on itself")
    seen.add(path.resolve())
    data = load_yaml(path)
    base = data.pop("base", None)
    if base is None:
        return data
    return merge(_load_with_base(resolve_config_path(base), seen), data)


def config_dict(config: RunConfig) -> dict[str, Any]:
    return to_dict(config)
