"""Virtual spring-damper model of the formation (paper Fig. 1, after Urcola and Montano 2009).

Every robot is a virtual point mass (mass ``mass``). Linked robots (Fig. 1) are
joined by a linear spring-damper on their distance and a torsional
spring-damper on the bearing of the link measured in the leader's frame:

    F_lin  = -[k (|d| - d0) + b d|d|/dt] d/|d|          on robot j, -F on i
    tau    = -k_t wrap(theta - theta0) - b_t dtheta/dt   (F = tau/|d| along n)

``d = p_j - p_i``, ``theta = atan2(d) - theta_leader``, ``n`` the unit normal
of ``d`` (counter-clockwise). ``dtheta/dt`` is the relative angular rate of
the link (the ``omega_i - omega_j`` of FACTS.md, taken as the rate of the
relative bearing, which is what the torsional damper must dissipate).

The leader pulls each follower through a spring-damper to its formation slot
(the slot is the leader pose ⊕ the slot offset and moves with the leader), and
each robot is repelled from the obstacle points of its own scan (one closest
point per angular sector, so the force does not grow with the scan
resolution; moving points, e.g. people, get more room) and from robots closer
than a personal radius.

Force -> unicycle (choice, documented): "project on the heading and steer".
The force moves the robot's virtual point mass, du/dt = F/mass (|u| capped
at v_max: anti-windup; the dampers act on u). v = u·h (the projection also
slows the robot while it turns), omega = k_heading·wrap(atan2(u) - theta),
braked (|omega| <= sqrt(2 alpha_max |err|)) so the heading stops on u's
direction. The command is then scaled into the Pioneer 3-AT speed limits
(keeping v/omega) and rate-limited to its acceleration limits. Feedback
linearisation of a point ahead of the axle was tried first and dropped: with
the angular-acceleration limit its heading oscillated in narrow passages.

Narrow passages: each follower blends its shape from the polygon towards a
column behind the leader as far as the free width its own scan shows on its
slot's side requires (shape_blend, morphed_formation), rate-limited, and
back when the room returns.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from formation_control.core import se2

EPS_DISTANCE = 1e-6  # below this a link or clearance is treated as zero [m]
PATH_RAMP = 0.15     # lateral band over which an obstacle point's weight goes from in-path to side [m]
SIGHT_RADIUS_FRACTION = 0.75  # a wall nearer the line to the shape slot than this x radius blocks it [1]
RECOVERY_MIN_DISTANCE = 0.5  # a recovering follower nearer its target than this keeps the full repulsion [m]


@dataclass(frozen=True)
class SpringDamperParams:
    """Gains and limits of the spring-damper controller (units in brackets)."""

    mass: float = 1.0                 # virtual mass [kg]
    k_link: float = 0.6               # linear link stiffness [N/m]
    b_link: float = 0.8               # linear link damping [N s/m]
    k_torsion: float = 0.6            # torsional stiffness [N m/rad]
    b_torsion: float = 0.6            # torsional damping [N m s/rad]
    k_slot: float = 0.8               # attraction to the formation slot [N/m]
    b_slot: float = 1.6               # damping relative to the slot velocity [N s/m]
    f_slot_max: float = 0.8           # cap of the slot + link force [N]
    k_repulsion: float = 0.4          # obstacle repulsion gain [N m]
    influence_radius: float = 0.6     # obstacle clearance beyond which no repulsion [m]
    f_repulsion_max: float = 3.0      # cap of the obstacle repulsion [N]
    moving_influence: float = 1.2     # clearance of a moving obstacle beyond which no repulsion [m]
    k_moving: float = 0.8             # moving-obstacle repulsion gain [N m]
    moving_speed: float = 0.25        # apparent point speed above which a point is moving [m/s]
    moving_min_shift: float = 0.06    # ... but never below this displacement between scans [m]
    moving_memory: float = 0.0        # a point seen moving keeps its place flagged this long [s] (0: off)
    moving_memory_radius: float = 0.3  # ... within this radius [m] (a standing person's outline)
    side_weight: float = 0.3          # weight of obstacle points abeam/behind vs. ahead [1]
    repulsion_sectors: int = 12       # angular sectors, one closest point each [1]
    k_robot_repulsion: float = 1.5    # robot-robot repulsion gain [N m]
    robot_influence: float = 0.8      # robot-robot disc gap beyond which no repulsion [m] (centres 2r + this)
    yield_shift: float = 0.5          # a higher-id robot yields: its neighbour is seen this far ahead [m]
    robot_radius: float = 0.4         # footprint disc [m]: half diagonal of the 0.626 x 0.505 m body
    width_margin: float = 0.25        # clearance kept to a side obstacle when the shape narrows [m]
    width_window_behind: float = 0.5  # free-width window starts this far behind the follower [m]
    width_window_ahead: float = 1.5   # ... and ends this far ahead of the leader [m]
    blend_rate_down: float = 0.5      # max rate of narrowing the shape [1/s]
    blend_rate_up: float = 0.15       # max rate of recovering the shape [1/s]
    k_heading: float = 1.0            # heading gain towards the virtual velocity [1/s]
    u_rest: float = 0.01              # virtual speed below which the robot aligns with the leader [m/s]
    omega_behind: float = 0.3         # yaw-rate limit while u is behind a robot that may not reverse [rad/s]
    v_max: float = 0.7                # Pioneer 3-AT forward speed limit [m/s] (FACTS.md)
    v_reverse_max: float = 0.3        # reverse speed limit [m/s]; 0 in the nodes' YAML (SICK: rear unseen)
    omega_max: float = np.deg2rad(140.0)  # yaw-rate limit [rad/s] (FACTS.md)
    a_max: float = 0.5                # linear acceleration limit [m/s^2]
    alpha_max: float = 1.75           # angular acceleration limit [rad/s^2] (ARIA RotAccel 100 deg/s^2)


def formation_offsets(n_robots: int, spacing: float) -> np.ndarray:
    """Return the slot offsets (n,2) [m] of a regular shape in the leader frame, leader (row 0) at the front.

    2 robots: a line (follower ``spacing`` behind); 3: equilateral triangle;
    4: square (a diamond with the leader at the front vertex); 5: regular
    pentagon. Side length ``spacing``; vertices counter-clockwise from the leader.
    """
    if n_robots < 1 or n_robots > 5:
        raise ValueError(f'formation shapes exist for 1..5 robots, got {n_robots}')
    if not spacing > 0.0:
        raise ValueError(f'spacing must be > 0, got {spacing}')
    if n_robots == 1:
        return np.zeros((1, 2))
    radius = spacing / (2.0 * np.sin(np.pi / n_robots))
    phi = 2.0 * np.pi * np.arange(n_robots) / n_robots
    offsets = np.stack([radius * (np.cos(phi) - 1.0), radius * np.sin(phi)], axis=1)
    offsets[0] = 0.0
    return offsets


def formation_links(n_robots: int) -> np.ndarray:
    """Return the linked pairs (L,2), i<j: the polygon's sides plus the leader's diagonals (Fig. 1).

    The leader's diagonals triangulate the polygon, so the mesh is rigid.
    """
    if n_robots < 2:
        return np.zeros((0, 2), dtype=int)
    pairs = {(i, (i + 1) % n_robots) for i in range(n_robots)}
    pairs |= {(0, j) for j in range(1, n_robots)}
    pairs = {(min(a, b), max(a, b)) for a, b in pairs if a != b}
    return np.array(sorted(pairs), dtype=int)


def rest_geometry(offsets: np.ndarray, links: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return rest lengths d0 (L,) [m] and rest bearings theta0 (L,) [rad] in the leader frame."""
    d = offsets[links[:, 1]] - offsets[links[:, 0]]
    return np.hypot(d[:, 0], d[:, 1]), np.arctan2(d[:, 1], d[:, 0])


def _unit_and_length(d: np.ndarray, fallback: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return unit vectors (L,2) and lengths (L,); below EPS_DISTANCE the unit is the fallback."""
    length = np.hypot(d[:, 0], d[:, 1])
    ok = length > EPS_DISTANCE
    unit = np.where(ok[:, None], d / np.maximum(length, EPS_DISTANCE)[:, None], fallback)
    return unit, length


def link_forces(positions: np.ndarray, velocities: np.ndarray, leader_heading: float,
                links: np.ndarray, d0: np.ndarray, theta0: np.ndarray,
                params: SpringDamperParams) -> np.ndarray:
    """Return the linear + torsional spring-damper forces on every robot (n,2) [N] (paper Fig. 1).

    positions, velocities: (n,2) in the map frame. Coincident robots (|d|=0)
    are pushed apart along the rest direction of their link (no NaN).
    """
    n = positions.shape[0]
    forces = np.zeros((n, 2))
    if links.shape[0] == 0:
        return forces
    i, j = links[:, 0], links[:, 1]
    d = positions[j] - positions[i]
    rest_world = theta0 + leader_heading
    fallback = np.stack([np.cos(rest_world), np.sin(rest_world)], axis=1)
    unit, length = _unit_and_length(d, fallback)
    normal = np.stack([-unit[:, 1], unit[:, 0]], axis=1)
    dv = velocities[j] - velocities[i]
    length_rate = np.sum(dv * unit, axis=1)
    f_lin = -(params.k_link * (length - d0) + params.b_link * length_rate)
    bearing = np.where(length > EPS_DISTANCE, np.arctan2(unit[:, 1], unit[:, 0]), rest_world)
    bearing_error = se2.wrap_angle(bearing - rest_world)
    safe_length = np.maximum(length, params.robot_radius)  # torque arm floor: bounded force
    bearing_rate = np.sum(dv * normal, axis=1) / safe_length
    torque = -params.k_torsion * bearing_error - params.b_torsion * bearing_rate
    f_j = f_lin[:, None] * unit + (torque / safe_length)[:, None] * normal
    np.add.at(forces, j, f_j)
    np.add.at(forces, i, -f_j)
    return forces


def slot_positions(leader_pose: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Return the slots (n,2) in the map: leader pose ⊕ offsets."""
    poses = np.zeros((offsets.shape[0], 3))
    poses[:, :2] = offsets
    return se2.compose(np.asarray(leader_pose, dtype=float), poses)[:, :2]


def slot_velocities(leader_pose: np.ndarray, leader_velocity: np.ndarray, leader_omega: float,
                    offsets: np.ndarray) -> np.ndarray:
    """Return the slot velocities (n,2): v_leader + omega x (R offset)."""
    c, s = np.cos(leader_pose[2]), np.sin(leader_pose[2])
    rotated = np.stack([c * offsets[:, 0] - s * offsets[:, 1], s * offsets[:, 0] + c * offsets[:, 1]], axis=1)
    return np.asarray(leader_velocity, dtype=float)[None, :] + leader_omega * np.stack(
        [-rotated[:, 1], rotated[:, 0]], axis=1)


def slot_forces(positions: np.ndarray, velocities: np.ndarray, slots: np.ndarray,
                slot_vels: np.ndarray, params: SpringDamperParams) -> np.ndarray:
    """Return the leader's pull (n,2) [N]: a spring-damper from each robot to its moving slot."""
    return params.k_slot * (slots - positions) + params.b_slot * (slot_vels - velocities)


def cap_norm(forces: np.ndarray, limit: float) -> np.ndarray:
    """Scale each row of (..., 2) down to norm <= limit."""
    norm = np.hypot(forces[..., 0], forces[..., 1])
    scale = np.minimum(1.0, limit / np.maximum(norm, EPS_DISTANCE))
    return forces * scale[..., None]


def _sector_repulsion(points: np.ndarray, influence: float, gain: float, side_weight: float,
                      params: SpringDamperParams) -> np.ndarray:
    """Return the summed repulsion (2,) of the closest point per sector among points (k,2), robot frame."""
    rng = np.hypot(points[:, 0], points[:, 1])
    clearance = rng - params.robot_radius
    near = clearance < influence
    if not np.any(near):
        return np.zeros(2)
    points, rng, clearance = points[near], rng[near], clearance[near]
    sector = np.floor((np.arctan2(points[:, 1], points[:, 0]) + np.pi)
                      / (2.0 * np.pi) * params.repulsion_sectors).astype(int) % params.repulsion_sectors
    order = np.lexsort((rng, sector))
    first = np.ones(order.size, dtype=bool)
    first[1:] = sector[order][1:] != sector[order][:-1]
    chosen = order[first]
    c = np.maximum(clearance[chosen], 0.02)
    # Points in the swept path ahead (x > 0, |y| < radius) push fully, others with side_weight: a robot
    # driving along a wall or through a door is not bounced off its sides, one heading into it is.
    # The weight ramps from full at |y| <= radius - PATH_RAMP to side_weight at |y| >= radius: a step there
    # made a follower aligned with a door flip its push from jamb to jamb as its heading wobbled.
    lateral = np.abs(points[chosen, 1])
    ramp = np.clip((params.robot_radius - lateral) / PATH_RAMP, 0.0, 1.0) * (points[chosen, 0] > 0.0)
    weight = side_weight + (1.0 - side_weight) * ramp
    magnitude = weight * gain * (1.0 / c - 1.0 / influence)
    away = -points[chosen] / np.maximum(rng[chosen], EPS_DISTANCE)[:, None]
    return np.sum(magnitude[:, None] * away, axis=0)


def repulsion_force(points: np.ndarray, params: SpringDamperParams,
                    moving: np.ndarray | None = None) -> np.ndarray:
    """Return the obstacle repulsion (2,) [N] in the robot frame from scan points (k,2) in the robot frame.

    Per angular sector the closest point within the influence radius (of the
    clearance, i.e. range minus robot radius) pushes with
    k (1/c - 1/c_inf) away from it; the sum is capped. Points flagged in
    ``moving`` (k,) bool (people: see moving_points) get a larger influence
    radius and full weight from every bearing: a person walking up is given
    room before they are in the robot's path.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    finite = np.all(np.isfinite(points), axis=1)
    moving = np.zeros(points.shape[0], dtype=bool) if moving is None else np.asarray(moving, bool)[finite]
    points = points[finite]
    if points.shape[0] == 0:
        return np.zeros(2)
    force = _sector_repulsion(points[~moving], params.influence_radius, params.k_repulsion,
                              params.side_weight, params)
    if np.any(moving):
        force = force + _sector_repulsion(points[moving], params.moving_influence, params.k_moving, 1.0, params)
    return cap_norm(force, params.f_repulsion_max)


def path_repulsion(scan_points: np.ndarray, pose: np.ndarray, path_dir: np.ndarray,
                   params: SpringDamperParams, moving: np.ndarray | None = None,
                   max_back: float = 0.0) -> np.ndarray:
    """Return the obstacle repulsion (2,) [N] in the map of a robot driving along a passable way: static
    obstacles push it back along path_dir (2,, unit, map) by max_back [N] at most.

    Moving points (people) repel fully (paper 4.3: give way to them). Static points centre the robot on
    its way; their push against path_dir beyond max_back is removed. The way is passable (the leader's
    local path, or the leader's own track for a follower that drives at it), the guard stops the robot
    in front of what it would hit, and a full static push left robots standing in front of a door
    they were meant to pass: the two jambs' repulsion (capped at 3 N) against a pull of 0.2-0.8 N
    (door_opens: the leader, session 4; a follower in the door, its target the track beyond it).
    """
    points = np.asarray(scan_points, dtype=float).reshape(-1, 2)
    moving = np.zeros(points.shape[0], dtype=bool) if moving is None else np.asarray(moving, dtype=bool)
    static = repulsion_force(points[~moving], params)
    people = repulsion_force(points[moving], params, np.ones(int(np.sum(moving)), dtype=bool))
    c, s = np.cos(pose[2]), np.sin(pose[2])
    rot = np.array([[c, -s], [s, c]])
    static, people = rot @ static, rot @ people
    along = float(static @ path_dir)
    excess = min(0.0, along + max(max_back, 0.0))  # the backward push beyond max_back
    return cap_norm(static - excess * path_dir + people, params.f_repulsion_max)


def moving_points(points: np.ndarray, previous_points: np.ndarray, increment: np.ndarray, dt: float,
                  params: SpringDamperParams) -> np.ndarray:
    """Return a mask (k,) of scan points (k,2) that moved faster than moving_speed since the previous scan.

    previous_points (p,2) are in the previous robot frame, increment (3,)
    the robot's motion between the scans (odometry, in the previous frame);
    a point is moving if no previous point, carried into the current frame,
    lies within moving_speed·dt of it (nearest neighbour, KD-tree).
    """
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    previous_points = np.asarray(previous_points, dtype=float).reshape(-1, 2)
    if points.shape[0] == 0 or previous_points.shape[0] == 0 or not dt > 0.0:
        return np.zeros(points.shape[0], dtype=bool)
    from scipy.spatial import cKDTree  # local: only the scan-differencing path needs scipy
    prev3 = np.zeros((previous_points.shape[0], 3))
    prev3[:, :2] = previous_points
    carried = se2.compose(se2.inverse(np.asarray(increment, dtype=float)), prev3)[:, :2]
    carried = carried[np.all(np.isfinite(carried), axis=1)]
    if carried.shape[0] == 0:
        return np.zeros(points.shape[0], dtype=bool)
    dist, _ = cKDTree(carried).query(points, k=1)
    # Beam spacing makes a static wall look displaced by up to half a beam gap: floor the tolerance.
    return dist > max(params.moving_speed * dt, params.moving_min_shift)


def near_points(points: np.ndarray, remembered: np.ndarray, radius: float) -> np.ndarray:
    """Return a mask (k,) of points (k,2) within ``radius`` of any remembered point (p,2), same frame.

    Keeps a person flagged as moving after they stop (people in the sim and in
    offices pause for a robot in front of them): the robot keeps giving them
    the moving-obstacle room instead of waiting face to face with them.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    remembered = np.asarray(remembered, dtype=float).reshape(-1, 2)
    if points.shape[0] == 0 or remembered.shape[0] == 0:
        return np.zeros(points.shape[0], dtype=bool)
    from scipy.spatial import cKDTree  # local: only this path needs scipy
    dist, _ = cKDTree(remembered).query(points, k=1)
    return dist <= radius


class MovingMemory:
    """Map-frame points recently seen moving, forgotten after ``duration`` [s] (see near_points)."""

    def __init__(self, duration: float, radius: float, max_range: float = 2.0, max_entries: int = 200) -> None:
        self.duration, self.radius, self.max_entries = float(duration), float(radius), int(max_entries)
        self.max_range = float(max_range)
        self._entries: list[tuple[float, np.ndarray]] = []

    def update(self, t: float, points_map: np.ndarray, moving: np.ndarray | None,
               ranges: np.ndarray | None = None) -> np.ndarray | None:
        """Remember points_map[moving] at time t; return moving OR near a remembered point (k,) (None: None).

        Only moving points closer than max_range (ranges (k,) from the robot; None: all) are remembered:
        far static points flagged by a timing error while the robot turns (error ~ range x turn) are not.
        """
        self._entries = [(te, p) for te, p in self._entries if 0.0 <= t - te <= self.duration]
        if moving is None:
            return None
        moving = np.asarray(moving, dtype=bool)
        keep = moving if ranges is None else moving & (np.asarray(ranges) < self.max_range)
        if np.any(keep):
            self._entries.append((t, np.asarray(points_map, dtype=float)[keep]))
            del self._entries[:-self.max_entries]
        if not self._entries or self.duration <= 0.0:
            return moving
        remembered = np.concatenate([p for _, p in self._entries])
        return moving | near_points(points_map, remembered, self.radius)


def robot_repulsion(positions: np.ndarray, leader_heading: float, params: SpringDamperParams) -> np.ndarray:
    """Return the robot-robot repulsion (n,2) [N]; the higher id yields (sees the lower id shifted ahead).

    The yield shift breaks the symmetry of two followers squeezed side by
    side (a narrow passage): the higher id falls back behind the lower id.
    """
    n = positions.shape[0]
    out = np.zeros((n, 2))
    if n < 2:
        return out
    i, j = np.triu_indices(n, 1)
    heading = np.array([np.cos(leader_heading), np.sin(leader_heading)])
    ahead = params.yield_shift * heading
    true_dist = np.hypot(*(positions[j] - positions[i]).T)
    c = np.maximum(true_dist - 2.0 * params.robot_radius, 0.02)
    magnitude = np.where(c < params.robot_influence,
                         params.k_robot_repulsion * (1.0 / c - 1.0 / params.robot_influence), 0.0)
    # j (higher id) is pushed away from i seen ahead; i away from j seen behind. Coincident: j back, i on.
    unit_j, _ = _unit_and_length(positions[j] - (positions[i] + ahead), np.broadcast_to(-heading, (i.size, 2)))
    unit_i, _ = _unit_and_length(positions[i] - (positions[j] - ahead), np.broadcast_to(heading, (i.size, 2)))
    np.add.at(out, j, magnitude[:, None] * unit_j)
    np.add.at(out, i, magnitude[:, None] * unit_i)
    out = cap_norm(out, params.f_repulsion_max)
    return out


def robot_velocity(pose: np.ndarray, command: np.ndarray) -> np.ndarray:
    """Return the planar velocity (2,) in the map of a unicycle at pose (3,) driving command (v, omega)."""
    return float(command[0]) * np.array([np.cos(pose[2]), np.sin(pose[2])])


def saturate_command(v: float, omega: float, previous: np.ndarray, dt: float,
                     params: SpringDamperParams) -> tuple[float, float, bool]:
    """Return (v, omega, clamped): speeds scaled into the limits, then rate-limited; NaN -> stop."""
    clamped = False
    if not (np.isfinite(v) and np.isfinite(omega)):
        v, omega, clamped = 0.0, 0.0, True
    if v < 0.0 and params.v_reverse_max <= 0.0:
        # No reverse at all: drop the backward part only. Scaling (v, omega) together to keep the
        # curvature would zero omega as well, and a robot whose virtual velocity points a hair
        # behind it could then never turn towards its goal (the leader stood still at the door).
        v, clamped = 0.0, True
    v_lim = params.v_max if v >= 0.0 else params.v_reverse_max
    scale = min(1.0, v_lim / max(abs(v), EPS_DISTANCE), params.omega_max / max(abs(omega), EPS_DISTANCE))
    if scale < 1.0:
        clamped = True
        v, omega = v * scale, omega * scale
    prev_v, prev_w = float(previous[0]), float(previous[1])
    if not (np.isfinite(prev_v) and np.isfinite(prev_w)):
        prev_v, prev_w = 0.0, 0.0
    dv_max, dw_max = params.a_max * dt, params.alpha_max * dt
    v_new = float(np.clip(v, prev_v - dv_max, prev_v + dv_max))
    w_new = float(np.clip(omega, prev_w - dw_max, prev_w + dw_max))
    # Rate limiting from an out-of-limit previous command must still land inside the limits.
    v_new = float(np.clip(v_new, -params.v_reverse_max, params.v_max))
    w_new = float(np.clip(w_new, -params.omega_max, params.omega_max))
    return v_new, w_new, clamped


def force_to_unicycle(force: np.ndarray, pose: np.ndarray, virtual_velocity: np.ndarray,
                      previous: np.ndarray, dt: float, params: SpringDamperParams,
                      rest_heading: float | None = None) -> tuple[float, float, bool, np.ndarray]:
    """Return (v, omega, clamped, u): one step of the virtual mass du/dt = F/m, turned into a command.

    u (2,) is the virtual mass velocity in the map (the controller's state,
    norm capped at v_max: anti-windup). v = u·h (projection on the heading,
    which also slows the robot while it turns), omega = k_heading·wrap(
    atan2(u) - theta), braked so the heading stops at u's direction (the
    front always turns towards u; v < 0 only backs off). With |u| below u_rest the robot turns to
    rest_heading (the leader's heading) if given. Saturated to the limits.
    """
    force = np.asarray(force, dtype=float)
    u = np.asarray(virtual_velocity, dtype=float)
    if not np.all(np.isfinite(force)):
        force = np.zeros(2)
    if not np.all(np.isfinite(u)):
        u = np.zeros(2)
    u = cap_norm(u + dt * force / params.mass, params.v_max)
    speed = float(np.hypot(u[0], u[1]))
    c, s = np.cos(pose[2]), np.sin(pose[2])
    v = c * u[0] + s * u[1]
    behind = False
    if speed > params.u_rest:
        # Always turn the front towards u: a robot that reversed would otherwise keep reversing.
        err = float(se2.wrap_angle(np.arctan2(u[1], u[0]) - pose[2]))
        behind = params.v_reverse_max <= 0.0 and abs(err) > 0.5 * np.pi
    elif rest_heading is not None:
        err = float(se2.wrap_angle(rest_heading - pose[2]))
    else:
        err = 0.0
    omega_brake = np.sqrt(2.0 * params.alpha_max * abs(err))
    omega = float(np.clip(params.k_heading * err, -omega_brake, omega_brake))
    if speed > params.u_rest and behind:
        # No reverse (the rear is unseen): u behind the robot stops it and turns it round only slowly, so
        # a brief pull from behind (repulsion jitter next to a person) is waited out, a lasting one (its
        # slot behind it) is not. Turning round at full rate made followers spin next to a person; not
        # turning at all left one facing away from its slot for good (corridor entrance, formation_sim).
        v = 0.0
        omega = float(np.clip(omega, -params.omega_behind, params.omega_behind))
    v, omega, clamped = saturate_command(v, omega, previous, dt, params)
    return v, omega, clamped, u


@dataclass(frozen=True)
class Formation:
    """Formation geometry: slot offsets (n,2), links (L,2), rest lengths and bearings (L,)."""

    offsets: np.ndarray
    links: np.ndarray
    d0: np.ndarray
    theta0: np.ndarray

    @classmethod
    def regular(cls, n_robots: int, spacing: float) -> 'Formation':
        """Build the regular shape of n robots with the given side length [m]."""
        offsets = formation_offsets(n_robots, spacing)
        links = formation_links(n_robots)
        d0, theta0 = rest_geometry(offsets, links)
        return cls(offsets, links, d0, theta0)


def follower_force(index: int, poses: np.ndarray, velocities: np.ndarray, leader_omega: float,
                   formation: Formation, scan_points: np.ndarray, params: SpringDamperParams,
                   moving: np.ndarray | None = None, frame: np.ndarray | None = None,
                   way: np.ndarray | None = None) -> np.ndarray:
    """Return the total virtual force (2,) in the map on follower ``index`` (Algorithm 2's strategy).

    poses (n,3) and velocities (n,2) of all robots in the map, row 0 the
    leader; scan_points (k,2) in the follower's own frame. frame (3,): the
    formation frame the slots and rest bearings are in (formation_frame;
    None: the leader's pose), leader_omega its turn rate [rad/s]. way (2,, unit, map): the
    direction to the follower's target while it recovers (follower_step): static obstacles then
    only centre it on the way there (path_repulsion), as they do the leader.
    """
    positions = poses[:, :2]
    leader = poses[0] if frame is None else np.asarray(frame, dtype=float)
    args = (leader[2], formation.links, formation.d0, formation.theta0, params)
    springs = link_forces(positions, np.zeros_like(velocities), *args)[index]
    dampers = link_forces(positions, velocities, *args)[index] - springs
    slots = slot_positions(leader, formation.offsets)
    slot_vels = slot_velocities(leader, velocities[0], leader_omega, formation.offsets)
    pull = params.k_slot * (slots[index] - positions[index])
    # Springs are capped (bounded pull however stretched); dampers apart, so the cap never removes damping.
    elastic = cap_norm(springs + pull, params.f_slot_max)
    damping = cap_norm(dampers + params.b_slot * (slot_vels[index] - velocities[index]), params.f_slot_max)
    if way is not None:
        rep_world = path_repulsion(scan_points, poses[index], way, params, moving)
    else:
        rep_local = repulsion_force(scan_points, params, moving)
        c, s = np.cos(poses[index, 2]), np.sin(poses[index, 2])
        rep_world = np.array([c * rep_local[0] - s * rep_local[1], s * rep_local[0] + c * rep_local[1]])
    elastic = slide_along(elastic, rep_world, params.f_slot_max)
    robots = robot_repulsion(positions, leader[2], params)[index]
    return elastic + damping + rep_world + robots


def slide_along(force: np.ndarray, repulsion: np.ndarray, full_at: float) -> np.ndarray:
    """Return force (2,) with its component into the obstacle (against repulsion (2,)) removed.

    The removed fraction grows with the repulsion, min(1, |rep|/full_at):
    far from obstacles nothing changes; close to one, what is left of the
    pull slides the robot along it (no local minimum in front of a wall
    face, e.g. at a corridor entrance).
    """
    norm = float(np.hypot(repulsion[0], repulsion[1]))
    if norm < EPS_DISTANCE:
        return force
    normal = repulsion / norm
    into = min(0.0, float(force @ normal))
    return force - min(1.0, norm / full_at) * into * normal


def spring_energy(positions: np.ndarray, velocities: np.ndarray, leader_heading: float,
                  formation: Formation, params: SpringDamperParams) -> float:
    """Return ½k(|d|-d0)² + ½k_t wrap(θ-θ0)² over links + ½m|v|² over robots [J] (point-mass version)."""
    links = formation.links
    d = positions[links[:, 1]] - positions[links[:, 0]]
    length = np.hypot(d[:, 0], d[:, 1])
    bearing_err = se2.wrap_angle(np.arctan2(d[:, 1], d[:, 0]) - formation.theta0 - leader_heading)
    return float(0.5 * params.k_link * np.sum((length - formation.d0) ** 2)
                 + 0.5 * params.k_torsion * np.sum(bearing_err ** 2)
                 + 0.5 * params.mass * np.sum(velocities ** 2))


def shape_error(relative_positions: np.ndarray, offsets: np.ndarray) -> float:
    """Return the RMS distance [m] of the followers from their slots, leader frame; inputs (n,2), row 0 leader."""
    if offsets.shape[0] < 2:
        return 0.0
    err = np.asarray(relative_positions, dtype=float)[1:] - offsets[1:]
    return float(np.sqrt(np.mean(np.sum(err ** 2, axis=1))))


def column_offsets(n_robots: int, spacing: float) -> np.ndarray:
    """Return the column (line) slots (n,2): robot j ``j·spacing`` behind the leader."""
    out = np.zeros((n_robots, 2))
    out[:, 0] = -spacing * np.arange(n_robots)
    return out


def morphed_formation(base: Formation, column: np.ndarray, blend: float) -> Formation:
    """Return the shape blend·base + (1-blend)·column with its rest geometry (1 = full shape, 0 = column)."""
    offsets = blend * base.offsets + (1.0 - blend) * column
    d0, theta0 = rest_geometry(offsets, base.links)
    return Formation(offsets, base.links, d0, theta0)


def free_half_width(points_leader: np.ndarray, follower_xy: np.ndarray, side: float,
                    params: SpringDamperParams) -> float:
    """Return the free lateral room [m] on ``side`` (+1 left, -1 right) of the leader's track.

    points_leader (k,2): obstacle points in the leader frame. Only points
    from ``width_window_behind`` behind the follower to ``width_window_ahead``
    ahead of the leader, on that side, count; inf if none.
    """
    pts = np.asarray(points_leader, dtype=float).reshape(-1, 2)
    if pts.shape[0] == 0:
        return float('inf')
    x_lo = min(follower_xy[0], 0.0) - params.width_window_behind
    sel = (pts[:, 0] >= x_lo) & (pts[:, 0] <= params.width_window_ahead) & (side * pts[:, 1] > 0.0)
    if not np.any(sel):
        return float('inf')
    return float(np.min(side * pts[sel, 1]))


def sights_blocked(points: np.ndarray, targets: np.ndarray, radius: float) -> np.ndarray:
    """Return (m,) True where an obstacle point (k,2) lies within radius of the segment from the origin to
    targets (m,2), all in the robot frame. Only the stretch between robot and target counts."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    targets = np.asarray(targets, dtype=float).reshape(-1, 2)
    if points.shape[0] == 0:
        return np.zeros(targets.shape[0], dtype=bool)
    length2 = np.maximum(np.sum(targets ** 2, axis=1), EPS_DISTANCE)  # (m,)
    t = (targets @ points.T) / length2[:, None]                        # (m, k) position along each segment
    d2 = np.sum(points ** 2, axis=1)[None, :] - t ** 2 * length2[:, None]  # squared distance to the line
    near = (t > 0.0) & (t < 1.0) & (d2 < radius ** 2)
    return np.any(near, axis=1) & (length2 > EPS_DISTANCE)


def sight_blocked(points: np.ndarray, target: np.ndarray, radius: float) -> bool:
    """Return True if an obstacle point (k,2) lies within radius of the segment from the origin to target (2,)."""
    return bool(sights_blocked(points, np.asarray(target, dtype=float)[None, :], radius)[0])


def track_target(pose: np.ndarray, frame: np.ndarray, slot: np.ndarray, track: tuple[np.ndarray, np.ndarray],
                 scan_points: np.ndarray, radius: float) -> np.ndarray:
    """Return the slot (2,, frame) a follower drives at when its own slot may be out of sight: a track point.

    The leader's track (points (m,2) in the frame, arc lengths (m,)) is where
    the leader drove, so it is passable. If the slot is in sight (no scan point
    (k,2), robot frame, within radius of the line to it) it is kept; else the
    first track point in sight at or behind the slot's arc position (scanning
    towards the tail), e.g. the middle of the door the leader went through;
    the slot itself if none is.
    """
    points, _ = track
    if points.shape[0] == 0:
        return slot
    to_robot = se2.relative(pose, se2.compose(frame, np.c_[points, np.zeros(len(points))]))[:, :2]
    here = se2.relative(pose, se2.compose(frame, np.array([*slot, 0.0])))[:2]
    if not sight_blocked(scan_points, here, radius):
        return slot
    start = int(np.argmin(np.hypot(*(points - slot).T)))  # the slot's place on the track
    clear = np.flatnonzero(~sights_blocked(scan_points, to_robot[start:], radius))
    return points[start + clear[0]] if clear.size else slot


def shape_blend(free_width: float, lateral_offset: float, previous: float, dt: float,
                params: SpringDamperParams) -> float:
    """Return the shape blend in [0,1] so the slot keeps width_margin from side obstacles, rate-limited.

    The target is the largest blend whose lateral slot offset keeps the
    robot's footprint ``width_margin`` away from the free half-width.
    """
    lateral = abs(lateral_offset)
    if lateral < EPS_DISTANCE or not np.isfinite(free_width):
        target = 1.0
    else:
        target = float(np.clip((free_width - params.robot_radius - params.width_margin) / lateral, 0.0, 1.0))
    step = target - previous
    step = max(step, -params.blend_rate_down * dt) if step < 0 else min(step, params.blend_rate_up * dt)
    return float(np.clip(previous + step, 0.0, 1.0))


def admissible_shape_error(relative_positions: np.ndarray, base: Formation, column: np.ndarray,
                           blends: np.ndarray = np.linspace(0.0, 1.0, 11)) -> float:
    """Return the smallest shape error [m] over the blends between shape and column (formation stretch)."""
    rel = np.asarray(relative_positions, dtype=float)
    if rel.shape[0] < 2:
        return 0.0
    slots = blends[:, None, None] * base.offsets[None, 1:] + (1.0 - blends[:, None, None]) * column[None, 1:]
    err = np.sqrt(np.mean(np.sum((rel[None, 1:] - slots) ** 2, axis=2), axis=1))
    return float(np.min(err))


def follower_step(index: int, poses: np.ndarray, velocities: np.ndarray, leader_omega: float,
                  base: Formation, column: np.ndarray, scan_points: np.ndarray, previous: np.ndarray,
                  virtual_velocity: np.ndarray, previous_blend: float, dt: float,
                  params: SpringDamperParams, moving: np.ndarray | None = None,
                  frame: np.ndarray | None = None, track: tuple[np.ndarray, np.ndarray] | None = None,
                  sight_points: np.ndarray | None = None,
                  extra_force: np.ndarray | None = None,
                  recovering: bool = False) -> tuple[float, float, bool, np.ndarray, float]:
    """Return (v, omega, clamped, u, blend): one follower's decision (paper Algorithm 2, decideFollowerStrategy).

    poses (n,3), velocities (n,2) in the map (row 0 leader); scan_points
    (k,2) in the follower frame; previous (2,) its last command, u (2,) its
    virtual mass velocity. The shape narrows towards the column where the
    follower's scan shows less free width than its slot needs, then the
    spring-damper force moves the virtual mass and becomes a saturated
    unicycle command. frame (3,): the formation frame (formation_frame.TrailFrame;
    None: the leader's pose); track: the leader's track in that frame (TrailFrame.track:
    points (m,2), arc lengths (m,)), where a follower whose slot is out of sight goes instead
    (track_target). sight_points (k,2, follower frame): what the sight tests see, e.g. the
    last seconds of scans carried into the current pose (a SICK sees only its front half, and a
    wall beside or behind the follower must still block the line to a slot); None: scan_points.
    extra_force (2,), map frame [N]: added to the spring-damper force (core.give_way). recovering:
    the follower is stuck (core.recovery.StuckMonitor): static obstacles do not push it back along
    the way to its target. The guard is applied by the caller.
    """
    frame = np.asarray(poses[0] if frame is None else frame, dtype=float)
    scan_points = np.asarray(scan_points, dtype=float).reshape(-1, 2)
    keep = np.all(np.isfinite(scan_points), axis=1)
    if moving is not None:
        moving = np.asarray(moving, dtype=bool)[keep]
    scan_points = scan_points[keep]
    rel = se2.relative(frame, poses[index])
    pts3 = np.zeros((scan_points.shape[0], 3))
    pts3[:, :2] = scan_points
    pts_leader = se2.compose(rel, pts3)[:, :2]
    lateral = float(base.offsets[index, 1])
    width = free_half_width(pts_leader, rel[:2], 1.0 if lateral >= 0.0 else -1.0, params)
    # A shape slot behind an obstacle (a wall between the follower and it: the leader has turned through
    # a door) is not driven at: the follower keeps to the column, which lies along the leader's track.
    slot_here = se2.relative(poses[index], se2.compose(frame, np.array([*base.offsets[index], 0.0])))[:2]
    seen = scan_points if sight_points is None else np.asarray(sight_points, dtype=float).reshape(-1, 2)
    seen = seen[np.all(np.isfinite(seen), axis=1)]
    radius = params.robot_radius * SIGHT_RADIUS_FRACTION
    blocked = sight_blocked(seen, slot_here, radius)
    if blocked:
        width = 0.0
    blend = shape_blend(width, lateral, previous_blend, dt, params)
    shape = morphed_formation(base, column, blend)
    if blocked:
        # Links to teammates beyond a wall would pull it into the wall (and slide it along the wrong side
        # of it): a link whose line of sight the scan shows blocked does not act on this follower.
        others = np.where(shape.links[:, 0] == index, shape.links[:, 1], shape.links[:, 0])
        mine = np.any(shape.links == index, axis=1)
        mates = se2.relative(poses[index], poses[others])[:, :2]
        acting = ~(mine & sights_blocked(seen, mates, radius))
        if not np.all(acting):
            shape = Formation(shape.offsets, shape.links[acting], shape.d0[acting], shape.theta0[acting])
        if track is not None:
            offsets = shape.offsets.copy()
            offsets[index] = track_target(poses[index], frame, offsets[index], track, seen, radius)
            shape = Formation(offsets, shape.links, shape.d0, shape.theta0)
    way = None
    if recovering:
        # Stuck (core.recovery): static obstacles only centre the follower on the straight way to its
        # target (the slot, or the point of the leader's track it drives at), as they do the leader.
        to_target = se2.compose(frame, np.array([*shape.offsets[index], 0.0]))[:2] - poses[index, :2]
        distance = float(np.hypot(to_target[0], to_target[1]))
        way = to_target / distance if distance > RECOVERY_MIN_DISTANCE else None
    # The springs and dampers act on the virtual mass: its own velocity is u, not the measured one,
    # so the dampers damp u directly (no wind-up of a lateral u the unicycle cannot realise at once).
    velocities = np.array(velocities, dtype=float)
    velocities[index] = virtual_velocity
    force = follower_force(index, poses, velocities, leader_omega, shape, scan_points, params, moving, frame, way)
    if extra_force is not None and np.all(np.isfinite(extra_force)):
        force = force + np.asarray(extra_force, dtype=float)
    v, omega, clamped, u = force_to_unicycle(force, poses[index], virtual_velocity, previous, dt, params,
                                             rest_heading=float(frame[2]))
    return v, omega, clamped, u, blend
