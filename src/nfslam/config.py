"""YAML configs validated into typed dataclasses.

Every section of a config is a dataclass; `from_dict` walks nested dataclasses, rejects unknown keys by
their dotted name (`mapping.iters` → "unknown key 'mapping.itres'"), and checks value types, so a typo in
a YAML file is an error naming the file and the key rather than a silently ignored setting.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

import yaml

from nfslam.errors import InputError

T = TypeVar("T")


def load_yaml(path: Path) -> dict[str, Any]:
    try:
        data = yaml.safe_load(Path(path).read_text())
    except OSError as exc:
        raise InputError(path, f"cannot read config: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise InputError(path, f"is not valid YAML{where}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise InputError(path, "top level of a config must be a mapping of keys")
    return data


def from_dict(cls: type[T], data: dict[str, Any], source: Path | str | None = None, prefix: str = "") -> T:
    """Build dataclass `cls` from `data`; missing keys take the dataclass defaults."""
    if not isinstance(data, dict):
        raise InputError(source, f"'{prefix.rstrip('.') or 'config'}' must be a mapping")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise InputError(source, f"unknown config key '{prefix}{unknown[0]}' (known: {', '.join(sorted(names))})")
    kwargs = {}
    for key, value in data.items():
        kwargs[key] = _convert(hints[key], value, source, f"{prefix}{key}")
    try:
        return cls(**kwargs)
    except ValueError as exc:  # a dataclass' own range check (`__post_init__`)
        raise InputError(source, f"config '{prefix.rstrip('.') or 'config'}': {exc}") from None


def _convert(hint: Any, value: Any, source: Path | str | None, key: str) -> Any:
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if dataclasses.is_dataclass(hint):
        return from_dict(hint, value or {}, source, f"{key}.")
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        last: InputError | None = None
        for arg in (a for a in args if a is not type(None)):
            try:
                return _convert(arg, value, source, key)
            except InputError as exc:
                last = exc
        raise last or InputError(source, f"config key '{key}' has an invalid value {value!r}")
    if origin is typing.Literal:
        if value not in args:
            raise InputError(source, f"config key '{key}' is {value!r}; allowed: {', '.join(map(repr, args))}")
        return value
    if origin in (list, tuple):
        if not isinstance(value, (list, tuple)):
            raise InputError(source, f"config key '{key}' must be a list, not {value!r}")
        inner = args[0] if args else Any
        items = [_convert(inner, v, source, f"{key}[{i}]") for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if hint is float and isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    if hint is Any or hint is object:
        return value
    if isinstance(hint, type) and not isinstance(value, hint) or (hint is not bool and isinstance(value, bool)):
        raise InputError(source, f"config key '{key}' must be {getattr(hint, '__name__', hint)}, not {value!r}")
    return value


def to_dict(obj: Any) -> dict[str, Any]:
    """The plain-dict form written into run.yaml (the fully resolved config)."""
    return dataclasses.asdict(obj)


def merge(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    """Deep merge of `override` into `base` (presets layered on defaults)."""
    out = dict(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merge(out[key], value)
        else:
            out[key] = value
    return out
