# Scenario loop_250m (paper Figs. 6-7): the 250 m corridor loop with people in the hall and a box
# appearing in the north corridor at t = 60 s (not in the prior map).
global_planner:
  ros__parameters:
    goal: [60.0, 45.0]         # north corridor: the short west/north route meets the box (Fig. 7) [m]
    # The least-risk plan (Fig. 7: "depending on the risk level, the corridor is considered traversable
    # or not"): 0.044 by the north corridor; with the box in the observed memory the corridor is closed
    # and the way round the loop (~227 m) needs 0.123. A fixed 0.1 found no path there (session 13).
    threshold_mode: exact
mission_monitor:
  ros__parameters:
    scenario: loop_250m
    world: loop_250m
    goal: [60.0, 45.0]         # = global_planner goal (the world file's goal [0, 10] lies on the way there:
                               # until session 4 the monitor used it and ended the mission 12.9 m after the start)
    timeout: 900.0             # [s, sim]
    # Soak / lap mode only (launch arg laps:=true, `make soak`): the loop's corridor corners, driven
    # anticlockwise from the start (5, 0) east through the hall side, north, west, south, again and
    # again until the timeout; the monitor publishes each leg as the straight centre line between two
    # corners (mission_monitor_node docstring). Ignored without laps:=true.
    lap_goals: [80.0, 0.0, 80.0, 45.0, 0.0, 45.0, 0.0, 0.0]   # four corners, x0, y0, x1, y1, ... [m]
    lap_goal_tolerance: 2.0    # leader within this of a corner: the next leg [m]
local_planner:
  ros__parameters:
    # Physical values (formation_planning README "Local path"): the FOV model has occlusion (a cell is
    # cleared only with free-space evidence: before the first fused feature / teammate on its bearing)
    # and the local obstacles are inflated by the leader's footprint, so the earlier work-arounds
    # (size 6, laser_range 1.5, laser_fov_deg 90, resolution 0.1, obstacle_risk 0.05) are reverted.
    size: 10.0
    resolution: 0.05
    laser_range: 8.0           # SICK LMS-200 [m]
    laser_fov_deg: 180.0
    obstacle_risk: 0.25
# formation_control: wall repulsion starts at influence_radius (0.6 m) of disc clearance; a 1.65 m
# triangle in a 3 m corridor has 0.275 m, so the followers were pushed inwards while in their slots
# and turned ~100 deg in place at the start. 0.27 m: no force in the slot; the guard still stops ahead.
follower_robot1:
  ros__parameters:
    influence_radius: 0.27
    k_repulsion: 1.0          # 0.4: with the short influence a follower drifted into the wall while the slots swung
follower_robot2:
  ros__parameters:
    influence_radius: 0.27
    k_repulsion: 1.0          # 0.4: with the short influence a follower drifted into the wall while the slots swung
follower_robot3:
  ros__parameters:
    influence_radius: 0.27
    k_repulsion: 1.0          # 0.4: with the short influence a follower drifted into the wall while the slots swung
follower_robot4:
  ros__parameters:
    influence_radius: 0.27
    k_repulsion: 1.0          # 0.4: with the short influence a follower drifted into the wall while the slots swung
leader:
  ros__parameters:
    # 1.2 m put the carrot straight behind the leader when the local path turns back (Fig. 4 door
    # behind the leader): its bearing flipped between +-pi and the leader turned left/right in turns.
    lookahead: 2.0
