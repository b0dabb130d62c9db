"""Measurement model (paper eqs. 4-5): known answers and finite-difference Jacobians."""
import numpy as np

from formation_control.core.se2 import wrap_angle
from formation_localization.core.features import LINE, POINT
from formation_localization.core.measurement import (features_in_parent_frame, features_in_robot_frame,
                                                     implicit_measurement, linearized_measurement)


def numeric(fun, x, eps=1e-6, angle_rows=(1,)):
    cols = []
    for i in range(x.size):
        d = np.zeros_like(x)
        d[i] = eps
        diff = fun(x + d) - fun(x - d)
        for r in angle_rows:
            diff[r] = wrap_angle(diff[r])
        cols.append(diff / (2 * eps))
    return np.stack(cols, axis=1)


def random_case(rng, m=3):
    x = np.concatenate([rng.uniform(-3, 3, 3)] + [np.r_[rng.uniform(-2, 2, 2), rng.uniform(-1, 1)]
                                                   for _ in range(m - 1)])
    return x


def test_point_and_line_known_answer():
    pose = np.array([[1.0, 2.0, np.pi / 2]])
    h, _, _ = features_in_robot_frame(pose, np.array([POINT]), np.array([[1.0, 5.0]]))
    np.testing.assert_allclose(h, [[3.0, 0.0]], atol=1e-12)
    # line y = 5 (alpha = pi/2, rho = 5) seen from (1, 2, pi/2): 3 m straight ahead
    h, _, _ = features_in_robot_frame(pose, np.array([LINE]), np.array([[5.0, np.pi / 2]]))
    np.testing.assert_allclose(h, [[3.0, 0.0]], atol=1e-12)
    # line y = 1 lies behind: flipped to rho >= 0
    h, _, _ = features_in_robot_frame(pose, np.array([LINE]), np.array([[1.0, np.pi / 2]]))
    np.testing.assert_allclose(h, [[1.0, np.pi]], atol=1e-12)


def test_parent_frame_inverts_robot_frame():
    rng = np.random.default_rng(3)
    for t in (POINT, LINE):
        for _ in range(50):
            pose = np.r_[rng.uniform(-4, 4, 2), rng.uniform(-np.pi, np.pi)][None]
            y = np.array([[rng.uniform(0.5, 6), rng.uniform(-np.pi, np.pi)]]) if t == LINE else rng.uniform(-6, 6, (1, 2))
            h, _, _ = features_in_robot_frame(pose, np.array([t]), y)
            back, _, _ = features_in_parent_frame(pose, np.array([t]), h)
            d = back - y
            d[:, 1] = wrap_angle(d[:, 1]) if t == LINE else d[:, 1]
            np.testing.assert_allclose(d, 0, atol=1e-9)


def test_jacobians_match_finite_differences():
    rng = np.random.default_rng(5)
    for trial in range(40):
        m = 3
        x = random_case(rng, m)
        robot = np.array([trial % m])
        t = np.array([POINT if trial % 2 else LINE])
        y_f = rng.uniform(-6, 6, (1, 2)) if t[0] == POINT else np.array([[rng.uniform(3, 8), rng.uniform(-np.pi, np.pi)]])
        y_e = rng.normal(0, 0.1, (1, 2))
        rows = () if t[0] == POINT else (1,)

        def f_of_x(xx):
            return -linearized_measurement(xx, robot, t, y_f, y_e)[0][0]

        def f_of_yf(yy):
            return -linearized_measurement(x, robot, t, yy[None], y_e)[0][0]

        def f_of_ye(yy):
            return -linearized_measurement(x, robot, t, y_f, yy[None])[0][0]

        nu, h_r, g_f, h_e = linearized_measurement(x, robot, t, y_f, y_e)
        np.testing.assert_allclose(h_r[0], numeric(f_of_x, x, angle_rows=rows), atol=1e-6)
        np.testing.assert_allclose(g_f[0], numeric(f_of_yf, y_f[0], angle_rows=rows), atol=1e-6)
        np.testing.assert_allclose(h_e[0], numeric(f_of_ye, y_e[0], angle_rows=rows), atol=1e-6)


def test_parent_frame_jacobians_match_finite_differences():
    rng = np.random.default_rng(8)
    for t in (POINT, LINE):
        for _ in range(20):
            pose = np.r_[rng.uniform(-3, 3, 2), rng.uniform(-np.pi, np.pi)]
            y = np.array([rng.uniform(1, 5), rng.uniform(-np.pi, np.pi)]) if t == LINE else rng.uniform(-4, 4, 2)
            rows = (1,) if t == LINE else ()
            _, gp, gy = features_in_parent_frame(pose[None], np.array([t]), y[None])
            fp = numeric(lambda p: features_in_parent_frame(p[None], np.array([t]), y[None])[0][0], pose, angle_rows=rows)
            fy = numeric(lambda q: features_in_parent_frame(pose[None], np.array([t]), q[None])[0][0], y, angle_rows=rows)
            np.testing.assert_allclose(gp[0], fp, atol=1e-6)
            np.testing.assert_allclose(gy[0], fy, atol=1e-6)


def test_implicit_measurement_wraps_line_angle():
    f = implicit_measurement(np.array([[1.0, 3.1]]), np.array([[1.0, -3.1]]), np.array([LINE]))
    np.testing.assert_allclose(f, [[0.0, 6.2 - 2 * np.pi]], atol=1e-12)


def test_line_through_the_robot_origin_gives_a_small_residual_not_pi():
    """rho ~ 0: the observation may come as (rho, alpha) or (-rho, alpha + pi); both give small residuals."""
    x = np.array([0.0, 0.02, 0.0])  # robot 2 cm above the line y = 0 (alpha = -pi/2, rho = 0 in B)
    line = np.array([[0.0, np.pi / 2]])
    for y_e in ([[0.02, -np.pi / 2]], [[0.01, np.pi / 2]]):  # consistent with it, and the other branch
        nu, h_r, g_f, _ = linearized_measurement(x, np.array([0]), np.array([LINE]), line, np.array(y_e))
        assert np.abs(nu[0, 1]) < 0.1 and np.abs(nu[0, 0]) < 0.05

        def f_of_x(xx):
            return -linearized_measurement(xx, np.array([0]), np.array([LINE]), line, np.array(y_e))[0][0]

        np.testing.assert_allclose(h_r[0], numeric(f_of_x, x, eps=1e-7), atol=1e-5)
