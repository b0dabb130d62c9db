# formation_sim sim node. Defaults equal the ones in formation_sim/sim_node.py.
sim:
  ros__parameters:
    use_sim_time: true         # harmless: the sim IS the clock; its timers are wall (steady) timers and
                               # its stamps come from the simulation time
    world: office_door         # worlds/<name>.yaml or a path
    robots: 3                  # robot0 (leader) .. robot{N-1}; spawn: line/triangle/square/pentagon
    spacing: 0.0               # spawn spacing [m]; 0 = the world's spawn.spacing (shrunk if it collides)
    unmapped_boxes: true       # false: leave out the world's boxes that are not in the prior map (the soak's
                               # laps: loop_250m's box leaves 1 m each side of the corridor, no lap closes)
    real_time_factor: 1.0      # sim seconds per wall second
    step: 0.05                 # simulation step [s]
    seed: 0
    lockstep: false            # wait after each scan cycle for every robot's cmd_vel
    lockstep_timeout: 1.0      # [wall s]
    lockstep_control_period: 0.0   # with lockstep, hold at each multiple [s, sim] for every controller's
                                   # cmd_vel; 0 = off (mission.launch.yaml: 0.1, the controllers' period)
    odom_period: 0.05          # odom + ground_truth period [s]
    hokuyo_on_leader: false    # paper: only the follower carries the Hokuyo
    systematic_laser_error: true   # per-scan range offset uniform in +-bias_max (the observer models it)
    # Pioneer 3-AT: 0.7 m/s and 140 deg/s (Pioneer 3 Operations Manual, MobileRobots; FACTS.md,
    # unverified). Acceleration limits are our choice (unverified), below ARIA's p3at limits.
    # Body 0.505 x 0.626 m -> collision disc 0.40 m (half diagonal).
    max_linear: 0.7
    max_angular_deg: 140.0
    max_linear_accel: 0.5
    max_angular_accel_deg: 100.0
    robot_radius: 0.4
    robot_scan_radius: 0.28
    cmd_timeout: 0.5
    # Wheel odometry noise (core/robot.py): variance per metre / per radian turned; our choice,
    # skid steer drifts most in rotation. Systematic scale errors off by default.
    odom_k_dd: 0.0004          # (2 cm)^2 per m
    odom_k_thd: 0.000076       # (0.5 deg)^2 per m
    odom_k_thth: 0.0012        # (2 deg)^2 per rad
    odom_scale_d: 0.0
    odom_scale_th: 0.0
    # SICK LMS-200 (SICK LMS200/211/221/291 technical description; FACTS.md): 180 deg, 0.5 deg,
    # 361 beams, 8 m (8.19 m mm-mode), 5 mm 1-sigma, +-15 mm systematic; 4 Hz = paper's 250 ms.
    sick:
      fov_deg: 180.0
      beams: 361
      range_min: 0.0
      range_max: 8.0
      sigma: 0.005
      sigma_rel: 0.0
      rel_from: 1.0e9
      bias_max: 0.015
      rate: 4.0
      scan_time: 0.0133
    # Hokuyo URG-04LX (Hokuyo URG-04LX spec; FACTS.md): 240 deg (steps 44-725 of 1024), 683 beams
    # at 0.3515625 deg, 0.02-5.6 m, +-10 mm below 1 m, 1 % beyond (as 1-sigma); 10 Hz device,
    # published at 4 Hz (the paper's 250 ms cycle).
    hokuyo:
      fov_deg: 239.765625
      beams: 683
      range_min: 0.02
      range_max: 5.6
      sigma: 0.01
      sigma_rel: 0.01
      rel_from: 1.0
      bias_max: 0.0
      rate: 4.0
      scan_time: 0.1
