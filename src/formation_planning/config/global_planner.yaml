# formation_planning global_planner node (paper section 3.2).
global_planner:
  ros__parameters:
    goal: [26.0, -20.0]        # [x, y] in map [m] (office_door goal); remove to wait
    # start: [2.5, 0.0]        # [x, y] [m]; unset = leader pose from /formation/state
    threshold_mode: exact      # exact (bottleneck) | fixed | stepwise (paper, step 0.01)
    threshold: 0.1             # fixed mode: traversable iff risk < threshold
    footprint_radius: 0.5      # risk inflation radius [m]
    min_replan_interval: 2.0   # [s]
