# Scenario door_risky (paper Fig. 3 c, f): office_door_closed world, fixed risk threshold 0.1.
# The prior map shows the poorly mapped door open, so the global plan goes through it; the door
# is closed in reality -> the local planner finds a dead end -> replanning via the corridor.
# World: mission.launch.yaml maps scenario -> world (office_door_closed). One section per node.
global_planner:
  ros__parameters:
    goal: [26.0, -20.0]        # office_door goal room [m]
    threshold_mode: fixed
    threshold: 0.1             # risk < 0.1 admits the door (bottleneck 0.07-0.08 at 0.17 m cells)
mission_monitor:
  ros__parameters:
    scenario: door_risky
    world: office_door_closed
    timeout: 400.0             # [s, sim]: ~32 m to the door, back and ~62 m of corridor at <= 0.5 m/s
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
