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
    # 6 m instead of 10 m: with 10 m the goal end of the U lies inside the local grid at the start,
    # and the FOV model (no occlusion) cleared the corridors' west end wall behind the followers
    # once they turned, opening a false shortcut around the shared wall's end (x = -2).
    size: 6.0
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
