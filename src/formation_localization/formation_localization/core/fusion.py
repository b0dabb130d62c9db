"""fuseFeatures (paper Algorithm 1): all robots' observations in one local view in the leader's frame.

Every observation of robot j (in robot j's frame) is moved into the leader's
frame robot0/base_link with the estimated relative pose x_j (a block of the
leader-centric state x_R), and the joint covariance of all moved features is
Σ = A P_R Aᵀ + B blkdiag(P_E) Bᵀ (A, B the Jacobians wrt x_R and the
observations), so features seen through the same relative pose are correlated.

Repeated sightings are merged, not duplicated: observations paired with the
same map feature form one group, and unpaired observations of the same type
from different robots are grouped when their difference passes a chi-square
gate (mutually compatible) and, for lines, their segments overlap or nearly touch
(collinear wall pieces either side of a door stay apart). A group's fused feature is the generalised
least-squares estimate with the group's full joint covariance,
x̂ = (Mᵀ Σ_g⁻¹ M)⁻¹ Mᵀ Σ_g⁻¹ z (M stacked identities), i.e. accounting for the
correlation through the shared poses; the fused joint covariance is W Σ Wᵀ.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from formation_control.core.se2 import wrap_angle
from formation_localization.core.association import Observations, chi2_gate
from formation_localization.core.features import LINE, FeatureSet
from formation_localization.core.measurement import features_in_parent_frame

FUSION_PROBABILITY = 0.99  # gate for merging unpaired sightings [1]
MERGE_GAP = 0.3  # unpaired collinear segments further apart than this stay separate [m]


@dataclass
class FusedView:
    """Fused features in the leader frame, their joint covariance (2F, 2F), member observations per feature."""

    features: FeatureSet
    joint_covariance: np.ndarray
    members: list[np.ndarray]


def observations_in_leader_frame(x_r: np.ndarray, p_r: np.ndarray, obs: Observations
                                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return params (N,2), joint covariance (2N,2N) and end points (N,4) of all observations in robot0's frame."""
    x_r = np.asarray(x_r, dtype=float)
    m = x_r.size // 3
    n = len(obs)
    rel = x_r.reshape(m, 3).copy()
    rel[0] = 0.0  # the leader's own frame
    poses = rel[obs.robot]
    fs = obs.features
    g, gp, gy = features_in_parent_frame(poses, fs.types, fs.params)
    a = np.zeros((n, 2, m, 3))
    follower = obs.robot > 0
    a[np.nonzero(follower)[0], :, obs.robot[follower], :] = gp[follower]
    a = a.reshape(2 * n, 3 * m)
    sigma = a @ p_r @ a.T
    blocks = gy @ fs.covariances @ np.swapaxes(gy, 1, 2)
    sigma = sigma.reshape(n, 2, n, 2)
    sigma[np.arange(n), :, np.arange(n), :] += blocks
    sigma = sigma.reshape(2 * n, 2 * n)
    zeros = np.zeros(n, dtype=np.int8)
    e0, _, _ = features_in_parent_frame(poses, zeros, fs.endpoints[:, :2])
    e1, _, _ = features_in_parent_frame(poses, zeros, fs.endpoints[:, 2:])
    endpoints = np.where((fs.types == LINE)[:, None], np.hstack([e0, e1]), 0.0)
    return g, 0.5 * (sigma + sigma.T), endpoints


def segments_touch(ep_a: np.ndarray, ep_b: np.ndarray, z_a: np.ndarray, margin: float = MERGE_GAP) -> np.ndarray:
    """Return (P,) True where two collinear segments (end points (P, 4) in one frame, the first's line
    parameters z_a (P, 2)) overlap or nearly touch; True where either has no extent information."""
    ep_a, ep_b = np.asarray(ep_a, float).reshape(-1, 4), np.asarray(ep_b, float).reshape(-1, 4)
    direction = np.stack([-np.sin(z_a[:, 1]), np.cos(z_a[:, 1])], axis=1)
    ta = np.einsum('pkj,pj->pk', ep_a.reshape(-1, 2, 2), direction)
    tb = np.einsum('pkj,pj->pk', ep_b.reshape(-1, 2, 2), direction)
    overlap = np.minimum(ta.max(1), tb.max(1)) - np.maximum(ta.min(1), tb.min(1))
    no_extent = ~(np.any(ep_a != 0, axis=1) & np.any(ep_b != 0, axis=1))
    return no_extent | (overlap >= -margin)


def _groups(obs: Observations, pairing: np.ndarray, z: np.ndarray, sigma: np.ndarray,
            probability: float, endpoints: np.ndarray) -> list[np.ndarray]:
    """Return observation index groups: same map pairing, or mutually compatible unpaired sightings."""
    n = len(obs)
    parent = np.arange(n)

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for f in np.unique(pairing[pairing >= 0]):
        idx = np.nonzero(pairing == f)[0]
        for i in idx[1:]:
            parent[find(int(i))] = find(int(idx[0]))
    # Unpaired sightings of one type by different robots, every pair at once: merged if their
    # difference passes the gate and, for lines, the segments overlap or nearly touch (collinear
    # but separate pieces, e.g. a wall either side of a door, stay apart).
    free = np.nonzero(pairing < 0)[0]
    types = obs.features.types
    ia, ib = np.triu_indices(free.size, k=1)
    a, b = free[ia], free[ib]
    sel = (types[a] == types[b]) & (obs.robot[a] != obs.robot[b])
    a, b = a[sel], b[sel]
    if a.size:
        s4 = sigma.reshape(n, 2, n, 2)
        d = z[a] - z[b]
        line = types[a] == LINE
        d[line, 1] = wrap_angle(d[line, 1])
        c = s4[a, :, a, :] + s4[b, :, b, :] - s4[a, :, b, :] - s4[b, :, a, :]
        d2 = np.einsum('pi,pi->p', d, np.linalg.solve(c, d[..., None])[..., 0])
        touch = np.ones(a.size, dtype=bool)
        if np.any(line):
            touch[line] = segments_touch(endpoints[a[line]], endpoints[b[line]], z[a[line]])
        merge = touch & (d2 < chi2_gate(probability, 2))
        for i, j in zip(a[merge], b[merge]):
            parent[find(int(j))] = find(int(i))
    roots = np.array([find(i) for i in range(n)])
    return [np.nonzero(roots == r)[0] for r in np.unique(roots)]


def fuse_features(x_r: np.ndarray, p_r: np.ndarray, obs: Observations, pairing: np.ndarray | None = None,
                  map_ids: np.ndarray | None = None, probability: float = FUSION_PROBABILITY) -> FusedView:
    """Return the leader's fused local view of all observations (paper Algorithm 1, fuseFeatures)."""
    n = len(obs)
    if n == 0:
        return FusedView(FeatureSet.empty(), np.zeros((0, 0)), [])
    pairing = np.full(n, -1, dtype=int) if pairing is None else np.asarray(pairing, dtype=int)
    z, sigma, endpoints = observations_in_leader_frame(x_r, p_r, obs)
    groups = _groups(obs, pairing, z, sigma, probability, endpoints)
    nf = len(groups)
    w = np.zeros((2 * nf, 2 * n))
    params = np.zeros((nf, 2))
    types = np.zeros(nf, dtype=np.int8)
    ids = np.full(nf, -1, dtype=np.int32)
    ep_out = np.zeros((nf, 4))
    for g, idx in enumerate(groups):
        rows = (2 * idx[:, None] + np.arange(2)[None, :]).reshape(-1)
        zg = z[idx].copy()
        is_line = obs.features.types[idx[0]] == LINE
        if is_line:  # average angles on the branch of the first sighting
            zg[:, 1] = zg[0, 1] + wrap_angle(zg[:, 1] - zg[0, 1])
        s_inv = np.linalg.inv(sigma[np.ix_(rows, rows)])
        mm = np.tile(np.eye(2), (idx.size, 1))
        info = mm.T @ s_inv @ mm
        wg = np.linalg.solve(info, mm.T @ s_inv)
        w[2 * g:2 * g + 2, rows] = wg
        est = wg @ zg.reshape(-1)
        types[g] = obs.features.types[idx[0]]
        if is_line:
            est[1] = wrap_angle(est[1])
            direction = np.array([-np.sin(est[1]), np.cos(est[1])])
            foot = est[0] * np.array([np.cos(est[1]), np.sin(est[1])])
            pts = endpoints[idx].reshape(-1, 2)
            t = (pts - foot) @ direction
            ep_out[g] = np.concatenate([foot + t.min() * direction, foot + t.max() * direction])
        params[g] = est
        paired = pairing[idx]
        if paired[0] >= 0:
            ids[g] = paired[0] if map_ids is None else map_ids[paired[0]]
    cov = w @ sigma @ w.T
    cov = 0.5 * (cov + cov.T)
    blocks = cov.reshape(nf, 2, nf, 2)[np.arange(nf), :, np.arange(nf), :]
    return FusedView(FeatureSet(types, params, blocks, ep_out, ids), cov, groups)
