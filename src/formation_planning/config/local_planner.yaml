# formation_planning local_planner node (paper section 3.3, eqs. 15-16).
local_planner:
  ros__parameters:
    size: 10.0              # local grid side [m]
    resolution: 0.05        # [m/cell]
    samples: 32             # feature samples per local map
    fov_samples: 32         # robot pose samples for P(seen)
    fov_decimation: 4       # P(seen) on 4x coarser cells (20 cm), upsampled (far-corner test: safe)
    laser_range: 8.0        # SICK LMS-200 on every robot [m]
    laser_fov_deg: 180.0    # SICK LMS-200 [deg]
    follower_laser_range: 5.6      # Hokuyo URG-04LX on the followers [m] (0 = none)
    follower_laser_fov_deg: 240.0  # Hokuyo URG-04LX [deg]
    bearing_bins: 360       # occlusion: pseudo-angle bins over 360 deg (0.64-1.27 deg each)
    gap_bins: 3             # occluder ranges min-filtered over +-3 bins: gaps of < ~4-7 deg between pieces close
    occlusion_margin: 0.05  # a cell is seen free only if its far corner is 5 cm before the first occluder [m]
    occlusion_risk: 0.0     # any cell hit by a feature sample occludes
    robot_radius: 0.3       # teammates occlude as discs [m] (Pioneer 3-AT)
    footprint_radius: 0.35  # local obstacles inflated by the leader's 0.25 m half-width + 0.1 m [m] (hard)
    clearance_radius: 1.5   # cells nearer an obstacle than this cost more: paths keep off door jambs and run
                            # down the middle of a 3 m corridor (0.9: a path 0.5 m off the middle, the door
                            # trigger missed) [m]
    clearance_weight: 2.0   # cost factor 1 + 2 at the footprint edge, 1 from clearance_radius (0: off) [1]
    teammate_radius: 1.4    # the path keeps off teammates: cells nearer a teammate's centre cost more [m]
    teammate_weight: 2.0    # cost factor 1 + 2 at a teammate's centre, 1 from teammate_radius (0: off) [1]
    teammate_waypoint_radius: 0.9  # a waypoint within 0.9 m of a teammate's centre (two 0.4 m discs + 0.1)
                                   # is no target while another reachable one is (0: off) [m]
    seen_probability: 0.9   # cells with free-space evidence in >= 90 % of pose samples take the observed risk
    obstacle_risk: 0.25     # risk > 0.25 -> obstacle (eq. 16 cost inf); a certain wall on a cell border gives 0.5 + 0.5
    waypoint_spacing: 0.5   # global path -> waypoints [m]
    target_tie: 0.3         # waypoints within 0.3 m of the least cost-to-go: the furthest is the target [m]
    # The target search (eq. 15 to every waypoint) on 10 cm blocks, the path at 5 cm in a 0.3 m band round the
    # coarse one (session 17, README "Coarse target search"): on three door_opens recordings the same path in
    # >= 90 % of the cycles, the same dead-end verdict in all, the cycle 14-18 % shorter. 1 = all at 5 cm.
    search_decimation: 2
    path_band: 0.3          # [m]
    memory_size: 60.0       # persistent map side without a global map [m]
    seed: 0
    leader_frame: robot0/base_link
    replan_cooldown: 5.0    # [s]
    dead_end_cycles: 3      # consecutive dead-end cycles (0.25 s each) before a replan request
    stall_time: 30.0        # the leader within stall_radius this long with a local path: replan (0: off) [s]
    stall_radius: 0.5       # [m]
