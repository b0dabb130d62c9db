# formation_planning local_planner node (paper section 3.3, eqs. 15-16).
local_planner:
  ros__parameters:
    size: 10.0              # local grid side [m]
    resolution: 0.05        # [m/cell]
    samples: 32             # feature samples per local map
    fov_samples: 32         # robot pose samples for P(seen)
    fov_decimation: 4       # P(seen) on 4x coarser cells (20 cm), upsampled
    laser_range: 8.0        # SICK LMS-200 [m]
    laser_fov_deg: 180.0    # SICK LMS-200 [deg]
    seen_probability: 0.9   # cells seen with P >= 0.9 update the persistent map
    obstacle_risk: 0.25     # risk > 0.25 -> obstacle (eq. 16 cost inf); a certain wall on a cell border gives 0.5 + 0.5
    waypoint_spacing: 0.5   # global path -> waypoints [m]
    memory_size: 60.0       # persistent map side without a global map [m]
    seed: 0
    leader_frame: robot0/base_link
    replan_cooldown: 5.0    # [s]
