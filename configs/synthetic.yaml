# The simulator's scenes (`nfslam simulate`) and other small, clean scenes: the paper's schedule with the
# finest level at 0.1 m, scans down-sampled to it, and samples and truncation scaled with it.
base: paper
preprocess:
  min_range: 1.5
  max_range: 80.0
field:
  resolution: 0.1
  # Trilinear interpolation instead of the paper's concatenation: continuous across voxel faces, which
  # meshes the simulator's town better (eval/bench_mapping.py).
  corner_inputs: sum
mapping:
  voxel_size: 0.1
  target_voxel_size: 0.02
  surface_std: 0.05
  free_range: [0.1, 1.5]
  behind_range: [0.05, 0.3]
  truncation: 0.3
tracking:
  optimizer: gn
  schedule: [2, 2, 12]
  gradient: central       # the field gradient by central differences (the paper preset: autograd)
  voxel_size: 0.4
