"""Any folder of `.bin`/`.ply`/`.pcd` scans in natural sort order, with optional poses and calibration.

Poses: a KITTI (3×4 rows) or TUM file, given or found as `poses.txt` / `poses_tum.txt` / `poses_kitti.txt`
in the folder; calibration: a KITTI-style `calib.txt` whose `Tr` maps the LiDAR into the poses' frame.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from natsort import natsorted

from nfslam.datasets.base import Frame, Sequence, check_pose_count, lidar_poses_from_file_frame, rebase
from nfslam.datasets.calibration import lidar_to_pose_frame
from nfslam.datasets.posefile import read_poses
from nfslam.datasets.scanfile import SCAN_SUFFIXES, read_scan
from nfslam.errors import InputError

POSE_FILE_NAMES = ("poses.txt", "poses_kitti.txt", "poses_tum.txt", "poses.tum")


class FolderSequence(Sequence):
    def __init__(
        self,
        root: Path,
        sequence: str | None = None,
        pose_file: Path | None = None,
        pose_format: str = "auto",
        calib_file: Path | None = None,
    ) -> None:
        root = Path(root)
        if sequence:
            root = root / str(sequence)
        if not root.is_dir():
            raise InputError(root, "scan folder does not exist")
        scans = [Path(p) for p in natsorted((p for p in root.iterdir() if p.suffix.lower() in SCAN_SUFFIXES), key=str)]
        if not scans:
            raise InputError(root, f"holds no scans ({', '.join(SCAN_SUFFIXES)})")

        if calib_file is None and (root / "calib.txt").is_file():
            calib_file = root / "calib.txt"
        T = lidar_to_pose_frame(Path(calib_file)) if calib_file is not None else np.eye(4)

        if pose_file is None:
            pose_file = next((root / n for n in POSE_FILE_NAMES if (root / n).is_file()), None)
        gt_poses, origin, stamps = None, np.eye(4), None
        if pose_file is not None:
            pose_file = Path(pose_file)
            poses, stamps = read_poses(pose_file, pose_format)
            check_pose_count(poses, len(scans), pose_file)
            gt_poses, origin = rebase(lidar_poses_from_file_frame(poses, T))
        times = stamps if stamps is not None else np.arange(len(scans), dtype=np.float64) * 0.1
        super().__init__(
            dataset="folder",
            root=root,
            sequence=root.name,
            scan_files=scans,
            times=times,
            gt_poses=gt_poses,
            gt_pose_file=pose_file,
            T_gt_lidar=T,
            gt_origin=origin,
        )

    @property
    def name(self) -> str:
        return f"folder-{self.sequence}"

    def _read(self, i: int) -> Frame:
        points, intensity, timestamps = read_scan(self.scan_files[i])
        return Frame(index=i, points=points, time=float(self.times[i]), intensity=intensity, timestamps=timestamps)
