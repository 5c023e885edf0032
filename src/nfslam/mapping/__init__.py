"""Mapping with known poses: samples and targets from a scan, the coarse-to-fine optimisation schedule,
forgetting regularisation and replay. Knows nothing about the CLI."""

from nfslam.mapping.mapper import Mapper, MapStats
from nfslam.mapping.replay import ReplayBuffer
from nfslam.mapping.sampler import NearestPoints, RaySamples, sample_rays, signed_targets

__all__ = ["MapStats", "Mapper", "NearestPoints", "RaySamples", "ReplayBuffer", "sample_rays", "signed_targets"]
