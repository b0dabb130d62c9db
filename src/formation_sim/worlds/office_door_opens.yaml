# Paper Fig. 4: two parallel 3 m corridors (south S, north N) share a thin wall
# with a door that is CLOSED in the prior map. The global path runs east along S,
# U-turns around the end of the shared wall and comes back west along N to the
# goal (~48 m). The door opens when the leader has just passed it: it is then
# behind the leader (outside its 180 deg SICK view) but beside/ahead of the
# followers, and gives a ~10 m shortcut to a later waypoint of the global path.
# The door opens by trigger (leader inside a circle) or, as a fallback, by time;
# a mission can also call /sim/set_door. The map origin (base frame) lies inside
# corridor S so that no wall line passes through it (rho ~ 0 is ill-conditioned).
name: office_door_opens
base_frame: {x: 0.0, y: 0.0, yaw_deg: 0.0}
start: {x: 2.0, y: 0.0, yaw_deg: 0.0}
goal: [2.0, 3.0]
waypoints: [[25.5, 0.0], [25.5, 3.0]]
spawn: {spacing: 1.5}
walls:
  - {polyline: [[-2.0, -1.5], [28.0, -1.5], [28.0, 4.5], [-2.0, 4.5], [-2.0, -1.5]]}
  - {polyline: [[-2.0, 1.5], [8.0, 1.5]]}
  - {polyline: [[9.4, 1.5], [23.0, 1.5]]}
doors:
  - name: door
    segment: [[8.0, 1.5], [9.4, 1.5]]
    open: false
    mapped_open: false
    trigger: {robot: robot0, within: [10.3, 0.0, 0.7], open: true}  # entered at x >= 9.6 on the axis: the door
                                                                    # (x <= 9.4) is behind the SICK's 180 deg; +-0.7 m across
    schedule: [{time: 60.0, open: true}]
mapping_route:
  - [[0.0, 0.0], [25.5, 0.0], [25.5, 3.0], [0.0, 3.0]]
