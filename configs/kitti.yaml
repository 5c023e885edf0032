# KITTI-scale streets (HDL-64E, ~120 k points per scan): the finest level at 0.25 m as in the paper,
# tracked with Gauss–Newton through the same coarse-to-fine level schedule. 30 mapping iterations per
# frame (the fast preset's 15 left the young map too rough to track: 0.13 m vs 0.02 m ATE on KITTI 00
# frames 0-24) and 3000 tracking points (8000 were slower and no more accurate).
base: fast
field:
  resolution: 0.25
mapping:
  iters: 30
  max_samples: 49152
tracking:
  optimizer: gn
  schedule: [2, 2, 12]
  voxel_size: 0.6
  max_points: 3000
