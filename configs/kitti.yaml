# KITTI-scale streets (HDL-64E, ~120 k points per scan): the finest level at 0.25 m as in the paper,
# tracked with Gauss–Newton through the same coarse-to-fine level schedule.
base: fast
field:
  resolution: 0.25
tracking:
  optimizer: gn
  schedule: [2, 2, 12]
  voxel_size: 0.6
