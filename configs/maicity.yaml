# MaiCity (simulated 64-beam scans of a small town, mesh ground truth): the synthetic preset's 0.1 m
# finest level, tracked with Gauss–Newton.
base: synthetic
tracking:
  optimizer: gn
  schedule: [2, 2, 12]      # iterations with the 1, 2 and 3 coarsest levels active
  voxel_size: 0.4           # m; scan down-sampling before tracking, finer than KITTI's for the finer map
