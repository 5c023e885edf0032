"""What a command runs on: a sequence opened with the loader options that apply to its loader, and the
frames `--frames` selects from it. One definition for `nfslam info`, `run` and `compare` and the library
functions behind them, so that they open and select alike.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from nfslam.datasets import Sequence, open_sequence
from nfslam.datasets.base import frame_range, span_text
from nfslam.errors import InputError


@dataclass(frozen=True)
class LoaderOptions:
    """The loader options a command takes; each loader uses those that apply to it."""

    pose_source: str | None = None  # KITTI: official or semantickitti
    vertical_correction: bool | None = None  # KITTI: None lets the loader choose (on for real KITTI)
    gt_poses: Path | None = None  # folder: a ground-truth pose file
    calib: Path | None = None  # folder: a calib.txt whose Tr maps LiDAR to the pose frame


def open_with(dataset: str, root: Path | None, seq: str | None, loader: LoaderOptions | None = None) -> Sequence:
    """Open a sequence with only the options that apply to the chosen loader (KITTI: sequence 00 unless
    told otherwise; the folder loader's root is its one sequence)."""
    loader = loader or LoaderOptions()
    options: dict = {}
    if dataset == "kitti":
        options = {"pose_source": loader.pose_source, "vertical_correction": loader.vertical_correction}
    elif dataset == "folder":
        options = {"pose_file": loader.gt_poses, "calib_file": loader.calib}
    if seq is None and dataset == "kitti":
        seq = "00"
    return open_sequence(dataset, root, seq, **options)


def parse_frames(text: str | None, n: int) -> range:
    """`a:b` or `a:b:step` (Python slice semantics, negative counts from the end) → the frames it selects
    within `n`; an InputError naming `--frames` for a bad range or a step that is not a positive integer."""
    try:
        return frame_range(text, n)
    except ValueError as exc:
        raise InputError(None, f"--frames '{text}' {exc}") from None


def select_frames(sequence: Sequence, text: str | None) -> tuple[Sequence, tuple[int, int]]:
    """What a command runs on for `--frames`: the sequence and `[start, stop)` for a:b (step 1, so run
    directories and run.yaml name no stride), or a strided view and all of its frames."""
    rows = parse_frames(text, len(sequence))
    if rows.step == 1:
        return sequence, (rows.start, rows.stop)
    view = sequence.strided(rows.start, rows.stop, rows.step)
    return view, (0, len(view))


def frames_label(sequence: Sequence, span: tuple[int, int]) -> str:
    """`0:25` or, for a strided view, the parent's scans it covers (`0:25:3`), for summaries."""
    return span_text(sequence.rows[span[0] : span[1]])
