"""Loop closure beside the odometry (candidates, verification, pose graph)."""

from nfslam.loops.closer import LoopCheck, LoopCloser
from nfslam.loops.options import LoopOptions
from nfslam.loops.posegraph import LoopConstraint

__all__ = ["LoopCheck", "LoopCloser", "LoopConstraint", "LoopOptions"]
