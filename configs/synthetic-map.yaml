# The simulator's scenes mapped with known poses (`nfslam run --poses gt`; eval/bench_mapping.py measures
# the meshes): `synthetic` plus what cuts the spurious sheets a voxel off the surface, so that the mesh
# mask can grow by one voxel and fill the gaps between far scan lines. SLAM on the simulator keeps
# `synthetic`: these settings are not measured for tracking.
base: synthetic
mapping:
  target: plane            # distances to the closest point's tangent plane, not to the point
  normal_samples: 2        # samples off the surface along its normal, either side
  normal_range: [0.05, 0.3]
  # A tenth of the paper preset's forgetting weights: with the full ones, regions first mapped from afar
  # keep a wrong coarse level that later close views cannot pull back.
  reg_weights: [0.001, 0.0003, 0.0001]
mesh:
  grow: 1                  # the mask grows by one voxel: the gaps between far scan lines are meshed
  # Along the observed surface's tangent plane only, not to every neighbour: the grown cells then continue
  # the surface instead of adding sheets beside it (a higher F-score on the simulated town).
  grow_along: surface
