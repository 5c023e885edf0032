# Defaults every preset starts from; each key is defined and explained in src/nfslam/runconfig.py.
dataset:
  pose_source: official        # KITTI ground truth: poses/NN.txt (semantickitti: sequences/NN/poses.txt)
  vertical_correction: null    # KITTI's 0.205° HDL-64E correction; null: on for real KITTI, off for simulated
preprocess:
  min_range: 1.5               # m; drops the ego vehicle's own returns
  max_range: 80.0              # m; far returns are sparse and noisy, and cost more than they add
