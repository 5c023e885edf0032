# The paper's settings (Sec. 4 and 4.D): F = 3 features per corner, K = 3 learnable levels at r, 2r, 4r,
# one MLP of 2 hidden layers × 32 per level, 50 mapping iterations per frame (coarse to fine in equal
# thirds), MSE loss (eq. 3), finest level 0.25 m for KITTI streets. Values the paper does not state
# (samples, learning rates, regularisation weights) are nfslam's choices; each key is explained where it
# is defined, in src/nfslam/runconfig.py.
base: default
field:
  resolution: 0.25
  levels: 3
  feature_dim: 3
  hidden_dim: 32
  hidden_layers: 2
  corner_inputs: concat
mapping:
  iters: 50
  batch_size: 16384
  voxel_size: 0.2
  target_voxel_size: 0.05
  surface_samples: 3
  surface_std: 0.1
  free_samples: 2
  free_range: [0.3, 3.0]
  behind_samples: 1
  behind_range: [0.1, 0.4]
  truncation: 0.5
  loss: mse
  lr_features: 0.05
  lr_decoders: 0.01
  reg_weights: [0.01, 0.003, 0.001]
  freeze_decoders_after: 10
  replay:
    enabled: true
tracking:                 # the paper's pose estimation: gradient descent, 80 iterations = 20 + 20 + 40
  optimizer: gd
  schedule: [20, 20, 40]
  gradient: autograd      # through the network, as the paper (central differences: 7 evaluations a step)
