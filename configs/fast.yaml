# A fast preset of nfslam's design (not the paper's): the paper's map (K = 3 levels, F = 3, 2×32 MLPs)
# trained with fewer, smaller iterations on a sparser sample set, for ≤ 300 ms per 64-beam scan on
# two CPU cores (eval/bench_mapping.py measures it).
base: paper
mapping:
  iters: 15
  batch_size: 4096
  voxel_size: 0.3
  dilation_shape: cross
  max_samples: 40960
  target_voxel_size: 0.15
  surface_samples: 2
  free_samples: 1
  behind_samples: 1
  replay:
    points_per_frame: 1024
tracking:                 # Gauss–Newton through the same coarse-to-fine schedule (see README "Tracking")
  optimizer: gn
  schedule: [2, 2, 12]
  gradient: central       # the field gradient by central differences (the paper preset: autograd)
