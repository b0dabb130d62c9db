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
    size: 6.0                 # see door_opens.yaml: a 10 m grid reached false shortcuts through gaps
    laser_fov_deg: 90.0       # cells beside the robots are not marked seen (the fused view often has a gap there)
    # The FOV model has no occlusion: a follower "saw" the far wall of the 3 m corridor behind its
    # teammate, the fused view had no wall there (occluded), the cells were cleared and the path went
    # through the wall to the goal end of the U. 1.5 m < the 2.3 m across the corridor from a follower, and
    # fewer cells beside the robots (where two pieces of a wall often leave a gap) are cleared.
    laser_range: 1.5
    # 5 cm cells: a wall is 1-2 cells thick; cells of the memory are updated in different cycles (the
    # FOV moves) from leader poses that differ by a few cm, so neighbouring columns held the wall one
    # row apart and an 8-connected path slipped diagonally between them. 10 cm keeps it in one row.
    resolution: 0.1
    obstacle_risk: 0.05       # >= 2 of 32 samples: a wall stepping between cell rows leaves no diagonal gap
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
