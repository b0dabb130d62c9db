# Leader localization node (ros2 run formation_localization md_ekf --ros-args --params-file <this>)
md_ekf:
  ros__parameters:
    robots: [robot0, robot1, robot2]     # leader first
    filter: md_ekf                       # ekf | md_ekf | schmidt
    md_variant: previous_noise           # previous_noise | augmented | paper | regularised (see README)
    ic_probability: 0.99                 # individual compatibility gate [1]
    jc_probability: 0.99                 # joint compatibility gate [1]
    # initial absolute poses in map, [x, y, yaw] per robot [m, m, rad] (office_door start, 1.5 m wedge)
    initial_poses: [2.5, 0.0, 0.0, 1.2, 0.75, 0.0, 1.2, -0.75, 0.0]
    initial_sigma: [0.1, 0.1, 0.05]      # [m, m, rad]
    odom_sigma_fixed: [0.005, 0.005, 0.003]  # per cycle [m, m, rad]
    odom_sigma_rate: [0.05, 0.03, 0.05]      # per metre / radian travelled [1]
    gather_window: 0.15                  # [s]
    gather_deadline: 0.3                 # [s]
    max_future: 0.5                      # [s]
    diagnostics_period: 1.0              # [s]
    # Range offset common to all beams of one scan (the SICK's systematic error), per sensor: the
    # observers' range_bias_sigma. Features of one scan then get their cross-covariances (README).
    range_bias_sensors: [scan]
    range_bias_sigma: [0.008660254037844387]   # [m] = 0.015/sqrt(3)
    update_with_corners: false           # corners are paired and fused, not used in the update (README)
    stale_after: 1.0                     # [s] diagnostics name a robot whose observations are older
