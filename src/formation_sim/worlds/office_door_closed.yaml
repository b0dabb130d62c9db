# Paper Fig. 3: office-like floor. Start (top left, near the base frame) and goal
# (room at the bottom right) are joined by (i) a long curved corridor (~62 m) and
# (ii) a shorter route (~42 m) through a door far from the base frame, hence
# poorly mapped. Here the door is CLOSED in reality although the prior map shows
# it as an opening: the route through it is a dead end (paper Fig. 3f, replanning).
# Corridors 3 m wide (a 3-robot triangle at 1.5 m spacing fits), door 1.4 m.
name: office_door_closed
base_frame: {x: 0.0, y: 0.0, yaw_deg: 0.0}
start: {x: 2.5, y: 0.0, yaw_deg: 0.0}
goal: [26.0, -20.0]
spawn: {spacing: 1.5}
walls:
  # corridor A top wall and corridor C east wall (ends on the room's top wall: T-junction)
  - {polyline: [[-1.5, 1.5], [25.5, 1.5], [25.5, -14.0]]}
  # corridor D west wall, then the outer side of the curved corridor, room bottom/east/top-right
  - {polyline: [[-1.5, 1.5], [-1.5, -24.0]]}
  - {arc: {center: [6.5, -24.0], radius: 8.0, from_deg: 180.0, to_deg: 270.0, segments: 8}}
  - {polyline: [[6.5, -32.0], [14.0, -32.0]]}
  - {arc: {center: [14.0, -25.5], radius: 6.5, from_deg: 270.0, to_deg: 360.0, segments: 6}}
  - {polyline: [[20.5, -25.5], [20.5, -24.0], [32.0, -24.0], [32.0, -14.0], [24.7, -14.0]]}
  # corridor C west wall, corridor A bottom wall, corridor D east wall, inner side of the curve
  - {polyline: [[22.5, -14.0], [22.5, -1.5], [1.5, -1.5], [1.5, -24.0]]}
  - {arc: {center: [6.5, -24.0], radius: 5.0, from_deg: 180.0, to_deg: 270.0, segments: 6}}
  - {polyline: [[6.5, -29.0], [14.0, -29.0]]}
  - {arc: {center: [14.0, -25.5], radius: 3.5, from_deg: 270.0, to_deg: 360.0, segments: 4}}
  - {polyline: [[17.5, -25.5], [17.5, -24.0], [16.0, -24.0], [16.0, -14.0], [23.3, -14.0]]}
doors:
  - {name: door, segment: [[23.3, -14.0], [24.7, -14.0]], open: false, mapped_open: true}
mapping_route:
  # leg 1: along corridor A, down corridor C, through the door into the goal room
  - [[0.0, 0.0], [24.0, 0.0], [24.0, -19.0], [29.0, -19.0]]
  # leg 2: down corridor D and around the curved corridor into the goal room
  - [[0.0, 0.0], [0.0, -24.0], [0.495, -26.487], [1.904, -28.596], [4.013, -30.005],
     [6.5, -30.5], [14.0, -30.5], [15.913, -30.119], [17.536, -29.036], [18.619, -27.413],
     [19.0, -25.5], [19.0, -20.0], [22.0, -20.0]]
