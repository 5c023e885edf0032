"""CLI options shared by every command that opens a dataset (info, run, compare) or prints a table (eval-ate,
eval-mesh, compare), defined once."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from nfslam.datasets import DATASETS, Sequence, open_sequence
from nfslam.datasets.base import frame_range, span_text
from nfslam.errors import InputError

DatasetOpt = Annotated[
    str,
    typer.Option("--dataset", "-d", help=f"Loader: {', '.join(DATASETS)}."),
]
RootOpt = Annotated[
    Path | None,
    typer.Option(
        "--root",
        "-r",
        help="Dataset root (KITTI: the folder holding sequences/ and poses/). "
        "Default: $NFSLAM_<DATASET>_ROOT, e.g. $NFSLAM_KITTI_ROOT.",
    ),
]
SeqOpt = Annotated[str | None, typer.Option("--seq", "-s", help="Sequence id, e.g. 00 or 05.")]
PoseSourceOpt = Annotated[
    str | None,
    typer.Option(
        "--pose-source",
        help="KITTI ground truth: 'official' (poses/NN.txt) or 'semantickitti' (sequences/NN/poses.txt). "
        "Overrides config key dataset.pose_source.",
    ),
]
VerticalCorrectionOpt = Annotated[
    bool | None,
    typer.Option(
        "--vertical-correction/--no-vertical-correction",
        help="KITTI 0.205° vertical-angle correction (default: on for real KITTI, off for simulated data). "
        "Overrides config key dataset.vertical_correction.",
    ),
]
GtPosesOpt = Annotated[
    Path | None,
    typer.Option("--gt-poses", help="folder loader: a ground-truth pose file (KITTI 3×4 or TUM)."),
]
CalibOpt = Annotated[
    Path | None,
    typer.Option("--calib", help="folder loader: a KITTI-style calib.txt whose Tr maps LiDAR → pose frame."),
]


def open_from_cli(
    dataset: str,
    root: Path | None,
    seq: str | None,
    pose_source: str | None = None,
    vertical_correction: bool | None = None,
    gt_poses: Path | None = None,
    calib: Path | None = None,
) -> Sequence:
    """Open a sequence with only the options that apply to the chosen loader."""
    options: dict = {}
    if dataset == "kitti":
        options = {"pose_source": pose_source, "vertical_correction": vertical_correction}
    elif dataset == "folder":
        options = {"pose_file": gt_poses, "calib_file": calib}
    if seq is None and dataset == "kitti":
        seq = "00"
    return open_sequence(dataset, root, seq, **options)


# No "a:b:step" in text rich prints: ":b:" is an emoji code.
FRAMES_HELP = (
    "Frame range START:STOP (Python slice, STOP excluded), or START:STOP:STEP to run every STEP-th scan as if "
    "consecutive (fast motion on real data; its run directory is <name>-every<STEP>-<method>)."
)
FramesOpt = Annotated[str | None, typer.Option("--frames", help=FRAMES_HELP)]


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


ConfigOpt = Annotated[
    str | None,
    typer.Option(
        "--config",
        "-c",
        help="nfslam preset, shipped with the package (configs/): kitti, maicity, synthetic, synthetic-map, tiny, "
        "paper, fast; or a YAML file (`base: PRESET` extends one). "
        "Default: kitti for KITTI, maicity for MaiCity, synthetic otherwise.",
    ),
]
MarkdownOpt = Annotated[bool, typer.Option("--markdown", help="Print the table as Markdown instead.")]
CsvOpt = Annotated[bool, typer.Option("--csv", help="Print the table as CSV (full precision) instead.")]


def table_style(markdown: bool, csv: bool) -> str:
    """The `evaluation.tables` style the two flags ask for."""
    if markdown and csv:
        raise InputError(None, "give --markdown or --csv, not both")
    return "markdown" if markdown else "csv" if csv else "rich"
