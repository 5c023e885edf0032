# CI regression bounds for `nfslam run` (SLAM, the `tiny` preset), set from measured values with a margin.
# tests/test_regression.py runs the pipeline on each sequence, evaluates it with the harness and fails
# when a figure exceeds its bound. Measured with `pytest -s tests/test_regression.py` (deterministic):
#   sim_tiny:   ATE 0.619 m, mesh Chamfer-L1 0.502 m, F-score 19.8 %
#   kitti_tiny: ATE 0.225 m against the SemanticKITTI poses (KISS-ICP: 0.031 m, ICP: 0.132 m)
sim_tiny:
  frames: "0:40"
  ate_m: 0.9
  chamfer_l1_m: 0.75
kitti_tiny:
  frames: "0:25"
  pose_source: semantickitti
  ate_m: 0.45
