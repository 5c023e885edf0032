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
tsdf:                             # TSDF fusion (Open3D VoxelBlockGrid): the mapping table's classical baseline
                                  # (compare --mapping); each scan is triangulated and rendered into depth images
                                  # around the sensor, which Open3D integrates. Figures: simulated tiny (--frames 8),
                                  # all 8 scans at ground-truth poses, eval-mesh with 300,000 samples; these values:
                                  # C-L1 18.2 cm, completeness 31.1 cm, 8.0 % of the mesh > 20 cm from the truth
  voxel_size: 0.1                 # m; 0.2: C-L1 31.1 cm
  truncation: 0.8                 # m; the ground is seen at grazing angles, where the distance along a ray is many
                                  # times the distance to the surface: 0.3 m leaves no voxel behind distant ground
                                  # (C-L1 28.1 cm, completeness 51 cm); 1.5: 17.9 cm, but 10.8 % > 20 cm off
  block_resolution: 8             # voxels along a block's edge (Open3D allocates whole blocks)
  min_range: 1.5                  # m, as nfslam's preprocess: the ego vehicle's returns
  max_range: 80.0                 # m; also the depth images' far limit
  faces: 6                        # virtual pinhole cameras around the sensor, 60 degrees wide each
  pixel_deg: 0.2                  # degrees per pixel at a face's centre: a voxel reads the depth at its pixel's
                                  # centre, off by up to half a pixel, which on grazing ground is decimetres
                                  # (C-L1 0.5: 33.7 cm, 0.3: 22.5, 0.1: 16.4 at 1.8 times the time)
  min_elevation_deg: -30.0        # the faces cover these elevations (HDL-64E and the simulator: -24.9 to +2);
  max_elevation_deg: 25.0         # returns outside them are not integrated
  max_edge: 4.0                   # m; a triangle of the scan with a longer edge spans a depth jump and is not
                                  # rendered (2: C-L1 30.5 cm; 6: 15.3 cm, but 13.2 % of the mesh > 20 cm off:
                                  # surfaces across depth jumps that are not there)
  weight_threshold: 1.0           # observations a voxel needs to take part in the mesh
  max_num_threads: 0              # Open3D's ray caster; 0: all cores
