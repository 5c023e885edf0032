"""Checkpoints of a SLAM run: the field, the optimiser states and the poses so far, written atomically.

A checkpoint is one `torch.save` file beside the run's outputs. It is written under a temporary name and
renamed into place, so a run killed while writing keeps the previous checkpoint intact; `--resume`
continues from the last one and, because every random generator's state is in it, ends with the same
result as an uninterrupted run.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from nfslam.errors import InputError
from nfslam.results import atomic_path

CHECKPOINT = "checkpoint.pt"
FORMAT = 6  # 2: tables without unused capacity; 3: voxel keys in two sorted runs; 4: training clock; 5: frames mapped;
# 6: the loop closer's anchors


def save_checkpoint(path: Path, state: dict[str, Any]) -> None:
    """Write `state` (with the format number) atomically: a run killed meanwhile keeps the last one."""
    with atomic_path(path) as tmp:
        torch.save({"format": FORMAT, **state}, tmp)


def load_checkpoint(path: Path) -> dict[str, Any]:
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "no checkpoint to resume from (the run wrote none yet)")
    try:
        # The file holds pickled nfslam objects (field, mapper, odometry) that this run itself wrote. Every
        # tensor goes back to the device it was saved from: the objects remember their device, so moving
        # their tensors to the CPU (map_location="cpu") broke a CUDA run's resume at the first look-up, and
        # mapping them to the GPU would move the generators' states, which must stay CPU byte tensors.
        # A CUDA checkpoint on a machine without CUDA fails here, with torch's reason.
        state = torch.load(path, map_location=None, weights_only=False)
    except Exception as exc:  # a truncated or foreign file: torch raises many kinds
        raise InputError(path, f"cannot read checkpoint: {str(exc).splitlines()[0]}") from None
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        raise InputError(path, "is not an nfslam checkpoint of this version")
    return state
