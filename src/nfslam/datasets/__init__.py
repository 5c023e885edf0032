"""Dataset loaders behind one `Sequence` shape, and the registry the CLI selects them from.

`open_sequence("kitti", sequence="05")` finds its root in `NFSLAM_KITTI_ROOT` when none is given, so
`nfslam run --dataset kitti --seq 05` works the way KITTI users expect; `frames="0:25:3"` opens a strided
view of it (every third scan as if consecutive), as a run directory recording that view re-opens it.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from nfslam.datasets.base import FRAMES_OPTION, Frame, Sequence, StridedSequence, frame_range
from nfslam.datasets.folder import FolderSequence
from nfslam.datasets.kitti import KittiSequence
from nfslam.datasets.maicity import MaiCitySequence
from nfslam.errors import InputError

DATASETS: dict[str, type[Sequence]] = {
    "kitti": KittiSequence,
    "maicity": MaiCitySequence,
    "folder": FolderSequence,
}

__all__ = ["DATASETS", "FRAMES_OPTION", "Frame", "Sequence", "StridedSequence", "open_sequence", "root_env_var"]


def root_env_var(dataset: str) -> str:
    return f"NFSLAM_{dataset.upper()}_ROOT"


def open_sequence(
    dataset: str, root: str | Path | None = None, sequence: str | None = None, **options: Any
) -> Sequence:
    """Open a sequence by loader name; options are the loader's keyword arguments (None values dropped),
    except `frames="a:b:step"`, which returns `Sequence.strided` of the opened sequence."""
    if dataset not in DATASETS:
        raise InputError(None, f"unknown dataset '{dataset}' (use one of {', '.join(DATASETS)})")
    if root is None:
        env = root_env_var(dataset)
        if not os.environ.get(env):
            raise InputError(None, f"no --root given for dataset '{dataset}' and ${env} is not set")
        root = os.environ[env]
    kwargs = {k: v for k, v in options.items() if v is not None}
    frames = kwargs.pop(FRAMES_OPTION, None)
    if sequence is not None:
        kwargs["sequence"] = sequence
    opened = DATASETS[dataset](Path(root).expanduser(), **kwargs)
    return opened if frames is None else _strided(opened, str(frames))


def _strided(sequence: Sequence, frames: str) -> StridedSequence:
    try:
        rows = frame_range(frames, len(sequence))
    except ValueError as exc:
        raise InputError(None, f"frames '{frames}' {exc}") from None
    return sequence.strided(rows.start, rows.stop, rows.step)
