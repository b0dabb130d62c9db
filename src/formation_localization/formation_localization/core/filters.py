"""Formation filters sharing prediction and linearisation: ``ekf``, ``md_ekf``, ``schmidt``.

State x_R (paper eq. 1): leader pose in B, followers relative to the leader.
Prediction (paper eq. 2) uses formation_control's leader-centric kinematics
(``formation_control.core.formation_model``) driven by the robots' odometry
increments: the spring-damper controllers (formation_control.core.spring_damper)
produce the motions that odometry measures, so the filter propagates the
formation with the measured increments and their covariance (Q = G Q_u Gᵀ).

Updates (only the update differs between filters):
- ``ekf``: paper eq. 5 with the map noise treated as white: R = G_F P_F G_Fᵀ +
  H_E P_E H_Eᵀ, P_F the joint covariance of the features paired now. Over-
  confident when consecutive steps see the same (or correlated) features.
- ``md_ekf``: measurement differencing, paper eqs. 6-14, in the generic
  Bryson-Johansen form (x_k = F x_{k-1} + v, Q; z_k = H x_k + n_k, n_k = Ψ n_{k-1}
  + ζ): Γ = Λ H_{R,k-1} F⁻¹, H* = H_R - Γ, w = Γ v + G_F n_k, P_w = Γ Q Γᵀ +
  G_F P_n G_Fᵀ, C = Q Γᵀ, S = H* P H*ᵀ + P_w + H_E P_E H_Eᵀ + H* C + Cᵀ H*ᵀ,
  K = (P H*ᵀ + C) S⁻¹. The innovation of the differenced measurement is
  r = ν_k - Λ ν_{k-1}, ν_{k-1} the residual of the previous step's pairings
  re-evaluated at the previous posterior (the linearisation point of z_{k-1}).
  The current observations y_E (augmented state, paper eq. 3, P = blkdiag(P_R,
  P_E)) enter through H_E P_E H_Eᵀ: with a block-diagonal P this is identical to
  carrying y_E in the state (tested). The paper's w keeps only Γ v and G_F n_k,
  although r_k also holds -Λ ε_{k-1}, the previous observations' white noise; the
  ``md_variant`` (``md_update``) decides: 'consider' (default since session 9)
  adds its covariance and its cross-covariance with the state, 'previous_noise'
  its covariance only, 'augmented' also its posterior mean (exact in the linear
  case without map_cross), 'paper' leaves it out (over-confident once the map
  noise differences out: the live door_opens replay, README).
  With ``track_map_cross`` (beyond the paper, md_update's map_cross) the state's
  cross-covariance with the whole map, P_RM, is kept as in schmidt; the first
  update is then the consider update.
  Observations of one scan may share a common error (``Pairings.offset/group``:
  the SICK's range offset): their cross-covariances enter H_E P_E H_Eᵀ.
  Steps the paper leaves open:
  * first step, or no pairings at the previous update: plain update (as ekf).
  * the paired set changes: eq. 7 is evaluated with the full sets, F_C =
    P_{F_k F_{k-1}} P_{F_{k-1}}⁻¹, so a feature paired at both steps is
    differenced (its F_C row is ≈ a unit block, P_n ≈ 0), a feature paired at k
    only enters through its part not predictable from the k-1 features (its
    row of P_n, eq. 8: new information), and a feature paired at k-1 only acts
    as a regressor in F_C (its k-1 residual is part of Λ z_{k-1}).
  * several observations of one feature (several robots): G_{F,k-1} then has
    more rows than columns and the paper's right inverse Gᵀ(GGᵀ)⁻¹ in eq. 13
    does not exist; we use the Moore-Penrose pseudo-inverse, identical to the
    paper's expression whenever G_{F,k-1} has full row rank.
    With ``difference_within_robot`` (the node's default since session 16) Λ keeps
    only the entries between one robot's observations at k and k-1: a feature is
    differenced against the same robot's previous sighting, and the map noise
    left over enters in full (``residual_map_noise_covariance``).
  * a robot whose observations are missing at k: its rows are simply absent
    from z_k; its k-1 rows still enter Λ z_{k-1}; nothing else changes.
  * several predictions between two updates: F and Q are accumulated
    (F ← F_j F, Q ← F_j Q F_jᵀ + Q_j) so eqs. 11-14 see the whole interval.
- ``schmidt``: Schmidt-Kalman consider filter: the whole map is a consider
  state; P_RM (3m x 2n) is propagated (F P_RM) and updated, the map estimate
  and P_M are never updated (K_M = 0).

Every covariance update is the Joseph form of the (possibly correlated) error
equation e⁺ = (I - K H) e - K w, evaluated as A J Aᵀ so P stays symmetric
PSD; then P is checked (finite, Cholesky). A failure returns an UpdateResult
with ok False and the reason, and the state is left unchanged.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from formation_control.core import formation_model as fm
from formation_control.core.se2 import wrap_angle
from formation_localization.core.association import chi2_gate
from formation_localization.core.features import StochasticMap
from formation_localization.core.measurement import linearized_measurement
from formation_localization.core.parallel_lines import jacobian_line_angles

FILTERS = ('ekf', 'md_ekf', 'schmidt', 'joint')
MD_VARIANTS = ('augmented', 'consider', 'paper', 'previous_noise', 'regularised')
DEFAULT_MD_VARIANT = 'consider'


# ----------------------------------------------------------------- paper equations

def augmented_state(x_r: np.ndarray, p_r: np.ndarray, y_e: np.ndarray, p_e: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Return x = [x_R; y_E] and P = blkdiag(P_R, P_E) (paper eq. 3). Shapes (3m+d,), (3m+d, 3m+d)."""
    d = y_e.size
    n = x_r.size
    p = np.zeros((n + d, n + d))
    p[:n, :n] = p_r
    p[n:, n:] = p_e
    return np.concatenate([x_r, y_e.reshape(-1)]), p


def colored_noise_transition(p_m_kk1: np.ndarray, p_m_k1: np.ndarray) -> np.ndarray:
    """Return F_C = P_{F_k F_{k-1}} P_{F_{k-1}}⁻¹ (paper eq. 7). Inputs (a, b), (b, b); output (a, b)."""
    return np.linalg.solve(p_m_k1, p_m_kk1.T).T


def colored_noise_covariance(p_m_k: np.ndarray, p_m_kk1: np.ndarray, p_m_k1: np.ndarray) -> np.ndarray:
    """Return P_n = P_{F_k} - P_{F_k F_{k-1}} P_{F_{k-1}}⁻¹ P_{F_{k-1} F_k} (paper eq. 8), (a, a)."""
    p_n = p_m_k - p_m_kk1 @ np.linalg.solve(p_m_k1, p_m_kk1.T)
    return 0.5 * (p_n + p_n.T)


def differencing_matrix(g_k: np.ndarray, f_c: np.ndarray, g_k1: np.ndarray) -> np.ndarray:
    """Return Λ_k = G_{F_k} F_C G_{F_{k-1}}⁺ (paper eq. 13, pseudo-inverse), (d_k, d_{k-1}).

    G_{F_{k-1}} has full column rank (every paired feature has an invertible 2x2 block), so
    G⁺ = (GᵀG)⁻¹Gᵀ, computed by a solve; the SVD pseudo-inverse is the fallback.
    """
    x = g_k @ f_c
    try:
        y = np.linalg.solve(g_k1.T @ g_k1, x.T)
    except np.linalg.LinAlgError:
        return x @ np.linalg.pinv(g_k1)
    return (g_k1 @ y).T


def differenced_measurement(z_k: np.ndarray, z_k1: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """Return r_k = z_k - Λ_k z_{k-1} (paper eq. 9), (d_k,)."""
    return z_k - lam @ z_k1


def differenced_jacobian(h_r_k: np.ndarray, h_r_k1: np.ndarray, f_k1: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """Return the x_R block of H*_k = H_{R_k} - Λ_k H_{R_{k-1}} F_{k-1}⁻¹ (paper eq. 11), (d_k, 3m)."""
    return h_r_k - lam @ np.linalg.solve(f_k1.T, h_r_k1.T).T


def differenced_noise_covariance(lam: np.ndarray, h_r_k1: np.ndarray, f_k1: np.ndarray, q_k1: np.ndarray,
                                 g_k: np.ndarray, p_n: np.ndarray) -> np.ndarray:
    """Return P_w for w = Λ H_{R,k-1} F⁻¹ v + G_F n_k (paper eq. 12), (d_k, d_k)."""
    gam = lam @ np.linalg.solve(f_k1.T, h_r_k1.T).T
    p_w = gam @ q_k1 @ gam.T + g_k @ p_n @ g_k.T
    return 0.5 * (p_w + p_w.T)


def within_robot_mask(robots_k: np.ndarray, robots_k1: np.ndarray) -> np.ndarray:
    """Return the (d_k, d_{k-1}) 0/1 mask of Λ's entries that link an observation at k to one of the same
    robot at k-1 (two rows per pairing; beyond the paper, ``md_update``'s ``within_robot``)."""
    rk, rk1 = np.repeat(np.asarray(robots_k), 2), np.repeat(np.asarray(robots_k1), 2)
    return (rk[:, None] == rk1[None, :]).astype(float)


def residual_map_noise_covariance(lam: np.ndarray, g_k: np.ndarray, g_k1: np.ndarray, p_m_k: np.ndarray,
                                  p_m_kk1: np.ndarray, p_m_k1: np.ndarray) -> np.ndarray:
    """Return Cov(B m) of the map noise left in r_k (eq. 9), B m = G_{F_k} n_k - Λ G_{F_{k-1}} n_{k-1}, for any Λ.

    With the paper's Λ (eq. 13: Λ G_{F_{k-1}} = G_{F_k} F_C) it equals G_{F_k} P_n G_{F_k}ᵀ (eq. 8, the
    map part of eq. 12); a masked Λ leaves more of the map noise, all of it accounted for here.
    """
    a = lam @ g_k1
    cov = (g_k @ p_m_k @ g_k.T - g_k @ p_m_kk1 @ a.T - a @ p_m_kk1.T @ g_k.T + a @ p_m_k1 @ a.T)
    return 0.5 * (cov + cov.T)


def correlation_term(q_k1: np.ndarray, lam: np.ndarray, h_r_k1: np.ndarray, f_k1: np.ndarray) -> np.ndarray:
    """Return C_k = E[v_{k-1} w_kᵀ] = Q (Λ H_{R,k-1} F⁻¹)ᵀ (paper, after eq. 14), (3m, d_k)."""
    gam = lam @ np.linalg.solve(f_k1.T, h_r_k1.T).T
    return q_k1 @ gam.T


def md_gain(p: np.ndarray, h_star: np.ndarray, p_w: np.ndarray, c: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray]:
    """Return (K, S): K = (P H*ᵀ + C) S⁻¹, S = H* P H*ᵀ + P_w + H* C + Cᵀ H*ᵀ (paper eq. 14)."""
    s = h_star @ p @ h_star.T + p_w + h_star @ c + c.T @ h_star.T
    s = 0.5 * (s + s.T)
    k = np.linalg.solve(s, (p @ h_star.T + c).T).T
    return k, s


def joseph_update(p: np.ndarray, h: np.ndarray, r: np.ndarray, k: np.ndarray,
                  c: np.ndarray | None = None) -> np.ndarray:
    """Return Cov((I - K H) e - K w) for Cov(e) = P, Cov(w) = R, Cov(e, w) = C (Joseph form, any K)."""
    n, d = p.shape[0], r.shape[0]
    a = np.hstack([np.eye(n) - k @ h, -k])
    joint = np.zeros((n + d, n + d))
    joint[:n, :n], joint[n:, n:] = p, r
    if c is not None:
        joint[:n, n:], joint[n:, :n] = c, c.T
    out = a @ joint @ a.T
    return 0.5 * (out + out.T)


def plain_update(p: np.ndarray, nu: np.ndarray, h_r: np.ndarray, g_f: np.ndarray, p_f: np.ndarray,
                 r_e: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, 'ObservationNoisePosterior']:
    """Return (dx, P⁺, NIS, posterior of ε) of the EKF update with white map noise (paper eq. 5).

    R = G_F P_F G_Fᵀ + H_E P_E H_Eᵀ.
    """
    r = g_f @ p_f @ g_f.T + r_e
    s = h_r @ p @ h_r.T + r
    s = 0.5 * (s + s.T)
    k = np.linalg.solve(s, (p @ h_r.T).T).T
    nis = float(nu @ np.linalg.solve(s, nu))
    return k @ nu, joseph_update(p, h_r, r, k), nis, observation_noise_posterior(k, s, nu, r_e)


def md_update(p: np.ndarray, nu_k: np.ndarray, nu_k1: np.ndarray, h_r_k: np.ndarray, h_r_k1: np.ndarray,
              g_k: np.ndarray, g_k1: np.ndarray, r_e: np.ndarray, f_k1: np.ndarray, q_k1: np.ndarray,
              p_m_k: np.ndarray, p_m_kk1: np.ndarray, p_m_k1: np.ndarray, r_e_k1: np.ndarray | None = None,
              variant: str = 'paper', prev_obs: 'ObservationNoisePosterior | None' = None,
              map_cross: 'MapCross | None' = None, within_robot: np.ndarray | None = None,
              diagnosis: dict | None = None
              ) -> tuple[np.ndarray, np.ndarray, float, 'ObservationNoisePosterior', np.ndarray | None]:
    """Return (dx, P⁺, NIS, posterior of ε_k, P_RM⁺ or None) of the MD-EKF update (paper eqs. 6-14),
    linearised data of k-1 and k.

    variant 'paper': eqs. 6-14 as published (the k-1 observation noise is not in w_k);
    'augmented': the k-1 observation noise ε_{k-1} (in ν_{k-1}, hence in r_k as -Λ ε_{k-1}) is
    kept as an augmented state (paper eq. 3 carried over one step): ``prev_obs`` = (ε̂, R⁺, D), its
    posterior mean and covariance after the k-1 update and its cross-covariance with the predicted
    state (``ObservationNoisePosterior``). The innovation is r_k + Λ ε̂, Λ R⁺ Λᵀ is added to the
    noise and C becomes C - D Λᵀ. Exact for a linear system whose observations carry white noise
    at both steps (tested against joint conditioning);
    'previous_noise': adds Λ H_E P_E,k-1 H_Eᵀ Λᵀ to P_w; 'consider': also Cov(e_R, -Λ ε_{k-1}) =
    -D Λᵀ to C, D = Cov(e_R, ε_{k-1}) = -F K_{k-1} R_{k-1} (``prev_obs.cross``), ε_{k-1} kept at its
    prior (mean 0): the consider-filter accounting, exact for a linear system with white
    observation noise at every step (with ``map_cross``: also when features are seen again after
    a gap; tested); 'regularised': Λ regresses the whole k noise (map + observations) on the
    whole k-1 noise. All coincide when P_E,k-1 = 0.

    ``map_cross`` (beyond the paper): the predicted state's cross-covariance with the whole map
    (``MapCross``). The map noise left in r_k, B m with B = G_{F_k} E_k - Λ G_{F_{k-1}} E_{k-1} (E the
    column selections; Cov(B m) = G P_n Gᵀ, eq. 8), is then correlated with the state error through
    P_RM Bᵀ, added to C; P_RM⁺ = P_RM - K (H* P_RM + B P_M) is returned. The paper takes this
    cross-covariance as zero, which holds while the map noise is a first-order Markov process in
    time; a feature seen before k-1, missed at k-1 and seen again at k (a lost message, a gap in
    view) breaks it: its noise enters r_k as new information the state has already absorbed.

    ``within_robot`` (beyond the paper; ``within_robot_mask``, not with 'regularised'): Λ keeps only the
    entries linking an observation to the same robot's observations at k-1, so a feature is differenced
    against its previous sighting by the same robot only; the map noise this leaves in r_k enters the
    noise in full (``residual_map_noise_covariance``) and, with ``map_cross``, its correlation with the
    state. Across robots, Λ carries another robot's k-1 angle residual times the two robots' along-wall
    separation, the direction a corridor leaves unobserved: the two of twelve door_opens recordings that
    failed with the paper's Λ (81.0, 89.4 % of the steps under the NEES bound) replay at 100 % within
    robots, all twelve at 99.1-100 % (README, "Differencing within a robot").

    nu_k (d_k,), nu_k1 (d_{k-1},): residuals; h_r_* (d, 3m); g_* (d, 2F); r_e (d_k, d_k) current
    observation noise H_E P_E H_Eᵀ; f_k1, q_k1 (3m, 3m) motion Jacobian / noise from k-1 to k;
    p_m_* the map covariance blocks of the features paired at k and k-1. ``diagnosis``, optional:
    a dict that receives the differenced innovation 'r' (d_k,) and its covariance 's' (d_k, d_k).
    """
    f_c = colored_noise_transition(p_m_kk1, p_m_k1)  # eq. 7
    p_n = colored_noise_covariance(p_m_k, p_m_kk1, p_m_k1)  # eq. 8
    if variant == 'regularised' and r_e_k1 is not None:
        cross = g_k @ p_m_kk1 @ g_k1.T
        cov_u1 = g_k1 @ p_m_k1 @ g_k1.T + r_e_k1
        lam = np.linalg.solve(cov_u1, cross.T).T
    else:
        lam = differencing_matrix(g_k, f_c, g_k1)  # eq. 13
        if within_robot is not None:
            lam = lam * within_robot
    r = differenced_measurement(nu_k, nu_k1, lam)  # eq. 9
    h_star = differenced_jacobian(h_r_k, h_r_k1, f_k1, lam)  # eq. 11
    if variant == 'regularised' and r_e_k1 is not None:
        gam = lam @ np.linalg.solve(f_k1.T, h_r_k1.T).T
        zeta = g_k @ p_m_k @ g_k.T + r_e - lam @ cross.T
        noise = gam @ q_k1 @ gam.T + 0.5 * (zeta + zeta.T)
    else:
        if within_robot is None:
            p_w = differenced_noise_covariance(lam, h_r_k1, f_k1, q_k1, g_k, p_n)  # eq. 12
        else:  # eq. 12 with the map part of a masked Λ
            p_w = (differenced_noise_covariance(lam, h_r_k1, f_k1, q_k1, g_k, np.zeros_like(p_n))
                   + residual_map_noise_covariance(lam, g_k, g_k1, p_m_k, p_m_kk1, p_m_k1))
        noise = p_w + r_e  # white part of r: w_k and the current observations (augmented state, eq. 3)
        if variant in ('previous_noise', 'consider') and r_e_k1 is not None:
            noise = noise + lam @ r_e_k1 @ lam.T
    c = correlation_term(q_k1, lam, h_r_k1, f_k1)
    if variant == 'augmented' and prev_obs is not None:
        r = r + lam @ prev_obs.mean  # E[-Λ ε_{k-1} | past] = -Λ ε̂
        noise = noise + lam @ prev_obs.covariance @ lam.T
        c = c - prev_obs.cross @ lam.T  # Cov(e_R, -Λ ε_{k-1})
    if variant == 'consider' and prev_obs is not None:
        c = c - prev_obs.cross @ lam.T  # Cov(e_R, -Λ ε_{k-1}); ε_{k-1} kept at its prior (mean 0, R_{k-1})
    if map_cross is not None:
        c = c + differenced_map_cross(map_cross, g_k, g_k1, lam)
    k, s = md_gain(p, h_star, noise, c)  # eq. 14
    nis = float(r @ np.linalg.solve(s, r))
    if diagnosis is not None:
        diagnosis.update(r=r, s=s)
    p_rm_new = None
    if map_cross is not None:
        b_pm = g_k @ map_cross.p_m[map_cross.cols_k] - lam @ (g_k1 @ map_cross.p_m[map_cross.cols_k1])
        p_rm_new = map_cross.p_rm - k @ (h_star @ map_cross.p_rm + b_pm)
    return (k @ r, joseph_update(p, h_star, noise, k, c), nis, observation_noise_posterior(k, s, r, r_e),
            p_rm_new)


def pairwise_nis(r: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Return each pairing's r_jᵀ S_jj⁻¹ r_j (K,) of a stacked innovation r (2K,) with covariance s (2K, 2K)."""
    k = r.size // 2
    blocks = s.reshape(k, 2, k, 2)[np.arange(k), :, np.arange(k), :]  # (K, 2, 2) diagonal blocks
    return np.einsum('ki,ki->k', r.reshape(k, 2), np.linalg.solve(blocks, r.reshape(k, 2, 1))[..., 0])


def differenced_outliers(r: np.ndarray, s: np.ndarray, probability: float, nis: float | None = None) -> np.ndarray:
    """Return the indices of the pairings to leave out of a differenced update whose innovation fails its gate.

    Empty if r (2K,) passes the joint test r S⁻¹ r <= chi2_2K(probability); else every pairing whose own
    2-dof statistic exceeds chi2_2(probability), or the worst one if none does (beyond the paper). The
    differenced innovation is the change of a residual between two sightings (eq. 9): a gross value
    means the two sightings are not of the same map feature (the loop's box, not in the map, seen
    beside the wall it parallels, was paired with the wall at one scan and the wall itself at the next:
    a NIS of 9 657 on 8 dof turned robot1 by 0.27 rad, and it never re-localised). ``nis``: r S⁻¹ r if
    the caller has it (md_update returns it), else computed here.
    """
    if nis is None and r.size:
        nis = float(r @ np.linalg.solve(s, r))
    if r.size == 0 or nis <= chi2_gate(probability, r.size):
        return np.zeros(0, dtype=np.int64)
    per_pair = pairwise_nis(r, s)
    over = np.flatnonzero(per_pair > chi2_gate(probability, 2))
    return over if over.size else np.array([int(np.argmax(per_pair))])


@dataclass
class MapCross:
    """The predicted state's cross-covariance with the whole map and where the paired features sit in it."""

    p_rm: np.ndarray  # (3m, 2n) Cov(e_R, m)
    p_m: np.ndarray  # (2n, 2n) the map's joint covariance
    cols_k: np.ndarray  # (2F_k,) map columns of the features paired at k
    cols_k1: np.ndarray  # (2F_{k-1},) ... at k-1


def differenced_map_cross(mc: MapCross, g_k: np.ndarray, g_k1: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """Return Cov(e_R, B m) = P_RM Bᵀ, B m = G_{F_k} n_k - Λ G_{F_{k-1}} n_{k-1} the map noise in r_k
    (eq. 9), (3m, d_k). Zero in the paper (the map noise Markov in time); see md_update."""
    return mc.p_rm[:, mc.cols_k] @ g_k.T - (mc.p_rm[:, mc.cols_k1] @ g_k1.T) @ lam.T


@dataclass
class ObservationNoisePosterior:
    """Posterior of one update's observation noise ε = H_E e_E (paper eq. 3's y_E block), kept one step.

    mean ε̂ (d,), covariance R⁺ (d, d), cross = Cov(e_R, ε) (3m, d); the prediction maps cross with F.
    """

    mean: np.ndarray
    covariance: np.ndarray
    cross: np.ndarray


def observation_noise_posterior(k: np.ndarray, s: np.ndarray, innovation: np.ndarray, r_e: np.ndarray
                                ) -> ObservationNoisePosterior:
    """Return ε̂ = R_E S⁻¹ y, R⁺ = R_E - R_E S⁻¹ R_E, Cov(e_R⁺, ε) = -K R_E for an update with innovation y.

    The innovation contains ε with unit gain (Cov(y, ε) = R_E) and the prior error does not (plain
    and differenced update alike): the augmented-state update of the y_E block (paper eq. 3).
    """
    s_inv_r = np.linalg.solve(s, r_e)
    cov = r_e - r_e @ s_inv_r
    return ObservationNoisePosterior(s_inv_r.T @ innovation, 0.5 * (cov + cov.T), -k @ r_e)


def check_covariance(p: np.ndarray) -> str:
    """Return '' if P is finite, symmetric and positive definite, else the reason."""
    if not np.all(np.isfinite(p)):
        return 'covariance not finite'
    if not np.allclose(p, p.T, rtol=1e-9, atol=1e-12):
        return 'covariance not symmetric'
    try:
        np.linalg.cholesky(p)
    except np.linalg.LinAlgError:
        return 'covariance not positive definite'
    return ''


# ----------------------------------------------------------------- filter object

@dataclass
class Pairings:
    """K paired observations: robot (K,), obs types (K,), params (K,2), covs (K,2,2), map feature (K,).

    Optional ``offset`` (K, 2) and ``group`` (K,): observations of one group (one scan) share a
    common error offset_j * b, b ~ N(0, 1) (the range offset, core.range_offset), already part of
    each own covariance; ``_linearise`` adds the cross-covariances offset_j offset_lᵀ within a group.
    """

    robot: np.ndarray
    types: np.ndarray
    params: np.ndarray
    covariances: np.ndarray
    feature: np.ndarray
    offset: np.ndarray | None = None
    group: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.robot.size)

    def subset(self, keep: np.ndarray) -> 'Pairings':
        """Return the pairings at indices (or boolean mask) ``keep``."""
        return Pairings(self.robot[keep], self.types[keep], self.params[keep], self.covariances[keep],
                        self.feature[keep], None if self.offset is None else self.offset[keep],
                        None if self.group is None else self.group[keep])

    @staticmethod
    def from_association(obs, pairing: np.ndarray, offset: np.ndarray | None = None,
                         group: np.ndarray | None = None) -> 'Pairings':
        """Return the pairings of an Observations object and a pairing array (-1 = unpaired)."""
        sel = np.nonzero(pairing >= 0)[0]
        fs = obs.features
        return Pairings(obs.robot[sel].astype(int), fs.types[sel], fs.params[sel],
                        fs.covariances[sel], pairing[sel].astype(int),
                        None if offset is None else np.asarray(offset, float)[sel],
                        None if group is None else np.asarray(group, int)[sel])


@dataclass
class UpdateResult:
    """Outcome of one update: ok, reason, NIS and dof, matched pairings, mode, time [ms]."""

    ok: bool
    reason: str = ''
    nis: float = 0.0
    dof: int = 0
    matched: int = 0
    mode: str = 'none'
    update_ms: float = 0.0
    dropped: int = 0  # pairings left out by the differenced-innovation gate (differenced_outliers)


@dataclass
class _Previous:
    """Memory of the last update for the MD-EKF."""

    x_post: np.ndarray
    pairings: Pairings
    obs_noise: 'ObservationNoisePosterior | None' = None  # ε_{k-1}; its cross is propagated by every prediction


@dataclass
class _Linearisation:
    nu: np.ndarray  # (d,)
    h_r: np.ndarray  # (d, 3m)
    g_f: np.ndarray  # (d, 2F) wrt the unique features `feats`
    r_e: np.ndarray  # (d, d) = H_E P_E H_Eᵀ
    feats: np.ndarray  # (F,) unique map feature indices
    cols: np.ndarray  # (2F,) map columns of the unique features
    dof: int = field(default=0)


def common_offset_covariance(columns: np.ndarray, group: np.ndarray) -> np.ndarray:
    """Return the (2K, 2K) cross-covariance c_j c_lᵀ between observations j ≠ l of the same group.

    ``columns`` (K, 2): each observation's response to its group's unit common error (the
    observer already put c_j c_jᵀ into the observation's own covariance, so the diagonal
    blocks are left out). With Σ_j ⪰ c_j c_jᵀ (core.range_offset.fit_to_covariances) the sum
    blkdiag(Σ_j) + this is the exact covariance blkdiag(Σ_j - c_j c_jᵀ) + C Cᵀ, PSD.
    """
    k = columns.shape[0]
    _, gid = np.unique(group, return_inverse=True)
    c = np.zeros((2 * k, gid.max() + 1))
    c[2 * np.arange(k), gid] = columns[:, 0]
    c[2 * np.arange(k) + 1, gid] = columns[:, 1]
    full = c @ c.T
    blocks = np.einsum('ki,kj->kij', columns, columns)
    for j in range(2):
        for i in range(2):
            full[2 * np.arange(k) + j, 2 * np.arange(k) + i] -= blocks[:, j, i]
    return full


def _linearise(x_r: np.ndarray, pairings: Pairings, stochastic_map: StochasticMap,
               map_params: np.ndarray | None = None, line_angles: np.ndarray | None = None) -> _Linearisation:
    """Return the stacked eq.-5 linearisation of the pairings at x_r (and at map_params (n,2), default the map's).

    ``line_angles`` (n,), optional: per map feature the angle of a line's position Jacobian
    (core.parallel_lines); default each line's own.
    """
    k = len(pairings)
    params = stochastic_map.features.params if map_params is None else map_params
    nu, h_r, g_blk, h_e = linearized_measurement(x_r, pairings.robot, pairings.types,
                                                 params[pairings.feature], pairings.params,
                                                 None if line_angles is None else line_angles[pairings.feature])
    feats, inv = np.unique(pairings.feature, return_inverse=True)
    g_f = np.zeros((2 * k, 2 * feats.size))
    for j in range(2):
        for i in range(2):
            g_f[2 * np.arange(k) + j, 2 * inv + i] = g_blk[:, j, i]
    r_e = np.zeros((2 * k, 2 * k))
    blocks = np.einsum('kij,kjl,kml->kim', h_e, pairings.covariances, h_e)
    for j in range(2):
        for i in range(2):
            r_e[2 * np.arange(k) + j, 2 * np.arange(k) + i] = blocks[:, j, i]
    if pairings.offset is not None and pairings.group is not None and k:
        r_e = r_e + common_offset_covariance(np.einsum('kij,kj->ki', h_e, pairings.offset), pairings.group)
    cols = np.stack([2 * feats, 2 * feats + 1], axis=1).reshape(-1)
    return _Linearisation(nu.reshape(-1), h_r.reshape(2 * k, -1), g_f, r_e, feats, cols, 2 * k)


class FormationFilter:
    """Leader-centric formation filter; ``name`` selects the update (ekf, md_ekf, schmidt, joint).

    ``joint`` (beyond the paper, diagnosis of the live over-confidence): one EKF over the formation
    and the whole map, the map's mean and covariance updated with the formation (EKF-SLAM started
    from the a-priori map). It is linearised at the refined map, so the product of the position
    error and the map-angle error that the consider (schmidt) and differenced filters leave out of
    their linearisation at the a-priori map shrinks as the map angles are learnt.
    """

    def __init__(self, name: str, x_r: np.ndarray, p_r: np.ndarray, stochastic_map: StochasticMap,
                 md_variant: str = DEFAULT_MD_VARIANT, parallel_line_sigma: float = 0.0,
                 track_map_cross: bool = False, parallel_line_false_split: float = 0.0,
                 difference_within_robot: bool = False, differenced_gate: float = 0.0) -> None:
        if name not in FILTERS:
            raise ValueError(f'unknown filter {name!r}; expected one of {", ".join(FILTERS)}')
        if md_variant not in MD_VARIANTS:
            raise ValueError(f'unknown md_variant {md_variant!r}; expected one of {", ".join(MD_VARIANTS)}')
        if not (np.isfinite(parallel_line_sigma) and parallel_line_sigma >= 0.0):
            raise ValueError(f'parallel_line_sigma must be finite and >= 0, got {parallel_line_sigma}')
        if not 0.0 <= parallel_line_false_split < 1.0:
            raise ValueError(f'parallel_line_false_split must be in [0, 1), got {parallel_line_false_split}')
        if not 0.0 <= differenced_gate < 1.0:
            raise ValueError(f'differenced_gate must be in [0, 1), got {differenced_gate}')
        # md_ekf: > 0, pairings whose differenced innovation fails this gate are left out of the update
        # (differenced_outliers; beyond the paper); 0: every pairing is used.
        self.differenced_gate = float(differenced_gate)
        self.md_variant = md_variant
        # md_ekf: keep Cov(x_R, map) (P_RM, as schmidt does) and use it in the differenced update
        # (md_update's map_cross); its first update, and any after one without pairings, is then the
        # consider update (equal to the plain one while P_RM = 0).
        self.track_map_cross = bool(track_map_cross)
        # md_ekf: difference a feature only against the same robot's previous sighting (md_update's
        # within_robot; beyond the paper, README "Differencing within a robot"); False: the paper's Λ.
        self.difference_within_robot = bool(difference_within_robot)
        # > 0: lines parallel within this many sigma share their position Jacobian's direction
        # (core.parallel_lines); 0: each line's own map angle (paper eq. 5). Not for 'joint',
        # which linearises at its refined map.
        self.parallel_line_sigma = float(parallel_line_sigma)
        # > 0: the threshold is at least the family-wise one for the map's line count (core.parallel_lines).
        self.parallel_line_false_split = float(parallel_line_false_split)
        self._line_angles: tuple[StochasticMap, np.ndarray] | None = None  # (map, its angles), see line_angles
        self.name = name
        self.x = np.asarray(x_r, dtype=float).copy()
        self.p = np.asarray(p_r, dtype=float).copy()
        reason = check_covariance(self.p)
        if reason or not np.all(np.isfinite(self.x)):
            raise ValueError(f'initial state: {reason or "not finite"}')
        self.set_map(stochastic_map)

    @property
    def robots(self) -> int:
        """Return the number of robots m."""
        return self.x.size // 3

    def set_map(self, stochastic_map: StochasticMap) -> None:
        """Replace the a-priori map; resets the MD memory and the Schmidt cross-covariance."""
        self.map = stochastic_map
        self.p_rm = np.zeros((self.x.size, stochastic_map.joint_covariance.shape[0]))
        self.map_params = stochastic_map.features.params.astype(float).copy()  # joint: the refined map mean
        self.p_mm = stochastic_map.joint_covariance.astype(float).copy()       # joint: its covariance
        self._previous: _Previous | None = None
        self._f_acc = np.eye(self.x.size)
        self._q_acc = np.zeros((self.x.size, self.x.size))

    @property
    def line_angles(self) -> np.ndarray | None:
        """Per map feature the angle of a line's position Jacobian (core.parallel_lines), or None
        (each line's own); computed once per map object."""
        if self.parallel_line_sigma <= 0 or self.name == 'joint':
            return None
        cached = self._line_angles
        if cached is None or cached[0] is not self.map:
            fs = self.map.features
            cached = (self.map, jacobian_line_angles(fs.types, fs.params, self.map.joint_covariance,
                                                     self.parallel_line_sigma, self.parallel_line_false_split))
            self._line_angles = cached
        return cached[1]

    def predict(self, increments: np.ndarray, increment_covariances: np.ndarray) -> UpdateResult:
        """Propagate with odometry increments (m,3) and their covariances (m,3,3) (paper eq. 2)."""
        u = np.asarray(increments, dtype=float).reshape(self.robots, 3)
        f, _ = fm.formation_motion_jacobians(self.x, u)
        q = fm.formation_process_noise(self.x, u, increment_covariances)
        x_new = fm.propagate_formation(self.x, u)
        p_new = f @ self.p @ f.T + q
        p_new = 0.5 * (p_new + p_new.T)
        reason = check_covariance(p_new) or ('' if np.all(np.isfinite(x_new)) else 'state not finite')
        if reason:
            return UpdateResult(False, f'predict: {reason}')
        self.x, self.p = x_new, p_new
        self.p_rm = f @ self.p_rm
        if self._previous is not None and self._previous.obs_noise is not None:
            self._previous.obs_noise.cross = f @ self._previous.obs_noise.cross
        self._f_acc = f @ self._f_acc
        self._q_acc = f @ self._q_acc @ f.T + q
        return UpdateResult(True, mode='predict')

    def update(self, pairings: Pairings) -> UpdateResult:
        """Update with the pairings of one scan time; the state is unchanged on failure."""
        t0 = time.perf_counter()
        if len(pairings) == 0:
            return UpdateResult(True, mode='none')
        lin = _linearise(self.x, pairings, self.map, self.map_params if self.name == 'joint' else None,
                         self.line_angles)
        offered = len(pairings)
        try:
            if self.name == 'joint':
                out = self._update_joint(lin)
            elif self.name == 'schmidt':
                out = self._update_schmidt(lin)
            elif self.name == 'md_ekf' and self._previous is not None and len(self._previous.pairings):
                out, pairings, lin = self._update_md(lin, pairings)
            elif self.name == 'md_ekf' and self.track_map_cross:
                out = self._update_schmidt(lin)
            else:
                out = self._update_plain(lin)
        except np.linalg.LinAlgError as exc:
            out = None, f'linear algebra: {exc}'
        x_new, extra = out if isinstance(out, tuple) and len(out) == 2 else (None, 'internal')
        ms = 1e3 * (time.perf_counter() - t0)
        if x_new is None:
            return UpdateResult(False, str(extra), matched=len(pairings), update_ms=ms)
        p_new, nis, mode, p_rm_new, obs_noise, map_new = extra
        reason = check_covariance(p_new) or ('' if np.all(np.isfinite(x_new)) else 'state not finite')
        if reason:
            return UpdateResult(False, f'update: {reason}', matched=len(pairings), mode=mode, update_ms=ms)
        self.x, self.p = x_new, p_new
        if p_rm_new is not None:
            self.p_rm = p_rm_new
        if map_new is not None:
            self.map_params, self.p_mm = map_new
        self._previous = _Previous(self.x.copy(), pairings, obs_noise)
        self._f_acc = np.eye(self.x.size)
        self._q_acc = np.zeros_like(self.p)
        return UpdateResult(True, '', nis, lin.dof, len(pairings), mode, 1e3 * (time.perf_counter() - t0),
                            offered - len(pairings))

    # -- updates return (x_new, (P_new, nis, mode, P_RM_new, Cov(e⁺, ε_k), (map mean, P_MM) or None))
    #    or (None, reason)

    def _apply(self, dx: np.ndarray) -> np.ndarray:
        x = self.x + dx
        x[2::3] = wrap_angle(x[2::3])
        return x

    def _update_plain(self, lin: _Linearisation):
        p_f = self.map.joint_covariance[np.ix_(lin.cols, lin.cols)]
        dx, p_new, nis, obs_noise = plain_update(self.p, lin.nu, lin.h_r, lin.g_f, p_f, lin.r_e)
        return self._apply(dx), (p_new, nis, 'plain', None, obs_noise, None)

    def _update_md(self, lin: _Linearisation, pairings: Pairings):
        """Return (the differenced update, the pairings it used, their linearisation).

        With differenced_gate, pairings whose differenced innovation fails it are left out and the
        update is recomputed without them (differenced_outliers), until it passes or none is left.
        """
        prev = self._previous
        lin1 = _linearise(prev.x_post, prev.pairings, self.map, line_angles=self.line_angles)
        pm = self.map.joint_covariance
        while True:
            cross = MapCross(self.p_rm, pm, lin.cols, lin1.cols) if self.track_map_cross else None
            diagnosis = {} if self.differenced_gate > 0.0 else None
            dx, p_new, nis, obs_noise, p_rm_new = md_update(
                self.p, lin.nu, lin1.nu, lin.h_r, lin1.h_r, lin.g_f, lin1.g_f, lin.r_e, self._f_acc, self._q_acc,
                pm[np.ix_(lin.cols, lin.cols)], pm[np.ix_(lin.cols, lin1.cols)], pm[np.ix_(lin1.cols, lin1.cols)],
                lin1.r_e, self.md_variant, prev.obs_noise, cross,
                within_robot_mask(pairings.robot, prev.pairings.robot) if self.difference_within_robot else None,
                diagnosis)
            drop = (differenced_outliers(diagnosis['r'], diagnosis['s'], self.differenced_gate, nis)
                    if diagnosis is not None else np.zeros(0, dtype=np.int64))
            if drop.size == 0:
                return (self._apply(dx), (p_new, nis, 'differenced', p_rm_new, obs_noise, None)), pairings, lin
            keep = np.setdiff1d(np.arange(len(pairings)), drop)
            if keep.size == 0:
                return (None, 'differenced gate: every pairing failed'), pairings, lin
            pairings = pairings.subset(keep)
            lin = _linearise(self.x, pairings, self.map, line_angles=self.line_angles)

    def _update_schmidt(self, lin: _Linearisation):
        pm = self.map.joint_covariance
        p_rf = self.p_rm[:, lin.cols]
        p_ff = pm[np.ix_(lin.cols, lin.cols)]
        hp = lin.h_r @ self.p + lin.g_f @ p_rf.T  # Cov(nu, e_R)
        s = hp @ lin.h_r.T + (lin.h_r @ p_rf + lin.g_f @ p_ff) @ lin.g_f.T + lin.r_e
        s = 0.5 * (s + s.T)
        k = np.linalg.solve(s, hp).T
        nis = float(lin.nu @ np.linalg.solve(s, lin.nu))
        a = np.eye(self.x.size) - k @ lin.h_r
        b = -k @ lin.g_f
        p_new = (a @ self.p @ a.T + a @ p_rf @ b.T + b @ p_rf.T @ a.T + b @ p_ff @ b.T
                 + k @ lin.r_e @ k.T)
        p_new = 0.5 * (p_new + p_new.T)
        p_rm_new = a @ self.p_rm + b @ pm[lin.cols, :]
        # md_ekf's consider first step: its next (differenced) step needs ε's cross-covariance; schmidt never does
        obs_noise = observation_noise_posterior(k, s, lin.nu, lin.r_e) if self.name == 'md_ekf' else None
        return self._apply(k @ lin.nu), (p_new, nis, 'consider', p_rm_new, obs_noise, None)

    def _update_joint(self, lin: _Linearisation):
        n, m = self.x.size, self.p_mm.shape[0]
        h = np.zeros((lin.dof, n + m))
        h[:, :n] = lin.h_r
        h[:, n + lin.cols] = lin.g_f
        p = np.block([[self.p, self.p_rm], [self.p_rm.T, self.p_mm]])
        ph = p @ h.T
        s = h @ ph + lin.r_e
        s = 0.5 * (s + s.T)
        k = np.linalg.solve(s, ph.T).T
        nis = float(lin.nu @ np.linalg.solve(s, lin.nu))
        a = np.eye(n + m) - k @ h
        p_new = a @ p @ a.T + k @ lin.r_e @ k.T
        p_new = 0.5 * (p_new + p_new.T)
        dz = k @ lin.nu
        reason = check_covariance(p_new[n:, n:])
        if reason:
            return None, f'joint map covariance: {reason}'
        map_new = (self.map_params + dz[n:].reshape(-1, 2), p_new[n:, n:])
        return self._apply(dz[:n]), (p_new[:n, :n], nis, 'joint', p_new[:n, n:], None, map_new)


def nees(x_true: np.ndarray, x_est: np.ndarray, p: np.ndarray) -> float:
    """Return the NEES eᵀ P⁻¹ e of a formation estimate, heading errors wrapped."""
    e = np.asarray(x_true, dtype=float) - np.asarray(x_est, dtype=float)
    e[2::3] = wrap_angle(e[2::3])
    return float(e @ np.linalg.solve(p, e))
