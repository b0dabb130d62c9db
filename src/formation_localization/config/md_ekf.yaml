# Leader localization node (ros2 run formation_localization md_ekf --ros-args --params-file <this>)
md_ekf:
  ros__parameters:
    robots: [robot0, robot1, robot2]     # leader first
    filter: md_ekf                       # ekf | md_ekf | schmidt
    # consider | previous_noise | augmented | paper | regularised (README). previous_noise since session 14:
    # 100 of 100 map draws of a door_opens recording pass (consider: 94), and 2- and 5-robot recordings
    # replay at 91.0 / 93.5 % of the steps <= upper (consider: 77.1 / 79.5 %). consider is the variant
    # that is exact in the linear limit (test_filters_equations.py); live, it was over-confident.
    md_variant: previous_noise
    ic_probability: 0.99                 # individual compatibility gate [1]
    jc_probability: 0.99                 # joint compatibility gate [1]
    # initial absolute poses in map, [x, y, yaw] per robot [m, m, rad] (office_door start, 1.5 m wedge)
    initial_poses: [2.5, 0.0, 0.0, 1.2, 0.75, 0.0, 1.2, -0.75, 0.0]
    initial_sigma: [0.1, 0.1, 0.05]      # [m, m, rad]
    # Odometry increment noise per cycle: var = fixed² + per_metre · distance + per_radian · rotation,
    # distance and rotation summed over the odometry messages of the cycle (README "Odometry noise").
    # The simulated Pioneer's values (formation_sim config/sim.yaml k_dd, k_thd, k_thth). Until session 16
    # sigma = fixed + rate · |net increment| (rate 0.05, 0.03, 0.05): its heading errors were 1.1-1.5
    # sigma RMS on a door_opens recording, 2-5 % of cycles beyond 3 sigma.
    odom_sigma_fixed: [0.005, 0.005, 0.003]            # floor per cycle [m, m, rad]
    odom_variance_per_metre: [0.0004, 0.0001, 0.000076]  # [m²/m, m²/m, rad²/m]
    odom_variance_per_radian: [0.0, 0.0, 0.0012]         # [m²/rad, m²/rad, rad²/rad]
    gather_window: 0.15                  # [s]
    gather_deadline: 0.3                 # [s]
    max_future: 0.5                      # [s]
    diagnostics_period: 1.0              # [s]
    # Range offset common to all beams of one scan (the SICK's systematic error), per sensor: with
    # sigma > 0 (= the observers' range_bias_sigma, 0.015/sqrt(3) m) features of one scan get their
    # cross-covariances. Off (0): each feature keeps the offset in its own covariance (observer) but
    # the leader treats features as independent. The cross-covariances make the difference of two
    # walls of one scan sub-millimetre precise, and the filters' linearised map bookkeeping is not
    # that good: over 13 map draws replayed on one recording (README, "Live consistency") md_ekf
    # was at or below the NEES upper bound on 20-96 % of steps with them, 55-97 % without.
    range_bias_sensors: [scan]
    range_bias_sigma: [0.0]              # [m]
    # A map feature pairs at most once per robot (default) or per scan (each laser of a follower):
    # per scan pairs both lasers' views of a wall, JCBB 4-7x faster, but less consistent (README).
    pair_once_per: robot
    update_with_corners: false           # corners are paired and fused, not used in the update (README)
    # Map lines parallel within 3 sigma of their angle difference share the direction of their
    # position Jacobian (README "Parallel walls"): the wedge between two parallel walls' map angles
    # is no along-wall information. 0 = each line's own map angle (paper eq. 5).
    parallel_line_sigma: 3.0             # [1]
    # ... at least: a fixed 3 sigma over all pairs of a large map's lines splits truly parallel walls
    # (the 250 m loop's 71 lines: 35 of 60 map draws). Family-wise: split with probability <= this
    # (Bonferroni over the line pairs: 4.43 sigma for door_opens' 15 lines, 5.07 for the loop's 71).
    parallel_line_false_split: 0.001     # [1]
    # md_ekf keeps the formation's cross-covariance with the map (P_RM, 3m x 2n) and uses it in the
    # differenced update (README "Map cross-covariance"): a feature seen again after a gap (a lost
    # message, a turn) is not new information. false = the paper's MD-EKF.
    track_map_cross: true
    # md_ekf differences a map feature only against the same robot's previous sighting of it (session 16,
    # README "Differencing within a robot"): the paper's Λ differences across robots too, and there it
    # carries another robot's angle residual times the robots' along-wall separation, which a corridor
    # does not observe. Twelve door_opens recordings replay at 99.1-100 % of the steps <= the NEES bound
    # within robots; the two that failed with the paper's Λ (81.0, 89.4 %) at 100 %. false = the paper.
    difference_within_robot: true
    # md_ekf leaves out of the update the pairings whose differenced innovation (the change of a residual
    # between two sightings, eq. 9) fails this chi-square gate (session 17, README "Differenced-innovation
    # gate"): on the loop, the box beside a wall was paired with the wall at one scan and the wall itself
    # at the next (NIS 9 657 on 8 dof), and robot1 turned 0.27 rad off for good. 0 = off (the paper).
    differenced_gate: 0.999
    stale_after: 1.0                     # [s] diagnostics name a robot whose observations are older
