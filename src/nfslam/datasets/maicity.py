"""MaiCity as its users have it: `mai_city/ply/sequences/NN/velodyne/*.ply`, `poses.txt`, `calib.txt`,
and the ground-truth cloud `mai_city/gt_map_pc_mai.ply`.

Poses are KITTI-style 3×4 rows in the frame `calib.txt`'s `Tr` names, converted to the LiDAR frame the
same way as KITTI's (SHINE-Mapping and PIN-SLAM read it so).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from natsort import natsorted

from nfslam.datasets.base import Frame, Sequence, check_pose_count, lidar_poses_from_file_frame, rebase
from nfslam.datasets.calibration import lidar_to_pose_frame
from nfslam.datasets.posefile import read_poses
from nfslam.datasets.scanfile import read_scan
from nfslam.errors import InputError

GT_MAP_NAME = "gt_map_pc_mai.ply"


def _find_maicity_root(root: Path) -> Path:
    """Accept the `mai_city` folder itself or any folder that holds it."""
    for candidate in (root, root / "mai_city"):
        if (candidate / "ply" / "sequences").is_dir():
            return candidate
    raise InputError(root, "not a MaiCity root: no 'ply/sequences' folder in it or in 'mai_city/' below it")


class MaiCitySequence(Sequence):
    def __init__(self, root: Path, sequence: str | int = "01") -> None:
        root = Path(root)
        if not root.is_dir():
            raise InputError(root, "MaiCity root folder does not exist")
        root = _find_maicity_root(root)
        seq = f"{int(sequence):02d}" if str(sequence).isdigit() else str(sequence)
        seq_dir = root / "ply" / "sequences" / seq
        velodyne = seq_dir / "velodyne"
        if not velodyne.is_dir():
            raise InputError(velodyne, f"no such folder: sequence '{seq}' not found under {root}")
        scans = [Path(p) for p in natsorted(velodyne.glob("*.ply"), key=str)]
        if not scans:
            raise InputError(velodyne, "holds no .ply scans")

        calib_file = seq_dir / "calib.txt"
        T = lidar_to_pose_frame(calib_file) if calib_file.exists() else np.eye(4)
        pose_file = seq_dir / "poses.txt"
        gt_poses, origin = None, np.eye(4)
        if pose_file.is_file():
            poses, _ = read_poses(pose_file, "kitti")
            check_pose_count(poses, len(scans), pose_file)
            gt_poses, origin = rebase(lidar_poses_from_file_frame(poses, T))
        else:
            pose_file = None
        gt_map = root / GT_MAP_NAME
        super().__init__(
            dataset="maicity",
            root=root,
            sequence=seq,
            scan_files=scans,
            times=np.arange(len(scans), dtype=np.float64) * 0.1,
            gt_poses=gt_poses,
            gt_pose_file=pose_file,
            T_gt_lidar=T,
            gt_origin=origin,
            gt_map=gt_map if gt_map.is_file() else None,
        )

    def _read(self, i: int) -> Frame:
        points, intensity, timestamps = read_scan(self.scan_files[i])
        return Frame(index=i, points=points, time=float(self.times[i]), intensity=intensity, timestamps=timestamps)
