# CI and the built-in demo (`nfslam run` with no arguments): the simulator's tiny sequence in seconds per
# frame on 2 CPU cores. Coarser than `synthetic` (finest level 0.2 m), the paper's concatenated corner
# inputs (they track better than summed ones), and enough mapping iterations for the young map to track
# the next scans (12 per frame track the tiny sequence to 0.25 m ATE, 36 to 0.01 m).
base: synthetic
field:
  resolution: 0.2
  corner_inputs: concat
mapping:
  iters: 36
  batch_size: 8192
  max_samples: 65536
  voxel_size: 0.2
  target_voxel_size: 0.05
  truncation: 0.4
tracking:
  optimizer: gn
  schedule: [2, 2, 8]
  voxel_size: 0.5
  max_points: 3000
