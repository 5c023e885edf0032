"""The steps of a frame, and the only place that knows their order:

    load → preprocess → track → map → loop closure → record

Tracking is a step of its own (`Pipeline.track`): with known poses (ground truth or a pose file) it
returns the given pose; the pose optimiser goes in the same place later. Mapping trains the field with
that pose. Loop closure (`nfslam.loops.LoopCloser`) takes the tracked pose and scan and keeps a
corrected trajectory beside the odometry; the map and the tracker stay in the odometry's frame.
Recording (the run directory) is the frame loop's (`nfslam.frameloop.run_frames`, driving
`Pipeline.step`), so this module knows nothing about result formats.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np
import torch

from nfslam.datasets import Sequence
from nfslam.datasets.base import Frame
from nfslam.errors import InputError
from nfslam.field import NeuralField
from nfslam.frameloop import FrameRecord
from nfslam.geometry.crop import range_mask
from nfslam.geometry.deskew import deskew, sweep_motion
from nfslam.geometry.transforms import motion_size
from nfslam.loops import LoopCloser
from nfslam.loops.anchor import FieldAnchors
from nfslam.mapping import Mapper, MapStats
from nfslam.runconfig import FieldOptions, RunConfig
from nfslam.stageclock import StageClock


@dataclasses.dataclass
class FrameResult(FrameRecord):
    """One processed frame: what the run directory records (`points` after preprocessing, `map_mib` the
    field's and the mapper's memory) and the mapper's report, which benchmarks read."""

    stats: MapStats = dataclasses.field(kw_only=True)
    # ms per stage: load, preprocess, deskew, track_* (the odometry's), map_* (the mapper's) and loop_*
    stage_ms: dict[str, float] = dataclasses.field(default_factory=dict, kw_only=True)


def _prefixed(prefix: str, stages: dict[str, float]) -> dict[str, float]:
    return {f"{prefix}_{name}": ms for name, ms in stages.items()}


def resolve_device(name: str) -> torch.device:
    """A torch device from the config's `device` string; InputError when it cannot be used here."""
    try:
        device = torch.device(name)
    except (RuntimeError, ValueError):
        raise InputError(None, f"device '{name}' is not a torch device (use cpu or cuda)") from None
    if device.type == "cuda" and not torch.cuda.is_available():
        raise InputError(None, f"device '{name}' requested but this torch build sees no CUDA device")
    if device.type not in ("cpu", "cuda"):
        raise InputError(None, f"device '{name}' is not supported (use cpu or cuda)")
    return device


def given_poses(sequence: Sequence, source: str | Path) -> np.ndarray:
    """Poses to map with: `gt` (the dataset's ground truth) or a KITTI/TUM pose file.

    A file is read in the frame of the dataset's ground-truth file (what `poses_kitti.txt` of a run
    directory holds) and converted to nfslam's LiDAR world; it must hold one pose per scan.
    """
    from nfslam.datasets.posefile import read_poses

    if str(source) == "gt":
        if sequence.gt_poses is None:
            raise InputError(sequence.root, f"--poses gt: sequence {sequence.name} has no ground-truth poses")
        return np.asarray(sequence.gt_poses, dtype=np.float64)
    path = Path(source)
    poses, _ = read_poses(path)
    if len(poses) != len(sequence):
        raise InputError(path, f"has {len(poses)} poses but the sequence has {len(sequence)} scans")
    return sequence.from_gt_file_frame(poses)


def check_semantic_input(config: RunConfig, sequence: Sequence) -> None:
    """InputError when semantics are on but the sequence has no per-point labels to learn from."""
    if config.semantics.enabled and not sequence.has_labels:
        raise InputError(
            Path(sequence.root),
            f"--semantics: sequence {sequence.name} has no labels (no labels/*.label SemanticKITTI files)",
        )


def field_options(config: RunConfig, closing: bool) -> FieldOptions:
    """The field as configured, with `forget_after` only where a loop closer runs. The clock hands a
    revisit to the loop closer; without one (`--no-loop-closure`, or mapping given poses) registering the
    scan to the old pass is the only correction a revisit gets, and rebuilding the place from the new scans
    only throws map away (simulated 05: odometry 0.287 m ATE with the whole map tracked, 0.521 m with the
    last 150 frames' map)."""
    return config.field if closing else dataclasses.replace(config.field, forget_after=0)


class Pipeline:
    """SLAM (tracking in the field, then mapping) or, with given poses, mapping alone."""

    def __init__(
        self,
        config: RunConfig,
        sequence: Sequence,
        poses: np.ndarray | None = None,
        profile: bool = False,
    ) -> None:
        from nfslam.tracking import FieldOdometry

        self.config = config
        self.sequence = sequence
        self.device = resolve_device(config.device)
        if poses is not None and len(poses) != len(sequence):
            raise ValueError(f"{len(poses)} poses for {len(sequence)} scans")
        self.poses = None if poses is None else np.asarray(poses, dtype=np.float64)
        self.semantics = config.semantics.enabled
        check_semantic_input(config, sequence)
        closing = poses is None and config.loop_closure.enabled
        self.field = NeuralField.from_options(field_options(config, closing), self.device, config.semantics)
        self.mapper = Mapper(self.field, config.mapping, profile=profile, semantics=config.semantics)
        self.odometry = None if poses is not None else FieldOdometry(self.field.tracking_view(), config.tracking)
        self.loops = LoopCloser(config.loop_closure) if closing else None
        every = config.loop_closure.anchor_every
        self.anchors = FieldAnchors(every) if closing and every else None

    def checkpoint_state(self, next_frame: int) -> dict:
        """What a resumed run needs: the field, the mapper (its generators included), the odometry, the
        loop closer and its anchors."""
        return {
            "next_frame": next_frame, "field": self.field, "mapper": self.mapper, "odometry": self.odometry,
            "loops": self.loops, "anchors": self.anchors,
        }  # fmt: skip

    def restore(self, state: dict) -> int:
        """Continue from `checkpoint_state`; returns the next frame to process."""
        self.field, self.mapper, self.odometry = state["field"], state["mapper"], state["odometry"]
        self.loops, self.anchors = state.get("loops"), state.get("anchors")
        return int(state["next_frame"])

    # -- the steps -----------------------------------------------------------------------------------------
    def crop_mask(self, points: np.ndarray) -> np.ndarray:
        """(N,) bool: the points the range crop keeps (so per-point labels can follow the points)."""
        pre = self.config.preprocess
        return range_mask(points, pre.min_range, pre.max_range)

    def preprocess(self, points: np.ndarray, path: Path | None = None) -> np.ndarray:
        """Range crop (config `preprocess`): what every method does to a scan before using it."""
        pre = self.config.preprocess
        kept = points[self.crop_mask(points)]
        if len(kept) == 0:
            raise InputError(
                path, f"scan has no points between {pre.min_range} m and {pre.max_range} m (empty after cropping)"
            )
        return np.ascontiguousarray(kept, dtype=np.float32)

    def track(
        self,
        index: int,
        raw: np.ndarray,
        sweep: np.ndarray | None,
        time: float | None = None,
        clock: StageClock | None = None,
    ) -> tuple[np.ndarray, str, np.ndarray]:
        """The pose of frame `index` (its timestamp `time`, seconds), a flag, and the scan `raw` deskewed
        with the motion that pose implies: the given pose ("given_pose"), or the field tracker's estimate
        ("" when it converged and fits the map, else why it cannot be trusted).

        A scan is deskewed with the predicted motion before it is tracked; where the motion then found
        differs from the prediction by more than `preprocess.retrack_tolerance` (a turn begins or ends:
        a 2° misjudged sweep bends the scan by 1° at its seam, and the tracker fits the bent scan), it is
        deskewed again with the motion found and tracked again from the pose found, up to
        `preprocess.deskew_retracks` times. `clock` is charged for the deskewing ("deskew"); the
        odometry times its own stages."""
        clock = clock or StageClock()
        if self.odometry is None:
            return self.poses[index], "given_pose", self.deskewed(raw, sweep, index)
        if not self.odometry.poses and self.sequence.gt_poses is not None:
            # A run on a frame range starts where the ground truth says, so it lives in the dataset's world.
            self.odometry.origin = np.asarray(self.sequence.gt_poses[index], dtype=np.float64)
        pre = self.config.preprocess
        motion = None if sweep is None else self.sweep_motion(index)
        points = raw if motion is None else deskew(raw, sweep, motion, pre.deskew_reference)
        clock.lap("deskew")
        pose, result = self.odometry.estimate(points, index, time)
        clock.restart()
        if sweep is not None and result is not None:
            # the motion found, before the frame is accepted: what the mapper's deskewing uses below (on
            # the second scan there was no prediction to deskew with, so it is always tracked again)
            found = self.odometry.sweep_motion_to(pose, time, pre.sweep_period)
            for _ in range(pre.deskew_retracks):
                if motion is not None and not self.motion_differs(motion, found):
                    break
                motion = found
                points = deskew(raw, sweep, motion, pre.deskew_reference)
                clock.lap("deskew")
                pose, result = self.odometry.refine(points, index, pose, result)
                clock.restart()
                found = self.odometry.sweep_motion_to(pose, time, pre.sweep_period)
            points = deskew(raw, sweep, found, pre.deskew_reference)
        self.odometry.accept(pose, time, result)
        clock.lap("deskew")
        return pose, "" if result is None else result.flags, points

    def motion_differs(self, used: np.ndarray, found: np.ndarray) -> bool:
        """Whether two sweep motions differ by more than `preprocess.retrack_tolerance` (m, degrees)."""
        metres, degrees = self.config.preprocess.retrack_tolerance
        moved, angle = motion_size(used, found)
        return bool(moved > metres or np.degrees(angle) > degrees)

    def map(self, points: np.ndarray, pose: np.ndarray, labels: np.ndarray | None = None) -> MapStats:
        """Train the field on the scan at its pose (and, with semantics on, on its training classes)."""
        return self.mapper.update(points, pose, labels)

    def labels_of(self, frame: Frame) -> np.ndarray | None:
        """Training classes (0..19) of the points `preprocess` keeps, or None with semantics off."""
        if not self.semantics:
            return None
        if frame.labels is None:
            raise InputError(frame.path, "--semantics: this scan has no labels")
        from nfslam.semantics import to_train_ids

        return to_train_ids(frame.labels)[self.crop_mask(frame.points)]

    def sweep_times(self, frame: Frame) -> np.ndarray | None:
        """Per-point sweep times of the points `preprocess` keeps, where the scan is to be deskewed."""
        if self.config.preprocess.deskew == "off" or frame.timestamps is None:
            return None
        return frame.timestamps[self.crop_mask(frame.points)]

    def sweep_motion(self, index: int) -> np.ndarray | None:
        """The sensor's motion over one sweep: from the given poses around frame `index`, or from the
        odometry's last two poses (before tracking frame `index`, the prediction; after, the estimate)."""
        period = self.config.preprocess.sweep_period
        if self.odometry is not None:
            return self.odometry.sweep_motion(period)
        a, b = (index - 1, index) if index > 0 else (0, 1)
        if b >= len(self.poses):
            return None
        times = self.sequence.times
        return sweep_motion(self.poses[a], self.poses[b], float(times[b] - times[a]), period)

    def deskewed(self, points: np.ndarray, sweep: np.ndarray | None, index: int) -> np.ndarray:
        """`points` moved to the sweep time their pose refers to (`preprocess.deskew_reference`), when
        the scan has per-point times and a motion is known; else `points` as they are."""
        motion = None if sweep is None else self.sweep_motion(index)
        if motion is None:
            return points
        return deskew(points, sweep, motion, self.config.preprocess.deskew_reference)

    def step(self, index: int) -> FrameResult:
        clock = StageClock(self.device, sync=True)
        frame = self.sequence[index]
        clock.lap("load")
        raw = self.preprocess(frame.points, frame.path)
        sweep = self.sweep_times(frame)
        labels = self.labels_of(frame)
        clock.lap("preprocess")
        t0 = time.perf_counter()
        pose, flags, points = self.track(index, raw, sweep, frame.time, clock)
        track_ms = self.odometry.stage_ms if self.odometry is not None else {}
        t1 = time.perf_counter()
        stats = self.map(points, pose, labels)
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)
        t2 = time.perf_counter()
        loop_ms = self.close_loops(pose, points)
        stages = {**clock.ms, **_prefixed("track", track_ms), **_prefixed("map", stats.stage_ms), **loop_ms}
        return FrameResult(
            index=index,
            pose=pose,
            track_ms=(t1 - t0) * 1000.0,
            map_ms=(t2 - t1) * 1000.0,
            points=len(points),
            flags=flags,
            stats=stats,
            map_mib=self.map_memory_mib(),
            loop_ms=sum(loop_ms.values()),
            loop_graph_ms=loop_ms.get("loop_optimise", 0.0),
            stage_ms=stages,
        )

    def close_loops(self, pose: np.ndarray, points: np.ndarray) -> dict[str, float]:
        """Hand the frame to the loop closer (when on); its ms per stage (keyframe, search, verify,
        optimise), prefixed `loop_`."""
        if self.loops is None:
            return {}
        self.loops.add(pose, points)
        if self.anchors is not None and self.odometry is not None:
            self._anchor(points)
        return _prefixed("loop", self.loops.stage_ms)

    def _anchor(self, points: np.ndarray) -> None:
        """On an anchor frame, track the scan kept `anchor_every` frames before again in the field and hand
        the constraint to the loop closer; keep this frame's scan for the next (`nfslam.loops.anchor`)."""
        assert self.anchors is not None and self.loops is not None and self.odometry is not None
        odometry = self.loops.odometry
        node = len(odometry) - 1
        place = self.anchors.due(node)
        if place is not None:
            t = time.perf_counter()
            relative, result = self.anchors.measure(self.odometry.tracker, place, odometry[place], odometry[node])
            self.loops.stage_ms["anchor"] = (time.perf_counter() - t) * 1000.0  # the tracking; the graph: optimise
            self.loops.add_anchor(place, relative, result.residual, result.valid_ratio)
        if self.anchors.keeps(node):
            self.anchors.keep(node, self.odometry.tracking_points(points, node))

    def map_memory_mib(self) -> float:
        """MiB held by the map: the field's tables and indices, the mapper's state (replay included) and
        the loop closer's keyframes."""
        loops = 0 if self.loops is None else self.loops.memory_bytes()
        return (self.field.memory_bytes() + self.mapper.memory_bytes() + loops) / 2**20

    def mesh(
        self,
        resolution: float | None = None,
        levels: int | None = None,
        color_by_level: bool = False,
        mask_level: int | None = None,
        mask: str = "observed",
        grow: int | None = None,
    ):
        """Marching-cubes mesh of the field (see `nfslam.mesh.extract_mesh`); the mask's level and growth
        default to the config's `mesh` section."""
        from nfslam.mesh import extract_mesh

        opts = self.config.mesh
        return extract_mesh(
            self.field,
            resolution=resolution,
            levels=levels,
            color_by_level=color_by_level,
            mask_level=opts.mask_level if mask_level is None else mask_level,
            mask=mask,
            grow=opts.grow if grow is None else grow,
            grow_along=opts.grow_along,
            plane_tolerance=opts.plane_tolerance,
            plane_angle=opts.plane_angle,
        )
