# Paper Fig. 3 c/f at a smaller scale (scenario door_risky_short, the mission test in `make test`;
# door_risky keeps the full office floor). A 3 m corridor runs east from the start to a 1.6 m door
# into the goal room; a side corridor (a junction 6 m after the start, a parallel corridor and a
# way down into the room) is the longer route (~24 m against ~16 m through the door). The prior
# map shows the door open; in reality it is CLOSED: the route through it is a dead end found in
# front of the door, and the replan takes the side corridor (paper Fig. 3f). No turn round in a
# corridor is needed (the junction lies just before the place where the dead end is declared).
# The door is 1.6 m (not 1.4 m as in office_door): 14 m from the base it is mapped well, and at
# the risk map's 0.17 m cells a 1.4 m door with the 0.5 m footprint inflation left no admissible cell.
name: office_door_closed_short
base_frame: {x: 0.0, y: 0.0, yaw_deg: 0.0}
start: {x: 2.0, y: 0.0, yaw_deg: 0.0}
goal: [17.5, 0.0]
spawn: {spacing: 1.5}
walls:
  # corridor A south wall, the room's west wall south of the door, room south and east walls,
  # corridor B north wall, the junction's west wall, corridor A north wall (west part), A's west end
  - {polyline: [[14.0, -0.8], [14.0, -3.0], [20.0, -3.0], [20.0, 7.5], [8.0, 7.5], [8.0, 1.5],
                [-1.5, 1.5], [-1.5, -1.5], [14.0, -1.5]]}
  # the room's west wall north of the door, room north wall, the way down's west wall, corridor B
  # south wall, the junction's east wall, corridor A north wall (east part)
  - {polyline: [[14.0, 0.8], [14.0, 3.0], [17.0, 3.0], [17.0, 4.5], [11.0, 4.5], [11.0, 1.5], [14.0, 1.5]]}
doors:
  - {name: door, segment: [[14.0, -0.8], [14.0, 0.8]], open: false, mapped_open: true}
mapping_route:
  # leg 1: along corridor A and through the door into the room
  - [[0.0, 0.0], [13.0, 0.0], [17.0, 0.0]]
  # leg 2: the junction, corridor B and the way down into the room
  - [[0.0, 0.0], [9.5, 0.0], [9.5, 6.0], [18.5, 6.0], [18.5, 0.0]]
