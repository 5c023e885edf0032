"""Geometry shared by mapping and tracking: integer voxel keys, voxel down-sampling, rigid transforms.

Everything here is whole-tensor torch (CPU or CUDA alike), so the hot paths never loop over points; the
range crop (`geometry.crop`), applied to scans as loaders return them, is NumPy.
"""

from nfslam.geometry.crop import range_mask
from nfslam.geometry.transforms import se3_exp, so3_exp, so3_hat, transform_points
from nfslam.geometry.voxel import (
    COORD_LIMIT,
    decode_keys,
    encode_keys,
    merge_sorted,
    sorted_lookup,
    voxel_downsample,
    voxel_keys,
)

__all__ = [
    "COORD_LIMIT",
    "decode_keys",
    "encode_keys",
    "merge_sorted",
    "range_mask",
    "se3_exp",
    "so3_exp",
    "so3_hat",
    "sorted_lookup",
    "transform_points",
    "voxel_downsample",
    "voxel_keys",
]
