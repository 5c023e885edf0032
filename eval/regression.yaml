# CI regression bounds for `nfslam run` (SLAM, the `tiny` preset), set from measured values with a margin.
# tests/test_regression.py runs the pipeline on each sequence, evaluates it with the harness and fails
# when a figure exceeds its bound. Measured (README "Measured figures"):
#   sim_tiny:   ATE 0.109 m, mesh Chamfer-L1 0.82 m   (nfslam run, the built-in demo)
#   kitti_tiny: see kitti_tiny.ate_m below
sim_tiny:
  frames: "0:40"
  ate_m: 0.30
  chamfer_l1_m: 1.2
kitti_tiny:
  frames: "0:25"
  pose_source: semantickitti
  ate_m: 1.5
