"""GenZ-ICP through its own Python API (`genz_icp.genz_icp.GenZICP`, what its `genz_icp_pipeline` drives
frame by frame): KISS-ICP's pipeline with an adaptive weighting of point-to-plane and point-to-point
residuals, robust where either one is degenerate (corridors, open fields).

Each odometry runs in a process of its own (`nfslam.genz_worker`, which says why): same scans, same poses,
however many runs one process makes. The frame time recorded includes handing the scan over (a few ms).
"""

from __future__ import annotations

import dataclasses
import os
import pickle
import subprocess
import sys
import weakref
from pathlib import Path

import numpy as np

from nfslam.baselines.odometry import deskew_stamps
from nfslam.baselines.settings import GenzIcpSettings


class GenzIcpOdometry:
    name = "genz-icp"

    def __init__(self, settings: GenzIcpSettings) -> None:
        self.settings = settings
        package_root = str(Path(__file__).resolve().parents[2])  # the directory holding nfslam/
        path = os.pathsep.join(p for p in (package_root, os.environ.get("PYTHONPATH")) if p)
        env = {**os.environ, "PYTHONPATH": path}
        self._worker = subprocess.Popen(
            [sys.executable, "-m", "nfslam.genz_worker"], stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env
        )
        self._stop = weakref.finalize(self, _stop_worker, self._worker)
        self._call(dataclasses.asdict(settings))

    def register(self, points: np.ndarray, timestamps: np.ndarray | None = None) -> np.ndarray:
        stamps = deskew_stamps(self.settings.deskew, timestamps)
        return self._call((np.ascontiguousarray(points, dtype=np.float64), stamps))

    def close(self) -> None:
        """End the worker process (also done when the odometry is garbage-collected)."""
        self._stop()

    def _call(self, request: object) -> np.ndarray | None:
        worker = self._worker
        try:
            pickle.dump(request, worker.stdin, protocol=pickle.HIGHEST_PROTOCOL)
            worker.stdin.flush()
            kind, value = pickle.load(worker.stdout)
        except (BrokenPipeError, EOFError):
            raise RuntimeError(f"the GenZ-ICP worker process ended (exit status {worker.wait()})") from None
        if kind != "ok":
            raise RuntimeError(f"GenZ-ICP failed in its worker process:\n{value}")
        return value


def _stop_worker(worker: subprocess.Popen) -> None:
    try:
        worker.stdin.close()  # EOF: the worker returns
        worker.wait(timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        worker.kill()
        worker.wait()
    finally:
        worker.stdout.close()
