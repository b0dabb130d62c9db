"""Leader-centric formation model: known answers, invariants, finite-difference Jacobians."""
import numpy as np

from formation_control.core import formation_model as fm
from formation_control.core import se2


def numeric_jacobian(fun, x, eps=1e-6):
    """Central differences of fun at x, angle entries (every third) wrapped."""
    x = np.asarray(x, dtype=float)
    cols = []
    for i in range(x.size):
        d = np.zeros_like(x)
        d[i] = eps
        diff = fun(x + d) - fun(x - d)
        diff[2::3] = se2.wrap_angle(diff[2::3])
        cols.append(diff / (2 * eps))
    return np.stack(cols, axis=1)


def random_formation(rng, m):
    return np.concatenate([rng.uniform(-5, 5, 3)] + [rng.uniform(-2, 2, 3) for _ in range(m - 1)])


def test_propagation_matches_absolute_motion():
    rng = np.random.default_rng(11)
    x = random_formation(rng, 3)
    u = rng.uniform(-0.3, 0.3, (3, 3))
    abs_before, _ = fm.absolute_poses(x)
    abs_after_expected = se2.compose(abs_before, u)
    abs_after, _ = fm.absolute_poses(fm.propagate_formation(x, u))
    np.testing.assert_allclose(abs_after, abs_after_expected, atol=1e-12)


def test_motion_jacobians_match_finite_differences():
    rng = np.random.default_rng(12)
    for m in (1, 2, 3, 5):
        x = random_formation(rng, m)
        u = rng.uniform(-0.3, 0.3, (m, 3))
        f, g = fm.formation_motion_jacobians(x, u)
        np.testing.assert_allclose(f, numeric_jacobian(lambda v: fm.propagate_formation(v, u), x), atol=1e-6)
        np.testing.assert_allclose(
            g, numeric_jacobian(lambda v: fm.propagate_formation(x, v.reshape(m, 3)), u.reshape(-1)), atol=1e-6)
        off_diagonal = f.copy()
        for i in range(m):
            off_diagonal[3 * i:3 * i + 3, 3 * i:3 * i + 3] = 0
        assert np.all(off_diagonal == 0), 'F must be block diagonal (paper eq. 2)'


def test_absolute_and_leader_centric_round_trip_with_covariance():
    rng = np.random.default_rng(13)
    x = random_formation(rng, 4)
    a = rng.normal(size=(12, 12))
    p = a @ a.T * 0.01 + np.eye(12) * 1e-4
    poses, cov_abs = fm.absolute_poses(x, p)
    x_back, p_back = fm.leader_centric_from_absolute(poses, cov_abs)
    np.testing.assert_allclose(x_back, x, atol=1e-12)
    np.testing.assert_allclose(p_back, p, atol=1e-10)
    np.testing.assert_allclose(fm.jacobian_absolute_poses(x),
                               numeric_jacobian(lambda v: fm.absolute_poses(v)[0].reshape(-1), x), atol=1e-6)


def test_process_noise_is_symmetric_psd_and_matches_monte_carlo():
    rng = np.random.default_rng(14)
    x = random_formation(rng, 3)
    u = rng.uniform(-0.2, 0.2, (3, 3))
    q_u = np.stack([np.diag([1e-4, 4e-5, 2e-4])] * 3)
    q = fm.formation_process_noise(x, u, q_u)
    assert np.allclose(q, q.T) and np.linalg.eigvalsh(q).min() > -1e-15
    samples = np.array([fm.propagate_formation(x, u + rng.multivariate_normal(np.zeros(3), q_u[0], size=3))
                        for _ in range(20000)])
    mc = np.cov(samples.T)
    # 20000 samples: relative standard error of a variance ~ sqrt(2/20000) = 1 %; 10 % is > 5 sigma.
    np.testing.assert_allclose(np.diag(mc), np.diag(q), rtol=0.1)
