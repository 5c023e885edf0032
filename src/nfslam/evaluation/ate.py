"""Trajectory accuracy: ATE and RPE through evo's own metric code, plus the KITTI drift.

evo is the reference users check against (`evo_ape kitti gt est -a`), so the alignment
(`PosePath3D.align` = Umeyama), the metrics (`metrics.APE` / `metrics.RPE`) and the timestamp association
(`sync.associate_trajectories`) are evo's, called the way `evo_ape` calls them; only the KITTI segment
drift, which evo lacks, is nfslam's own (`drift.py`).

Two sources of pairs:
- a run directory: the estimate is `poses_kitti.txt` (already in the ground-truth file's frame), the
  ground truth the dataset's own pose file (re-opened from run.yaml) restricted to the run's rows
  (`Run.rows`: the frame range, or every step-th row for a run on a strided view, `--frames a:b:step`);
  with a TUM `--gt`, `poses_tum.txt` is associated to it by timestamp instead;
- a pose file and `--gt`: both KITTI (matched by row) or both TUM (matched by timestamp).

RPE and drift are computed on the aligned estimate: for se3/origin/none that is the same as on the raw
one (both are invariant to a rigid transform of the whole estimate, which is why the KITTI devkit needs
no alignment); with sim3 they include the scale correction.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from nfslam.datasets import FRAMES_OPTION
from nfslam.datasets.base import span_text
from nfslam.datasets.posefile import read_poses
from nfslam.errors import InputError
from nfslam.evaluation.drift import DriftResult, kitti_drift
from nfslam.results import POSES_KITTI, POSES_ODOMETRY_KITTI, POSES_ODOMETRY_TUM, POSES_TUM, Run

ALIGNMENTS = ("se3", "sim3", "origin", "none")
DRIFT_MIN_PATH_M = 100.0  # the shortest KITTI segment; below it no drift segment fits
STAT_KEYS = ("rmse", "mean", "median", "std", "min", "max")


@dataclass
class TrajectoryPair:
    """Ground truth and estimate, associated pose by pose, with the labels the tables print."""

    gt: np.ndarray  # (N, 4, 4), the ground-truth file's frame
    est: np.ndarray  # (N, 4, 4), same frame
    name: str
    method: str
    dataset: str | None = None
    sequence: str | None = None
    gt_file: Path | None = None
    est_file: Path | None = None
    run_dir: Path | None = None
    stamps: np.ndarray | None = None
    fps: float | None = None
    notes: list[str] = field(default_factory=list)
    metrics_key: str = "ate"  # where metrics.json keeps the result: "ate", or "ate_odometry" beside it


@dataclass
class AteResult:
    """Everything eval-ate reports for one pair; `as_dict` is what goes into metrics.json under "ate"."""

    pair: TrajectoryPair
    align: str
    ate: dict[str, float]
    path_length: float
    rpe_t: dict[str, float] | None
    rpe_r_deg: dict[str, float] | None
    drift: DriftResult | None
    scale: float
    alignment: np.ndarray | None  # 4×4 (scaled) transform applied to the estimate
    errors: np.ndarray  # per-pose position error after alignment
    gt_xyz: np.ndarray
    est_xyz: np.ndarray  # aligned
    distances: np.ndarray  # distance travelled along the ground truth

    @property
    def frames(self) -> int:
        return len(self.errors)

    @property
    def ate_percent(self) -> float | None:
        return None if self.path_length <= 0 else self.ate["rmse"] / self.path_length * 100.0

    def as_dict(self) -> dict:
        p = self.pair
        return {
            "align": self.align,
            "frames": self.frames,
            "gt_file": None if p.gt_file is None else str(p.gt_file),
            "est_file": None if p.est_file is None else str(p.est_file),
            "ate_m": self.ate,
            "ate_percent": self.ate_percent,
            "path_length_m": self.path_length,
            "rpe_t_m": self.rpe_t,
            "rpe_r_deg": self.rpe_r_deg,
            "rpe_delta_frames": 1,
            "drift": None if self.drift is None else self.drift.as_dict(),
            "scale": self.scale,
            "alignment": None if self.alignment is None else self.alignment.tolist(),
            "fps": p.fps,
            "notes": list(p.notes),
        }


def _stats(metric: object) -> dict[str, float]:
    from evo.core.metrics import StatisticsType

    return {k: float(metric.get_statistic(StatisticsType(k))) for k in STAT_KEYS}  # type: ignore[attr-defined]


def evaluate_pair(pair: TrajectoryPair, align: str = "se3") -> AteResult:
    """ATE after `align`, per-frame RPE and KITTI drift of one associated pair, all through evo."""
    from evo.core import lie_algebra, metrics
    from evo.core.geometry import GeometryException
    from evo.core.trajectory import PosePath3D

    if align not in ALIGNMENTS:
        raise InputError(None, f"unknown alignment '{align}' (use one of {', '.join(ALIGNMENTS)})")
    n = len(pair.est)
    where = pair.est_file or pair.run_dir
    if n == 0:
        raise InputError(where, "no poses to evaluate")
    if align in ("se3", "sim3") and n < 3:
        raise InputError(where, f"{align} alignment needs at least 3 poses, the estimate has {n}")

    traj_ref = PosePath3D(poses_se3=list(pair.gt))
    traj_est = PosePath3D(poses_se3=list(pair.est))
    aligned = copy.deepcopy(traj_est)
    scale, alignment = 1.0, None
    try:
        if align in ("se3", "sim3"):
            r, t, s = aligned.align(traj_ref, correct_scale=align == "sim3")
            scale, alignment = float(s), lie_algebra.sim3(r, t, s)
        elif align == "origin":
            alignment = aligned.align_origin(traj_ref)
    except GeometryException as exc:
        raise InputError(where, f"cannot align the trajectories: {exc}") from None

    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((traj_ref, aligned))

    rpe_t = rpe_r = None
    if n >= 2:
        rpe_trans = metrics.RPE(metrics.PoseRelation.translation_part, delta=1, delta_unit=metrics.Unit.frames)
        rpe_trans.process_data((traj_ref, aligned))
        rpe_rot = metrics.RPE(metrics.PoseRelation.rotation_angle_deg, delta=1, delta_unit=metrics.Unit.frames)
        rpe_rot.process_data((traj_ref, aligned))
        rpe_t, rpe_r = _stats(rpe_trans), _stats(rpe_rot)

    path_length = float(traj_ref.path_length)
    drift = None
    if path_length >= DRIFT_MIN_PATH_M:
        drift = kitti_drift(np.asarray(traj_ref.poses_se3), np.asarray(aligned.poses_se3))
    return AteResult(
        pair=pair,
        align=align,
        ate=_stats(ape),
        path_length=path_length,
        rpe_t=rpe_t,
        rpe_r_deg=rpe_r,
        drift=drift,
        scale=scale,
        alignment=alignment,
        errors=np.asarray(ape.error, dtype=np.float64),
        gt_xyz=np.asarray(traj_ref.positions_xyz),
        est_xyz=np.asarray(aligned.positions_xyz),
        distances=np.asarray(traj_ref.distances),
    )


# -- pairing ------------------------------------------------------------------------------------------------


def _match_counts(
    gt: np.ndarray, est: np.ndarray, gt_file: Path, est_file: Path, allow_partial: bool, what: str = ""
) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Row-matched KITTI poses: equal counts, or the common prefix with `allow_partial`."""
    if len(gt) == len(est):
        return gt, est, []
    if not allow_partial:
        raise InputError(
            est_file,
            f"has {len(est)} poses but the ground truth {gt_file} has {len(gt)}{what} "
            "(pass --allow-partial to evaluate the common prefix)",
        )
    n = min(len(gt), len(est))
    return gt[:n], est[:n], [f"partial: first {n} of {len(est)} estimated / {len(gt)} ground-truth poses"]


def _associate(
    gt: np.ndarray,
    gt_stamps: np.ndarray,
    est: np.ndarray,
    est_stamps: np.ndarray,
    gt_file: Path,
    est_file: Path,
    max_diff: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """TUM pairs, associated by timestamp with evo's `sync.associate_trajectories`."""
    from evo.core import sync
    from evo.core.trajectory import PoseTrajectory3D

    traj_gt = PoseTrajectory3D(poses_se3=list(gt), timestamps=gt_stamps)
    traj_est = PoseTrajectory3D(poses_se3=list(est), timestamps=est_stamps)
    try:
        traj_gt, traj_est = sync.associate_trajectories(traj_gt, traj_est, max_diff=max_diff)
    except sync.SyncException as exc:
        raise InputError(est_file, f"no timestamps match {gt_file} within {max_diff} s: {exc}") from None
    notes = []
    if traj_est.num_poses < len(est):
        notes.append(f"associated {traj_est.num_poses} of {len(est)} estimated poses by timestamp")
    return (
        np.asarray(traj_gt.poses_se3),
        np.asarray(traj_est.poses_se3),
        np.asarray(traj_est.timestamps),
        notes,
    )


def pair_from_files(
    est_file: Path, gt_file: Path, fmt: str = "auto", allow_partial: bool = False, max_diff: float = 0.01
) -> TrajectoryPair:
    """A pose file against a ground-truth file: both KITTI (by row) or both TUM (by timestamp)."""
    est_file, gt_file = Path(est_file), Path(gt_file)
    gt, gt_stamps = read_poses(gt_file, fmt)
    est, est_stamps = read_poses(est_file, fmt)
    if (gt_stamps is None) != (est_stamps is None):
        est_fmt, gt_fmt = ("TUM", "KITTI") if gt_stamps is None else ("KITTI", "TUM")
        raise InputError(
            est_file, f"is in {est_fmt} format but the ground truth {gt_file} is {gt_fmt}: give both in one format"
        )
    stamps = None
    if gt_stamps is None:
        gt, est, notes = _match_counts(gt, est, gt_file, est_file, allow_partial)
    else:
        gt, est, stamps, notes = _associate(gt, gt_stamps, est, est_stamps, gt_file, est_file, max_diff)
    return TrajectoryPair(
        gt=gt,
        est=est,
        name=est_file.name,
        method=est_file.stem,
        gt_file=gt_file,
        est_file=est_file,
        stamps=stamps,
        notes=notes,
    )


def _dataset_label(info: dict) -> str | None:
    """What the table calls the dataset: the sequence name less its id (`sim-town` for `sim-town-00`, and
    for a strided view's `sim-town-00-every3`)."""
    name, seq = str(info.get("name") or ""), info.get("sequence")
    if seq is not None:
        head, sep, tail = name.rpartition(f"-{seq}")
        if sep and (not tail or tail.startswith("-every")):
            return head
    return info.get("dataset")


def _sequence_label(info: dict) -> str | None:
    """The table's sequence id; a strided run's also says which scans (`00 (0:25:3)`), so that it never
    reads as a contiguous run of the same sequence."""
    seq = info.get("sequence")
    if seq is None:
        return None
    stride = (info.get("options") or {}).get(FRAMES_OPTION)
    return str(seq) if stride is None else f"{seq} ({stride})"


def _rows_text(rows: range) -> str:
    return f"[{rows.start}, {rows.stop})" if rows.step == 1 else span_text(rows)


def pair_from_run(
    run: Run,
    gt_file: Path | None = None,
    fmt: str = "auto",
    allow_partial: bool = False,
    max_diff: float = 0.01,
    odometry: bool = False,
) -> TrajectoryPair:
    """A run directory against its dataset's ground truth (or `gt_file`), restricted to its frame range;
    with `odometry`, the odometry's poses of a run that closed loops (`poses_odometry_*`) instead."""
    if gt_file is None:
        seq = run.sequence()
        if seq.gt_pose_file is None:
            raise InputError(
                run.run_dir, f"the run's dataset ({seq.name} at {seq.root}) has no ground truth; pass --gt FILE"
            )
        gt_file = Path(seq.gt_pose_file)
    gt_file = Path(gt_file)
    gt, gt_stamps = read_poses(gt_file, fmt)
    rows = run.rows
    kitti_name, tum_name = (POSES_ODOMETRY_KITTI, POSES_ODOMETRY_TUM) if odometry else (POSES_KITTI, POSES_TUM)
    est_file = run.run_dir / kitti_name
    poses = read_poses(est_file, "kitti")[0] if odometry else run.poses
    stamps = None
    if gt_stamps is None:
        what = ""
        if len(rows) and len(gt) > rows[-1] and rows != range(len(gt)):
            gt = gt[np.asarray(rows)]  # a ground truth for the whole sequence: take the run's rows
            what = f" for the run's frames {_rows_text(rows)}"
        gt, est, notes = _match_counts(gt, poses, gt_file, est_file, allow_partial, what)
    else:
        est_file = run.run_dir / tum_name
        est, est_stamps = read_poses(est_file, "tum")
        if est_stamps is None:  # pragma: no cover - read_poses(…, "tum") always gives stamps
            raise InputError(est_file, "has no timestamps")
        gt, est, stamps, notes = _associate(gt, gt_stamps, est, est_stamps, gt_file, est_file, max_diff)
    status = run.info.get("status")
    if status != "complete":
        notes.append(f"run status: {status}")
    return TrajectoryPair(
        gt=gt,
        est=est,
        name=f"{run.name} (odometry)" if odometry else run.name,
        method=f"{run.method} (odometry)" if odometry else run.method,
        dataset=_dataset_label(run.info),
        sequence=_sequence_label(run.info),
        gt_file=gt_file,
        est_file=est_file,
        run_dir=run.run_dir,
        stamps=stamps,
        fps=run.fps(),
        notes=notes,
        metrics_key="ate_odometry" if odometry else "ate",
    )


__all__ = [
    "ALIGNMENTS",
    "AteResult",
    "TrajectoryPair",
    "evaluate_pair",
    "pair_from_files",
    "pair_from_run",
]
