"""The process that runs one GenZ-ICP odometry for `nfslam.baselines.genz.GenzIcpOdometry`.

GenZ-ICP 0.3.2 keeps its adaptive voxel size in a function-local `static` of the C++
`GenZICP::RegisterFrame`, shared by every instance in a process and initialised only once: a second
odometry in the same process starts from the voxel size where the first one stopped (and ignores its own
`voxel_size`), so the same scans give other poses (KITTI tiny: up to 5 cm apart). Its own
`genz_icp_pipeline` runs one sequence per process, so this worker does the same: one odometry per process.

It lives outside `nfslam.baselines` so that the child imports numpy and genz_icp only (the package's
imports take seconds). Protocol, pickled on stdin/stdout: the settings as a dict, then `(points, stamps)`
per scan (`None` ends it); each answered by `("ok", value)` or `("error", traceback)`. The C++ side may
print, so stdout is redirected to stderr and the answers go to a duplicate of the original stdout.
"""

from __future__ import annotations

import os
import pickle
import signal
import sys
import traceback
from typing import Any


def genz_odometry(settings: dict[str, Any]):
    """A `genz_icp.genz_icp.GenZICP` set up from GenzIcpSettings' fields, as its pipeline sets it up."""
    from genz_icp.config import GenZConfig
    from genz_icp.genz_icp import GenZICP

    s = settings
    config = GenZConfig()
    config.data.min_range = s["min_range"]
    config.data.max_range = s["max_range"]
    config.data.deskew = s["deskew"] != "off"
    # GenZ-ICP's own rule for an unset voxel size (genz_icp.config.load_config): max range / 100.
    config.mapping.voxel_size = s["voxel_size"] if s["voxel_size"] is not None else float(s["max_range"] / 100.0)
    config.mapping.map_cleanup_radius = s["map_cleanup_radius"]
    config.mapping.desired_num_voxelized_points = s["desired_num_voxelized_points"]
    config.mapping.planarity_threshold = s["planarity_threshold"]
    config.mapping.max_points_per_voxel = s["max_points_per_voxel"]
    config.adaptive_threshold.initial_threshold = s["initial_threshold"]
    config.adaptive_threshold.min_motion_th = s["min_motion_th"]
    config.registration.max_num_iterations = s["max_num_iterations"]
    config.registration.convergence_criterion = s["convergence_criterion"]
    return GenZICP(config=config)  # its Python wrapper turns the C++ terminal status off


def serve() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle; it closes our stdin
    answers = os.fdopen(os.dup(sys.stdout.fileno()), "wb")
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())
    requests = sys.stdin.buffer

    def answer(kind: str, value: Any) -> None:
        pickle.dump((kind, value), answers, protocol=pickle.HIGHEST_PROTOCOL)
        answers.flush()

    import numpy as np

    try:
        settings = pickle.load(requests)
        odometry = genz_odometry(settings)
    except EOFError:
        return
    except Exception:
        answer("error", traceback.format_exc())
        return
    answer("ok", None)
    while True:
        try:
            request = pickle.load(requests)
        except EOFError:
            return
        if request is None:
            return
        try:
            points, stamps = request
            odometry.register_frame(points, stamps)
            answer("ok", np.array(odometry.last_pose, dtype=np.float64))
        except Exception:
            answer("error", traceback.format_exc())


if __name__ == "__main__":
    serve()
