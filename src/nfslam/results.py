"""The run directory contract: what `nfslam run` (and the baselines) write, and what every evaluator reads.

A run lives in `results/<dataset>-<seq>-<method>[-tag]/`:

- `poses_kitti.txt`: one 3×4 row per frame, in the frame of the dataset's own ground-truth file
  (`Sequence.to_gt_file_frame`), so `evo_ape kitti <gt file> poses_kitti.txt` works without conversion;
- `poses_tum.txt`: the same poses with the sequence's timestamps (`t x y z qx qy qz qw`);
- `timings.csv`: `frame,track_ms,map_ms,points,flags,map_mib,loop_ms,loop_graph_ms`, one row per frame
  (`map_mib`: the map's memory after the frame, 0 for methods without a map; `loop_ms`: loop search,
  verification and pose-graph optimisation, of which `loop_graph_ms` the pose graph; files without the
  last columns still read);
- with loop closure: `poses_kitti.txt`/`poses_tum.txt` hold the corrected poses once the run ends (the
  odometry's while it runs), `poses_odometry_kitti.txt`/`poses_odometry_tum.txt` the odometry's, and
  `loops.csv` every loop candidate registered (`node,place,distance,fitness,rmse,correction,accepted,
  weight,kind`: accepted by verification, then kept (1) or dropped (0) as an outlier by the pose graph;
  kind `loop`, or `anchor` for an earlier scan tracked again in the field, `nfslam.loops.anchor`), and
  with anchors `anchors.csv`, each anchor's measurement (frames, the tracker's fit, T_place_node), which
  `nfslam close-loops` replays as measured;
- `run.yaml`: how to re-open the dataset (loader, absolute root, sequence, loader options, frame range
  `[start, stop)`), the method, tag, fully resolved config, package versions, status and times. A run on a
  strided view (`--frames a:b:step`) records the view: `options.frames: a:b:step`, its name
  (`kitti-00-every3`) and a frame range of the view's frames, so `Run.rows` maps each pose row back to
  the ground-truth file's row;
- `mesh.ply` (optional) and `metrics.json` (written by the evaluators, merged by key).

Poses, timings and the run.yaml status are written as frames finish (each line flushed), so a killed run
still leaves a directory the evaluators can read; files rewritten whole go through `atomic_path` (a
temporary name, then `os.replace`), so a reader never sees half a file.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import datetime as _dt
import inspect
import io
import json
import os
import re
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml

from nfslam.datasets import DATASETS, FRAMES_OPTION, Sequence, open_sequence
from nfslam.datasets.base import recorded_rows
from nfslam.errors import InputError
from nfslam.interrupts import interrupts_deferred

if TYPE_CHECKING:  # open3d is heavy to import; only write_mesh needs it
    import open3d

RUN_FILE = "run.yaml"
POSES_KITTI = "poses_kitti.txt"
POSES_TUM = "poses_tum.txt"
TIMINGS = "timings.csv"
MESH = "mesh.ply"
METRICS = "metrics.json"
POSES_ODOMETRY_KITTI = "poses_odometry_kitti.txt"
POSES_ODOMETRY_TUM = "poses_odometry_tum.txt"
LOOPS = "loops.csv"
ANCHORS = "anchors.csv"
LOOP_COLUMNS = ("node", "place", "distance", "fitness", "rmse", "correction", "accepted", "weight", "kind")
# anchors.csv: each anchor's measurement (`nfslam.loops.anchor`), which a replay of the run's loops cannot
# make again without the field: frames, the tracker's fit, and T_place_node row-major (3×4; empty if refused)
ANCHOR_POSE = tuple(f"t{r}{c}" for r in range(3) for c in range(4))
ANCHOR_COLUMNS = ("node", "place", "fitness", "rmse", "accepted", *ANCHOR_POSE)
TIMING_COLUMNS = ("frame", "track_ms", "map_ms", "points", "flags", "map_mib", "loop_ms", "loop_graph_ms")
STATUSES = ("running", "complete", "interrupted", "failed")
CHECKPOINT_FILE = "checkpoint.pt"  # nfslam.checkpoint.CHECKPOINT, named here without importing torch
RUN_FILES = (
    RUN_FILE, POSES_KITTI, POSES_TUM, TIMINGS, MESH, METRICS, "ate.png", CHECKPOINT_FILE, POSES_ODOMETRY_KITTI,
    POSES_ODOMETRY_TUM, LOOPS, "ate_odometry.png",
)  # fmt: skip
_VERSIONED = {
    "nfslam": ("nfslam",),
    "torch": ("torch",),
    "open3d": ("open3d", "open3d-cpu"),
    "kiss-icp": ("kiss-icp", "kiss_icp"),
    "genz-icp": ("genz-icp", "genz_icp"),
    "evo": ("evo",),
    "numpy": ("numpy",),
}


def _slug(text: str) -> str:
    """A name safe as one path component: no separators or spaces, so tags cannot escape `results/`."""
    slug = re.sub(r"[^A-Za-z0-9._+=-]+", "_", str(text)).strip("._")
    if not slug:
        raise ValueError(f"'{text}' gives an empty run directory name component")
    return slug


def run_dir_name(sequence: Sequence, method: str, tag: str | None = None) -> str:
    """`<dataset>-<seq>-<method>[-tag]`, e.g. `kitti-00-nfslam-fast`."""
    parts = [sequence.name, method] + ([tag] if tag else [])
    return "-".join(_slug(p) for p in parts)


def package_versions() -> dict[str, str | None]:
    """Installed versions, read from package metadata so that torch and open3d need not be imported."""
    from importlib.metadata import PackageNotFoundError, version

    out: dict[str, str | None] = {}
    for key, dists in _VERSIONED.items():
        out[key] = None
        for dist in dists:
            try:
                out[key] = version(dist)
                break
            except PackageNotFoundError:
                continue
    return out


def to_plain(value: Any) -> Any:
    """YAML/JSON-safe copy of a config value: paths to str, numpy to Python, dataclasses to dicts."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return to_plain(dataclasses.asdict(value))
    if isinstance(value, dict):
        return {str(k): to_plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, set)):
        return [to_plain(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, np.ndarray):
        return to_plain(value.tolist())
    if isinstance(value, np.generic):
        return to_plain(value.item())
    if isinstance(value, float) and not np.isfinite(value):
        return None  # JSON has no NaN/inf; a missing figure reads as null
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if hasattr(value, "model_dump"):  # pydantic-like config objects
        return to_plain(value.model_dump())
    return str(value)


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).astimezone().isoformat(timespec="seconds")


@contextlib.contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """A temporary name to write the whole of `path` under; renamed onto `path` when the block ends
    without an error, deleted in any case, so that a reader (or a killed writer) never leaves half a file.

    The name lies in the same folder (a rename within one file system is atomic) and ends in `path`'s
    suffix, because writers such as Open3D and matplotlib choose the format by it."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}{path.suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def atomic_write_text(path: Path, text: str) -> None:
    """Write a whole text file atomically (`atomic_path`), synced to the disk before the rename."""
    with atomic_path(path) as tmp, open(tmp, "w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())


def _dump_yaml(data: dict) -> str:
    return yaml.safe_dump(to_plain(data), sort_keys=False, default_flow_style=False, allow_unicode=True)


def _loader_kwargs(dataset: str, options: dict) -> dict:
    """The loader options its constructor accepts: loaders also report derived facts (e.g. `simulated`).
    A strided view's `frames` is kept: `open_sequence` takes it, not the loader."""
    cls = DATASETS.get(dataset)
    if cls is None:
        return dict(options)
    params = inspect.signature(cls.__init__).parameters
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        return dict(options)
    accepted = {k for k in params if k not in ("self", "root", "sequence")} | {FRAMES_OPTION}
    return {k: v for k, v in options.items() if k in accepted}


def _sequence_source(sequence: Sequence) -> dict:
    """How to re-open `sequence` with `open_sequence`: loader name, absolute root, sequence, options."""
    options = to_plain(dict(sequence.options))
    root = Path(sequence.root).resolve()
    seq_arg: str | None = sequence.sequence
    if sequence.dataset == "folder":
        # A folder sequence's root already is the scan folder (the sequence name is its basename), and
        # its pose file is a constructor argument rather than an option it reports.
        seq_arg = None
        if sequence.gt_pose_file is not None:
            options.setdefault("pose_file", str(Path(sequence.gt_pose_file).resolve()))
    return {"dataset": sequence.dataset, "root": str(root), "sequence": seq_arg, "options": options}


class RunWriter:
    """Writes one run directory frame by frame; use it as a context manager.

    `add_frame` appends to `poses_kitti.txt`, `poses_tum.txt` and `timings.csv` and flushes each line, so
    a run that is killed keeps every finished frame; `run.yaml` says `running` until `close()`, and the
    `with` block closes it with the status its ending gives (`ending_status`).
    """

    def __init__(
        self,
        run_dir: Path,
        sequence: Sequence,
        method: str,
        config: dict,
        frames: tuple[int, int] | None = None,
        tag: str | None = None,
        overwrite: bool = False,
        resume_frames: int | None = None,
    ) -> None:
        """`resume_frames=k` continues an existing run of the same method: its first k frames are kept
        (lines past them, written after the checkpoint the run resumes from, are dropped) and new frames
        are appended."""
        self.run_dir = Path(run_dir)
        self.sequence = sequence
        self.method = method
        self.tag = tag
        n = len(sequence)
        start, stop = (0, n) if frames is None else (int(frames[0]), int(frames[1]))
        if not 0 <= start < stop <= n:
            raise InputError(None, f"frame range [{start}, {stop}) is not inside the sequence's {n} frames")
        self.frames = (start, stop)
        self.count = 0
        self._closed = False

        if self.run_dir.exists() and not self.run_dir.is_dir():
            raise InputError(self.run_dir, "exists and is not a directory")
        if resume_frames is not None:
            self._reopen(config, int(resume_frames))
            return
        check_run_dir(self.run_dir, overwrite=overwrite)
        existing = _existing_run_files(self.run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        for f in existing:
            f.unlink()

        self.info: dict[str, Any] = {
            **_sequence_source(sequence),
            "name": sequence.name,
            "frames": [start, stop],
            "frames_done": 0,
            "method": method,
            "tag": tag,
            "gt_pose_file": None if sequence.gt_pose_file is None else str(Path(sequence.gt_pose_file).resolve()),
            "status": "running",
            "created": _now(),
            "finished": None,
            "versions": package_versions(),
            "config": to_plain(config),
        }
        self._write_info()
        # These stay open for the writer's lifetime (closed in `close`), line-buffered so each frame's
        # line reaches the disk as soon as it is written.
        self._kitti = open(self.run_dir / POSES_KITTI, "w", buffering=1)  # noqa: SIM115
        self._tum = open(self.run_dir / POSES_TUM, "w", buffering=1)  # noqa: SIM115
        self._timings = open(self.run_dir / TIMINGS, "w", buffering=1, newline="")  # noqa: SIM115
        self._timings.write(",".join(TIMING_COLUMNS) + "\n")

    def _reopen(self, config: dict, keep: int) -> None:
        try:
            info = yaml.safe_load((self.run_dir / RUN_FILE).read_text())
        except (OSError, yaml.YAMLError) as exc:
            raise InputError(self.run_dir / RUN_FILE, f"cannot resume: {str(exc).splitlines()[0]}") from None
        if not isinstance(info, dict) or info.get("method") != self.method:
            raise InputError(self.run_dir, f"cannot resume: it does not hold a '{self.method}' run")
        if list(info.get("frames") or []) != list(self.frames):
            raise InputError(self.run_dir, f"cannot resume: it was run on frames {info.get('frames')}")
        stride = (info.get("options") or {}).get(FRAMES_OPTION)
        if stride != self.sequence.options.get(FRAMES_OPTION):
            raise InputError(self.run_dir, f"cannot resume: it was run on the strided frames {stride}")
        for name, header in ((POSES_KITTI, 0), (POSES_TUM, 0), (TIMINGS, 1)):
            path = self.run_dir / name
            lines = path.read_text().splitlines(keepends=True) if path.is_file() else []
            if len(lines) < keep + header:
                raise InputError(path, f"holds {len(lines) - header} frames, fewer than the checkpoint's {keep}")
            atomic_write_text(path, "".join(lines[: keep + header]))
        self.info = {**info, "status": "running", "finished": None, "config": to_plain(config)}
        self.count = keep
        self._write_info()
        self._kitti = open(self.run_dir / POSES_KITTI, "a", buffering=1)  # noqa: SIM115
        self._tum = open(self.run_dir / POSES_TUM, "a", buffering=1)  # noqa: SIM115
        self._timings = open(self.run_dir / TIMINGS, "a", buffering=1, newline="")  # noqa: SIM115

    # -- writing -------------------------------------------------------------------------------------------
    def add_frame(
        self,
        index: int,
        pose: np.ndarray,
        track_ms: float = 0.0,
        map_ms: float = 0.0,
        points: int = 0,
        flags: str = "",
        map_mib: float = 0.0,
        loop_ms: float = 0.0,
        loop_graph_ms: float = 0.0,
    ) -> None:
        """Record frame `index`'s pose (4×4 `T_world_lidar`, nfslam's LiDAR world) and its timings.

        The LiDAR world is the one of `sequence.gt_poses` (sequence frame 0 at identity); a run on a frame
        range that starts from `gt_poses[start]` (as the baselines do) therefore stays comparable without
        alignment, while one that starts from identity needs `--align se3|origin` to be evaluated.
        Frames must come in order without gaps (`start, start+1, ...`): KITTI pose files are matched to
        the ground truth by row number (a strided view's frames are consecutive in the view).
        """
        if self._closed:
            raise RuntimeError("RunWriter is closed")
        expected = self.frames[0] + self.count
        if index != expected:
            raise ValueError(f"frame {index} added out of order: expected frame {expected}")
        if index >= self.frames[1]:
            raise ValueError(f"frame {index} is outside the run's range [{self.frames[0]}, {self.frames[1]})")
        pose = np.asarray(pose, dtype=np.float64)
        if pose.shape != (4, 4) or not np.isfinite(pose).all():
            raise ValueError(f"frame {index}: pose must be a finite 4×4 matrix, got shape {pose.shape}")
        # Each line is formatted whole, then written with one call and flushed (line buffering); the three
        # lines and the count are written together, a Ctrl-C or SIGTERM acting after them.
        kitti, tum = pose_lines(self.sequence, pose[None], np.array([index]))
        row = io.StringIO()
        csv.writer(row, lineterminator="\n").writerow(
            [index, f"{float(track_ms):.3f}", f"{float(map_ms):.3f}", int(points), flags, f"{float(map_mib):.3f}",
             f"{float(loop_ms):.3f}", f"{float(loop_graph_ms):.3f}"]
        )  # fmt: skip
        with interrupts_deferred():
            self._kitti.write(kitti)
            self._tum.write(tum)
            self._timings.write(row.getvalue())
            self.count += 1

    def replace_poses(self, poses: np.ndarray) -> None:
        """Keep the poses written so far as the odometry's (`poses_odometry_*`) and make `poses` (N, 4, 4),
        one per frame written, the run's poses: what a run with loop closure ends with."""
        if len(poses) != self.count:
            raise ValueError(f"replace_poses needs {self.count} poses, got {len(poses)}")
        with interrupts_deferred():
            for handle in (self._kitti, self._tum):
                handle.close()
            write_corrected_poses(self.run_dir, self.sequence, self.frames[0], poses)
            self._kitti = open(self.run_dir / POSES_KITTI, "a", buffering=1)  # noqa: SIM115
            self._tum = open(self.run_dir / POSES_TUM, "a", buffering=1)  # noqa: SIM115

    def write_mesh(self, mesh: open3d.geometry.TriangleMesh) -> Path:
        """Write `mesh.ply` atomically (`atomic_path`)."""
        import open3d as o3d

        path = self.run_dir / MESH
        with atomic_path(path) as tmp:
            if not o3d.io.write_triangle_mesh(str(tmp), mesh):
                raise OSError(f"Open3D could not write {tmp}")
        return path

    def close(self, status: str = "complete") -> None:
        """Close the pose and timing files and rewrite run.yaml with the status and frame count."""
        if status not in STATUSES:
            raise ValueError(f"status must be one of {STATUSES}, not '{status}'")
        if self._closed:
            return
        for f in (self._kitti, self._tum, self._timings):
            f.close()
        self._closed = True
        self.info["status"] = status
        self.info["frames_done"] = self.count
        self.info["finished"] = _now()
        self._write_info()

    def _write_info(self) -> None:
        atomic_write_text(self.run_dir / RUN_FILE, _dump_yaml(self.info))

    def __enter__(self) -> RunWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: Any) -> None:
        self.close(ending_status(exc))


def pose_lines(sequence: Sequence, poses: np.ndarray, indices: np.ndarray) -> tuple[str, str]:
    """The KITTI and TUM lines of `poses` (nfslam's LiDAR world) of `sequence`'s frames `indices`, in the
    frame of its ground-truth file, through evo's writers."""
    from evo.core.trajectory import PosePath3D, PoseTrajectory3D
    from evo.tools import file_interface

    file_poses = list(sequence.to_gt_file_frame(np.asarray(poses, dtype=np.float64)))
    kitti = io.StringIO()
    file_interface.write_kitti_poses_file(kitti, PosePath3D(poses_se3=file_poses))
    tum = io.StringIO()
    stamps = np.asarray(sequence.times, dtype=np.float64)[np.asarray(indices)]
    file_interface.write_tum_trajectory_file(tum, PoseTrajectory3D(poses_se3=file_poses, timestamps=stamps))
    return kitti.getvalue(), tum.getvalue()


def write_corrected_poses(run_dir: Path, sequence: Sequence, first: int, poses: np.ndarray) -> None:
    """Make `poses` (N, 4, 4, nfslam's LiDAR world, frames `first`, `first+1`, ...) the run's pose files,
    keeping those they replace as the odometry's (`poses_odometry_*`) unless the odometry's are there
    already (loops closed again start from the odometry, not from an earlier correction)."""
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4) or not np.isfinite(poses).all():
        raise ValueError(f"corrected poses must be finite (N, 4, 4), got shape {poses.shape}")
    kitti, tum = pose_lines(sequence, poses, np.arange(first, first + len(poses)))
    run_dir = Path(run_dir)
    for name, odometry, text in ((POSES_KITTI, POSES_ODOMETRY_KITTI, kitti), (POSES_TUM, POSES_ODOMETRY_TUM, tum)):
        if not (run_dir / odometry).is_file():
            atomic_write_text(run_dir / odometry, (run_dir / name).read_text())
        atomic_write_text(run_dir / name, text)


def _write_csv(path: Path, columns: tuple[str, ...], rows: list[tuple]) -> Path:
    """A header of `columns`, then `rows`, written atomically."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(columns)
    writer.writerows(rows)
    atomic_write_text(path, out.getvalue())
    return path


def write_anchors(run_dir: Path, rows: list[tuple]) -> Path:
    """`anchors.csv`: one row per anchor measured, in `ANCHOR_COLUMNS` order (atomically)."""
    return _write_csv(Path(run_dir) / ANCHORS, ANCHOR_COLUMNS, rows)


def read_anchors(run_dir: Path) -> list[dict[str, Any]]:
    """`anchors.csv`'s rows (none where the run measured no anchor): frames, fit, and the 4×4 relative
    pose (None where the anchor was refused)."""
    path = Path(run_dir) / ANCHORS
    if not path.is_file():
        return []
    rows = []
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            relative = None
            if r["accepted"] == "1":
                relative = np.eye(4)
                relative[:3] = np.array([float(r[k]) for k in ANCHOR_POSE]).reshape(3, 4)
            rows.append({"node": int(r["node"]), "place": int(r["place"]), "fitness": float(r["fitness"]),
                         "rmse": float(r["rmse"]), "relative": relative})  # fmt: skip
    return rows


def write_loops(run_dir: Path, rows: list[tuple]) -> Path:
    """`loops.csv`: one row per loop candidate registered, in `LOOP_COLUMNS` order (atomically)."""
    return _write_csv(Path(run_dir) / LOOPS, LOOP_COLUMNS, rows)


def ending_status(exc: BaseException | None) -> str:
    """How a run ended, in the one vocabulary of run.yaml: `complete` without an exception, `interrupted`
    for Ctrl-C and SIGTERM (`nfslam.interrupts.Terminated` is a KeyboardInterrupt), `failed` for any other.
    An interrupted run keeps its checkpoint for `--resume`; a failed one needs its cause fixed first."""
    if exc is None:
        return "complete"
    return "interrupted" if isinstance(exc, KeyboardInterrupt) else "failed"


def check_run_dir(run_dir: Path, overwrite: bool = False, resume: bool = False) -> None:
    """An InputError when `run_dir` cannot take a new run (with `resume`: has no checkpoint to continue).

    `nfslam run` calls it before any work starts, so that a conflict costs nothing and changes nothing;
    `RunWriter` checks a new run again. The message names the two flags that settle a conflict."""
    run_dir = Path(run_dir)
    if overwrite and resume:
        raise InputError(None, "give --overwrite (start again) or --resume (continue), not both")
    if run_dir.exists() and not run_dir.is_dir():
        raise InputError(run_dir, "exists and is not a directory")
    if resume and not (run_dir / CHECKPOINT_FILE).is_file():
        raise InputError(
            run_dir / CHECKPOINT_FILE, "no checkpoint to resume from (the run wrote none yet); --overwrite starts again"
        )
    if not (resume or overwrite) and _existing_run_files(run_dir):
        raise InputError(run_dir, _conflict(run_dir))


def _conflict(run_dir: Path) -> str:
    """What `run_dir` holds and the flag that settles it: --resume only where a run left a checkpoint."""
    what = _describe_existing(run_dir)
    if (run_dir / CHECKPOINT_FILE).is_file():
        return f"already holds an unfinished run ({what}): pass --resume to continue it or --overwrite to replace it"
    return f"already holds a run ({what}): pass --overwrite to replace it (--resume continues only an unfinished run)"


def _existing_run_files(run_dir: Path) -> list[Path]:
    return [run_dir / f for f in RUN_FILES if (run_dir / f).exists()]


def _describe_existing(run_dir: Path) -> str:
    try:
        info = yaml.safe_load((run_dir / RUN_FILE).read_text()) or {}
        return f"method {info.get('method')}, status {info.get('status')}"
    except (OSError, yaml.YAMLError, AttributeError):
        return "files of an earlier run"


@dataclasses.dataclass
class Run:
    """A run directory read back: what every evaluator works from."""

    run_dir: Path
    info: dict
    method: str
    poses: np.ndarray  # (N, 4, 4), as in poses_kitti.txt (the ground-truth file's frame)
    timings: dict[str, np.ndarray]

    @classmethod
    def load(cls, run_dir: Path) -> Run:
        """Read run.yaml, poses_kitti.txt and timings.csv; InputError for anything missing or unreadable."""
        from nfslam.datasets.posefile import read_poses

        run_dir = Path(run_dir)
        if not run_dir.is_dir():
            raise InputError(run_dir, "run directory does not exist")
        info_file = run_dir / RUN_FILE
        if not info_file.is_file():
            raise InputError(run_dir, f"not a run directory: no {RUN_FILE}")
        try:
            info = yaml.safe_load(info_file.read_text())
        except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
            raise InputError(info_file, f"cannot read: {str(exc).splitlines()[0]}") from None
        if not isinstance(info, dict):
            raise InputError(info_file, "is not a mapping of run facts")
        for key in ("dataset", "root", "method"):
            if key not in info:
                raise InputError(info_file, f"lacks the '{key}' entry")
        pose_file = run_dir / POSES_KITTI
        if not pose_file.is_file():
            raise InputError(run_dir, f"run directory holds no poses ({POSES_KITTI} missing)")
        if pose_file.stat().st_size == 0:
            raise InputError(pose_file, "holds no poses (the run finished no frame)")
        poses, _ = read_poses(pose_file, "kitti")
        return cls(run_dir=run_dir, info=info, method=str(info["method"]), poses=poses, timings=_read_timings(run_dir))

    @property
    def frames(self) -> tuple[int, int]:
        """The frame range `[start, stop)` the run was started on (it may have finished fewer)."""
        start, stop = self.info.get("frames") or (0, len(self.poses))
        return int(start), int(stop)

    @property
    def rows(self) -> range:
        """The ground-truth file's rows (scan numbers) the run's frame range covers: `frames` itself, or
        for a strided view (`options.frames`) the parent's scans it stands for. From run.yaml alone, so
        evaluating against a given ground-truth file needs no dataset on disk."""
        start, stop = self.frames
        stride = (self.info.get("options") or {}).get(FRAMES_OPTION)
        if stride is None:
            return range(start, stop)
        try:
            return recorded_rows(str(stride))[start:stop]
        except ValueError:
            raise InputError(self.run_dir / RUN_FILE, f"options.frames '{stride}' is not START:STOP:STEP") from None

    @property
    def name(self) -> str:
        return self.run_dir.name

    def sequence(self) -> Sequence:
        """Re-open the dataset the run was made on, with the same loader options."""
        options = _loader_kwargs(self.info["dataset"], dict(self.info.get("options") or {}))
        return open_sequence(self.info["dataset"], self.info["root"], self.info.get("sequence"), **options)

    def fps(self) -> float | None:
        """Frames per second over tracking, mapping and loop-closure time, or None when the run recorded no timings."""
        if not self.timings or "track_ms" not in self.timings:
            return None
        t = self.timings
        total_ms = float(np.sum(t["track_ms"]) + np.sum(t["map_ms"]) + np.sum(t["loop_ms"]))
        if total_ms <= 0:
            return None
        return len(self.timings["track_ms"]) / (total_ms / 1000.0)


def _read_timings(run_dir: Path) -> dict[str, np.ndarray]:
    path = run_dir / TIMINGS
    if not path.is_file():
        return {}
    try:
        with open(path, newline="") as f:
            rows = list(csv.reader(f))
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(path, f"cannot read: {exc}") from None
    if not rows:
        return {}
    header = rows[0]
    if tuple(header) not in (TIMING_COLUMNS[:n] for n in range(5, len(TIMING_COLUMNS) + 1)):  # older runs
        raise InputError(path, f"header is {','.join(header)}, expected {','.join(TIMING_COLUMNS)}")
    # a killed run may leave a partial last line; an old run resumed since has rows one column longer
    body = [r[: len(header)] for r in rows[1:] if len(r) >= len(header)]
    cols = list(zip(*body, strict=True)) if body else [() for _ in header]
    try:
        return {
            "frame": np.array(cols[0], dtype=np.int64),
            "track_ms": np.array(cols[1], dtype=np.float64),
            "map_ms": np.array(cols[2], dtype=np.float64),
            "points": np.array(cols[3], dtype=np.int64),
            "flags": np.array(cols[4], dtype=str),
            "map_mib": np.array(cols[5] if len(cols) > 5 else [0.0] * len(cols[0]), dtype=np.float64),
            "loop_ms": np.array(cols[6] if len(cols) > 6 else [0.0] * len(cols[0]), dtype=np.float64),
            "loop_graph_ms": np.array(cols[7] if len(cols) > 7 else [0.0] * len(cols[0]), dtype=np.float64),
        }
    except ValueError as exc:
        raise InputError(path, f"unreadable row: {exc}") from None


def is_run_dir(path: Path) -> bool:
    return (Path(path) / RUN_FILE).is_file()


def find_runs(path: Path) -> list[Path]:
    """PATH itself if it is a run directory, else every run directory below it (sorted)."""
    path = Path(path)
    if is_run_dir(path):
        return [path]
    if not path.is_dir():
        return []
    return sorted(p.parent for p in path.rglob(RUN_FILE) if p.is_file())


def runs_in(folder: Path) -> list[Path]:
    """`find_runs` for a folder the user named as holding runs: an InputError naming it when it holds none
    (what eval-ate and eval-mesh say alike for a folder)."""
    runs = find_runs(folder)
    if not runs:
        raise InputError(folder, f"holds no run directory (no {RUN_FILE} found in it or below it)")
    return runs


@contextlib.contextmanager
def _locked(folder: Path) -> Iterator[None]:
    """An advisory lock on the run folder itself (no lock file left behind), so that eval-ate and
    eval-mesh run at the same time do not lose each other's key in the read-merge-replace."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not on POSIX
        yield
        return
    fd = os.open(folder, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)


def write_metrics(run_dir: Path, key: str, metrics: dict) -> None:
    """Merge `{key: metrics}` into `metrics.json` atomically, keeping the other evaluators' keys."""
    run_dir = Path(run_dir)
    path = run_dir / METRICS
    with _locked(run_dir):
        data: dict = {}
        if path.is_file():
            try:
                data = json.loads(path.read_text())
            except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
                raise InputError(path, f"cannot merge into it: {str(exc).splitlines()[0]}") from None
            if not isinstance(data, dict):
                raise InputError(path, "is not a JSON object")
        data[key] = to_plain(metrics)
        atomic_write_text(path, json.dumps(data, indent=2, allow_nan=False) + "\n")


def read_metrics(run_dir: Path) -> dict:
    """metrics.json as a dict ({} when there is none)."""
    path = Path(run_dir) / METRICS
    if not path.is_file():
        return {}
    try:
        return json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(path, f"cannot read: {str(exc).splitlines()[0]}") from None
