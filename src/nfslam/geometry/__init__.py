"""Geometry shared by mapping and tracking: integer voxel keys, voxel down-sampling, rigid transforms.

Everything here is whole-tensor torch (CPU or CUDA alike), so the hot paths never loop over points.
"""

from nfslam.geometry.transforms import se3_exp, so3_exp, so3_hat, transform_points
from nfslam.geometry.voxel import (
    COORD_LIMIT,
    crop_range,
    decode_keys,
    encode_keys,
    merge_sorted,
    sorted_lookup,
    voxel_downsample,
    voxel_keys,
)

__all__ = [
    "COORD_LIMIT",
    "crop_range",
    "decode_keys",
    "encode_keys",
    "merge_sorted",
    "se3_exp",
    "so3_exp",
    "so3_hat",
    "sorted_lookup",
    "transform_points",
    "voxel_downsample",
    "voxel_keys",
]
