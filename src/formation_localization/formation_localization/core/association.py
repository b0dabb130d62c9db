"""Data association of all robots' observations with the a-priori map: IC gating + JCBB.

Individual compatibility (IC): observation j of robot i and map feature f of
the same type are compatible when the Mahalanobis distance of the innovation
nu = y_E - h(x̂_R, ŷ_F) with S = H_R P_R H_Rᵀ + G_F P_F G_Fᵀ + P_E is below the
chi-square gate chi2(2, p_ic). Lines must also overlap the map segment's
extent (observation end points moved to B with the current estimate).

Joint compatibility branch and bound (JCBB, Neira & Tardós 2001): depth-first
over the observations that have IC candidates, a hypothesis is extended only
while the stacked innovation of all its pairings, with the full covariance
(correlated through P_R and the map's joint covariance P_M), passes
chi2(2h, p_jc). The "leave unpaired" branch is explored only if it can still
beat the best hypothesis found; ties in the number of pairings are broken by
the lower joint NIS. Unpaired observations (people, boxes, a door missing
from the map) stay unpaired. A map feature may be paired with observations of
different robots but at most once per robot.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.stats import chi2

from formation_control.core.se2 import wrap_angle
from formation_localization.core.features import LINE, FeatureSet, StochasticMap
from formation_localization.core.measurement import (features_in_parent_frame, features_in_robot_frame,
                                                     linearized_measurement, other_line_form_is_closer,
                                                     robot_poses_and_jacobians)

IC_PROBABILITY = 0.99  # individual gate confidence [1]
JC_PROBABILITY = 0.99  # joint gate confidence [1]
EXTENT_MARGIN = 0.3  # slack when comparing a line's extent with the map segment [m]
MIN_OVERLAP_FRACTION = 0.6  # share of an observed segment that must lie on the map segment [1]
# Interpretation-tree nodes before JCBB returns its best so far [1]. 1 500 since session 5: on two
# door_opens replays the pairings (and every NEES) equal those with 5 000, and the p99 search time
# falls from 174-201 ms to 45-49 ms (with 1 000 too the pairings are equal; with 500 one NEES
# fraction moves by 0.012). The long searches branch over which of a follower's two laser views
# of a wall to keep (pair_once_per: robot), ties in the pairing count.
MAX_NODES = 1500
COARSE_GATE = (2.0, 0.6)  # pre-gate before the Mahalanobis test: distance [m] (rho for lines), angle [rad]


@lru_cache(maxsize=256)
def chi2_gate(probability: float, dof: int) -> float:
    """Return the chi-square quantile of ``dof`` degrees of freedom (cached: scipy's ppf costs ~0.15 ms
    a call, and the leader's cycle asks the same few gates every time)."""
    return float(chi2.ppf(probability, dof))


@dataclass
class Observations:
    """All robots' observations of one scan time, stacked: robot (N,) and the features (N)."""

    robot: np.ndarray
    features: FeatureSet

    def __len__(self) -> int:
        return int(self.robot.size)

    def subset(self, index: np.ndarray) -> 'Observations':
        """Return the observations at ``index``."""
        return Observations(self.robot[index], self.features.subset(index))


def stack_observations(per_robot: list[FeatureSet | None]) -> Observations:
    """Return one Observations from a list indexed by robot (None or empty = robot missing)."""
    robots, sets = [], []
    for i, fs in enumerate(per_robot):
        if fs is not None and len(fs):
            robots.append(np.full(len(fs), i, dtype=int))
            sets.append(fs)
    if not sets:
        return Observations(np.zeros(0, dtype=int), FeatureSet.empty())
    return Observations(np.concatenate(robots),
                        FeatureSet(np.concatenate([s.types for s in sets]),
                                   np.concatenate([s.params for s in sets]),
                                   np.concatenate([s.covariances for s in sets]),
                                   np.concatenate([s.endpoints for s in sets]),
                                   np.concatenate([s.ids for s in sets])))


@dataclass
class Candidates:
    """IC-compatible (observation, feature) pairs with their linearisation."""

    obs: np.ndarray  # (C,) observation index
    feat: np.ndarray  # (C,) map feature index
    nu: np.ndarray  # (C, 2) innovation
    s: np.ndarray  # (C, 2, 2) innovation covariance
    d2: np.ndarray  # (C,) Mahalanobis distance squared
    h_r: np.ndarray  # (C, 2, 3m)
    g_f: np.ndarray  # (C, 2, 2)


@dataclass
class AssociationResult:
    """Pairing per observation (-1 = unpaired), joint NIS and its dof, nodes explored."""

    pairing: np.ndarray
    joint_nis: float
    dof: int
    nodes: int
    truncated: bool

    @property
    def matched(self) -> int:
        """Return the number of paired observations."""
        return int(np.count_nonzero(self.pairing >= 0))


def _segment_overlap(obs: Observations, cand_obs: np.ndarray, cand_feat: np.ndarray,
                     stochastic_map: StochasticMap, poses: np.ndarray) -> np.ndarray:
    """Return a mask: line candidates whose observed segment (in B) overlaps the map segment."""
    keep = np.ones(cand_obs.size, dtype=bool)
    fs, mp = obs.features, stochastic_map.features
    ln = fs.types[cand_obs] == LINE
    ep_o = fs.endpoints[cand_obs]
    ep_m = mp.endpoints[cand_feat]
    usable = ln & np.any(ep_o != 0, axis=1) & np.any(ep_m != 0, axis=1)
    if not np.any(usable):
        return keep
    idx = np.nonzero(usable)[0]
    pose = poses[obs.robot[cand_obs[idx]]]
    ones = np.zeros(idx.size, dtype=np.int8)  # POINT transform for end points
    a, _, _ = features_in_parent_frame(pose, ones, ep_o[idx, :2])
    b, _, _ = features_in_parent_frame(pose, ones, ep_o[idx, 2:])
    m0, m1 = ep_m[idx, :2], ep_m[idx, 2:]
    d = m1 - m0
    length = np.linalg.norm(d, axis=1)
    u = d / np.maximum(length, 1e-9)[:, None]
    ta = np.einsum('ki,ki->k', a - m0, u)
    tb = np.einsum('ki,ki->k', b - m0, u)
    lo, hi = np.minimum(ta, tb), np.maximum(ta, tb)
    # Most of the observed segment must lie on the map segment: collinear walls
    # split by doors share (rho, alpha) and differ only in extent.
    inside = np.minimum(hi, length + EXTENT_MARGIN) - np.maximum(lo, -EXTENT_MARGIN)
    keep[idx] = inside >= MIN_OVERLAP_FRACTION * np.maximum(hi - lo, 1e-6)
    return keep


def _coarse_pairs(x_r: np.ndarray, stochastic_map: StochasticMap, obs: Observations
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Return (obs, feature) index pairs of equal type that pass a cheap distance pre-gate in the observing
    robot's frame (where the Mahalanobis test compares them too, h of paper eq. 5).

    Not in B: a line's (rho, alpha) in B moves with the robot's heading error times the lever arm from
    B's origin, so far from it a small heading error fails any fixed gate. Session 21, the 250 m loop's
    soak recording at x ~ 60 m: a follower's estimated heading 0.04 rad off (1 sigma 0.017) moved its
    view of the wall 0.7 m away by 1.57 m in rho_B (past the origin: rho flipped sign), every one of its
    observations lost its pairing, and its estimate drifted 0.9 m off on odometry alone. In the robot's
    frame the heading error turns a line but does not move its distance to the robot.
    """
    mp = stochastic_map.features
    n = len(mp)
    poses, _ = robot_poses_and_jacobians(x_r)
    m = poses.shape[0]
    h, _, _ = features_in_robot_frame(np.repeat(poses, n, axis=0), np.tile(mp.types, m), np.tile(mp.params, (m, 1)))
    pred = h.reshape(m, n, 2)[obs.robot]  # (k, n, 2): each map feature as the observing robot would see it
    ln = obs.features.types == LINE
    same = obs.features.types[:, None] == mp.types[None, :]
    flip = same & ln[:, None] & other_line_form_is_closer(pred[..., 1], obs.features.params[:, None, 1])
    pred[flip] = np.stack([-pred[flip, 0], pred[flip, 1] + np.pi], axis=1)
    diff = obs.features.params[:, None, :] - pred
    diff[ln, :, 1] = wrap_angle(diff[ln, :, 1])
    line_near = (np.abs(diff[..., 0]) < COARSE_GATE[0]) & (np.abs(diff[..., 1]) < COARSE_GATE[1])
    point_near = np.hypot(diff[..., 0], diff[..., 1]) < COARSE_GATE[0]
    near = np.where(ln[:, None], line_near, point_near)
    return np.nonzero(same & near)


def individual_compatibility(x_r: np.ndarray, p_r: np.ndarray, stochastic_map: StochasticMap,
                             obs: Observations, probability: float = IC_PROBABILITY) -> Candidates:
    """Return every IC-compatible (observation, map feature) pair, sorted by observation then distance."""
    mp = stochastic_map.features
    n, k = len(mp), len(obs)
    if n == 0 or k == 0:
        z = np.zeros(0, dtype=int)
        m3 = np.asarray(x_r).size
        return Candidates(z, z, np.zeros((0, 2)), np.zeros((0, 2, 2)), np.zeros(0),
                          np.zeros((0, 2, m3)), np.zeros((0, 2, 2)))
    oi, fi = _coarse_pairs(x_r, stochastic_map, obs)
    nu, h_r, g_f, _ = linearized_measurement(x_r, obs.robot[oi], obs.features.types[oi], mp.params[fi],
                                             obs.features.params[oi])
    pm = stochastic_map.joint_covariance
    p_ff = pm.reshape(n, 2, n, 2)[fi, :, fi, :]
    s = (h_r @ p_r @ np.swapaxes(h_r, 1, 2) + g_f @ p_ff @ np.swapaxes(g_f, 1, 2)
         + obs.features.covariances[oi])
    s = 0.5 * (s + np.swapaxes(s, 1, 2))
    d2 = np.einsum('ki,ki->k', nu, np.linalg.solve(s, nu[..., None])[..., 0])
    keep = d2 < chi2_gate(probability, 2)
    if np.any(keep):
        poses, _ = robot_poses_and_jacobians(x_r)
        keep[keep] = _segment_overlap(obs, oi[keep], fi[keep], stochastic_map, poses)
    idx = np.nonzero(keep)[0]
    order = np.lexsort((d2[idx], oi[idx]))
    idx = idx[order]
    return Candidates(oi[idx], fi[idx], nu[idx], s[idx], d2[idx], h_r[idx], g_f[idx])


class _JointState:
    """Inverse Cholesky factor L⁻¹ (``chol``) of a hypothesis' joint innovation covariance, y = L⁻¹ nu."""

    def __init__(self) -> None:
        self.chol = np.zeros((0, 0))
        self.y = np.zeros(0)
        self.nis = 0.0


def candidate_covariance(cand: Candidates, obs: Observations, p_r: np.ndarray,
                         stochastic_map: StochasticMap) -> np.ndarray:
    """Return Cov(nu_a, nu_b) for all candidate pairs (2C, 2C), through P_R, P_M and shared observations."""
    c = cand.obs.size
    n = len(stochastic_map.features)
    h = cand.h_r.reshape(2 * c, -1)
    g = np.zeros((2 * c, 2 * n))
    rows = 2 * np.arange(c)
    for j in range(2):
        for i in range(2):
            g[rows + j, 2 * cand.feat + i] = cand.g_f[:, j, i]
    used = np.unique(2 * cand.feat[:, None] + np.arange(2)[None, :])
    gu = g[:, used]
    s = h @ p_r @ h.T + gu @ stochastic_map.joint_covariance[np.ix_(used, used)] @ gu.T
    s = s.reshape(c, 2, c, 2)
    ia, ib = np.nonzero(cand.obs[:, None] == cand.obs[None, :])
    s[ia, :, ib, :] += obs.features.covariances[cand.obs[ia]]
    s = s.reshape(2 * c, 2 * c)
    return 0.5 * (s + s.T)


def joint_nis(cand: Candidates, chosen: np.ndarray, s_all: np.ndarray) -> float:
    """Return the joint NIS of the candidates ``chosen`` by direct evaluation."""
    if chosen.size == 0:
        return 0.0
    rows = (2 * chosen[:, None] + np.arange(2)[None, :]).reshape(-1)
    nu = cand.nu[chosen].reshape(-1)
    return float(nu @ np.linalg.solve(s_all[np.ix_(rows, rows)], nu))


def jcbb(cand: Candidates, obs: Observations, p_r: np.ndarray, stochastic_map: StochasticMap,
         probability: float = JC_PROBABILITY, max_nodes: int = MAX_NODES,
         scan: np.ndarray | None = None) -> AssociationResult:
    """Return the largest jointly compatible hypothesis (lowest joint NIS among equals).

    A map feature pairs at most once per scan: ``scan`` (N,) names each observation's scan (one
    robot's laser at one time); default one scan per robot.
    """
    n_obs = len(obs)
    pairing = np.full(n_obs, -1, dtype=int)
    if cand.obs.size == 0:
        return AssociationResult(pairing, 0.0, 0, 0, False)
    s_all = candidate_covariance(cand, obs, p_r, stochastic_map)
    order = np.unique(cand.obs)
    per_obs = [np.nonzero(cand.obs == o)[0] for o in order]
    n_levels = len(order)
    gates = np.array([chi2_gate(probability, 2 * k) for k in range(1, n_levels + 2)])
    scans = obs.robot if scan is None else np.asarray(scan)
    keys = [(int(scans[cand.obs[c]]), int(cand.feat[c])) for c in range(cand.obs.size)]
    # Fast exact path: one candidate per observation, no feature twice for a robot, and the whole
    # hypothesis jointly compatible: it is the unique hypothesis with the maximum pairing count.
    if all(p.size == 1 for p in per_obs) and len(set(keys)) == len(keys):
        chosen = np.arange(cand.obs.size)
        nis = joint_nis(cand, chosen, s_all)
        if nis < gates[n_levels - 1]:
            pairing[cand.obs] = cand.feat
            return AssociationResult(pairing, nis, 2 * chosen.size, 1, False)
    # Greedy seed (nearest candidate first, skip what breaks joint compatibility): a good first
    # bound, so the branch and bound prunes every branch that cannot pair more observations.
    greedy, g_state, g_used = [], _JointState(), set()
    for level in range(n_levels):
        for c in per_obs[level]:
            if keys[c] in g_used:
                continue
            new = _extend(cand, greedy, int(c), g_state, s_all)
            if new.nis < gates[len(greedy)]:
                greedy.append(int(c))
                g_state = new
                g_used.add(keys[c])
                break
    best = {'pairs': len(greedy), 'nis': g_state.nis, 'hyp': list(greedy)}
    nodes = [0]
    # Keys (scan, feature) the levels from each one on could still pair: every pairing takes a distinct
    # key and a distinct level, so min(levels left, keys left unused) bounds the pairings still to come.
    # Two lasers of one robot seeing the same wall offer one key twice: the bound counts it once.
    suffix_keys = [frozenset()] * (n_levels + 1)
    for level in range(n_levels - 1, -1, -1):
        suffix_keys[level] = suffix_keys[level + 1] | {keys[c] for c in per_obs[level]}

    def can_add(level: int, used: set) -> int:
        return min(n_levels - level, len(suffix_keys[level] - used))

    def recurse(level: int, hyp: list[int], state: _JointState, used: set) -> None:
        # Bound: a branch that cannot beat the best pairing count is done; one that can at best tie
        # it needs a lower joint NIS, and NIS never falls as pairings are added (each adds |y_c|^2).
        reach = len(hyp) + can_add(level, used)
        if reach < best['pairs'] or (reach == best['pairs'] and state.nis >= best['nis']):
            return
        nodes[0] += 1
        if nodes[0] > max_nodes:
            return
        if level == n_levels:
            if len(hyp) > best['pairs'] or (len(hyp) == best['pairs'] and state.nis < best['nis']):
                best.update(pairs=len(hyp), nis=state.nis, hyp=list(hyp))
            return
        for c in per_obs[level]:
            if keys[c] in used:
                continue
            new = _extend(cand, hyp, int(c), state, s_all)
            if new.nis < gates[len(hyp)]:
                used.add(keys[c])
                hyp.append(int(c))
                recurse(level + 1, hyp, new, used)
                hyp.pop()
                used.discard(keys[c])
        if len(hyp) + can_add(level + 1, used) > best['pairs']:  # leave it unpaired (JCBB's star branch)
            recurse(level + 1, hyp, state, used)

    recurse(0, [], _JointState(), set())
    chosen = np.asarray(best['hyp'], dtype=int)
    if chosen.size:
        pairing[cand.obs[chosen]] = cand.feat[chosen]
    nis = 0.0 if chosen.size == 0 else float(best['nis'])
    return AssociationResult(pairing, nis, 2 * int(chosen.size), nodes[0], nodes[0] > max_nodes)


def _chol2(m: np.ndarray) -> np.ndarray | None:
    """Return the lower Cholesky factor of a 2x2 matrix, None if not positive definite."""
    a = m[0, 0]
    if not a > 0:
        return None
    l00 = np.sqrt(a)
    l10 = m[1, 0] / l00
    d = m[1, 1] - l10 * l10
    if not d > 0:
        return None
    return np.array([[l00, 0.0], [l10, np.sqrt(d)]])


def _extend(cand: Candidates, hyp: list[int], c: int, state: _JointState, s_all: np.ndarray) -> _JointState:
    """Return the joint state of hyp + [c] by extending the inverse Cholesky factor L⁻¹ (stable)."""
    rc = slice(2 * c, 2 * c + 2)
    new = _JointState()
    new.nis = np.inf
    d = 2 * len(hyp)
    if d:
        rows = (2 * np.asarray(hyp)[:, None] + np.arange(2)[None, :]).reshape(-1)
        l = state.chol @ s_all[rows, rc]  # L⁻¹ b, (d, 2)
        lc = _chol2(s_all[rc, rc] - l.T @ l)
    else:
        l = np.zeros((0, 2))
        lc = _chol2(s_all[rc, rc])
    if lc is None:
        return new
    lc_inv = np.array([[1.0 / lc[0, 0], 0.0], [-lc[1, 0] / (lc[0, 0] * lc[1, 1]), 1.0 / lc[1, 1]]])
    yc = lc_inv @ (cand.nu[c] - l.T @ state.y)
    new.nis = state.nis + float(yc @ yc)
    inv = np.zeros((d + 2, d + 2))
    inv[:d, :d] = state.chol
    inv[d:, :d] = -lc_inv @ l.T @ state.chol
    inv[d:, d:] = lc_inv
    new.chol = inv
    new.y = np.concatenate([state.y, yc])
    return new


def associate(x_r: np.ndarray, p_r: np.ndarray, stochastic_map: StochasticMap, obs: Observations,
              ic_probability: float = IC_PROBABILITY, jc_probability: float = JC_PROBABILITY,
              max_nodes: int = MAX_NODES, scan: np.ndarray | None = None) -> AssociationResult:
    """Return the JCBB pairing of all robots' observations with the map (``scan``: see ``jcbb``)."""
    cand = individual_compatibility(x_r, p_r, stochastic_map, obs, ic_probability)
    return jcbb(cand, obs, p_r, stochastic_map, jc_probability, max_nodes, scan)
