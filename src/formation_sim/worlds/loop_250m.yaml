# Paper Figs. 6-7: a building loop of ~250 m (corridor centre line 80 m x 45 m,
# 3 m wide) with a wide, populated hall (20 m x 11.5 m) on the south side and a
# box that appears in the north corridor at t = 60 s (not in the prior map).
# Mission: the loop waypoints, then the goal on the west corridor (~235 m).
name: loop_250m
base_frame: {x: 2.0, y: 0.0, yaw_deg: 0.0}
start: {x: 5.0, y: 0.0, yaw_deg: 0.0}
goal: [0.0, 10.0]
waypoints: [[80.0, 0.0], [80.0, 45.0], [0.0, 45.0]]
spawn: {spacing: 1.5}
walls:
  - {polyline: [[-1.5, -1.5], [25.0, -1.5], [25.0, -10.0], [45.0, -10.0], [45.0, -1.5],
                [81.5, -1.5], [81.5, 46.5], [-1.5, 46.5], [-1.5, -1.5]]}
  - {polyline: [[1.5, 1.5], [78.5, 1.5], [78.5, 43.5], [1.5, 43.5], [1.5, 1.5]]}
boxes:
  - {name: box, center: [40.0, 45.0], size: [1.0, 1.0], yaw_deg: 0.0, appear_time: 60.0, in_map: false}
people:
  - {name: p1, radius: 0.25, speed: 0.6, waypoints: [[28.0, -2.0], [42.0, -2.0]]}
  - {name: p2, radius: 0.25, speed: 0.8, waypoints: [[30.0, -8.0], [30.0, -3.0], [40.0, -3.0], [40.0, -8.0]]}
  - {name: p3, radius: 0.25, speed: 0.5, waypoints: [[43.0, -9.0], [27.0, -5.0]]}
  - {name: p4, radius: 0.25, speed: 0.7, waypoints: [[35.0, -9.0], [35.0, 0.5]]}
# Long loop: a smaller random walk than the office default keeps the far corner at
# ~0.35 m (1 sigma) instead of metres (a real mapping run would have closed the loop).
prior_map: {sigma_xy: 0.01, sigma_theta: 0.0004}
mapping_route:
  - [[2.0, 0.0], [26.5, 0.0], [26.5, -8.5], [43.5, -8.5], [43.5, 0.0], [80.0, 0.0], [80.0, 45.0], [40.0, 45.0]]
  - [[2.0, 0.0], [0.0, 0.0], [0.0, 45.0], [40.0, 45.0]]
