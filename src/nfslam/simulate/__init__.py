"""Procedural LiDAR simulator writing the KITTI odometry layout, with exact ground truth.

`simulate(out, PRESETS["tiny"])` writes a sequence in a few seconds; every parameter of a preset can be
overridden with `dataclasses.replace`, and the same configuration always writes the same bytes. With
`trajectory` set (a KITTI or TUM pose file) the sensor follows the file's poses through a street built
around that path instead of the preset's street grid.
"""

from nfslam.simulate.config import SimConfig
from nfslam.simulate.presets import PRESETS
from nfslam.simulate.simulator import SimulationSummary, check_inputs, simulate

__all__ = ["PRESETS", "SimConfig", "SimulationSummary", "check_inputs", "simulate"]
