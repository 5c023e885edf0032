"""Fixed baseline parameters (the paper compares with "parameters fixed for all sequences").

The values live in `configs/baselines.yaml`; these dataclasses are the typed form and their defaults
equal that file, so a missing file changes nothing.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from nfslam.config import from_dict, load_yaml
from nfslam.runconfig import preset_dir


@dataclass
class IcpSettings:
    """Open3D point-to-plane ICP, scan to previous scan."""

    min_range: float = 1.5  # m; the ego vehicle's returns
    max_range: float = 80.0  # m
    voxel_size: float = 0.5  # m; both scans are voxel-down-sampled before registration
    normal_radius: float = 1.5  # m; KD-tree hybrid search for target normals
    normal_max_nn: int = 30
    max_correspondence_distance: float = 1.0  # m
    max_iterations: int = 50
    relative_fitness: float = 1e-6
    relative_rmse: float = 1e-6


@dataclass
class KissIcpSettings:
    """KISS-ICP's own defaults (kiss-icp 1.3.0, as in its paper): deskew only where point times exist."""

    min_range: float = 0.0
    max_range: float = 100.0
    deskew: Literal["auto", "on", "off"] = "auto"  # auto: when the loader gives per-point timestamps
    voxel_size: float | None = None  # None: KISS-ICP's heuristic, max_range / 100
    max_points_per_voxel: int = 20
    initial_threshold: float = 2.0
    min_motion_th: float = 0.1
    max_num_iterations: int = 500
    convergence_criterion: float = 1e-4
    max_num_threads: int = 0  # 0: all cores (its registration sums are still reproducible; see tests)


@dataclass
class GenzIcpSettings:
    """GenZ-ICP 0.3.2's own defaults (`genz_icp.config.GenZConfig`); deskew as KISS-ICP's row (where point
    times exist), as its tuning guide advises for vehicles. No thread count: its pipeline takes none."""

    min_range: float = 0.3
    max_range: float = 100.0
    deskew: Literal["auto", "on", "off"] = "auto"  # auto: when the loader gives per-point timestamps
    voxel_size: float | None = 0.3  # m, local map voxels; None: its heuristic, max_range / 100
    map_cleanup_radius: float = 100.0  # m, local map kept around the sensor
    desired_num_voxelized_points: int = 2000  # the scan's adaptive voxel filter aims at this many points
    planarity_threshold: float = 0.2  # surface variation below which a map neighbourhood counts as planar
    max_points_per_voxel: int = 1
    initial_threshold: float = 2.0  # m, correspondence threshold until enough motion is seen
    min_motion_th: float = 0.1  # m, motion below which the adaptive threshold is not updated
    max_num_iterations: int = 100
    convergence_criterion: float = 1e-4


@dataclass
class TsdfSettings:
    """TSDF fusion with Open3D's VoxelBlockGrid, the mapping table's classical baseline: each scan is
    triangulated in its own azimuth/elevation grid and rendered into `faces` virtual pinhole depth images
    around the sensor, which Open3D integrates (it integrates depth images, not points)."""

    voxel_size: float = 0.1  # m
    truncation: float = 0.8  # m; LiDAR sees the ground at grazing angles, where distance along a ray is many
    # times the distance to the surface: a band of a few voxels leaves no voxel behind distant ground
    block_resolution: int = 8  # voxels along a block's edge (Open3D allocates whole blocks)
    min_range: float = 1.5  # m, as nfslam's preprocess: the ego vehicle's returns
    max_range: float = 80.0  # m; also the depth images' far limit
    faces: int = 6  # virtual cameras around the sensor, each 360/faces degrees wide
    pixel_deg: float = 0.2  # angle of one pixel at a face's centre
    min_elevation_deg: float = -30.0  # the faces cover elevations from this ...
    max_elevation_deg: float = 25.0  # ... to this (returns outside are not integrated)
    max_edge: float = 4.0  # m; longer triangles of the scan's surface (depth jumps) are not rendered
    weight_threshold: float = 1.0  # observations a voxel needs to take part in the mesh
    max_num_threads: int = 0  # Open3D's ray caster; 0: all cores

    def __post_init__(self) -> None:
        if self.voxel_size <= 0 or self.truncation < self.voxel_size:
            raise ValueError("voxel_size must be > 0 and truncation at least one voxel")
        if self.faces < 3 or not 0 < self.pixel_deg < 10:
            raise ValueError("faces must be >= 3 and pixel_deg in (0, 10)")
        if not -90 < self.min_elevation_deg < self.max_elevation_deg < 90:
            raise ValueError("need -90 < min_elevation_deg < max_elevation_deg < 90")
        if not 0 <= self.min_range < self.max_range or self.max_edge <= 0 or self.block_resolution < 1:
            raise ValueError("need 0 <= min_range < max_range, max_edge > 0 and block_resolution >= 1")


@dataclass
class BaselineSettings:
    icp: IcpSettings = field(default_factory=IcpSettings)
    kiss_icp: KissIcpSettings = field(default_factory=KissIcpSettings)
    genz_icp: GenzIcpSettings = field(default_factory=GenzIcpSettings)
    tsdf: TsdfSettings = field(default_factory=TsdfSettings)

    def of(self, method: str) -> IcpSettings | KissIcpSettings | GenzIcpSettings | TsdfSettings:
        """The settings of baseline `method` ("icp", "kiss-icp", "genz-icp", "tsdf"): what its run.yaml
        records."""
        if method == "icp":
            return self.icp
        if method == "kiss-icp":
            return self.kiss_icp
        if method == "genz-icp":
            return self.genz_icp
        if method == "tsdf":
            return self.tsdf
        raise KeyError(f"no settings for baseline '{method}'")


DEFAULT_NAME = "baselines.yaml"  # beside the nfslam presets, shipped with the package


def load_baseline_settings(path: Path | None = None) -> BaselineSettings:
    """The settings in `path`, or in the shipped baselines.yaml (whose absence leaves the defaults above)."""
    if path is None:
        path = preset_dir() / DEFAULT_NAME
        data = load_yaml(path) if path.is_file() else {}
    else:
        data = load_yaml(path)
    return from_dict(BaselineSettings, data, path)
