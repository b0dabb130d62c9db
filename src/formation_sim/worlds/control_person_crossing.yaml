# Issue 6 (formation_control in the sim, paper sec. 4.3): a person walks out of a side
# corridor and crosses the path of a 3-robot triangle (side 1.5 m) driving along a
# 4 m wide corridor; the formation gives way (deforms) and recovers its shape.
#   main corridor x -1..34, y -2..2      start (3, 0), goal (30, 0)
#   side corridor x 13..15, y -12..12    person p1 walks (14, -11) <-> (14, 11) at 0.4 m/s
#                                        (on the main corridor axis at t = 27.5 s if not held up,
#                                        when the leader is ~1 m before x = 14)
# The person yields (stands while a robot's disc is within 0.5 m ahead) and, held up for their
# patience (2-4 s, from the sim's seed), gives way: up to 1 m back along the path, stands aside
# while a robot is within 1.5 m ahead (at most the patience again), walks on (formation_sim
# core/simulator.py Walkers): a follower and the person can no longer wait for each other for ever.
name: control_person_crossing
base_frame: {x: 0.0, y: 0.0, yaw_deg: 0.0}
start: {x: 3.0, y: 0.0, yaw_deg: 0.0}
goal: [30.0, 0.0]
spawn: {spacing: 1.5}
walls:
  - {polyline: [[13.0, 12.0], [13.0, 2.0], [-1.0, 2.0], [-1.0, -2.0], [13.0, -2.0], [13.0, -12.0]]}
  - {polyline: [[15.0, 12.0], [15.0, 2.0], [34.0, 2.0], [34.0, -2.0], [15.0, -2.0], [15.0, -12.0]]}
  - {polyline: [[13.0, 12.0], [15.0, 12.0]]}
  - {polyline: [[13.0, -12.0], [15.0, -12.0]]}
people:
  - {name: p1, radius: 0.25, speed: 0.4, waypoints: [[14.0, -11.0], [14.0, 11.0]]}
mapping_route:
  - [[0.0, 0.0], [32.0, 0.0]]
  - [[0.0, 0.0], [14.0, 0.0], [14.0, -11.0]]
  - [[0.0, 0.0], [14.0, 0.0], [14.0, 11.0]]
