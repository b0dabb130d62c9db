"""Filter equations (paper eqs. 3, 7-14) against direct numpy evaluation; MD update against exact conditioning."""
import numpy as np
import pytest

from formation_localization.core import filters as flt


def spd(rng, n, scale=1.0):
    a = rng.normal(size=(n, n))
    return scale * (a @ a.T / n + 0.5 * np.eye(n))


@pytest.fixture
def rng():
    return np.random.default_rng(42)


def test_eq3_augmented_state(rng):
    x_r, p_r = rng.normal(size=6), spd(rng, 6)
    y_e, p_e = rng.normal(size=4), spd(rng, 4)
    x, p = flt.augmented_state(x_r, p_r, y_e, p_e)
    np.testing.assert_array_equal(x, np.r_[x_r, y_e])
    expected = np.zeros((10, 10))
    expected[:6, :6], expected[6:, 6:] = p_r, p_e
    np.testing.assert_array_equal(p, expected)


def test_eq7_eq8_colored_noise(rng):
    joint = spd(rng, 10)
    p_k, p_kk1, p_k1 = joint[:4, :4], joint[:4, 4:], joint[4:, 4:]
    np.testing.assert_allclose(flt.colored_noise_transition(p_kk1, p_k1), p_kk1 @ np.linalg.inv(p_k1), atol=1e-12)
    np.testing.assert_allclose(flt.colored_noise_covariance(p_k, p_kk1, p_k1),
                               p_k - p_kk1 @ np.linalg.inv(p_k1) @ p_kk1.T, atol=1e-12)


def test_eq9_eq11_eq12_eq13_and_correlation(rng):
    d_k, d_k1, f_k, f_k1, n = 6, 4, 6, 4, 9
    g_k, g_k1 = rng.normal(size=(d_k, f_k)), rng.normal(size=(d_k1, f_k1))
    f_c = rng.normal(size=(f_k, f_k1))
    lam = flt.differencing_matrix(g_k, f_c, g_k1)
    np.testing.assert_allclose(lam, g_k @ f_c @ g_k1.T @ np.linalg.inv(g_k1 @ g_k1.T), atol=1e-10)  # square G: paper form
    z_k, z_k1 = rng.normal(size=d_k), rng.normal(size=d_k1)
    np.testing.assert_allclose(flt.differenced_measurement(z_k, z_k1, lam), z_k - lam @ z_k1, atol=1e-12)
    h_k, h_k1, f = rng.normal(size=(d_k, n)), rng.normal(size=(d_k1, n)), rng.normal(size=(n, n)) + 3 * np.eye(n)
    f_inv = np.linalg.inv(f)
    np.testing.assert_allclose(flt.differenced_jacobian(h_k, h_k1, f, lam), h_k - lam @ h_k1 @ f_inv, atol=1e-10)
    q, p_n = spd(rng, n), spd(rng, f_k)
    gam = lam @ h_k1 @ f_inv
    np.testing.assert_allclose(flt.differenced_noise_covariance(lam, h_k1, f, q, g_k, p_n),
                               gam @ q @ gam.T + g_k @ p_n @ g_k.T, atol=1e-9)
    np.testing.assert_allclose(flt.correlation_term(q, lam, h_k1, f), q @ gam.T, atol=1e-10)


def test_eq13_pseudo_inverse_when_a_feature_is_seen_twice(rng):
    # two observations of one feature: G_{k-1} is 4x2, the paper's right inverse does not exist
    g_k1 = np.vstack([rng.normal(size=(2, 2)), rng.normal(size=(2, 2))])
    g_k = rng.normal(size=(2, 2))
    f_c = np.eye(2)
    lam = flt.differencing_matrix(g_k, f_c, g_k1)
    np.testing.assert_allclose(lam @ g_k1, g_k @ f_c, atol=1e-10)  # the coloured part cancels exactly


def test_eq14_gain(rng):
    n, d = 9, 6
    p, h, p_w = spd(rng, n), rng.normal(size=(d, n)), spd(rng, d)
    c = 0.1 * rng.normal(size=(n, d))
    k, s = flt.md_gain(p, h, p_w, c)
    s_direct = h @ p @ h.T + p_w + h @ c + c.T @ h.T
    np.testing.assert_allclose(s, s_direct, atol=1e-10)
    np.testing.assert_allclose(k, (p @ h.T + c) @ np.linalg.inv(s_direct), atol=1e-10)


def test_joseph_form_matches_direct_covariance(rng):
    n, d = 5, 3
    p, h, r = spd(rng, n), rng.normal(size=(d, n)), spd(rng, d)
    c = 0.1 * rng.normal(size=(n, d))
    k = rng.normal(size=(n, d))  # any gain
    a = np.eye(n) - k @ h
    direct = a @ p @ a.T + k @ r @ k.T - a @ c @ k.T - k @ c.T @ a.T
    np.testing.assert_allclose(flt.joseph_update(p, h, r, k, c), direct, atol=1e-10)


def test_folded_observation_noise_equals_augmented_state(rng):
    """MD gain with H_E P_E H_Eᵀ folded into the noise equals the gain of the eq.-3 augmented state."""
    n, d = 6, 4
    p_r, p_e = spd(rng, n), spd(rng, d)
    h_star, p_w = rng.normal(size=(d, n)), spd(rng, d)
    c = 0.1 * rng.normal(size=(n, d))
    h_e = -np.eye(d)
    _, p_aug = flt.augmented_state(np.zeros(n), p_r, np.zeros(d), p_e)
    k_aug, s_aug = flt.md_gain(p_aug, np.hstack([h_star, h_e]), p_w, np.vstack([c, np.zeros((d, d))]))
    k_fold, s_fold = flt.md_gain(p_r, h_star, p_w + h_e @ p_e @ h_e.T, c)
    np.testing.assert_allclose(s_aug, s_fold, atol=1e-10)
    np.testing.assert_allclose(k_aug[:n], k_fold, atol=1e-10)


def _condition(mean, cov, obs_rows, values):
    """Exact Gaussian conditioning of mean/cov on the linear functions obs_rows @ x = values."""
    s = obs_rows @ cov @ obs_rows.T
    k = cov @ obs_rows.T @ np.linalg.inv(s)
    return mean + k @ (values - obs_rows @ mean), cov - k @ s @ k.T


def test_md_update_equals_exact_conditioning_on_a_linear_case():
    """With all measurement noise at k-1 coloured (no white part), differencing is exact (Bryson-Johansen)."""
    rng = np.random.default_rng(7)
    n, nf = 3, 4  # state dim, map features (2 params each)
    f = np.eye(n) + 0.1 * rng.normal(size=(n, n))
    q = spd(rng, n, 0.01)
    p0 = spd(rng, n, 0.5)
    mu0 = rng.normal(size=n)
    y_hat = rng.normal(size=2 * nf)
    l = np.tril(rng.normal(size=(2 * nf, 2 * nf)))
    p_m = 0.05 * (l @ l.T) + 0.2 * np.ones((2 * nf, 2 * nf)) + 0.01 * np.eye(2 * nf)  # strongly correlated
    set0, set1 = np.array([0, 1, 2, 3]), np.array([2, 3, 4, 5, 6, 7])  # feature 1 at both, 0 only at k-1, 2-3 new
    h0, h1 = rng.normal(size=(4, n)), rng.normal(size=(6, n))
    g0, g1 = np.eye(4) + 0.2 * rng.normal(size=(4, 4)), np.eye(6) + 0.2 * rng.normal(size=(6, 6))
    r_e = spd(rng, 6, 0.02)
    # joint vector u = [x0 (n), v (n), y (2nf), e1 (6)]
    dim = 2 * n + 2 * nf + 6
    mean = np.r_[mu0, np.zeros(n), y_hat, np.zeros(6)]
    cov = np.zeros((dim, dim))
    cov[:n, :n], cov[n:2 * n, n:2 * n] = p0, q
    cov[2 * n:2 * n + 2 * nf, 2 * n:2 * n + 2 * nf] = p_m
    cov[-6:, -6:] = r_e
    sel_y0 = np.zeros((4, 2 * nf))
    sel_y0[np.arange(4), set0] = 1
    sel_y1 = np.zeros((6, 2 * nf))
    sel_y1[np.arange(6), set1] = 1
    row_x0 = np.hstack([np.eye(n), np.zeros((n, dim - n))])
    row_x1 = np.hstack([f, np.eye(n), np.zeros((n, dim - 2 * n))])
    row_z0 = np.hstack([h0, np.zeros((4, n)), g0 @ sel_y0, np.zeros((4, 6))])
    row_z1 = np.hstack([h1 @ f, h1, g1 @ sel_y1, np.eye(6)])
    truth = mean + np.linalg.cholesky(cov + 1e-12 * np.eye(dim)) @ rng.normal(size=dim)
    z0, z1 = row_z0 @ truth, row_z1 @ truth
    # exact: condition x1 on (z0, z1)
    m_post, c_post = _condition(mean, cov, np.vstack([row_z0, row_z1]), np.r_[z0, z1])
    x1_exact, p1_exact = row_x1 @ m_post, row_x1 @ c_post @ row_x1.T
    # filter: plain update at k-1 (white R = G P_F Gᵀ), predict, MD update at k
    nu0 = z0 - h0 @ mu0 - g0 @ y_hat[set0]
    dx, p0_post, _, _ = flt.plain_update(p0, nu0, h0, g0, p_m[np.ix_(set0, set0)], np.zeros((4, 4)))
    x0_post = mu0 + dx
    x1_pred, p1_pred = f @ x0_post, f @ p0_post @ f.T + q
    nu1 = z1 - h1 @ x1_pred - g1 @ y_hat[set1]
    nu0_post = z0 - h0 @ x0_post - g0 @ y_hat[set0]
    dx1, p1, nis, *_ = flt.md_update(p1_pred, nu1, nu0_post, h1, h0, g1, g0, r_e, f, q,
                                 p_m[np.ix_(set1, set1)], p_m[np.ix_(set1, set0)], p_m[np.ix_(set0, set0)])
    np.testing.assert_allclose(x1_pred + dx1, x1_exact, atol=1e-9)
    np.testing.assert_allclose(p1, p1_exact, atol=1e-9)
    assert np.isfinite(nis) and nis > 0


def _two_step_white_noise_case(seed: int):
    """Linear two-step case whose observations carry white noise at k-1 AND at k (the live sim's situation).

    Returns the exact posterior of x_k given (z_{k-1}, z_k) and the filter's inputs.
    """
    rng = np.random.default_rng(seed)
    n, nf = 3, 4
    f = np.eye(n) + 0.1 * rng.normal(size=(n, n))
    q = spd(rng, n, 0.01)
    p0 = spd(rng, n, 0.5)
    mu0 = rng.normal(size=n)
    y_hat = rng.normal(size=2 * nf)
    l = np.tril(rng.normal(size=(2 * nf, 2 * nf)))
    p_m = 0.05 * (l @ l.T) + 0.2 * np.ones((2 * nf, 2 * nf)) + 0.01 * np.eye(2 * nf)
    set0, set1 = np.array([0, 1, 2, 3]), np.array([2, 3, 4, 5, 6, 7])
    h0, h1 = rng.normal(size=(4, n)), rng.normal(size=(6, n))
    g0, g1 = np.eye(4) + 0.2 * rng.normal(size=(4, 4)), np.eye(6) + 0.2 * rng.normal(size=(6, 6))
    r_e0, r_e1 = spd(rng, 4, 0.3), spd(rng, 6, 0.3)  # white observation noise at k-1 and k, not small
    # joint vector u = [x0 (n), v (n), y (2nf), e0 (4), e1 (6)]
    dim = 2 * n + 2 * nf + 10
    mean = np.r_[mu0, np.zeros(n), y_hat, np.zeros(10)]
    cov = np.zeros((dim, dim))
    cov[:n, :n], cov[n:2 * n, n:2 * n] = p0, q
    cov[2 * n:2 * n + 2 * nf, 2 * n:2 * n + 2 * nf] = p_m
    cov[-10:-6, -10:-6], cov[-6:, -6:] = r_e0, r_e1
    sel_y0 = np.zeros((4, 2 * nf))
    sel_y0[np.arange(4), set0] = 1
    sel_y1 = np.zeros((6, 2 * nf))
    sel_y1[np.arange(6), set1] = 1
    row_x1 = np.hstack([f, np.eye(n), np.zeros((n, dim - 2 * n))])
    row_z0 = np.hstack([h0, np.zeros((4, n)), g0 @ sel_y0, np.eye(4), np.zeros((4, 6))])
    row_z1 = np.hstack([h1 @ f, h1, g1 @ sel_y1, np.zeros((6, 4)), np.eye(6)])
    truth = mean + np.linalg.cholesky(cov + 1e-12 * np.eye(dim)) @ rng.normal(size=dim)
    z0, z1 = row_z0 @ truth, row_z1 @ truth
    m_post, c_post = _condition(mean, cov, np.vstack([row_z0, row_z1]), np.r_[z0, z1])
    exact = (row_x1 @ m_post, row_x1 @ c_post @ row_x1.T)
    # filter: plain update at k-1 (map noise white, plus the observation noise), predict, MD update at k
    nu0 = z0 - h0 @ mu0 - g0 @ y_hat[set0]
    dx, p0_post, _, eps0 = flt.plain_update(p0, nu0, h0, g0, p_m[np.ix_(set0, set0)], r_e0)
    x0_post = mu0 + dx
    x1_pred, p1_pred = f @ x0_post, f @ p0_post @ f.T + q
    eps0.cross = f @ eps0.cross  # Cov(e_pred, ε_{k-1}) after the prediction
    nu1 = z1 - h1 @ x1_pred - g1 @ y_hat[set1]
    nu0_post = z0 - h0 @ x0_post - g0 @ y_hat[set0]
    args = (p1_pred, nu1, nu0_post, h1, h0, g1, g0, r_e1, f, q,
            p_m[np.ix_(set1, set1)], p_m[np.ix_(set1, set0)], p_m[np.ix_(set0, set0)], r_e0)
    return exact, x1_pred, args, eps0


def test_md_update_augmented_equals_exact_conditioning_with_white_noise_at_both_steps():
    """The k-1 observation noise is in r_k = ν_k - Λ ν_{k-1}: 'augmented' accounts for it exactly.

    Regression of the live over-confidence (replay of a door_opens recording: MD-EKF ANEES 30.7 / 9,
    18 % of steps below the upper bound with 'paper'): the paper's w_k omits ε_{k-1}, so when the
    differencing removes the map noise the white observation noise is under-counted. Here 'paper'
    (and 'previous_noise', which ignores the cross-covariance with the state) is visibly off.
    """
    for seed in (3, 11, 29):
        (x_exact, p_exact), x1_pred, args, eps0 = _two_step_white_noise_case(seed)
        dx, p1, nis, *_ = flt.md_update(*args, variant='augmented', prev_obs=eps0)
        np.testing.assert_allclose(x1_pred + dx, x_exact, atol=1e-9)
        np.testing.assert_allclose(p1, p_exact, atol=1e-9)
        _, p_paper, *_ = flt.md_update(*args, variant='paper')
        _, p_prev, *_ = flt.md_update(*args, variant='previous_noise')
        # paper: under-counts the noise -> smaller covariance than the exact one (over-confident)
        assert np.trace(p_paper) < np.trace(p_exact) - 1e-3
        assert not np.allclose(p_prev, p_exact, atol=1e-4)


def test_formation_filter_tracks_previous_observation_cross_covariance():
    """The filter object carries Cov(e_R, ε_{k-1}) = -K R_E through predictions (F accumulated)."""
    from formation_localization.core.features import FeatureSet, StochasticMap
    feats = FeatureSet(types=np.array([0, 0], dtype=np.int8), params=np.array([[2.0, 0.0], [2.0, np.pi / 2]]),
                       covariances=np.tile(np.eye(2) * 1e-4, (2, 1, 1)), endpoints=np.zeros((2, 4)),
                       ids=np.arange(2, dtype=np.int32))
    pm = StochasticMap(feats, np.eye(4) * 1e-3 + 5e-4)
    filt = flt.FormationFilter('md_ekf', np.zeros(3), np.eye(3) * 0.01, pm)
    pair = flt.Pairings(np.zeros(2, int), np.zeros(2, np.int8), np.array([[2.01, 0.0], [1.99, np.pi / 2]]),
                        np.tile(np.eye(2) * 4e-4, (2, 1, 1)), np.arange(2))
    assert filt.update(pair).mode == 'plain'
    cross = filt._previous.obs_noise.cross.copy()
    assert cross.shape == (3, 4) and np.abs(cross).max() > 0
    filt.predict(np.array([[0.1, 0.0, 0.05]]), np.tile(np.eye(3) * 1e-6, (1, 1, 1)))
    filt.predict(np.array([[0.1, 0.02, -0.05]]), np.tile(np.eye(3) * 1e-6, (1, 1, 1)))
    np.testing.assert_allclose(filt._previous.obs_noise.cross, filt._f_acc @ cross, atol=1e-15)
    assert filt.update(pair).mode == 'differenced'


def test_ekf_update_differs_from_exact_when_map_noise_is_correlated():
    """Sanity contrast: the white-noise EKF is not the exact answer on the same kind of case."""
    rng = np.random.default_rng(1)
    n = 2
    p = spd(rng, n)
    h = np.eye(2)
    g = np.eye(2)
    p_f = np.eye(2) * 0.5
    dx, p1, _, _ = flt.plain_update(p, np.ones(2), h, g, p_f, np.zeros((2, 2)))
    # second update with the same feature counted again as white noise shrinks P further (over-confidence)
    _, p2, _, _ = flt.plain_update(p1, np.ones(2), h, g, p_f, np.zeros((2, 2)))
    exact = np.linalg.inv(np.linalg.inv(p) + np.linalg.inv(p_f))  # the same map error seen twice adds nothing
    np.testing.assert_allclose(p1, exact, atol=1e-12)
    assert np.trace(p2) < 0.8 * np.trace(exact)



def _resighting_run(u: np.ndarray, sys: dict, track: bool, variant: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Run plain (k=0) -> MD (k=1, other features) -> MD (k=2, the k=0 features again) on the linear
    system ``sys`` for the underlying vector u = [x0, v0, v1, m, ε0, ε1, ε2]; return (x2, x̂2⁺, P2⁺)."""
    n, p_m, m_hat, r = sys['n'], sys['p_m'], sys['m_hat'], sys['r']
    nm = p_m.shape[0]
    x0, v0, v1, m = u[:n], u[n:2 * n], u[2 * n:3 * n], u[3 * n:3 * n + nm]
    eps = [u[3 * n + nm + 4 * k:3 * n + nm + 4 * k + 4] for k in range(3)]
    f, q, hs, gs, cols = sys['f'], sys['q'], sys['h'], sys['g'], sys['cols']
    xs = [x0, f @ x0 + v0]
    xs.append(f @ xs[1] + v1)
    zs = [hs[k] @ xs[k] + gs[k] @ m[cols[k]] + eps[k] for k in range(3)]
    # k = 0: plain update (map noise white: exact while Cov(x, m) = 0), then its cross-covariance with m
    p_ff = p_m[np.ix_(cols[0], cols[0])]
    k = np.linalg.solve(hs[0] @ sys['p0'] @ hs[0].T + gs[0] @ p_ff @ gs[0].T + r[0], hs[0] @ sys['p0']).T
    nu = zs[0] - hs[0] @ sys['mu0'] - gs[0] @ m_hat[cols[0]]
    dx, p, _, obs = flt.plain_update(sys['p0'], nu, hs[0], gs[0], p_ff, r[0])
    x_hat, p_rm = sys['mu0'] + dx, -k @ gs[0] @ p_m[cols[0]]
    for step in (1, 2):
        x_post_prev = x_hat
        x_hat, p, p_rm = f @ x_hat, f @ p @ f.T + q, f @ p_rm
        obs.cross = f @ obs.cross
        c_k, c_k1 = cols[step], cols[step - 1]
        nu_k = zs[step] - hs[step] @ x_hat - gs[step] @ m_hat[c_k]
        nu_k1 = zs[step - 1] - hs[step - 1] @ x_post_prev - gs[step - 1] @ m_hat[c_k1]
        cross = flt.MapCross(p_rm, p_m, c_k, c_k1) if track else None
        dx, p, _, obs, p_rm_new = flt.md_update(
            p, nu_k, nu_k1, hs[step], hs[step - 1], gs[step], gs[step - 1], r[step], f, q,
            p_m[np.ix_(c_k, c_k)], p_m[np.ix_(c_k, c_k1)], p_m[np.ix_(c_k1, c_k1)], r[step - 1],
            variant=variant, prev_obs=obs, map_cross=cross)
        x_hat = x_hat + dx
        p_rm = p_rm_new if track else p_rm
    return xs[2], x_hat, p


def _resighting_case(seed: int, obs_scale: float) -> tuple[dict, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    n, nf = 3, 4
    l = np.tril(rng.normal(size=(2 * nf, 2 * nf)))
    p_m = 0.05 * (l @ l.T) + 0.2 * np.ones((2 * nf, 2 * nf)) + 0.01 * np.eye(2 * nf)
    sys = {'n': n, 'p_m': p_m, 'm_hat': rng.normal(size=2 * nf), 'f': np.eye(n) + 0.1 * rng.normal(size=(n, n)),
           'q': spd(rng, n, 0.01), 'h': [rng.normal(size=(4, n)) for _ in range(3)],
           'g': [np.eye(4) + 0.2 * rng.normal(size=(4, 4)) for _ in range(3)],
           'cols': [np.arange(4), np.arange(4, 8), np.arange(4)],
           'mu0': rng.normal(size=n), 'p0': spd(rng, n, 0.5), 'r': [spd(rng, 4, obs_scale) for _ in range(3)]}
    blocks = [sys['p0'], sys['q'], sys['q'], p_m] + sys['r']
    cov = np.zeros((sum(b.shape[0] for b in blocks),) * 2)
    i = 0
    for b in blocks:
        cov[i:i + b.shape[0], i:i + b.shape[0]] = b
        i += b.shape[0]
    mean = np.r_[sys['mu0'], np.zeros(2 * n), sys['m_hat'], np.zeros(12)]
    w, v = np.linalg.eigh(cov)  # a square root L Lᵀ = cov (PSD: the ε blocks are 0 without observation noise)
    return sys, mean, v * np.sqrt(np.clip(w, 0.0, None))


def _filter_and_true_covariance(sys, mean, chol, track, variant):
    """The filter's P and its error's exact covariance (the filter is affine in the data, so the
    error's covariance follows from running it on the prior's Cholesky columns)."""
    x_true, x_hat, p = _resighting_run(mean, sys, track, variant)
    e0 = x_true - x_hat
    cols_e = [(lambda out: out[0] - out[1])(_resighting_run(mean + chol[:, j], sys, track, variant)) - e0
              for j in range(mean.size)]
    return p, sum(np.outer(c, c) for c in cols_e)


def test_md_update_with_map_cross_is_consistent_when_a_feature_is_seen_again_after_a_gap():
    """Features paired at k=0, others at k=1, the first ones again at k=2 (a lost message, a gap in view).

    The MD-EKF difference at k=2 regresses on the k=1 features only, so the k=0 features' map error
    enters r_2 as new information although the state absorbed it at k=0. With ``map_cross`` the
    state-map cross-covariance accounts for it: without observation noise, P equals the error's exact
    covariance; the paper's update (no cross-covariance) reports a covariance smaller than its
    error's in some direction (over-confident).
    """
    for seed in (5, 17, 23):
        sys, mean, chol = _resighting_case(seed, 0.0)
        p, true_cov = _filter_and_true_covariance(sys, mean, chol, True, 'paper')
        np.testing.assert_allclose(p, true_cov, atol=1e-9)
        p, true_cov = _filter_and_true_covariance(sys, mean, chol, False, 'paper')
        assert np.linalg.eigvalsh(p - true_cov).min() < -1e-3 * np.trace(true_cov)


def test_md_update_consider_variant_is_exact_with_observation_noise_at_every_step():
    """The same three steps with white observation noise at each: r_k holds -Λ ε_{k-1}, and the state
    error is correlated with ε_{k-1} through the k-1 gain (Cov = -F K R). 'consider' keeps ε_{k-1} at
    its prior and adds that cross-covariance: with map_cross its P is the error's exact covariance.
    'previous_noise' (no cross-covariance) is over-confident: its P is below the true covariance by
    more than 10 % in some direction (measured 25-32 % on these seeds)."""
    for seed in (5, 17, 23):
        sys, mean, chol = _resighting_case(seed, 0.3)
        p, true_cov = _filter_and_true_covariance(sys, mean, chol, True, 'consider')
        np.testing.assert_allclose(p, true_cov, atol=1e-9)
        p, true_cov = _filter_and_true_covariance(sys, mean, chol, True, 'previous_noise')
        whitened = np.linalg.solve(np.linalg.cholesky(true_cov), np.linalg.solve(np.linalg.cholesky(true_cov), p).T)
        assert np.linalg.eigvalsh(0.5 * (whitened + whitened.T)).min() < 0.9
