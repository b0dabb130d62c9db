"""Minimum-clearance safety guard from a robot's own scan, applied last to every command.

Whatever the planner or the spring-damper model says, the translational
speed is scaled down linearly when the clearance in the direction of motion
falls below ``d_slow`` and set to zero below ``d_stop``. Clearance is the
smaller of: the distance the footprint (a disc of ``robot_radius``) can
travel along the arc of the command (constant v, omega) before it touches a
scan point (a follower swinging towards a wall while it turns is stopped),
and the clearance in the straight band ahead (radius + ``side_margin``).
That clearance also caps the speed at the braking speed: a robot that
can decelerate at ``decel`` and reacts after ``latency`` must come to rest
``d_stop`` before the obstacle (v tau + v^2 / 2a <= clearance - d_stop);
the linear slow-down alone let a follower reach a wall at 0.65 m/s
0.3 m away, more than the 0.42 m a 0.5 m/s^2 base needs to stop.
Reversing into space the scan does not cover (``rear_visible`` false: the
SICK sees the front 180 deg only) is refused: translation stops. Turning in
place is always allowed (the Pioneer 3-AT is skid-steer; its collision
footprint is a disc), except while the base is still braking from a faster speed: then
the turn must not sweep the coasting disc into a scan point (coast_omega).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from formation_control.core import se2
from formation_control.core.formation_model import unicycle_increment


class GuardState(IntEnum):
    """Outcome of the guard for one command."""

    CLEAR = 0
    SLOW = 1
    STOP = 2


@dataclass(frozen=True)
class GuardParams:
    """Guard thresholds (units in brackets)."""

    robot_radius: float = 0.4    # footprint disc [m]: half diagonal of the 0.626 x 0.505 m body
    d_slow: float = 0.5          # clearance below which speed is scaled down [m]
    d_stop: float = 0.1          # clearance below which translation stops [m]
    side_margin: float = 0.05    # extra half-width of the swept corridor [m]
    rear_visible: bool = False   # the scan covers the band behind the robot (else: never reverse) [bool]
    arc_slow: float = 0.2        # arc clearance below which speed is scaled down (d_stop < arc_slow) [m]
    horizon: float = 1.0         # arc length checked ahead (>= d_slow) [m]
    arc_step: float = 0.02       # arc sampling step [m]
    decel: float = 0.5           # braking deceleration the base achieves (formation_sim max_linear_accel) [m/s^2]
    latency: float = 0.1         # command to braking delay (one 10 Hz control period) [s]

    def validate(self) -> None:
        """Raise ValueError unless 0 <= d_stop < d_slow and the radius is positive."""
        if not self.robot_radius > 0.0:
            raise ValueError(f'robot_radius must be > 0, got {self.robot_radius}')
        if not 0.0 <= self.d_stop < self.d_slow:
            raise ValueError(f'need 0 <= d_stop < d_slow, got d_stop={self.d_stop} d_slow={self.d_slow}')
        if not self.d_stop < self.arc_slow:
            raise ValueError(f'need d_stop < arc_slow, got d_stop={self.d_stop} arc_slow={self.arc_slow}')
        if not (self.horizon >= self.d_slow and self.arc_step > 0.0):
            raise ValueError(f'need horizon >= d_slow and arc_step > 0, got {self.horizon}, {self.arc_step}')
        if not (self.decel > 0.0 and self.latency >= 0.0):
            raise ValueError(f'need decel > 0 and latency >= 0, got decel={self.decel} latency={self.latency}')


def braking_speed(distance: float, decel: float, latency: float) -> float:
    """Return the largest speed [m/s] that stops within distance [m]: v latency + v^2 / (2 decel) = distance."""
    if distance <= 0.0:
        return 0.0
    return decel * (math.sqrt(latency ** 2 + 2.0 * distance / decel) - latency)


def directional_clearance(points: np.ndarray, direction: float, params: GuardParams) -> float:
    """Return the clearance [m] along +x (direction=+1) or -x (-1) of scan points (k,2) in the robot frame.

    Points in the swept band |y| < radius + margin ahead of the centre count
    with their distance to the disc boundary along x; inf if none.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    points = points[np.all(np.isfinite(points), axis=1)]
    if points.shape[0] == 0:
        return float('inf')
    half = params.robot_radius + params.side_margin
    x = direction * points[:, 0]
    band = (np.abs(points[:, 1]) < half) & (x > 0.0)
    if not np.any(band):
        return float('inf')
    y = np.minimum(np.abs(points[band, 1]), params.robot_radius)
    # Distance along x from the disc boundary at lateral offset y to the point.
    return float(np.min(x[band] - np.sqrt(params.robot_radius ** 2 - y ** 2)))


def arc_clearance(points: np.ndarray, v: float, omega: float, params: GuardParams) -> float:
    """Return the clearance [m] along the arc of (v, omega): the arc length the disc travels before contact.

    points (k,2) in the robot frame. The arc has curvature omega/|v| and is
    sampled every arc_step up to ``horizon`` (clearance resolution); a point
    already inside the disc counts only if the motion brings the centre
    closer to it. inf if nothing is hit within the horizon or v = 0. The
    straight band (directional_clearance, radius + side_margin) is checked
    as well by guard_command.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    points = points[np.all(np.isfinite(points), axis=1)]
    if v == 0.0 or points.shape[0] == 0:
        return float('inf')
    s = np.arange(1, int(np.ceil(params.horizon / params.arc_step)) + 1) * params.arc_step
    kappa = omega / abs(v)
    sign = 1.0 if v > 0.0 else -1.0
    if abs(kappa) < 1e-6:
        centres = np.stack([sign * s, np.zeros_like(s)], axis=1)
    else:
        centres = np.stack([sign * np.sin(kappa * s) / kappa, sign * (1.0 - np.cos(kappa * s)) / kappa], axis=1)
    # Only points within reach of the swept arc matter (cheap prefilter).
    reach = params.horizon + params.robot_radius + params.side_margin
    points = points[np.hypot(points[:, 0], points[:, 1]) < reach]
    if points.shape[0] == 0:
        return float('inf')
    d0 = np.hypot(points[:, 0], points[:, 1])
    d = np.hypot(points[None, :, 0] - centres[:, None, 0], points[None, :, 1] - centres[:, None, 1])
    hit = (d < params.robot_radius) & (d < d0[None, :] - 1e-9)
    rows = np.flatnonzero(np.any(hit, axis=1))
    if rows.size == 0:
        return float('inf')
    return float(s[rows[0]] - params.arc_step)  # the last free arc length


def base_speed(commands, now: float, accel: float) -> float:
    """Return the base's forward speed [m/s] at ``now`` as its acceleration limit lets it follow the
    commands sent ((time, v, omega), oldest first; none: standing).

    Open-loop, as the base ramps (formation_sim: |dv/dt| <= max_linear_accel): the oldest command is
    taken as reached (the history spans longer than a ramp from v_max to 0).
    """
    commands = list(commands)
    if not commands:
        return 0.0
    v = float(commands[0][1])
    ends = [float(c[0]) for c in commands[1:]] + [max(float(now), float(commands[-1][0]))]  # each holds until
    for (t0, target, _), t1 in zip(commands, ends):
        step = accel * max(t1 - float(t0), 0.0)
        v += float(np.clip(float(target) - v, -step, step))
    return v


COAST_TURNS = (0.5, 0.0, -0.5, -1.0)  # coast_omega's fallbacks, fractions of the commanded turn [1]
COAST_AWAY = 0.5  # coast_omega's turn away when none is commanded [rad/s]


def coast_omega(v: float, omega: float, v_base: float, points: np.ndarray, params: GuardParams) -> float:
    """Return the turn rate to command while the base, braking, still moves faster than the command v.

    Slowing from v_base to v it covers v_base latency + (v_base^2 - v^2) / (2 decel) along the arc
    of (v_base, omega) whatever is commanded. If that arc sweeps the disc into a scan point within
    this distance plus d_stop, the turn steers the braking robot into it (a follower braking in a
    door turned into the jamb: formation_sim, door_opens with lost and late observations, 0.007 m):
    the first of omega x (1, 0.5, 0, -0.5, -1) (no turn commanded: 0, +-COAST_AWAY) whose arc keeps
    that clearance, else the one with the most.
    """
    if not v_base > max(v, 0.0):
        return omega
    need = v_base * params.latency + (v_base ** 2 - max(v, 0.0) ** 2) / (2.0 * params.decel) + params.d_stop
    candidates = [omega] + ([f * omega for f in COAST_TURNS] if omega != 0.0 else [COAST_AWAY, -COAST_AWAY])
    best, best_clear = omega, -1.0
    for candidate in candidates:
        clear = arc_clearance(points, v_base, candidate, params)
        if clear >= need:
            return candidate
        if clear > best_clear:
            best, best_clear = candidate, clear
    return best


def guard_command(v: float, omega: float, points: np.ndarray, params: GuardParams,
                  v_base: float | None = None) -> tuple[float, float, GuardState, float]:
    """Return (v, omega, state, clearance) after the guard; points (k,2) in the robot frame.

    Clearance: the smaller of directional_clearance (slowing from d_slow) and arc_clearance (slowing
    from arc_slow), stop at d_stop; the smaller also caps |v| at braking_speed; reversing
    without a rear view (rear_visible false) stops translation (clearance 0). v_base [m/s]: the
    base's speed now (base_speed); while it brakes towards the command, its turn rate is checked
    against what it still covers (coast_omega; a turn on the spot is a turn on a coast then).
    """
    v_out, omega_out, state, clearance = _guard_translation(v, omega, points, params)
    if v_base is not None:
        omega_out = coast_omega(v_out, omega_out, v_base, points, params)
    return v_out, omega_out, state, clearance


def _guard_translation(v: float, omega: float, points: np.ndarray, params: GuardParams
                       ) -> tuple[float, float, GuardState, float]:
    """Return guard_command's (v, omega, state, clearance) without the braking base's turn check."""
    if v == 0.0:
        return v, omega, GuardState.CLEAR, float('inf')
    if v < 0.0 and not params.rear_visible:
        return 0.0, omega, GuardState.STOP, 0.0
    straight = directional_clearance(points, 1.0 if v > 0.0 else -1.0, params)
    arc = arc_clearance(points, v, omega, params)
    clearance = min(straight, arc)
    if clearance <= params.d_stop:
        return 0.0, omega, GuardState.STOP, clearance
    # Along the arc the slow-down starts later (arc_slow): heading corrections in a door (arcs grazing a
    # jamb) must not throttle the robot, a turn swinging into a wall must still be stopped in time.
    scale = min(1.0, (straight - params.d_stop) / (params.d_slow - params.d_stop),
                (arc - params.d_stop) / (params.arc_slow - params.d_stop))
    if np.isfinite(clearance):
        # The robot moves along the arc, so it must be able to stop within the arc's clearance too: capped on
        # the straight one only, a follower turning in a door had the jamb's clearance shrink twice as fast as
        # it drove and coasted into it, braking (formation_sim, door_opens with late observations, 0.007 m).
        scale = min(scale, braking_speed(clearance - params.d_stop, params.decel, params.latency) / abs(v))
    if scale < 1.0:
        return v * scale, omega, GuardState.SLOW, clearance
    return v, omega, GuardState.CLEAR, clearance


def carry_points(points: np.ndarray, pose_then: np.ndarray | None, pose_now: np.ndarray) -> np.ndarray:
    """Return scan points (k,2) taken at pose_then (3,) expressed in the robot frame at pose_now (3,).

    The SICK runs at 4 Hz: a scan is up to 0.25 s old when the 10 Hz guard
    uses it, 0.17 m of travel at 0.7 m/s. None (pose unknown): unchanged.
    """
    if pose_then is None or points.shape[0] == 0:
        return points
    pts3 = np.zeros((points.shape[0], 3))
    pts3[:, :2] = points
    return se2.compose(se2.inverse(se2.relative(pose_then, pose_now)), pts3)[:, :2]


def dead_reckon(pose: np.ndarray, command: np.ndarray, age: float) -> np.ndarray:
    """Return pose (3,) carried forward by the command (v, omega) held for age [s] (0 if age <= 0).

    The formation state arrives at 4 Hz, one SICK period: the state's pose is up to
    0.25 s old when the 10 Hz guard uses it, 0.16 m at 0.65 m/s, which a guard that carried
    the scan only into that pose missed (formation_sim, door_opens under load).
    """
    if not age > 0.0:
        return np.asarray(pose, dtype=float)
    return se2.compose(pose, unicycle_increment(float(command[0]), float(command[1]), min(age, 1.0)))


def integrate_commands(pose: np.ndarray, commands, t_from: float, t_to: float) -> np.ndarray:
    """Return pose (3,) at t_from carried to t_to by the commands issued ((time, v, omega), oldest first).

    Each command holds from its time to the next one's; the command in force at t_from is the last
    one issued at or before it (none: standing). Open-loop, as dead_reckon, but through every
    command of the interval: a robot turning on the spot reverses its turn every few tenths of a
    second, and one held command carried a scan half a second the wrong way.
    """
    pose = np.asarray(pose, dtype=float)
    if not t_to > t_from:
        return pose
    times = np.array([c[0] for c in commands], dtype=float)
    k = int(np.searchsorted(times, t_from, side='right')) - 1  # the command in force at t_from (-1: none)
    t = t_from
    while t < t_to:
        end = min(float(times[k + 1]) if k + 1 < times.size else np.inf, t_to)
        if k >= 0 and end > t:
            pose = se2.compose(pose, unicycle_increment(float(commands[k][1]), float(commands[k][2]), end - t))
        t = max(t, end)
        k += 1
    return pose


MAX_CARRY_AGE = 1.0  # a state older than this is not carried further (the nodes stop at their stale timeout) [s]


def carry_state(poses: np.ndarray, velocities: np.ndarray, index: int, own_now: np.ndarray,
                age: float) -> np.ndarray:
    """Return the formation state's poses (n,3, map) carried to now, for the control laws.

    The state is the estimate at a scan's stamp: 0.25 s old on arrival in a nominal run, 0.5-0.75 s
    with 30 % of the observations lost and 200 +- 200 ms late. Steering on it is feedback through a
    delay: in the core simulation a 0.5 s old state made the followers weave (95th percentile of
    |heading| 1.76 rad against 0.28 rad fresh) and stretched the triangle to 2.03 m of shape error
    in a 3 m corridor (scenarios.run_late_state; carried: 0.52 rad, 0.65 m). Robot ``index`` is put at own_now (its pose carried by its own commands since
    the stamp, integrate_commands); every other robot moves by its velocity (n,2, map) for ``age``
    [s] (at most MAX_CARRY_AGE), heading kept. The guard sees its teammates the same way.
    """
    out = np.array(poses, dtype=float)
    out[:, :2] += min(max(float(age), 0.0), MAX_CARRY_AGE) * np.asarray(velocities, dtype=float)
    out[index] = own_now
    return out


def pose_at_stamp(history, stamp: float, fallback: np.ndarray | None, commands,
                  slack: float = 0.5, ahead: float = 1.0) -> np.ndarray | None:
    """Return the robot's pose at a scan's ``stamp`` from its state history ((stamp, pose) oldest first).

    Inside the history: interpolated (se2.pose_from_history). Newer than the newest state (the state
    of a scan comes after the scan: 0.25 s in a nominal run, 0.5-0.75 s with 30 % of the observations
    lost and 200 +- 200 ms late) by at most ``ahead``: the newest pose carried by the commands issued
    since (``integrate_commands``). Clamping it to the newest pose posed the scans of a robot turning
    on the spot 0.15 rad off (median; 0.45 rad p90), and the scan differencing took the walls for
    moving people (formation_sim, the leader in front of the door_opens door).
    """
    if history:
        last_stamp, last_pose = history[-1]
        if last_stamp < stamp <= last_stamp + ahead:
            return integrate_commands(last_pose, commands, last_stamp, stamp)
    return se2.pose_from_history(history, stamp, fallback, slack)


MAX_SCAN_RANGE = 1000.0  # a LaserScan range_max beyond this is garbage, not a laser [m]


def scan_geometry_ok(angle_min: float, angle_increment: float, range_min: float, range_max: float) -> bool:
    """True when a LaserScan's geometry is finite and 0 <= range_min < range_max <= MAX_SCAN_RANGE."""
    values = (angle_min, angle_increment, range_min, range_max)
    return all(math.isfinite(v) for v in values) and 0.0 <= range_min < range_max <= MAX_SCAN_RANGE


def passing_distance(params: GuardParams, mate_radius):
    """Return the lateral distance [m] (per teammate disc radius) at which a teammate's disc stays out of
    the guard's straight band: band half-width (radius + side_margin) + the disc's radius (pass_force)."""
    return params.robot_radius + params.side_margin + np.asarray(mate_radius, dtype=float)


def disc_outline(centres: np.ndarray, radius, count: int = 24) -> np.ndarray:
    """Return points (m*count, 2) on the circles of ``radius`` around centres (m,2): teammates' footprints.

    The guard sees teammates as their full collision discs from the state (the
    laser sees a smaller body, and nothing outside its field of view).
    """
    centres = np.asarray(centres, dtype=float).reshape(-1, 2)
    radius = np.broadcast_to(np.asarray(radius, dtype=float), (centres.shape[0],))  # one per centre, or shared
    a = 2.0 * np.pi * np.arange(count) / count
    ring = np.stack([np.cos(a), np.sin(a)], axis=1)
    return (centres[:, None, :] + radius[:, None, None] * ring[None, :, :]).reshape(-1, 2)


def without_teammates(points: np.ndarray, pose: np.ndarray, others: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """Return the scan points (k,2, frame of ``pose``) not within ``radius`` (per teammate, (m,)) of a teammate.

    A teammate's returns must not act as an obstacle (it repels through the state, and a turning
    teammate's returns look like a moving person): with the estimate a decimetre off, a fixed margin
    left them in (the leader yielded to a spinning follower at a door, formation_sim with 30 % of the
    observations lost), so the nodes grow the radius with the teammate's position uncertainty.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    others = np.asarray(others, dtype=float).reshape(-1, 3)
    if points.shape[0] == 0 or others.shape[0] == 0:
        return points
    rel = se2.relative(np.asarray(pose, dtype=float), others)[:, :2]
    d2 = np.sum((points[:, None, :] - rel[None, :, :]) ** 2, axis=2)
    return points[~np.any(d2 < np.square(np.asarray(radius, dtype=float).reshape(1, -1)), axis=1)]


def teammate_sigma(covariance: np.ndarray, relative: np.ndarray, me: int, k_sigma: float = 2.0) -> np.ndarray:
    """Return, per other robot, k_sigma x the 1-sigma uncertainty [m] of its position relative to robot ``me``.

    The leader-centric state (paper eq. 1) holds each follower's pose relative to the leader; the
    position of robot j seen from robot i is x_j - x_i (x_0 = 0), so its covariance is
    P_jj + P_ii - P_ij - P_ji (2x2 position blocks), plus the lever arm of i's heading uncertainty
    (distance x sigma_theta_i). The guard inflates each teammate's disc by this: estimated poses a
    decimetre off otherwise let two discs touch while the guard still saw 0.1 m of clearance.
    """
    p = np.asarray(covariance, dtype=float)
    rel = np.asarray(relative, dtype=float).reshape(-1, 3)
    m = rel.shape[0]

    def block(a: int, b: int) -> np.ndarray:
        if a == 0 or b == 0:  # the leader's pose relative to itself is exact
            return np.zeros((2, 2))
        return p[3 * a:3 * a + 2, 3 * b:3 * b + 2]

    var_theta = p[3 * me + 2, 3 * me + 2] if me > 0 else 0.0
    out = []
    for j in range(m):
        if j == me:
            continue
        c = block(j, j) + block(me, me) - block(j, me) - block(me, j)
        dist = float(np.hypot(*(rel[j, :2] - rel[me, :2]))) if j > 0 and me > 0 else float(np.hypot(*rel[max(j, me), :2]))
        sigma = np.sqrt(max(float(np.linalg.eigvalsh(0.5 * (c + c.T))[-1]), 0.0)) + dist * np.sqrt(max(var_theta, 0.0))
        out.append(k_sigma * sigma)
    return np.array(out)


def scan_to_points(ranges: np.ndarray, angle_min: float, angle_increment: float,
                   range_min: float, range_max: float) -> np.ndarray:
    """Return the valid returns (k,2) of a LaserScan in the sensor frame (NaN/inf/out-of-range dropped)."""
    ranges = np.asarray(ranges, dtype=float)
    angles = angle_min + angle_increment * np.arange(ranges.size)
    ok = np.isfinite(ranges) & (ranges >= range_min) & (ranges <= range_max)
    r, a = ranges[ok], angles[ok]
    return np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
