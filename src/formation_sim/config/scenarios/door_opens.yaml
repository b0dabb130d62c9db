# Scenario door_opens (paper Fig. 4): two parallel corridors with a door closed in the prior map.
# The global plan is the ~48 m U; the door opens (trigger: leader at (10, 0)) behind the leader,
# where only the followers see it; the fused view shows it and the local planner targets a later
# waypoint of the global path through the door (~10 m shortcut).
global_planner:
  ros__parameters:
    goal: [2.0, 3.0]           # the world's goal [m]
    threshold_mode: fixed
    threshold: 0.1
mission_monitor:
  ros__parameters:
    scenario: door_opens
    world: office_door_opens
    timeout: 200.0             # [s, sim]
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
leader:
  ros__parameters:
    # 1.2 m put the carrot straight behind the leader when the local path turns back (Fig. 4 door
    # behind the leader): its bearing flipped between +-pi and the leader turned left/right in turns.
    lookahead: 2.0
