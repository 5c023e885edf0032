"""Evaluation: trajectories (ATE/RPE via evo, KITTI drift) and meshes (SHINE-Mapping protocol).

Reads only run directories (`nfslam.results`) and plain files; knows nothing of the SLAM core. Modules are
imported on demand by the CLI, so `nfslam --help` does not pay for evo, Open3D or matplotlib.
"""
