"""CLI options defined once: those shared by every command that opens a dataset (info, run, compare) or
prints a table (eval-ate, eval-mesh, compare), and each command's own as module-level aliases, so that a
command's signature is one line per option."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from nfslam.comparison import METHODS
from nfslam.datasets import DATASETS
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


# No "a:b:step" in text rich prints: ":b:" is an emoji code.
FRAMES_HELP = (
    "Frame range START:STOP (Python slice, STOP excluded), or START:STOP:STEP to run every STEP-th scan as if "
    "consecutive (fast motion on real data; its run directory is <name>-every<STEP>-<method>)."
)
FramesOpt = Annotated[str | None, typer.Option("--frames", help=FRAMES_HELP)]


ConfigOpt = Annotated[
    str | None,
    typer.Option(
        "--config",
        "-c",
        help="nfslam preset, shipped with the package (configs/): kitti, maicity, synthetic, synthetic-map, tiny, "
        "paper, fast; or a YAML file (`base: PRESET` extends one). "
        "Default: kitti for KITTI (simulated sequences too), maicity for MaiCity, synthetic otherwise.",
    ),
]
MarkdownOpt = Annotated[bool, typer.Option("--markdown", help="Print the table as Markdown instead.")]
CsvOpt = Annotated[bool, typer.Option("--csv", help="Print the table as CSV (full precision) instead.")]


def table_style(markdown: bool, csv: bool) -> str:
    """The `evaluation.tables` style the two flags ask for."""
    if markdown and csv:
        raise InputError(None, "give --markdown or --csv, not both")
    return "markdown" if markdown else "csv" if csv else "rich"


# -- nfslam run ------------------------------------------------------------------------------------------
PosesOpt = Annotated[
    str | None,
    typer.Option(
        "--poses",
        help="Map with known poses: 'gt' (the dataset's ground truth) or a KITTI/TUM pose file in the "
        "frame of the dataset's ground-truth file (as a run's poses_kitti.txt), one pose per scan.",
    ),
]
RunOutputOpt = Annotated[Path, typer.Option("--output", "-o", help="Folder the run directory is created in.")]
TagOpt = Annotated[str | None, typer.Option("--tag", help="Suffix of the run directory name.")]
OverwriteOpt = Annotated[bool, typer.Option("--overwrite", help="Replace an existing run directory.")]
ResumeOpt = Annotated[
    bool, typer.Option("--resume", help="Continue a killed or interrupted run from its last checkpoint.")
]
CheckpointEveryOpt = Annotated[
    int,
    typer.Option(
        "--checkpoint-every",
        help="Frames between checkpoints, at least (0: none); more where writing would exceed 3 % of the time.",
    ),
]
DeviceOpt = Annotated[str | None, typer.Option("--device", help="cpu or cuda. Overrides config key device.")]
MeshOpt = Annotated[bool, typer.Option("--mesh/--no-mesh", help="Write mesh.ply after the last frame.")]
MeshResolutionOpt = Annotated[
    float | None,
    typer.Option("--mesh-resolution", help="Marching-cubes cell size (m). Default: field.resolution."),
]
MeshLevelsOpt = Annotated[
    int | None,
    typer.Option("--mesh-levels", help="Mesh only the N coarsest levels' prediction (default: all)."),
]
ColorByLevelOpt = Annotated[
    bool,
    typer.Option("--color-by-level", help="Colour the mesh by what the finer levels add to the coarsest."),
]
ResolutionOpt = Annotated[
    float | None, typer.Option("--resolution", help="Finest level edge (m). Overrides config key field.resolution.")
]
LevelsOpt = Annotated[int | None, typer.Option("--levels", help="Learnable levels. Overrides config key field.levels.")]
ItersOpt = Annotated[
    int | None, typer.Option("--iters", help="Mapping iterations per frame. Overrides config key mapping.iters.")
]
BatchSizeOpt = Annotated[
    int | None,
    typer.Option("--batch-size", help="Samples per iteration. Overrides config key mapping.batch_size."),
]
VoxelSizeOpt = Annotated[
    float | None,
    typer.Option("--voxel-size", help="Scan down-sampling (m). Overrides config key mapping.voxel_size."),
]
LossOpt = Annotated[str | None, typer.Option("--loss", help="mse or bce. Overrides config key mapping.loss.")]
ReplayOpt = Annotated[
    bool | None,
    typer.Option("--replay/--no-replay", help="Replay near the sensor. Overrides config key mapping.replay.enabled."),
]
MinRangeOpt = Annotated[
    float | None, typer.Option("--min-range", help="Metres. Overrides config key preprocess.min_range.")
]
MaxRangeOpt = Annotated[
    float | None, typer.Option("--max-range", help="Metres. Overrides config key preprocess.max_range.")
]
SemanticsOpt = Annotated[
    bool | None,
    typer.Option(
        "--semantics/--no-semantics",
        help="Learn SemanticKITTI classes with the geometry (needs labels/*.label); the mesh is coloured "
        "by class and mesh_labels.npy written. Overrides config key semantics.enabled.",
    ),
]
LoopClosureOpt = Annotated[
    bool | None,
    typer.Option(
        "--loop-closure/--no-loop-closure",
        help="Close loops where the route returns: poses_kitti.txt holds the corrected poses, "
        "poses_odometry_kitti.txt the tracker's, loops.csv the loops. Overrides config key loop_closure.enabled.",
    ),
]
SemanticEncodingOpt = Annotated[
    str | None,
    typer.Option("--semantic-encoding", help="onehot or embedding. Overrides config key semantics.encoding."),
]

# -- nfslam compare --------------------------------------------------------------------------------------
CompareSeqOpt = Annotated[
    str | None,
    typer.Option(
        "--seq",
        "-s",
        help="Sequences, comma-separated: 00,05. Default: the loader's own (KITTI 00, MaiCity 01; the folder "
        "loader's --root is its one sequence).",
    ),
]
BaselinesOpt = Annotated[
    str, typer.Option("--baselines", "-b", help=f"Methods, comma-separated: {', '.join(METHODS)}.")
]
CompareOutputOpt = Annotated[Path, typer.Option("--output", "-o", help="Folder of run directories.")]
RerunOpt = Annotated[bool, typer.Option("--rerun", help="Run methods again even when their run exists.")]
BaselineConfigOpt = Annotated[
    Path | None, typer.Option("--baseline-config", help="Baseline parameters (default configs/baselines.yaml).")
]
WorkersOpt = Annotated[
    int,
    typer.Option(
        "--workers",
        min=0,
        help="Run the methods as tasks on a local Dask cluster of N processes, the cores divided among them "
        "(0: one after another in this process).",
    ),
]
SchedulerOpt = Annotated[
    str | None,
    typer.Option(
        "--scheduler",
        help="Submit the runs to the Dask scheduler at this address (e.g. tcp://host:8786); its workers must "
        "see the same paths (shared filesystem).",
    ),
]
MappingOpt = Annotated[
    bool,
    typer.Option(
        "--mapping",
        help="The mapping table (the paper's Table II) on one sequence instead: nfslam with its own and with "
        "ground-truth poses, TSDF fusion at ground-truth and KISS-ICP poses; meshes evaluated as eval-mesh does "
        "(--baselines is not used).",
    ),
]
GtMapOpt = Annotated[
    Path | None,
    typer.Option(
        "--gt-map",
        help="With --mapping: the ground-truth mesh or point cloud to evaluate against (default: the dataset's "
        "map, e.g. the simulator's gt_mesh.ply), in the LiDAR frame of the sequence's first scan.",
    ),
]

# -- nfslam eval-ate and eval-mesh -----------------------------------------------------------------------
SaveOpt = Annotated[
    bool, typer.Option("--save/--no-save", help="Write the figures into each run directory's metrics.json.")
]
AtePathsArg = Annotated[
    list[Path],
    typer.Argument(
        help="Run directories, folders of them (searched recursively), or pose files (these need --gt).",
        show_default=False,
    ),
]
AteGtOpt = Annotated[
    Path | None,
    typer.Option(
        "--gt",
        help="Ground-truth pose file (KITTI 3×4 or TUM). Required for pose files; for run directories it "
        "replaces the dataset's own ground truth (sliced to the run's frame range when longer).",
    ),
]
PoseFormatOpt = Annotated[str, typer.Option("--format", help="Pose file format: auto (detected), kitti or tum.")]
AlignOpt = Annotated[
    str,
    typer.Option(
        "--align",
        help="Alignment before ATE: se3 (Umeyama, as evo_ape -a), sim3 (with scale, as -as), origin "
        "(first poses), none.",
    ),
]
AllowPartialOpt = Annotated[
    bool,
    typer.Option("--allow-partial", help="Evaluate the common prefix when pose counts differ."),
]
MaxDiffOpt = Annotated[
    float, typer.Option("--t-max-diff", help="TUM files: largest timestamp difference to associate (s).")
]
PlotOpt = Annotated[
    bool, typer.Option("--plot", help="Write ate.png per run: top view coloured by error, error over distance.")
]
PlotDirOpt = Annotated[
    Path | None,
    typer.Option(
        "--plot-dir",
        help="Folder for the plots (default: each run directory; for pose files the current folder).",
    ),
]
MeshPredsArg = Annotated[
    list[Path],
    typer.Argument(
        help="Predicted meshes or point clouds (PLY), or run directories holding mesh.ply (or folders of them).",
        show_default=False,
    ),
]
MeshGtOpt = Annotated[
    Path | None,
    typer.Option(
        "--gt",
        help="Ground-truth mesh or point cloud. Default for run directories: the dataset's map "
        "(simulator gt_cloud.ply / gt_mesh.ply, MaiCity gt_map_pc_mai.ply), assumed in the run's LiDAR "
        "world frame.",
    ),
]
VoxelOpt = Annotated[float, typer.Option("--voxel", help="Voxel down-sampling of both sides (m); 0: off.")]
AccTruncOpt = Annotated[
    float, typer.Option("--acc-trunc", help="Accuracy ignores predicted points farther than this (m).")
]
CompTruncOpt = Annotated[
    float, typer.Option("--comp-trunc", help="Completeness clamps ground-truth distances at this (m).")
]
ThresholdOpt = Annotated[
    float, typer.Option("--threshold", help="Precision / recall / F-score distance threshold (m).")
]
CropOpt = Annotated[
    bool, typer.Option("--crop/--no-crop", help="Crop the prediction to the ground truth's bounding box.")
]
CropMarginOpt = Annotated[float, typer.Option("--crop-margin", help="Enlarge the crop box by this on every axis (m).")]
SampleDensityOpt = Annotated[float, typer.Option("--sample-density", help="Mesh sampling density (points per m²).")]
SamplePointsOpt = Annotated[
    int | None, typer.Option("--sample-points", help="Sample exactly this many points per mesh instead.")
]
MaxPointsOpt = Annotated[
    int,
    typer.Option("--max-points", help="Most points sampled at once (larger meshes: in down-sampled pieces)."),
]
SeedOpt = Annotated[int, typer.Option("--seed", help="Seed of the uniform mesh sampler.")]
SaveErrorsOpt = Annotated[
    Path | None,
    typer.Option("--save-errors", help="Write the evaluated predicted points coloured by error (PLY)."),
]
SemanticEvalOpt = Annotated[
    bool,
    typer.Option(
        "--semantics",
        help="Also per-class and mean IoU of the class-labelled mesh (a run made with --semantics --mesh) "
        "against labelled ground truth (simulator gt_cloud.label, else the run's labelled scans at "
        "ground-truth poses), by nearest-neighbour transfer.",
    ),
]
SemanticPlotOpt = Annotated[
    Path | None,
    typer.Option("--semantic-plot", help="With --semantics: write a top view of the class-coloured mesh (PNG)."),
]
SemanticMaxDistOpt = Annotated[
    float,
    typer.Option("--semantic-max-dist", help="Ground-truth points farther from the mesh are unmapped (m)."),
]

# -- nfslam simulate -------------------------------------------------------------------------------------
SimOutArg = Annotated[Path, typer.Argument(help="Root folder to create (KITTI layout: sequences/00, poses/00.txt).")]
SimPresetOpt = Annotated[str, typer.Option("--preset", help="tiny (seconds, for tests) or town (a loop, ~560 scans).")]
SimSeedOpt = Annotated[int | None, typer.Option("--seed", help="Random seed for the scene and the sensor noise.")]
SimFramesOpt = Annotated[
    str | None,
    typer.Option(
        "--frames",
        help="N scans, or a cut A:B (A: to the end) of the route's or trajectory's frames, re-based so frame A "
        "is the identity (default: the preset's count, or the whole trajectory file).",
    ),
]
AzimuthStepsOpt = Annotated[int | None, typer.Option("--azimuth-steps", help="Columns per revolution.")]
SimMaxRangeOpt = Annotated[float | None, typer.Option("--max-range", help="Maximum range in metres.")]
NoiseOpt = Annotated[float | None, typer.Option("--noise", help="Range noise sigma in metres.")]
DropoutOpt = Annotated[float | None, typer.Option("--dropout", help="Fraction of returns randomly dropped.")]
MotionDistortionOpt = Annotated[
    bool | None,
    typer.Option(
        "--motion-distortion/--no-motion-distortion",
        help="Cast each column from the pose at its own time (and write point_times/).",
    ),
]
PoseSweepTimeOpt = Annotated[
    float | None,
    typer.Option(
        "--pose-sweep-time",
        help="With motion distortion: where in the sweep (0-1) the frame pose is taken; KISS-ICP 1.3 uses 1.",
    ),
]
SpeedOpt = Annotated[float | None, typer.Option("--speed", metavar="M/S", help="Cruising speed on straights.")]
TurnSpeedOpt = Annotated[float | None, typer.Option("--turn-speed", metavar="M/S", help="Speed through turns.")]
TurnRadiusOpt = Annotated[
    float | None,
    typer.Option("--turn-radius", metavar="M", help="Corner radius (yaw rate = turn speed / radius)."),
]
StartSpeedOpt = Annotated[float | None, typer.Option("--start-speed", metavar="M/S", help="Speed at the first scan.")]
VibrationOpt = Annotated[
    float | None,
    typer.Option("--vibration", metavar="DEG", help="Per-frame roll/pitch jitter of the sensor (std, degrees)."),
]
GradeOpt = Annotated[
    float | None,
    typer.Option("--grade", metavar="FRACTION", help="Road grade along the route's first leg (0.08 = 8 %)."),
]
RepeatPeriodOpt = Annotated[
    float | None,
    typer.Option(
        "--repeat-period",
        metavar="M",
        help="With --trajectory: the buildings, gaps, cars, poles and trees repeat identically every M metres "
        "in world x and y (look-alike places, for loop-closure tests).",
    ),
]
TrajectoryOpt = Annotated[
    Path | None,
    typer.Option(
        "--trajectory",
        metavar="FILE",
        help="Drive this KITTI (3x4, camera frame) or TUM pose file instead of the street grid: one scan per "
        "pose, a procedural street built around the path.",
    ),
]
SimCalibOpt = Annotated[
    Path | None,
    typer.Option(
        "--calib",
        metavar="FILE",
        help="KITTI calib.txt whose Tr takes a KITTI trajectory's camera poses to the LiDAR "
        "(default: the simulator's own Tr).",
    ),
]
ForceOpt = Annotated[bool, typer.Option("--force", help="Replace OUT if it exists.")]
