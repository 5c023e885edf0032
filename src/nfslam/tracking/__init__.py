"""Pose estimation of each new scan in the neural field (the paper's section 3.C)."""

from nfslam.tracking.odometry import FieldOdometry, constant_velocity
from nfslam.tracking.options import TrackingOptions
from nfslam.tracking.tracker import Tracker, TrackResult, robust_weights

__all__ = ["FieldOdometry", "TrackResult", "Tracker", "TrackingOptions", "constant_velocity", "robust_weights"]
