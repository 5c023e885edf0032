# CI regression bounds for `nfslam run` (SLAM), set from measured values with a margin.
# tests/test_regression.py runs the pipeline on each sequence, evaluates it with the harness and fails
# when a figure exceeds its bound. Measured with `pytest -s tests/test_regression.py` (deterministic):
#   sim_tiny 0:25 (tiny preset):     ATE 0.0103 m, mesh Chamfer-L1 0.128 m, F-score 57.8 % (vs gt_mesh.ply,
#                                    sampled at 400 points per m²; the ground truth is what all 40 frames saw)
#   kitti_tiny 0:25 (kitti preset):  ATE 0.0177 m against the SemanticKITTI poses (KISS-ICP: 0.031 m,
#                                    GenZ-ICP 0.021 m, ICP: 0.132 m; the tiny preset: 0.0243 m in 1.6x the time)
# sim_tiny runs 25 of the sequence's 40 frames and KITTI its own preset, so that the suite stays under
# 10 minutes on a slow 2-core machine.
# Bounds are about twice the measured figure (the Chamfer-L1 1.6x): other CPUs and builds round differently.
sim_tiny:
  preset: tiny
  frames: "0:25"
  ate_m: 0.03
  chamfer_l1_m: 0.25
kitti_tiny:
  preset: kitti
  frames: "0:25"
  pose_source: semantickitti
  ate_m: 0.03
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
# Fast motion (tests/test_fast_motion.py): `nfslam run -c kitti` where the constant-velocity guess is far
# off; besides the ATE bound, no frame may be off the ground truth's motion by > 0.25 m or 1° unflagged.
fast_motion:
  sharp_turn:
    # the tiny street turning at 6.2° per frame, with 0.3° of roll/pitch vibration per frame
    simulate: "--preset tiny --speed 8 --turn-speed 7.3 --turn-radius 7 --vibration 0.3 --frames 36"
    frames: "0:36"
    ate_m: 0.05
  sharp_turn_distorted:
    # the same drive with motion distortion (per-point sweep times): every scan smeared by its motion, up
    # to 6.2° at the apex, and the vibration's 0.3° unpredictable from the scan before. Measured: ATE
    # 0.023 m with the deskew retracks (preprocess.deskew_retracks: 2), 0.049 m deskewing only with the
    # predicted motion (deskew_retracks: 0)
    simulate: "--preset tiny --speed 8 --turn-speed 7.3 --turn-radius 7 --vibration 0.3 --frames 36 --motion-distortion"
    frames: "0:36"
    ate_m: 0.035
  kitti_every_third:
    frames: "0:25:3"  # 2.5 m per frame
    ate_m: 0.05
  curve_at_speed:
    # the motion benchmark's curve2 drive: a 90° curve taken at 2 m per frame (4° per frame at its apex),
    # 93 frames through the street built around the path (simulate --trajectory). Measured: ATE 0.014 m,
    # path 0.029 % short (tracking.voxel_point: mean, 0.031 m and 0.078 %: a bias in every step)
    drive: curve2
    ate_m: 0.025
    length_error: 0.0005  # |estimated path length / true - 1|
