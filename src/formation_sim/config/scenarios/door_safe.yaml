# Scenario door_safe (paper Fig. 3 d): the same office_door_closed world, fixed threshold 0.05:
# the door's risk (0.07-0.08) is not admitted, the global plan takes the long curved corridor.
global_planner:
  ros__parameters:
    goal: [26.0, -20.0]
    threshold_mode: fixed
    threshold: 0.05
mission_monitor:
  ros__parameters:
    scenario: door_safe
    world: office_door_closed
    timeout: 300.0             # [s, sim]: ~62 m route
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
