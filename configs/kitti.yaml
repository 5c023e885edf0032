# KITTI-scale streets (HDL-64E, ~120 k points per scan): the finest level at 0.25 m as in the paper,
# tracked with Gauss–Newton through the same coarse-to-fine level schedule. 30 mapping iterations per
# frame (the fast preset's 15 left the young map too rough to track: 0.13 m vs 0.02 m ATE on KITTI 00
# frames 0-24) and 3000 tracking points (8000 were slower and no more accurate).
# Free-space and behind samples over the same range on both sides of the hit: with free space sampled
# over 0.3-3 m in front and 0.1-0.4 m behind, the band around the surface held more samples behind it
# and the fit put the surface 3 cm in front of the measured points; tracked from its true pose a scan of
# the simulated town moved 21 mm up off the road (`eval/bench_tracking.py`), and SLAM on the town drifted
# upwards by 0.3 % of the distance (ATE 0.11-0.73 m). Symmetric: -6 mm, town ATE 0.050 m.
# A Gauss-Newton stage ends once a step gains less than 1.5 % of the cost (default 0.3 %): tracking
# 164 -> 103 ms per KITTI scan, KITTI 00 0-24 ATE 0.015 -> 0.014 m, town 0.040 -> 0.037 m, 2.2 fps
# over the town's 564 frames; 3 % went further (112 ms) but the town ended at 0.055 m.
base: fast
field:
  resolution: 0.25
mapping:
  iters: 30
  max_samples: 49152
  free_range: [0.1, 1.0]
  behind_range: [0.1, 1.0]
tracking:
  optimizer: gn
  schedule: [2, 2, 12]
  converged_gain: 0.015
  voxel_size: 0.6
  max_points: 3000
