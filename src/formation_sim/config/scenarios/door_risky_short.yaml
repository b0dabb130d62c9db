# Scenario door_risky_short (paper Fig. 3 c, f at a smaller scale; the mission test in `make test`):
# office_door_closed_short world, fixed risk threshold 0.1. The prior map shows the door open, so the
# global plan goes through it (~16 m); the door is closed in reality -> the local planner finds a dead
# end in front of it -> replanning via the side corridor (~24 m). door_risky is the full office floor.
global_planner:
  ros__parameters:
    goal: [17.5, 0.0]          # the goal room [m]
    threshold_mode: fixed
    threshold: 0.1
mission_monitor:
  ros__parameters:
    scenario: door_risky_short
    world: office_door_closed_short
    timeout: 200.0             # [s, sim]
local_planner:
  ros__parameters:
    size: 10.0                 # the same physical values as door_risky
    resolution: 0.05
    laser_range: 8.0           # SICK LMS-200 [m]
    laser_fov_deg: 180.0
    obstacle_risk: 0.25
