# Follower node (formation_control follower): one process per follower.
# Load with: ros2 run formation_control follower --ros-args --params-file follower.yaml -p robot_id:=robot1
/**:
  ros__parameters:
    robot_id: robot1          # this follower (not the leader)
    spacing: 1.5              # formation side length [m] (= office_door spawn spacing; shape from the robot count)
    rate: 10.0                # control rate [Hz]
    stale_timeout: 1.0        # formation state older than this stops the robot [s]
    scan_timeout: 1.0         # scan older than this stops the robot [s]
    moving_lag: 0.4           # scan-differencing baseline for moving obstacles (people) [s]
    frame_chord: 1.0      # formation frame heading: chord over this much leader track [m] (formation_frame.py)
    laser_x: 0.0              # laser position ahead of base_link [m]
    robot_filter_margin: 0.15 # scan points this close to a teammate's footprint are the teammate [m]
    state_topic: /formation/state
    path_topic: /formation/path_ahead  # the leader's path ahead (leader node), for give-way; empty: none
    # Give way to the leader's path ahead (core/give_way.py): pushed off it within the clearance
    give_way_clearance: 1.0   # [m]; 0 = off (2 x robot_radius + 0.2)
    give_way_lookahead: 3.0   # length of the leader's path ahead kept free [m]
    k_give_way: 1.5           # [N/m]
    f_give_way_max: 1.5       # [N] (above f_slot_max: it wins over the slot)
    give_way_path_timeout: 2.0  # a local path older than this is ignored [s]
    stuck_speed: 0.05         # commanded |v| below this counts as standing [m/s] (core/recovery.py)
    stuck_time: 3.0           # standing this long is stuck: static obstacles then only centre the robot [s]; 0 = off
    recovery_time: 5.0        # a recovery lasts this long [s]
    scan_topic: ''            # empty: /<robot_id>/scan
    cmd_vel_topic: ''         # empty: /<robot_id>/cmd_vel
    # Spring-damper gains (README "Model and gains")
    k_link: 0.6               # linear link stiffness [N/m]
    b_link: 0.8               # linear link damping [N s/m]
    k_torsion: 0.6            # torsional stiffness [N m/rad]
    b_torsion: 0.6            # torsional damping [N m s/rad]
    k_slot: 0.8               # attraction to the formation slot [N/m]
    b_slot: 1.6               # damping relative to the slot velocity [N s/m]
    f_slot_max: 0.8           # cap of the spring pull [N]
    k_repulsion: 0.4          # obstacle repulsion gain [N m]
    influence_radius: 0.6     # obstacle clearance beyond which no repulsion [m]
    f_repulsion_max: 3.0      # cap of the repulsion [N]
    k_moving: 0.8             # moving-obstacle repulsion gain [N m]
    moving_influence: 1.2     # moving-obstacle influence clearance [m]
    moving_memory: 0.0        # a point seen moving keeps its place flagged this long [s]; 0 = off (8 s flagged
                              # walls after timing errors in formation_sim: followers spun, see README)
    moving_memory_radius: 0.3 # radius of a remembered moving point [m]
    robot_radius: 0.4         # footprint disc [m]: half diagonal of the Pioneer 3-AT 0.626 x 0.505 m body
    k_robot_repulsion: 1.5    # teammate repulsion gain [N m]
    robot_influence: 0.8      # teammate disc gap beyond which no repulsion [m]: reaches 2 x 0.4 + 0.8 = 1.6 m
    k_heading: 1.0            # heading gain [1/s] (2.0 weaved in formation_sim: loop delay)
    # Pioneer 3-AT limits (FACTS.md, operations manual, unverified)
    v_max: 0.7                # [m/s]
    v_reverse_max: 0.0        # [m/s] 0: never reverse: the SICK sees the front 180 deg only (the guard refuses too)
    omega_max: 2.443          # 140 deg/s [rad/s]
    a_max: 0.5                # [m/s^2]
    alpha_max: 1.75           # 100 deg/s^2, ARIA default rotational acceleration [rad/s^2]
    # Safety guard (own scan, applied last)
    d_slow: 0.5               # clearance ahead below which speed is scaled down [m]
    d_stop: 0.1               # clearance ahead below which translation stops [m]
    brake_decel: 0.5          # guard: the base's braking deceleration [m/s^2] (sim max_linear_accel)
    brake_latency: 0.1        # guard: command-to-braking delay [s] (one control period)
