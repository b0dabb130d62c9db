"""Known answers and finite-difference Jacobians of the SE(2) algebra."""
import numpy as np
import pytest

from formation_control.core import se2


def numeric_jacobian(fun, x, eps=1e-6):
    """Central finite differences of fun at x (heading differences wrapped)."""
    x = np.asarray(x, dtype=float)
    cols = []
    for i in range(x.size):
        d = np.zeros_like(x)
        d[i] = eps
        diff = fun(x + d) - fun(x - d)
        diff[2] = se2.wrap_angle(diff[2])
        cols.append(diff / (2 * eps))
    return np.stack(cols, axis=1)


def test_compose_known_answer():
    a = np.array([1.0, 2.0, np.pi / 2])
    b = np.array([1.0, 0.0, 0.0])
    np.testing.assert_allclose(se2.compose(a, b), [1.0, 3.0, np.pi / 2], atol=1e-12)


def test_inverse_is_identity_under_compose():
    rng = np.random.default_rng(3)
    poses = rng.uniform(-5, 5, size=(100, 3))
    ident = se2.compose(poses, se2.inverse(poses))
    np.testing.assert_allclose(ident, np.zeros_like(poses), atol=1e-12)


def test_wrap_angle_range():
    angles = np.linspace(-20, 20, 1001)
    w = se2.wrap_angle(angles)
    assert np.all(w > -np.pi) and np.all(w <= np.pi)
    np.testing.assert_allclose(np.cos(w), np.cos(angles), atol=1e-12)
    assert se2.wrap_angle(-np.pi) == pytest.approx(np.pi)


def test_jacobians_match_finite_differences():
    rng = np.random.default_rng(5)
    for _ in range(20):
        a, b = rng.uniform(-3, 3, 3), rng.uniform(-3, 3, 3)
        j1, j2 = se2.jacobians_compose(a, b)
        np.testing.assert_allclose(j1, numeric_jacobian(lambda v: se2.compose(v, b), a), atol=1e-6)
        np.testing.assert_allclose(j2, numeric_jacobian(lambda v: se2.compose(a, v), b), atol=1e-6)
        np.testing.assert_allclose(se2.jacobian_inverse(a), numeric_jacobian(se2.inverse, a), atol=1e-6)


def test_interpolate_pose_wraps_the_angle_and_clamps():
    stamps = np.array([0.0, 1.0])
    poses = np.array([[0.0, 0.0, np.pi - 0.1], [1.0, 2.0, -np.pi + 0.1]])
    mid = se2.interpolate_pose(stamps, poses, 0.5)
    assert np.allclose(mid[:2], [0.5, 1.0]) and np.isclose(abs(mid[2]), np.pi)
    assert np.allclose(se2.interpolate_pose(stamps, poses, -1.0), poses[0])
    assert np.allclose(se2.interpolate_pose(stamps, poses, 5.0), poses[1])
    assert se2.interpolate_pose(np.zeros(0), np.zeros((0, 3)), 0.0) is None
