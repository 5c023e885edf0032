"""The run configuration: one typed tree, loaded from a YAML preset in `configs/` plus CLI overrides.

Sections: `dataset` (loader options), `preprocess` (what every method, ours and the baselines, does to a
scan before using it). Later sections (`field`, `mapping`, `tracking`) hang off the same tree so that
`run.yaml` records everything a run depended on.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from nfslam.config import from_dict, load_yaml, merge, to_dict
from nfslam.errors import InputError

CONFIG_DIR = Path(__file__).resolve().parents[2] / "configs"


@dataclass
class DatasetOptions:
    # Which ground-truth file is the reference for KITTI: the official poses/NN.txt or SemanticKITTI's
    # sequences/NN/poses.txt (they differ by ~0.3 m ATE on the first frames of 00; see shared/data/README).
    pose_source: Literal["official", "semantickitti"] = "official"
    # KITTI's HDL-64E vertical-angle correction (0.205°, as KISS-ICP/PIN-SLAM apply it). None: on for real
    # KITTI, off for the simulator's output (which has no such error).
    vertical_correction: bool | None = None


@dataclass
class PreprocessOptions:
    min_range: float = 1.5  # m; drops the ego vehicle's own returns
    max_range: float = 80.0  # m; the far, sparse, noisy returns add little and cost a lot


@dataclass
class RunConfig:
    dataset: DatasetOptions = field(default_factory=DatasetOptions)
    preprocess: PreprocessOptions = field(default_factory=PreprocessOptions)


def resolve_config_path(name_or_path: str | Path) -> Path:
    """A path to a YAML file, or the name of a preset in `configs/` (`kitti` → configs/kitti.yaml)."""
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml") or path.exists():
        if not path.is_file():
            raise InputError(path, "config file does not exist")
        return path
    preset = CONFIG_DIR / f"{name_or_path}.yaml"
    if not preset.is_file():
        known = ", ".join(sorted(p.stem for p in CONFIG_DIR.glob("*.yaml")))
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
