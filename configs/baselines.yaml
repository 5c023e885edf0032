# Fixed baseline parameters, the same on every sequence (the paper's Table I protocol), read by
# `nfslam compare`; each key is defined in src/nfslam/baselines/settings.py.
icp:                              # Open3D point-to-plane ICP, scan to previous scan
  min_range: 1.5                  # m, range crop before registration (as nfslam's preprocess)
  max_range: 80.0                 # m
  voxel_size: 0.5                 # m, voxel down-sampling of both scans
  normal_radius: 1.5              # m, KD-tree hybrid search radius for the target's normals
  normal_max_nn: 30               # neighbours at most in that search
  max_correspondence_distance: 1.0  # m; pairs farther apart are not matched
  max_iterations: 50
  relative_fitness: 1.0e-6        # ICP convergence criteria
  relative_rmse: 1.0e-6
kiss_icp:                         # KISS-ICP 1.3.0, its own defaults (as its paper runs it)
  min_range: 0.0
  max_range: 100.0
  deskew: auto                    # auto | on | off; auto: only when the loader has per-point times (KITTI: off)
  voxel_size: null                # null: KISS-ICP's heuristic, max_range / 100
  max_points_per_voxel: 20
  initial_threshold: 2.0
  min_motion_th: 0.1
  max_num_iterations: 500
  convergence_criterion: 1.0e-4
  max_num_threads: 0              # 0: all cores
genz_icp:                         # GenZ-ICP 0.3.2, its own defaults (genz_icp.config.GenZConfig); its pretuned
                                  # kitti.yaml / outdoor.yaml gave the same ATE on KITTI tiny at half the fps
  min_range: 0.3                  # m, range crop before registration
  max_range: 100.0                # m; also scales its adaptive threshold
  deskew: auto                    # auto | on | off, as kiss_icp (its default is off; its tuning guide: on for vehicles)
  voxel_size: 0.3                 # m, local map voxels and the first scan's voxel filter; null: max_range / 100
  map_cleanup_radius: 100.0       # m, map voxels farther than this from the sensor are dropped
  desired_num_voxelized_points: 2000  # the scan's voxel filter adapts its size to keep about this many points
  planarity_threshold: 0.2        # surface variation below which a map neighbourhood counts as a plane
                                  # (point-to-plane residual), else point-to-point
  max_points_per_voxel: 1         # map points kept per voxel
  initial_threshold: 2.0          # m, correspondence threshold until the sensor has moved 5 * min_motion_th
  min_motion_th: 0.1              # m, motion below which the adaptive threshold is not updated
  max_num_iterations: 100         # ICP iterations at most per scan
  convergence_criterion: 1.0e-4   # stop when the update's norm is below this
