# Issue 6 (formation_control in the sim, paper sec. 4.3): a 3-robot triangle of side
# 1.5 m (2.3 m wide with the 0.40 m collision discs) leaves a 4 m hall, drives an
# 8 m corridor only 1.6 m wide (side by side is impossible: two discs need 1.6 m),
# recovers its shape in a 14 m hall, passes a 1.4 m door (one robot at a time: two
# discs need 1.6 m) and recovers again in the goal hall.
#   hall A  x -1..8,   y -2..2      start (3, 0)
#   corridor x 8..16,  y -0.8..0.8
#   hall B  x 16..30,  y -2..2
#   door    x = 30,    y -0.7..0.7 (open; as office_door)
#   hall C  x 30..46,  y -2..2      goal (42, 0)
name: control_narrow_corridor
base_frame: {x: 0.0, y: 0.0, yaw_deg: 0.0}
start: {x: 3.0, y: 0.0, yaw_deg: 0.0}
goal: [42.0, 0.0]
spawn: {spacing: 1.5}
walls:
  # north side: hall A, corridor, hall B, upper door jamb
  - {polyline: [[-1.0, -2.0], [-1.0, 2.0], [8.0, 2.0], [8.0, 0.8], [16.0, 0.8], [16.0, 2.0], [30.0, 2.0], [30.0, 0.7]]}
  # south side: hall A, corridor, hall B, lower door jamb
  - {polyline: [[-1.0, -2.0], [8.0, -2.0], [8.0, -0.8], [16.0, -0.8], [16.0, -2.0], [30.0, -2.0], [30.0, -0.7]]}
  # hall C
  - {polyline: [[30.0, 2.0], [46.0, 2.0], [46.0, -2.0], [30.0, -2.0]]}
doors:
  - {name: door, segment: [[30.0, -0.7], [30.0, 0.7]], open: true, mapped_open: true}
mapping_route:
  - [[0.0, 0.0], [44.0, 0.0]]
