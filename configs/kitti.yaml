# KITTI-scale streets (HDL-64E, ~120 k points per scan): the fast preset's map and Gauss–Newton tracking
# with the paper's 0.25 m finest level, more mapping per frame, and a symmetric sampling band.
base: fast
field:
  resolution: 0.25          # m; the paper's finest level for street scenes
  # Frames after which a part of the map no scan has trained is left out of tracking and refitted by the
  # scans that see it again (`mapping.stale_rows`): a revisit goes to the loop closer instead of the
  # tracker jumping onto the drifted old pass, a jump the pose graph would take for motion. Longer than a
  # street stays in view (~100 frames). Simulated 05 (2761 frames, loop closure on): ATE 0.283 -> 0.092
  # m. Off without loop closure, where that jump is the only correction a revisit gets.
  forget_after: 150
mapping:
  # Adam iterations per frame, coarse to fine. Fewer leave the newest parts of the map under-fitted (the
  # fast preset's 15: too rough to track), and under-fitted surfaces bias every step the same way: on a
  # simulated 10 % climb (KITTI 03's path) 30 iterations pitched the trajectory 0.34° nose-down over 250
  # frames, 45 0.05° (full 03: ATE 0.172 -> 0.074 m); a higher learning rate instead made it worse.
  iters: 45
  # The first scan alone is the map the next ones are tracked against: fitted with 30 iterations it
  # tilts the first steps by 0.1 deg in pitch, which stays in the whole trajectory (5x costs ~1 s once).
  first_frame_iters: 150
  max_samples: 49152        # samples per frame at most: fewer cost accuracy, more cost time
  # Free-space and behind samples over the same range on both sides of the hit: where one side's band
  # holds more samples near the surface, the fit pulls the surface that way (a few cm off the points).
  free_range: [0.1, 1.0]    # m before the hit
  behind_range: [0.1, 1.0]  # m behind the hit
  # A street stays in view for ~100 frames; summed importance stiffens its rows with each of them until
  # new scans cannot correct the map, and the tracker then follows only 60-75 % of the car's pitch and
  # roll changes: on simulated 07 the trajectory tilted 1.2° and drifted 2.6 m in height. Keeping 0.9 of a
  # row's importance per frame bounds it at ~10 frames' worth (07 frames 0-600: tilt 1.16° -> 0.12°).
  importance_decay: 0.9
  # A tenth of the paper's forgetting weights (as synthetic-map): with the full ones, road first mapped
  # from afar, sparse and at grazing angles, keeps its low fit when close scans see it, the tracker
  # sinks onto it and the next scans are mapped lower still (simulated 8 % climb, 88 frames: the own-pose
  # mesh 11 % worse in C-L1 than the ground-truth-pose one; with these 7 %). The price: a young map
  # slides more under the tracker along the road (88 frames with 0.3° vibration: ATE 0.011 -> 0.025 m).
  reg_weights: [0.001, 0.0003, 0.0001]
  # The MLPs train over the first 30 frames, then stay fixed (the shared decoders must not drift with
  # each new street). After only 10 they are a draw of those frames' samples: the same 88 simulated
  # frames mapped with ground-truth poses read C-L1 7.8-9.7 cm over three sampling seeds, 7.7-7.8 cm
  # with 30.
  freeze_decoders_after: 30
  # Replaying the field's own surface near the sensor re-teaches it what it already holds, against the
  # new scan; with the decoders frozen only the rows a scan sees are trained, so no street forgets without
  # it. With replay on the town's odometry read 0.235 m, off 0.028 m (importance_decay 0.9 in both).
  replay:
    enabled: false
tracking:
  optimizer: gn
  # Gauss–Newton iterations with the 1, 2 and 3 coarsest levels. A speed change the constant-velocity
  # guess misses (0.55 m at 3 m per frame) needs up to 6 coarse steps of the 0.3 m trust region: after 2,
  # the finer levels settled 0.26 m short. Where the guess is right the stage stops after 1-2 (below).
  schedule: [6, 2, 12]
  # A Gauss–Newton stage ends once a step lowers the cost by less than 1.5 %: a third less tracking time
  # than the default 0.3 % at the same accuracy; 3 % tracks the simulated town less well.
  converged_gain: 0.015
  voxel_size: 0.6           # m; scan down-sampling before tracking
  # Points per scan (of the down-sampled ones). Each frame's pose error is mapped in and the next scan is
  # tracked against it, so the height drifts as a random walk whose step is the tracker's noise; more
  # points shrink that step. Simulated town, 564 frames, mapping seeds 0 / 1, 3000 -> 8000 points: RMS
  # off the ground truth without alignment 2.3 / 4.7 -> 1.7 / 3.5 cm, ATE 0.010 / 0.012 -> 0.007 /
  # 0.007 m, own-pose mesh C-L1 6.97 / 7.89 -> 6.93 / 7.57 cm. Tracking costs 25 % (town) to 55 %
  # (KITTI tiny) more, a frame up to 6 % (eval/bench_profile.py --preset, both in one run).
  max_points: 8000
loop_closure:
  # Every 20 frames the field tracks again the scan it tracked 20 frames before; where the map has moved
  # under the tracker since (the young map's MLPs training, a turn's rows retrained), the scan lands
  # elsewhere, and the pose graph takes that motion out of the trajectory (`nfslam.loops.anchor`).
  # Simulated town, 564 frames: ATE 0.025 -> 0.013 m, 13.7 -> 2.2 cm RMS off the ground truth without
  # alignment; simulated 07, 1101 frames: ATE 0.031 -> 0.011 m, 5.9 -> 3.7 cm (`anchor_sigma`'s default).
  # Every 10 frames rolled the town's first turn by 0.05°; every 20 costs one tracking per 20 frames.
  anchor_every: 20
