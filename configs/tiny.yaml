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
  # Free-space and behind samples 1 m deep on both sides of the hit (as the kitti preset): behind a
  # surface the synthetic base trains only 0.3 m, and the allocated voxels farther in keep an untrained,
  # near-zero SDF that reads as a second surface. On the tiny sequence that put a false minimum 0.2-0.3 m
  # under the road: frame 7 tracked there whenever the pose search missed it (0:25 ATE 0.014 m, or 0.055
  # with a 0.28 m unflagged drop in height after a 1e-7 change in rounding); with the deeper band 0.010 m.
  free_range: [0.1, 1.0]
  behind_range: [0.1, 1.0]
tracking:
  optimizer: gn
  schedule: [2, 2, 8]
  voxel_size: 0.5
  max_points: 3000
