"""Measurement model of the formation (paper eqs. 4-5) with analytic Jacobians.

Robot i observes a map feature y_F (given in the base frame B) as y_E in its own
body frame. The implicit measurement function (paper eq. 4) chosen here is

    f(x_R, y_F, y_E) = h(p_i(x_R), y_F) - y_E = 0,   angle component wrapped,

where p_i(x_R) is robot i's absolute pose obtained by compounding the
leader-centric state (``formation_model.absolute_poses``) and h transforms the
map feature into robot i's frame:

    POINT [x, y]:       h = R(theta)^T ([x, y] - t)
    LINE  [rho, alpha]: h = [rho - t_x cos(alpha) - t_y sin(alpha), alpha - theta]
                        (flipped to rho >= 0, alpha + pi when the line passes
                        behind the robot's origin on the other side)

Linearised (paper eq. 5) around (x̂_R, ŷ_F, y_E):
    nu = -f(x̂_R, ŷ_F, y_E) ≈ H_R δx_R + G_F δy_F + H_E δy_E,  H_E = -I,
with δ = true - estimate. ``nu`` is the usual innovation y_E - h(x̂_R, ŷ_F).
Shapes: K pairings; H_R (K, 2, 3m), G_F (K, 2, 2), H_E (K, 2, 2).
"""
from __future__ import annotations

import numpy as np

from formation_control.core import formation_model as fm
from formation_control.core.se2 import wrap_angle
from formation_localization.core.features import LINE, POINT

__all__ = ['POINT', 'LINE', 'robot_poses_and_jacobians', 'features_in_robot_frame',
           'features_in_parent_frame', 'implicit_measurement', 'linearized_measurement']


def robot_poses_and_jacobians(x_r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return absolute poses (m, 3) and d p_i / d x_R (m, 3, 3m) of every robot."""
    poses, _ = fm.absolute_poses(x_r)
    jac = fm.jacobian_absolute_poses(x_r)
    m = poses.shape[0]
    return poses, jac.reshape(m, 3, 3 * m)


def features_in_robot_frame(poses: np.ndarray, types: np.ndarray, params: np.ndarray,
                            normal_angles: np.ndarray | None = None
                            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return h (K,2), dh/dpose (K,2,3), dh/dy_F (K,2,2) for features (frame B) seen from poses (K,3).

    ``normal_angles`` (K,), optional: the angle at which a line's dρ/d(x, y) is evaluated instead
    of its own α (core.parallel_lines); h and dh/dy_F always use ``params``.
    """
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    params = np.asarray(params, dtype=float).reshape(-1, 2)
    types = np.asarray(types).reshape(-1)
    k = params.shape[0]
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    h = np.zeros((k, 2))
    hp = np.zeros((k, 2, 3))
    gf = np.zeros((k, 2, 2))
    pt = types == POINT
    if np.any(pt):
        dx = params[pt, 0] - poses[pt, 0]
        dy = params[pt, 1] - poses[pt, 1]
        cp, sp = c[pt], s[pt]
        hx, hy = cp * dx + sp * dy, -sp * dx + cp * dy
        h[pt, 0], h[pt, 1] = hx, hy
        hp[pt, 0, 0], hp[pt, 0, 1], hp[pt, 0, 2] = -cp, -sp, hy
        hp[pt, 1, 0], hp[pt, 1, 1], hp[pt, 1, 2] = sp, -cp, -hx
        gf[pt, 0, 0], gf[pt, 0, 1] = cp, sp
        gf[pt, 1, 0], gf[pt, 1, 1] = -sp, cp
    ln = types == LINE
    if np.any(ln):
        rho, alpha = params[ln, 0], params[ln, 1]
        x, y = poses[ln, 0], poses[ln, 1]
        ca, sa = np.cos(alpha), np.sin(alpha)
        rho_r = rho - x * ca - y * sa
        sign = np.where(rho_r < 0, -1.0, 1.0)
        h[ln, 0] = sign * rho_r
        h[ln, 1] = wrap_angle(alpha - poses[ln, 2] + np.where(sign < 0, np.pi, 0.0))
        if normal_angles is not None:
            a_j = np.asarray(normal_angles, dtype=float).reshape(-1)[ln]
            hp[ln, 0, 0], hp[ln, 0, 1] = -sign * np.cos(a_j), -sign * np.sin(a_j)
        else:
            hp[ln, 0, 0], hp[ln, 0, 1] = -sign * ca, -sign * sa
        hp[ln, 1, 2] = -1.0
        gf[ln, 0, 0], gf[ln, 0, 1] = sign, sign * (x * sa - y * ca)
        gf[ln, 1, 1] = 1.0
    return h, hp, gf


def features_in_parent_frame(poses: np.ndarray, types: np.ndarray, params: np.ndarray
                             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return g (K,2), dg/dpose (K,2,3), dg/dy (K,2,2): features in a robot frame expressed in its parent frame."""
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    params = np.asarray(params, dtype=float).reshape(-1, 2)
    types = np.asarray(types).reshape(-1)
    k = params.shape[0]
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    g = np.zeros((k, 2))
    gp = np.zeros((k, 2, 3))
    gy = np.zeros((k, 2, 2))
    pt = types == POINT
    if np.any(pt):
        px, py = params[pt, 0], params[pt, 1]
        cp, sp = c[pt], s[pt]
        g[pt, 0] = poses[pt, 0] + cp * px - sp * py
        g[pt, 1] = poses[pt, 1] + sp * px + cp * py
        gp[pt, 0, 0] = 1.0
        gp[pt, 1, 1] = 1.0
        gp[pt, 0, 2] = -sp * px - cp * py
        gp[pt, 1, 2] = cp * px - sp * py
        gy[pt, 0, 0], gy[pt, 0, 1] = cp, -sp
        gy[pt, 1, 0], gy[pt, 1, 1] = sp, cp
    ln = types == LINE
    if np.any(ln):
        rho, alpha = params[ln, 0], params[ln, 1]
        a_par = alpha + poses[ln, 2]
        ca, sa = np.cos(a_par), np.sin(a_par)
        x, y = poses[ln, 0], poses[ln, 1]
        rho_p = rho + x * ca + y * sa
        sign = np.where(rho_p < 0, -1.0, 1.0)
        g[ln, 0] = sign * rho_p
        g[ln, 1] = wrap_angle(a_par + np.where(sign < 0, np.pi, 0.0))
        d_rho_da = -x * sa + y * ca
        gp[ln, 0, 0], gp[ln, 0, 1], gp[ln, 0, 2] = sign * ca, sign * sa, sign * d_rho_da
        gp[ln, 1, 2] = 1.0
        gy[ln, 0, 0], gy[ln, 0, 1] = sign, sign * d_rho_da
        gy[ln, 1, 1] = 1.0
    return g, gp, gy


def implicit_measurement(h: np.ndarray, y_e: np.ndarray, types: np.ndarray) -> np.ndarray:
    """Return f = h - y_E (K,2), LINE angle wrapped (paper eq. 4)."""
    f = np.asarray(h, dtype=float) - np.asarray(y_e, dtype=float)
    ln = np.asarray(types).reshape(-1) == LINE
    f[ln, 1] = wrap_angle(f[ln, 1])
    return f


def other_line_form_is_closer(predicted_alpha: np.ndarray, observed_alpha: np.ndarray) -> np.ndarray:
    """Return where a predicted line's other form (-rho, alpha + pi) is closer in angle to the observed one.

    A line passing near the robot's origin has two almost equal representations; comparing with
    the closer one keeps a small rho from turning into a pi residual.
    """
    d_alpha = wrap_angle(np.asarray(observed_alpha, dtype=float) - np.asarray(predicted_alpha, dtype=float))
    return np.abs(wrap_angle(d_alpha - np.pi)) < np.abs(d_alpha)


def linearized_measurement(x_r: np.ndarray, robot_index: np.ndarray, types: np.ndarray,
                           map_params: np.ndarray, y_e: np.ndarray, normal_angles: np.ndarray | None = None
                           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Return (nu (K,2), H_R (K,2,3m), G_F (K,2,2), H_E (K,2,2)) of paper eq. 5 for K pairings.

    nu = -f(x̂_R, ŷ_F, y_E) is the innovation; robot_index (K,) selects each
    pairing's observing robot (0 = leader); ``normal_angles`` (K,), optional: the lines' angles
    for H_R (``features_in_robot_frame``).
    """
    robot_index = np.asarray(robot_index, dtype=int).reshape(-1)
    poses, dpose = robot_poses_and_jacobians(x_r)
    h, hp, gf = features_in_robot_frame(poses[robot_index], types, map_params, normal_angles)
    # The line form closer to the observation (other_line_form_is_closer).
    ln = np.nonzero(np.asarray(types).reshape(-1) == LINE)[0]
    if ln.size:
        flip = other_line_form_is_closer(h[ln, 1], np.asarray(y_e, dtype=float).reshape(-1, 2)[ln, 1])
        if np.any(flip):
            f = ln[flip]
            h[f, 0] = -h[f, 0]
            h[f, 1] = wrap_angle(h[f, 1] + np.pi)
            hp[f, 0, :] = -hp[f, 0, :]
            gf[f, 0, :] = -gf[f, 0, :]
    h_r = np.einsum('kij,kjl->kil', hp, dpose[robot_index])
    nu = -implicit_measurement(h, y_e, types)
    h_e = np.broadcast_to(-np.eye(2), (len(robot_index), 2, 2)).copy()
    return nu, h_r, gf, h_e
