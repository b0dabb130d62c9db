"""Leader-centric formation kinematics (paper eqs. 1-2) with analytic Jacobians.

State ``x_R`` (paper eq. 1), length 3m for m robots: the leader pose in the
base frame B, then each follower's pose relative to the leader. Each robot's
motion over one step is its odometry increment ``u_i`` (pose change in its
own frame). The spring-damper controllers (``spring_damper``) decide the
velocities that produce these increments; the odometry measures them, so
localization propagates the formation with the measured increments:

    x0' = x0 ⊕ u0,     xj' = ⊖u0 ⊕ xj ⊕ uj     (j = 1..r)

F = ∂x'/∂x is block diagonal, as the paper states; the noise enters through
G = ∂x'/∂u, so Q = G Q_u Gᵀ couples each follower with the leader's odometry.
"""
from __future__ import annotations

import numpy as np

from formation_control.core import se2


def _blocks(x: np.ndarray) -> np.ndarray:
    """Return the state (3m,) as an (m, 3) array of poses."""
    x = np.asarray(x, dtype=float)
    if x.ndim != 1 or x.size % 3:
        raise ValueError(f'formation state must have 3m entries, got shape {x.shape}')
    return x.reshape(-1, 3)


def propagate_formation(x_r: np.ndarray, increments: np.ndarray) -> np.ndarray:
    """Return x_R at k from x_R at k-1 and odometry increments (m, 3) (paper eq. 2, noise-free part)."""
    poses = _blocks(x_r)
    u = np.asarray(increments, dtype=float).reshape(poses.shape)
    out = np.empty_like(poses)
    out[0] = se2.compose(poses[0], u[0])
    if len(poses) > 1:
        inv_u0 = se2.inverse(u[0])
        out[1:] = se2.compose(inv_u0, se2.compose(poses[1:], u[1:]))
    return out.reshape(-1)


def formation_motion_jacobians(x_r: np.ndarray, increments: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return (F, G): Jacobians of propagate_formation wrt x_R (3m,3m) and the increments (3m,3m) (paper eq. 2)."""
    poses = _blocks(x_r)
    u = np.asarray(increments, dtype=float).reshape(poses.shape)
    m = len(poses)
    f = np.zeros((3 * m, 3 * m))
    g = np.zeros((3 * m, 3 * m))
    f[:3, :3], g[:3, :3] = se2.jacobians_compose(poses[0], u[0])
    inv_u0 = se2.inverse(u[0])
    j_inv_u0 = se2.jacobian_inverse(u[0])
    for j in range(1, m):
        moved = se2.compose(poses[j], u[j])
        d_moved_dx, d_moved_du = se2.jacobians_compose(poses[j], u[j])
        d_out_dinv, d_out_dmoved = se2.jacobians_compose(inv_u0, moved)
        rows = slice(3 * j, 3 * j + 3)
        f[rows, rows] = d_out_dmoved @ d_moved_dx
        g[rows, rows] = d_out_dmoved @ d_moved_du
        g[rows, :3] = d_out_dinv @ j_inv_u0
    return f, g


def formation_process_noise(x_r: np.ndarray, increments: np.ndarray,
                            increment_covariances: np.ndarray) -> np.ndarray:
    """Return Q_{k-1} = G blkdiag(Q_u) Gᵀ (3m,3m) for per-robot increment covariances (m,3,3) (paper eq. 2)."""
    _, g = formation_motion_jacobians(x_r, increments)
    m = g.shape[0] // 3
    q_u = np.zeros((3 * m, 3 * m))
    for i, cov in enumerate(np.asarray(increment_covariances, dtype=float).reshape(m, 3, 3)):
        q_u[3 * i:3 * i + 3, 3 * i:3 * i + 3] = cov
    q = g @ q_u @ g.T
    return 0.5 * (q + q.T)


def absolute_poses(x_r: np.ndarray, p_r: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None]:
    """Return each robot's pose in B (m,3) and, given P_R, their joint covariance (3m,3m), by compounding."""
    poses = _blocks(x_r)
    out = poses.copy()
    if len(poses) > 1:
        out[1:] = se2.compose(poses[0], poses[1:])
    if p_r is None:
        return out, None
    jac = jacobian_absolute_poses(x_r)
    cov = jac @ np.asarray(p_r, dtype=float) @ jac.T
    return out, 0.5 * (cov + cov.T)


def jacobian_absolute_poses(x_r: np.ndarray) -> np.ndarray:
    """Return ∂(absolute poses)/∂x_R, (3m,3m)."""
    poses = _blocks(x_r)
    m = len(poses)
    jac = np.eye(3 * m)
    for j in range(1, m):
        j1, j2 = se2.jacobians_compose(poses[0], poses[j])
        jac[3 * j:3 * j + 3, :3] = j1
        jac[3 * j:3 * j + 3, 3 * j:3 * j + 3] = j2
    return jac


def leader_centric_from_absolute(poses: np.ndarray, covariance: np.ndarray | None = None
                                 ) -> tuple[np.ndarray, np.ndarray | None]:
    """Return x_R (3m,) from absolute poses (m,3) and, given their joint covariance (3m,3m), P_R."""
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    x_r = poses.copy()
    if len(poses) > 1:
        x_r[1:] = se2.relative(poses[0], poses[1:])
    x_r = x_r.reshape(-1)
    if covariance is None:
        return x_r, None
    m = len(poses)
    jac = np.eye(3 * m)
    inv0 = se2.inverse(poses[0])
    j_inv0 = se2.jacobian_inverse(poses[0])
    for j in range(1, m):
        j1, j2 = se2.jacobians_compose(inv0, poses[j])
        jac[3 * j:3 * j + 3, :3] = j1 @ j_inv0
        jac[3 * j:3 * j + 3, 3 * j:3 * j + 3] = j2
    cov = jac @ np.asarray(covariance, dtype=float) @ jac.T
    return x_r, 0.5 * (cov + cov.T)


def odometry_increment(previous_odom_pose: np.ndarray, odom_pose: np.ndarray) -> np.ndarray:
    """Return the pose change between two odometry poses, in the earlier robot frame."""
    return se2.relative(previous_odom_pose, odom_pose)


def unicycle_increment(v: np.ndarray | float, omega: np.ndarray | float, dt: float) -> np.ndarray:
    """Return the exact pose increment (..., 3) of a unicycle driving (v, omega) for dt, in its own frame."""
    v = np.asarray(v, dtype=float)
    omega = np.asarray(omega, dtype=float)
    dth = omega * dt
    small = np.abs(dth) < 1e-9
    safe = np.where(small, 1.0, omega)
    dx = np.where(small, v * dt, v / safe * np.sin(dth))
    dy = np.where(small, 0.5 * v * dt * dth, v / safe * (1.0 - np.cos(dth)))
    return np.stack([dx, dy, dth], axis=-1)
