# CI and the built-in demo (`nfslam run` with no arguments): the simulator's tiny sequence in seconds per
# frame on 2 CPU cores. Coarser than `synthetic` (finest level 0.2 m) and fewer iterations.
base: synthetic
field:
  resolution: 0.2
mapping:
  iters: 12
  batch_size: 8192
  voxel_size: 0.2
  target_voxel_size: 0.05
  truncation: 0.4
tracking:
  optimizer: gn
  schedule: [2, 2, 8]
  voxel_size: 0.5
  max_points: 4000
