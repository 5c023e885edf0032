# A fast preset of nfslam's design (not the paper's): the paper's map (K = 3 levels, F = 3, 2×32 MLPs)
# trained with fewer, smaller iterations on a sparser sample set, for ≤ 300 ms per 64-beam scan on
# two CPU cores (eval/bench_mapping.py measures it).
base: paper
mapping:
  iters: 15
  batch_size: 4096
  voxel_size: 0.3           # m; scan down-sampling before sampling: fewer points to sample from
  dilation_shape: cross     # allocate neighbours along the axes only: fewer voxels to train and look up
  max_samples: 40960        # samples per frame at most, drawn at random: bounds the frame's sampling cost
  target_voxel_size: 0.15   # m; a sparser target cloud makes the nearest-point look-ups cheaper
  # A frame is mapped once the sensor has moved 0.2 m or turned 1° since the last one mapped: a standing
  # vehicle's scans are only tracked. Mapped, they let the map and the pose creep together (simulated
  # KITTI 07's stop: 10 cm down; at 0.5 m, every other frame of slow driving went unmapped and tracked worse).
  min_motion: [0.2, 1.0]
  # Samples per point: one fewer than the paper's near the surface and in free space.
  surface_samples: 2
  free_samples: 1
  behind_samples: 1
  replay:
    points_per_frame: 1024  # replayed points per frame, in proportion to the smaller batches
tracking:                   # Gauss–Newton through the paper's coarse-to-fine level schedule
  optimizer: gn
  schedule: [2, 2, 12]      # iterations with the 1, 2 and 3 coarsest levels active
  gradient: central         # the field gradient by central differences (the paper preset: autograd)
