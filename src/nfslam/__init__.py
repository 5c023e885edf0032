"""nfslam: LiDAR SLAM in a hierarchical neural feature field, with a dataset-evaluation harness."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("nfslam")
except PackageNotFoundError:  # running from a source tree that was not installed
    __version__ = "0.0.0+unknown"
