"""Directions at which the filters evaluate a map line's position Jacobian (beyond the paper).

Paper eq. 5 linearises the measurement at the map estimate: a line observation's ρ depends on
the robot position through the map normal n(α̂_F). Two walls that are parallel in the world get
map angles α̂ that differ by their mapping error (a few tenths of a degree), and the linearised
model then reads the robot's position *along* the walls from the wedge between them: an
information the observations do not hold (their angle difference is the true one, zero), and
that the first-order model cannot discount, because it is the product of the along-wall error and
the map-angle error (second order). A corridor, where along-wall position is unobservable, then
becomes over-confident along the corridor (README, "Parallel walls").

An EKF may evaluate its Jacobians at any point consistent with its estimate (as observability-
constrained EKFs do to keep an unobservable direction unobservable). Here the lines whose map
angles are statistically indistinguishable from parallel (every pair of a group within
``k_sigma`` standard deviations of their angle difference, from the map's joint covariance;
complete-linkage grouping, so no chain of small steps joins two distinguishable walls) share
one direction: their circular mean (mod π). Only the position Jacobian uses it; the innovation
and the map Jacobian G_F keep α̂_F, so the map noise model is unchanged.

The test is run on every pair of the map's lines at once, so a fixed 3σ splits truly parallel
walls often in a large map: the shipped 250 m loop (71 lines) into 4 groups of the 2 directions,
and 35 of 60 of its map draws (the largest pairwise z within a truly parallel set: median 3.21,
max 4.47). A split group reads along-wall position from the wedge again (door_opens map draw 78:
51 % of the steps under the NEES bound split, 91 % merged). ``false_split`` sets the threshold
family-wise instead: Bonferroni over the P = n(n-1)/2 line pairs, k = Φ⁻¹(1 - false_split / 2P),
never below k_sigma. The costs are lopsided (a split makes the filter over-confident; merging two
walls 4-5σ apart only leaves out their real wedge), so md_ekf.yaml asks for 0.001: 4.43σ for
door_opens' 15 lines, 5.07σ for the loop's 71.
"""
from __future__ import annotations

import numpy as np
from scipy.cluster.hierarchy import fcluster, linkage
from scipy.spatial.distance import squareform
from scipy.stats import norm

from formation_control.core.se2 import wrap_angle
from formation_localization.core.features import LINE


def family_sigma(lines: int, false_split: float) -> float:
    """Return the pairwise threshold [σ] at which ``lines`` truly parallel lines are split with
    probability at most ``false_split`` (Bonferroni over their n(n-1)/2 pairs, two-sided); 0 if
    false_split is 0 or there is no pair."""
    if not 0.0 <= false_split < 1.0:
        raise ValueError(f'false_split must be in [0, 1), got {false_split}')
    pairs = lines * (lines - 1) // 2
    if false_split == 0.0 or pairs < 1:
        return 0.0
    return float(norm.isf(false_split / (2.0 * pairs)))


def parallel_line_groups(types: np.ndarray, params: np.ndarray, joint_covariance: np.ndarray,
                         k_sigma: float, false_split: float = 0.0) -> np.ndarray:
    """Return a group label per feature (n,): lines of one label are pairwise parallel within k; -1 for points.

    The test of lines i, j: |wrap_π(α_i - α_j)| ≤ k σ_ij, σ_ij² = P_αiαi + P_αjαj - 2 P_αiαj, with
    k = max(k_sigma, family_sigma(lines, false_split)).
    """
    types = np.asarray(types).reshape(-1)
    labels = np.full(types.size, -1, dtype=int)
    lines = np.nonzero(types == LINE)[0]
    if lines.size == 0:
        return labels
    if lines.size == 1:
        labels[lines] = 0
        return labels
    alpha = np.asarray(params, dtype=float)[lines, 1]
    cov = np.asarray(joint_covariance, dtype=float)[np.ix_(2 * lines + 1, 2 * lines + 1)]
    var = np.diag(cov)[:, None] + np.diag(cov)[None, :] - 2.0 * cov
    diff = 0.5 * wrap_angle(2.0 * (alpha[:, None] - alpha[None, :]))  # lines are parallel mod π
    z = np.abs(diff) / np.sqrt(np.maximum(var, 1e-18))
    z = 0.5 * (z + z.T)
    np.fill_diagonal(z, 0.0)
    tree = linkage(squareform(z, checks=False), method='complete')
    k = max(float(k_sigma), family_sigma(int(lines.size), false_split))
    labels[lines] = fcluster(tree, t=k, criterion='distance') - 1
    return labels


def jacobian_line_angles(types: np.ndarray, params: np.ndarray, joint_covariance: np.ndarray,
                         k_sigma: float, false_split: float = 0.0) -> np.ndarray:
    """Return per feature (n,) the angle for the position Jacobian: a line's group mean (mod π,
    nearest to its own α̂), its own α̂ when alone; points keep params[:, 1] (unused)."""
    params = np.asarray(params, dtype=float)
    out = params[:, 1].copy()
    labels = parallel_line_groups(types, params, joint_covariance, k_sigma, false_split)
    for label in np.unique(labels[labels >= 0]):
        members = np.nonzero(labels == label)[0]
        mean = 0.5 * np.angle(np.mean(np.exp(2j * out[members])))
        out[members] = wrap_angle(mean + np.pi * np.round((out[members] - mean) / np.pi))
    return out
