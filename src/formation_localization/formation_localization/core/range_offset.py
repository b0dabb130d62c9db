"""Sensitivity of a scan's features to the range offset common to all its beams (the SICK's systematic error).

The observer (core.extraction) adds σ_b² g gᵀ to each feature's own 2x2 covariance, g =
d[ρ, α]/d b (or d[x, y]/d b for a corner), but the message carries no cross-covariance, so
features of one scan look independent although the offset b moves all of them together
(replay of a door_opens recording: whitened ρ errors of two SICK lines of one scan have a
mean product of 0.96, i.e. correlation ≈ 1). The leader rebuilds g from each feature's
geometry and adds σ_b² g_j g_lᵀ between features j, l of the same scan (``offset_columns``).

Line (laser at the base_link origin, beams at uniform bearing steps between the segment's
end points): a point at bearing φ moves by b (u·n) = b cos(φ - α) across the line; the
total-least-squares fit of ``fit_lines`` responds with g = Σ_i [b_i, a_i] (u_i·n),
a_i = -(s_i - s̄)/S_ss, b_i = 1/N + s̄ a_i, s_i = ρ tan(φ_i - α) along the line.
Corner (intersection of two lines of the same message, found geometrically): first order
through the 2x2 solve of ``extraction.line_intersections``: g = J₁ g₁ + J₂ g₂.
"""
from __future__ import annotations

import math

import numpy as np

from formation_localization.core.features import LINE, POINT, FeatureSet

BEARING_STEP = math.radians(0.5)  # beam spacing used to sample a segment (SICK LMS-200) [rad]
CORNER_LINE_TOLERANCE = 1e-6  # a corner lies on its two lines to rounding [m]


def line_offset_gain(params: np.ndarray, endpoints: np.ndarray, step: float = BEARING_STEP) -> np.ndarray:
    """Return g (k, 2) = d[ρ, α]/d(common range offset) of k lines seen from the origin."""
    params = np.asarray(params, dtype=float).reshape(-1, 2)
    endpoints = np.asarray(endpoints, dtype=float).reshape(-1, 4)
    out = np.zeros((params.shape[0], 2))
    for j, ((rho, alpha), ends) in enumerate(zip(params, endpoints)):
        rel = np.arctan2(np.sin(np.arctan2(ends[[1, 3]], ends[[0, 2]]) - alpha),
                         np.cos(np.arctan2(ends[[1, 3]], ends[[0, 2]]) - alpha))  # bearings - α
        lo, hi = float(rel.min()), float(rel.max())
        n = max(int(round((hi - lo) / step)) + 1, 2)
        phi = np.linspace(lo, hi, n)
        phi = np.clip(phi, -1.55, 1.55)  # beams almost along the line carry no offset information
        s = rho * np.tan(phi)
        ds = s - s.mean()
        s_ss = float(ds @ ds)
        incidence = np.cos(phi)
        if s_ss <= 1e-12:
            out[j] = [incidence.mean(), 0.0]
            continue
        a = -ds / s_ss
        b = 1.0 / n + s.mean() * a
        out[j] = [float(b @ incidence), float(a @ incidence)]
    return out


def corner_offset_gain(point: np.ndarray, line_a: np.ndarray, line_b: np.ndarray,
                       gain_a: np.ndarray, gain_b: np.ndarray) -> np.ndarray:
    """Return g (2,) = d[x, y]/d b of the intersection ``point`` of lines a and b with gains g_a, g_b."""
    aa, ab = float(line_a[1]), float(line_b[1])
    c1, s1, c2, s2 = math.cos(aa), math.sin(aa), math.cos(ab), math.sin(ab)
    det = c1 * s2 - s1 * c2
    inv = np.array([[s2, -s1], [-c2, c1]]) / det
    along1 = -s1 * point[0] + c1 * point[1]
    along2 = -s2 * point[0] + c2 * point[1]
    return inv @ np.array([gain_a[0] - along1 * gain_a[1], gain_b[0] - along2 * gain_b[1]])


def offset_gains(features: FeatureSet, step: float = BEARING_STEP) -> np.ndarray:
    """Return g (n, 2) for every feature of one scan; a corner without two lines through it gets its radial unit vector."""
    n = len(features)
    g = np.zeros((n, 2))
    lines = np.flatnonzero(features.types == LINE)
    if lines.size:
        g[lines] = line_offset_gain(features.params[lines], features.endpoints[lines], step)
    for j in np.flatnonzero(features.types == POINT):
        p = features.params[j]
        if lines.size:
            rho, alpha = features.params[lines, 0], features.params[lines, 1]
            on = lines[np.abs(p[0] * np.cos(alpha) + p[1] * np.sin(alpha) - rho) < CORNER_LINE_TOLERANCE]
        else:
            on = lines
        if on.size >= 2:
            g[j] = corner_offset_gain(p, features.params[on[0]], features.params[on[1]], g[on[0]], g[on[1]])
        else:
            r = float(np.hypot(*p))
            g[j] = p / r if r > 0 else 0.0
    return g


def fit_to_covariances(columns: np.ndarray, covariances: np.ndarray) -> np.ndarray:
    """Return columns c_j scaled down where needed so that every Σ_j - c_j c_jᵀ stays positive semi-definite.

    c_j = σ_b g_j is an approximation of what the observer put into Σ_j; t_j² ≤ 1/(c_jᵀ Σ_j⁻¹ c_j)
    keeps the rebuilt joint covariance (Σ_j - c_j c_jᵀ on the diagonal, plus C Cᵀ) valid.
    """
    c = np.asarray(columns, dtype=float).reshape(-1, 2)
    if c.size == 0:
        return c
    q = np.einsum('ki,ki->k', c, np.linalg.solve(covariances, c[:, :, None])[:, :, 0])
    scale = np.where(q > 0.999, np.sqrt(0.999 / np.maximum(q, 1e-300)), 1.0)
    return c * scale[:, None]
