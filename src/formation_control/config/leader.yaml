# Leader node (formation_control leader): pure pursuit on /planning/local_path.
# Load with: ros2 run formation_control leader --ros-args --params-file leader.yaml
/**:
  ros__parameters:
    robot_id: robot0            # the leader (first id of /formation/state)
    spacing: 1.5                # formation side length [m] (= office_door spawn spacing; shape from the robot count)
    rate: 10.0                  # control rate [Hz]
    stale_timeout: 1.0          # formation state older than this stops the leader [s]
    scan_timeout: 1.0           # scan older than this stops the leader [s]
    moving_lag: 0.4             # scan-differencing baseline for moving obstacles [s]
    frame_chord: 1.0        # formation frame heading: chord over this much leader track [m] (formation_frame.py)
    laser_x: 0.0                # laser position ahead of base_link [m]
    path_topic: /planning/local_path
    goal_topic: /planning/global_path      # its last point is the mission goal (empty: the local path's end)
    state_topic: /formation/state
    scan_topic: ''              # empty: /<robot_id>/scan
    cmd_vel_topic: ''           # empty: /<robot_id>/cmd_vel
    status_topic: /mission/leader_status   # MissionStatus; REACHED at the goal
    path_ahead_topic: /formation/path_ahead  # the first path_ahead_length of the local path, for the followers' give-way
    path_ahead_length: 3.0    # [m] (= the followers' give_way_lookahead)
    path_ahead_step: 0.25     # point spacing [m]
    # Pure pursuit and slow-down
    lookahead: 1.2              # carrot distance [m]
    v_nominal: 0.5              # cruise speed [m/s]
    goal_tolerance: 0.3         # goal reached within this distance [m]
    slowdown_radius: 1.5        # speed ramps down within this distance of the goal [m]
    stretch_start: 0.3          # shape error where slowing starts [m]
    stretch_stop: 1.5           # shape error where the speed factor reaches stretch_min_factor [m]
    stretch_min_factor: 0.2     # [1]
    stretch_halt: 3.0           # shape error beyond which the leader waits [m]
    turn_in_place: 1.2          # carrot bearing beyond which the leader turns in place [rad]
    b_track: 2.0                # damper towards the pursuit velocity [N s/m]
    # Passing teammates ahead (turning round in a corridor: leader_strategy.pass_force)
    pass_gain: 3.0              # sideways push per metre of missing lateral room [N/m]; 0 = off
    pass_margin: 0.1            # lateral room kept beyond the guard's need [m]
    pass_window: 2.0            # teammates up to this far ahead count [m]
    pass_wait: 4.0              # the leader standing this long sidesteps [s]
    pass_hold: 8.0              # ... for this long [s]
    # Obstacle repulsion and limits (same model as the followers)
    k_repulsion: 0.4
    influence_radius: 0.6
    f_repulsion_max: 3.0
    k_moving: 0.8
    moving_influence: 1.2
    moving_memory: 0.0          # a point seen moving keeps its place flagged this long [s]; 0 = off (README)
    moving_memory_radius: 0.3   # radius of a remembered moving point [m]
    robot_radius: 0.4           # footprint disc [m] (= the sim's collision disc)
    k_heading: 1.0              # heading gain [1/s]
    v_max: 0.7                  # Pioneer 3-AT [m/s] (FACTS.md)
    v_reverse_max: 0.0          # [m/s] 0: never reverse: the SICK sees the front 180 deg only (the guard refuses too)
    omega_max: 2.443            # 140 deg/s [rad/s]
    a_max: 0.5                  # [m/s^2]
    alpha_max: 1.75             # [rad/s^2]
    d_slow: 0.5                 # guard slow clearance [m]
    d_stop: 0.1                 # guard stop clearance [m]
    brake_decel: 0.5          # guard: the base's braking deceleration [m/s^2] (sim max_linear_accel)
    brake_latency: 0.1        # guard: command-to-braking delay [s] (one control period)
