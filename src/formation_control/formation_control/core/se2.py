"""Planar pose algebra (SE(2)) with analytic Jacobians, shared by every package.

Poses are numpy arrays ``[x, y, theta]`` in metres and radians (REP 103).
``compose(a, b)`` is the pose ``b`` (given in frame ``a``) expressed in the
frame of ``a``'s parent (Smith-Self-Cheeseman's ``a ⊕ b``); ``inverse(a)`` is
``⊖a``. All functions accept stacked poses of shape (..., 3).
"""
from __future__ import annotations

import numpy as np

# Inputs with |x| or |y| beyond this are garbage, in every package (observations, odometry, maps,
# paths): differences of two finite coordinates near 1e308 overflow to inf (a fuzzed path crashed the
# leader), and no robot of this project travels 1000 km. [m]
MAX_COORD = 1.0e6


def wrap_angle(angle: np.ndarray | float) -> np.ndarray | float:
    """Wrap an angle [rad] to (-pi, pi]."""
    wrapped = np.pi - np.mod(np.pi - np.asarray(angle, dtype=float), 2.0 * np.pi)
    return float(wrapped) if np.ndim(wrapped) == 0 else wrapped


def compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Return a ⊕ b: pose b (relative to a) in a's parent frame. Shapes (..., 3)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 0] + c * b[..., 0] - s * b[..., 1]
    out[..., 1] = a[..., 1] + s * b[..., 0] + c * b[..., 1]
    out[..., 2] = wrap_angle(a[..., 2] + b[..., 2])
    return out


def inverse(a: np.ndarray) -> np.ndarray:
    """Return ⊖a, so that compose(a, inverse(a)) is the identity. Shape (..., 3)."""
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    out = np.empty(a.shape)
    out[..., 0] = -c * a[..., 0] - s * a[..., 1]
    out[..., 1] = s * a[..., 0] - c * a[..., 1]
    out[..., 2] = wrap_angle(-a[..., 2])
    return out


def relative(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Return ⊖a ⊕ b: pose b expressed in frame a (both given in a common frame)."""
    return compose(inverse(a), b)


def jacobians_compose(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return (J1, J2) = (d(a⊕b)/da, d(a⊕b)/db), each 3x3, for single poses.

    J1 = [[1, 0, -s bx - c by], [0, 1, c bx - s by], [0, 0, 1]],
    J2 = [[c, -s, 0], [s, c, 0], [0, 0, 1]] with c, s = cos, sin of a's heading.
    """
    c, s = np.cos(a[2]), np.sin(a[2])
    j1 = np.array([[1.0, 0.0, -s * b[0] - c * b[1]],
                   [0.0, 1.0, c * b[0] - s * b[1]],
                   [0.0, 0.0, 1.0]])
    j2 = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return j1, j2


def jacobian_inverse(a: np.ndarray) -> np.ndarray:
    """Return d(⊖a)/da, 3x3, for a single pose."""
    c, s = np.cos(a[2]), np.sin(a[2])
    x, y = a[0], a[1]
    return np.array([[-c, -s, s * x - c * y],
                     [s, -c, c * x + s * y],
                     [0.0, 0.0, -1.0]])


def interpolate_pose(stamps: np.ndarray, poses: np.ndarray, t: float) -> np.ndarray | None:
    """Return the pose (3,) at time t, linear between the stamped poses (m,) / (m,3) (angle wrapped).

    Clamped to the first/last pose outside their span; None if there is none.
    Used to give a scan the robot pose of its own stamp (not of whatever state
    was the latest when it arrived: under load that differed by 0.1-0.3 s).
    """
    stamps = np.asarray(stamps, dtype=float)
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    if stamps.size == 0:
        return None
    k = int(np.searchsorted(stamps, t))
    if k <= 0:
        return poses[0].copy()
    if k >= stamps.size:
        return poses[-1].copy()
    a, b = poses[k - 1], poses[k]
    f = (t - stamps[k - 1]) / max(stamps[k] - stamps[k - 1], 1e-9)
    out = a + f * (b - a)
    out[2] = wrap_angle(a[2] + f * wrap_angle(b[2] - a[2]))
    return out


def pose_from_history(history, stamp: float, fallback: np.ndarray | None, slack: float = 0.5) -> np.ndarray | None:
    """Return the pose at ``stamp`` interpolated in a history of (stamp, pose) pairs, oldest first.

    ``fallback`` when the history is empty or the stamp lies more than ``slack`` [s] outside it (a
    controller looks up where it was when a scan was taken: the leader's and the followers' guard).
    """
    if not history:
        return fallback
    stamps = np.array([t for t, _ in history])
    if not stamps[0] - slack <= stamp <= stamps[-1] + slack:
        return fallback
    return interpolate_pose(stamps, np.array([q for _, q in history]), stamp)
