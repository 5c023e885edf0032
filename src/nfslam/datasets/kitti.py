"""KITTI odometry (and SemanticKITTI, and nfslam's simulator output, which uses the same layout).

Layout: `ROOT/sequences/NN/velodyne/*.bin`, `calib.txt`, `times.txt`, optional `labels/*.label` and
SemanticKITTI `poses.txt`; the official ground truth in `ROOT/poses/NN.txt`. Both pose files are in the
left-camera frame and are converted to the LiDAR frame with `Tr` once, here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from nfslam.datasets.base import (
    Frame,
    Sequence,
    check_labels,
    check_pose_count,
    lidar_poses_from_file_frame,
    rebase,
)
from nfslam.datasets.calibration import lidar_to_pose_frame
from nfslam.datasets.posefile import read_poses
from nfslam.datasets.scanfile import read_labels, read_scan
from nfslam.errors import InputError

POSE_SOURCES = ("official", "semantickitti")
SIMULATION_MARKER = "simulation.yaml"


VERTICAL_OFFSET_DEG = 0.205  # KISS-ICP's and PIN-SLAM's figure for the HDL-64E in KITTI


def correct_vertical_angle(points: np.ndarray) -> np.ndarray:
    """Undo the HDL-64E's ~0.205° vertical-angle miscalibration in KITTI, as KISS-ICP and PIN-SLAM do.

    KISS-ICP's rotation (each point by 0.205° about the horizontal axis p × z) in closed form: the point's
    horizontal part scales by cos θ - z sin θ / r and its height becomes z cos θ + r sin θ (r its
    horizontal range). In float64 as KISS-ICP computes, it returns the same float32 values as
    `kiss_icp_pybind._correct_kitti_scan` (`tests/test_datasets.py` compares them on the real scans) at
    half the time (2.7 vs 5.3 ms per scan), most of which was the copy into and out of its point vector.
    """
    theta = np.deg2rad(VERTICAL_OFFSET_DEG)
    p = np.asarray(points, dtype=np.float64)
    r = np.hypot(p[:, 0], p[:, 1])
    # A point on the axis (r = 0) has no rotation axis: KISS-ICP leaves it at cos θ times itself.
    scale = np.cos(theta) - np.divide(p[:, 2] * np.sin(theta), r, out=np.zeros_like(r), where=r > 0)
    out = np.empty_like(p)
    out[:, :2] = p[:, :2] * scale[:, None]
    out[:, 2] = p[:, 2] * np.cos(theta) + r * np.sin(theta)
    return out.astype(np.float32)


def _simulation_label(root: Path) -> str:
    import yaml

    try:
        info = yaml.safe_load((root / SIMULATION_MARKER).read_text()) or {}
        preset = (info.get("config") or {}).get("preset")
    except (OSError, yaml.YAMLError, AttributeError):
        preset = None
    return f"sim-{preset}" if preset else "sim"


class KittiSequence(Sequence):
    def __init__(
        self,
        root: Path,
        sequence: str | int = "00",
        pose_source: str = "official",
        vertical_correction: bool | None = None,
    ) -> None:
        root = Path(root)
        if not root.is_dir():
            raise InputError(root, "KITTI root folder does not exist")
        if not (root / "sequences").is_dir() and (root / "dataset" / "sequences").is_dir():
            root = root / "dataset"  # the folder the KITTI zips unpack into
        seq = f"{int(sequence):02d}" if str(sequence).isdigit() else str(sequence)
        seq_dir = root / "sequences" / seq
        velodyne = seq_dir / "velodyne"
        if not velodyne.is_dir():
            raise InputError(velodyne, f"no such folder: sequence '{seq}' not found under {root}")
        scans = sorted(velodyne.glob("*.bin"))
        if not scans:
            raise InputError(velodyne, "holds no .bin scans")
        if pose_source not in POSE_SOURCES:
            raise InputError(None, f"pose source '{pose_source}' unknown (use {' or '.join(POSE_SOURCES)})")

        simulated = (root / SIMULATION_MARKER).is_file()
        if vertical_correction is None:
            vertical_correction = not simulated

        calib_file = seq_dir / "calib.txt"
        T_cam_lidar = lidar_to_pose_frame(calib_file) if calib_file.exists() else np.eye(4)

        times_file = seq_dir / "times.txt"
        times = self._read_times(times_file, len(scans))

        gt_poses, origin, pose_file = None, np.eye(4), None
        pose_file = root / "poses" / f"{seq}.txt" if pose_source == "official" else seq_dir / "poses.txt"
        if pose_file.is_file():
            cam_poses, _ = read_poses(pose_file, "kitti")
            check_pose_count(cam_poses, len(scans), pose_file)
            if not calib_file.exists():
                raise InputError(calib_file, "missing: needed to convert the ground truth to the LiDAR frame")
            gt_poses, origin = rebase(lidar_poses_from_file_frame(cam_poses, T_cam_lidar))
        elif pose_source == "semantickitti":
            raise InputError(pose_file, "SemanticKITTI pose file requested but it does not exist")
        else:
            pose_file = None

        label_dir = seq_dir / "labels"
        label_files = None
        if label_dir.is_dir():
            label_files = [label_dir / f"{s.stem}.label" for s in scans]
            missing = [p for p in label_files if not p.is_file()]
            if missing:
                raise InputError(missing[0], f"label file missing ({len(missing)} of {len(scans)} scans lack one)")

        # The exact mesh before the sampled cloud: at 50-100 points/m² a cloud alone adds its spacing (~5 cm)
        # to the accuracy of a perfect reconstruction.
        gt_map = next((p for p in (seq_dir / "gt_mesh.ply", seq_dir / "gt_cloud.ply") if p.is_file()), None)
        super().__init__(
            dataset="kitti",
            root=root,
            sequence=seq,
            scan_files=scans,
            times=times,
            gt_poses=gt_poses,
            gt_pose_file=pose_file,
            T_gt_lidar=T_cam_lidar,
            gt_origin=origin,
            gt_map=gt_map,
            label_files=label_files,
            options={
                "pose_source": pose_source,
                "vertical_correction": bool(vertical_correction),
                "simulated": simulated,
            },
        )
        self._point_times_dir = seq_dir / "point_times"
        self._label = _simulation_label(root) if simulated else "kitti"

    @property
    def name(self) -> str:
        """`kitti-05`, or `sim-town-00` for the simulator's output, so their run directories never collide."""
        return f"{self._label}-{self.sequence}"

    @staticmethod
    def _read_times(times_file: Path, n_scans: int) -> np.ndarray:
        if not times_file.exists():
            return np.arange(n_scans, dtype=np.float64) * 0.1
        try:
            times = np.atleast_1d(np.loadtxt(times_file, dtype=np.float64))
        except (ValueError, OSError) as exc:
            raise InputError(times_file, f"cannot parse timestamps: {exc}") from None
        if len(times) != n_scans:
            raise InputError(times_file, f"has {len(times)} timestamps but the sequence has {n_scans} scans")
        return times

    def _read(self, i: int) -> Frame:
        scan = self.scan_files[i]
        points, intensity, _ = read_scan(scan)
        if self.options["vertical_correction"]:
            points = correct_vertical_angle(points)
        labels = None
        if self.label_files:
            labels = read_labels(self.label_files[i])
            check_labels(labels, len(points), self.label_files[i])
        timestamps = None
        times_file = self._point_times_dir / f"{scan.stem}.bin"
        if times_file.is_file():
            timestamps = np.fromfile(times_file, dtype=np.float32).astype(np.float64)
            if len(timestamps) != len(points):
                raise InputError(times_file, f"has {len(timestamps)} times but the scan has {len(points)} points")
        return Frame(
            index=i,
            points=points,
            time=float(self.times[i]),
            intensity=intensity,
            timestamps=timestamps,
            labels=labels,
        )
