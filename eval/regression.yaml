# CI regression bounds for `nfslam run` (SLAM, the `tiny` preset), set from measured values with a margin.
# tests/test_regression.py runs the pipeline on each sequence, evaluates it with the harness and fails
# when a figure exceeds its bound. Measured with `pytest -s tests/test_regression.py` (deterministic):
#   sim_tiny:   ATE 0.0104 m (KISS-ICP: 0.079 m), mesh Chamfer-L1 0.131 m, F-score 44.8 % (vs gt_mesh.ply,
#               sampled at 400 points per m²: at 2500 the evaluation took 230 s of the suite for 0.123 m)
#   kitti_tiny: ATE 0.0223 m against the SemanticKITTI poses (KISS-ICP: 0.031 m, ICP: 0.132 m)
# Bounds are about twice the measured figure: other CPUs and library builds round differently.
sim_tiny:
  frames: "0:40"
  ate_m: 0.03
  chamfer_l1_m: 0.2
kitti_tiny:
  frames: "0:25"
  pose_source: semantickitti
  ate_m: 0.045
# Semantic mapping (tests/test_semantics.py): `nfslam run --poses gt --semantics --mesh`, then
# `nfslam eval-mesh --semantics`; the mesh's mean IoU must exceed the bound (measured, with margin).
# Measured with `pytest -s tests/test_semantics.py` (deterministic on CPU; one-hot, cross-entropy):
#   sim_tiny 0:6 (tiny preset):   mean IoU 82.8 % (road 94.0, building 89.5, car 84.2, vegetation 91.7,
#                                 trunk 60.5, pole 77.0) against the simulator's gt_cloud.label
#   kitti_tiny 0:3 (kitti preset): mean IoU 79.1 % over 12 classes against the labelled scans
semantics:
  sim_tiny:
    frames: "0:6"
    mean_iou_min: 70.0
  kitti_tiny:
    frames: "0:3"
    mean_iou_min: 60.0
