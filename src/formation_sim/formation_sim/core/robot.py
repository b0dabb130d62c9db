"""Pioneer 3-AT as a unicycle: command limits, wheel odometry with noise and drift, collisions.

Odometry model (per step, true increments: distance d [m], rotation dth [rad]):
    d_m   = d (1 + s_d)   + n_d,   n_d  ~ N(0, k_dd |d|)
    dth_m = dth (1 + s_th) + n_th, n_th ~ N(0, k_thd |d| + k_thth |dth|)
so the noise variance grows in proportion to the distance travelled and the angle turned
(skid-steer platforms drift most in rotation: k_thth). s_d, s_th are per-robot systematic
scale errors (drift) drawn once in +-scale_d, +-scale_th (0 = off). The reported odometry
covariance propagates the random part only (the estimator does not know s_d, s_th).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from formation_control.core.se2 import wrap_angle

CONTACT_MARGIN = 0.05  # clearance that ends a collision episode [m]


@dataclass(frozen=True)
class RobotLimits:
    """Kinematic limits and body size (defaults: config/sim.yaml, sources there)."""

    max_linear: float = 0.7                   # [m/s]
    max_angular: float = math.radians(140.0)  # [rad/s]
    max_linear_accel: float = 0.5             # [m/s^2]
    max_angular_accel: float = math.radians(100.0)  # [rad/s^2]
    radius: float = 0.4                       # collision disc (0.505 x 0.626 m body: half diagonal) [m]
    scan_radius: float = 0.28                 # disc other robots' lasers see (half of mean body side) [m]
    cmd_timeout: float = 0.5                  # stop without a fresh cmd_vel for this long [s]


@dataclass(frozen=True)
class OdometryNoise:
    """Odometry noise coefficients (module docstring)."""

    k_dd: float = 4.0e-4        # distance variance per metre [m^2/m]
    k_thd: float = 7.6e-5       # heading variance per metre, (0.5 deg)^2/m [rad^2/m]
    k_thth: float = 1.2e-3      # heading variance per radian turned, (2 deg)^2/rad [rad^2/rad]
    scale_d: float = 0.0        # systematic distance scale error bound [-]
    scale_th: float = 0.0       # systematic rotation scale error bound [-]


def clamp_command(v: float, w: float, limits: RobotLimits) -> tuple[float, float, bool] | None:
    """Return (v, w, clamped) within the limits, or None when the command is not finite."""
    if not (math.isfinite(v) and math.isfinite(w)):
        return None
    cv = min(max(v, -limits.max_linear), limits.max_linear)
    cw = min(max(w, -limits.max_angular), limits.max_angular)
    return cv, cw, (cv != v or cw != w)


def approach(current: float, target: float, max_delta: float) -> float:
    """Return current moved towards target by at most max_delta."""
    return current + min(max(target - current, -max_delta), max_delta)


def unicycle_step(pose: np.ndarray, v: float, w: float, dt: float) -> np.ndarray:
    """Return the pose (3,) after driving (v [m/s], w [rad/s]) for dt [s] (exact arc)."""
    x, y, th = pose
    if abs(w) < 1e-9:
        return np.array([x + v * dt * math.cos(th), y + v * dt * math.sin(th), th])
    r = v / w
    th1 = th + w * dt
    return np.array([x + r * (math.sin(th1) - math.sin(th)), y - r * (math.cos(th1) - math.cos(th)),
                     wrap_angle(th1)])


def sample_odometry_increment(d: np.ndarray, dth: np.ndarray, noise: OdometryNoise, scale: tuple[float, float],
                              rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Return measured increments (d_m, dth_m) for true (d, dth), arrays of any equal shape."""
    d = np.asarray(d, dtype=float)
    dth = np.asarray(dth, dtype=float)
    sd = np.sqrt(noise.k_dd * np.abs(d))
    sth = np.sqrt(noise.k_thd * np.abs(d) + noise.k_thth * np.abs(dth))
    return (d * (1.0 + scale[0]) + sd * rng.standard_normal(d.shape),
            dth * (1.0 + scale[1]) + sth * rng.standard_normal(dth.shape))


def odometry_increment_covariance(d: float, dth: float, noise: OdometryNoise) -> np.ndarray:
    """Return the 2x2 covariance of the measured increments (d_m, dth_m)."""
    return np.diag([noise.k_dd * abs(d), noise.k_thd * abs(d) + noise.k_thth * abs(dth)])


def integrate_odometry(pose: np.ndarray, cov: np.ndarray, d: float, dth: float,
                       inc_cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return (pose, cov) after a measured increment, midpoint heading; cov (3, 3).

    x' = x + d cos(th + dth/2), y' = y + d sin(th + dth/2), th' = th + dth;
    F = d(x')/d(x), G = d(x')/d(d, dth); P' = F P F^T + G Q G^T.
    """
    th_m = pose[2] + 0.5 * dth
    c, s = math.cos(th_m), math.sin(th_m)
    new = np.array([pose[0] + d * c, pose[1] + d * s, wrap_angle(pose[2] + dth)])
    f = np.array([[1.0, 0.0, -d * s], [0.0, 1.0, d * c], [0.0, 0.0, 1.0]])
    g = np.array([[c, -0.5 * d * s], [s, 0.5 * d * c], [0.0, 1.0]])
    return new, f @ cov @ f.T + g @ inc_cov @ g.T


def point_segment_distance(p: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Return the distances (S,) [m] from point p (2,) to the (S, 4) segments."""
    if not len(segments):
        return np.zeros(0)
    a, e = segments[:, :2], segments[:, 2:] - segments[:, :2]
    t = np.clip(np.einsum('si,si->s', p - a, e) / np.maximum(np.einsum('si,si->s', e, e), 1e-18), 0.0, 1.0)
    q = a + t[:, None] * e
    return np.hypot(p[0] - q[:, 0], p[1] - q[:, 1])


def clearance(p: np.ndarray, radius: float, segments: np.ndarray, centers: np.ndarray,
              radii: np.ndarray) -> float:
    """Return the smallest gap [m] between a disc (p, radius) and segments/discs (< 0: overlap)."""
    gaps = [np.inf]
    if len(segments):
        gaps.append(float(point_segment_distance(p, segments).min()) - radius)
    if len(centers):
        gaps.append(float((np.hypot(*(np.asarray(centers) - p).T) - radii).min()) - radius)
    return min(gaps)


@dataclass
class SimRobot:
    """One simulated robot: true state, command handling, odometry, collision bookkeeping."""

    name: str
    pose: np.ndarray
    limits: RobotLimits
    noise: OdometryNoise
    rng: np.random.Generator
    v: float = 0.0
    w: float = 0.0
    target_v: float = 0.0
    target_w: float = 0.0
    last_cmd_time: float = -math.inf
    odom_pose: np.ndarray = field(default_factory=lambda: np.zeros(3))
    odom_cov: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))
    odom_v: float = 0.0
    odom_w: float = 0.0
    scale: tuple[float, float] = (0.0, 0.0)
    in_collision: bool = False
    collisions: int = 0
    cmd_rejected: int = 0
    cmd_clamped: int = 0
    distance: float = 0.0

    def __post_init__(self) -> None:
        self.pose = np.asarray(self.pose, dtype=float).copy()
        self.scale = (float(self.rng.uniform(-1, 1) * self.noise.scale_d),
                      float(self.rng.uniform(-1, 1) * self.noise.scale_th))

    def command(self, v: float, w: float, now: float) -> str:
        """Take a cmd_vel (v [m/s], w [rad/s]) at sim time now [s]; return 'ok', 'clamped' or 'rejected'."""
        result = clamp_command(v, w, self.limits)
        if result is None:
            self.cmd_rejected += 1
            return 'rejected'
        self.target_v, self.target_w, clamped = result
        self.last_cmd_time = now
        if clamped:
            self.cmd_clamped += 1
            return 'clamped'
        return 'ok'

    def step(self, now: float, dt: float, obstacles: tuple[np.ndarray, np.ndarray, np.ndarray]) -> bool:
        """Advance by dt [s] at sim time now; obstacles = (segments, centers, radii). Return True on a new collision."""
        if now - self.last_cmd_time > self.limits.cmd_timeout:
            self.target_v, self.target_w = 0.0, 0.0
        self.v = approach(self.v, self.target_v, self.limits.max_linear_accel * dt)
        self.w = approach(self.w, self.target_w, self.limits.max_angular_accel * dt)
        candidate = unicycle_step(self.pose, self.v, self.w, dt)
        segments, centers, radii = obstacles
        gap_new = clearance(candidate[:2], self.limits.radius, segments, centers, radii)
        new_collision = False
        if gap_new < 0.0:
            new_collision = not self.in_collision
            if new_collision:
                self.collisions += 1
            self.in_collision = True
            gap_now = clearance(self.pose[:2], self.limits.radius, segments, centers, radii)
            if gap_now >= 0.0 or gap_new < gap_now - 1e-9:
                # Blocked: stop where we are (motions that get out of an overlap are allowed).
                self.v = self.w = self.target_v = self.target_w = 0.0
                candidate = self.pose.copy()
        else:
            # A contact episode ends only once the robot is clear by CONTACT_MARGIN, so a
            # controller pushing against a wall counts one collision, not one per step.
            self.in_collision = self.in_collision and gap_new < CONTACT_MARGIN
        d_true = float(np.hypot(*(candidate[:2] - self.pose[:2])))
        if self.v < 0.0:
            d_true = -d_true
        dth_true = float(wrap_angle(candidate[2] - self.pose[2]))
        self.pose = candidate
        self.distance += abs(d_true)
        d_m, dth_m = sample_odometry_increment(np.array(d_true), np.array(dth_true), self.noise, self.scale, self.rng)
        inc_cov = odometry_increment_covariance(d_true, dth_true, self.noise)
        self.odom_pose, self.odom_cov = integrate_odometry(self.odom_pose, self.odom_cov, float(d_m), float(dth_m),
                                                           inc_cov)
        self.odom_v, self.odom_w = float(d_m) / dt, float(dth_m) / dt
        return new_collision
