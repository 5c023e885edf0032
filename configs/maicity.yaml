# MaiCity (simulated 64-beam scans of a small town, mesh ground truth): the synthetic preset's 0.1 m
# finest level, tracked with Gauss–Newton.
base: synthetic
tracking:
  optimizer: gn
  schedule: [2, 2, 12]
  voxel_size: 0.4
