"""Prior map builder: SPD joint covariance, uncertainty growing with distance, correlations."""
import numpy as np
import pytest
from scipy import stats

from formation_localization.core.features import LINE, POINT, load_map_npz, validate_stochastic_map

from formation_sim.core.prior_map import (build_prior_map, corner_points, feature_pose_jacobian,
                                          segment_line_params, wrap_line_error)
from formation_sim.core.world import load_world

from conftest import MAPS, SHIPPED, WORLDS


@pytest.fixture(scope='module')
def office():
    world = load_world(WORLDS / 'office_door.yaml')
    return world, build_prior_map(world, seed=1)


def position_std(result):
    """Per-feature position std [m]: rho std for lines, radial std for points."""
    f = result.stochastic_map.features
    std = np.sqrt(np.diagonal(result.stochastic_map.joint_covariance)).reshape(-1, 2)
    return np.where(f.types == LINE, std[:, 0], np.hypot(std[:, 0], std[:, 1]))


def test_joint_covariance_symmetric_positive_definite(office):
    _, result = office
    cov = result.stochastic_map.joint_covariance
    np.testing.assert_array_equal(cov, cov.T)
    assert np.linalg.eigvalsh(cov).min() > 0.0
    validate_stochastic_map(result.stochastic_map)
    # diagonal blocks repeat the joint covariance
    f = result.stochastic_map.features
    np.testing.assert_allclose(f.covariances[3], cov[6:8, 6:8])


def test_uncertainty_grows_with_distance_fig3a(office):
    world, result = office
    std = position_std(result)
    rho, _ = stats.spearmanr(result.mapped_distance, std)
    assert rho > 0.8
    near = std[result.mapped_distance <= 5.0]
    # Fig. 3a: sharp near the base frame, blurred far away (door jambs, ~32 m of mapping)
    f = result.stochastic_map.features
    jambs = [i for i in range(len(f)) if f.types[i] == POINT and
             np.min(np.hypot(*(result.true_params[i] - world.door('door').segment.reshape(2, 2)).T)) < 1e-6]
    assert len(jambs) == 2
    assert np.median(near) < 0.02 and np.max(near) < 0.05
    assert np.min(std[jambs]) > 0.15


def test_neighbouring_features_strongly_correlated(office):
    _, result = office
    f = result.stochastic_map.features
    cov = result.stochastic_map.joint_covariance
    sd = np.sqrt(np.diagonal(cov))
    corr = cov / np.outer(sd, sd)
    pts = np.flatnonzero((f.types == POINT) & (result.mapped_distance > 15.0))
    checked = 0
    for i in pts:
        for j in pts:
            if i < j and np.hypot(*(result.true_params[i] - result.true_params[j])) < 3.5:
                # the two jambs / neighbouring corners, seen from nearby poses: x with x, y with y
                assert corr[2 * i, 2 * j] > 0.5 and corr[2 * i + 1, 2 * j + 1] > 0.5
                checked += 1
    assert checked >= 3


def test_ignoring_correlations_is_overconfident(office):
    """The mean error of collinear far wall pieces is far more uncertain than a diagonal model says."""
    _, result = office
    f = result.stochastic_map.features
    cov = result.stochastic_map.joint_covariance
    # pieces of corridor C's west wall (x = 22.5): rho components
    idx = [2 * i for i in range(len(f)) if f.types[i] == LINE and abs(result.true_params[i, 0] - 22.5) < 1e-6
           and abs(np.sin(result.true_params[i, 1])) < 1e-6]
    assert len(idx) >= 2
    w = np.full(len(idx), 1.0 / len(idx))
    full = w @ cov[np.ix_(idx, idx)] @ w
    diag = w @ np.diag(np.diagonal(cov)[idx]) @ w
    assert full > 1.5 * diag


def test_deterministic_for_seed_and_seed_changes_draw():
    world = load_world(WORLDS / 'office_door_opens.yaml')
    a = build_prior_map(world, 7).stochastic_map
    b = build_prior_map(world, 7).stochastic_map
    c = build_prior_map(world, 8).stochastic_map
    np.testing.assert_array_equal(a.features.params, b.features.params)
    np.testing.assert_array_equal(a.joint_covariance, b.joint_covariance)
    np.testing.assert_array_equal(a.joint_covariance, c.joint_covariance)
    assert np.abs(a.features.params - c.features.params).max() > 1e-4


def test_map_error_consistent_with_covariance():
    """NEES of the drawn map error over 20 seeds: mean inside the two-sided 99 % chi-square bounds."""
    world = load_world(WORLDS / 'office_door.yaml')
    nees = []
    for seed in range(20):
        r = build_prior_map(world, seed)
        m = r.stochastic_map
        e = wrap_line_error(m.features.params, r.true_params, m.features.types).reshape(-1)
        nees.append(e @ np.linalg.solve(m.joint_covariance, e))
    dof = len(e)
    n = len(nees)
    lo, hi = stats.chi2.ppf([0.005, 0.995], n * dof) / n
    assert lo < np.mean(nees) < hi


@pytest.mark.parametrize('name', SHIPPED)
def test_committed_maps_match_builder(name):
    """maps/<world>.npz is what build_prior_map writes for seed 1 (catches stale maps)."""
    stored, seed, source = load_map_npz(str(MAPS / f'{name}.npz'))
    assert seed == 1 and f'world={name}' in source
    fresh = build_prior_map(load_world(WORLDS / f'{name}.yaml'), seed).stochastic_map
    np.testing.assert_allclose(stored.features.params, fresh.features.params, atol=1e-12)
    np.testing.assert_allclose(stored.joint_covariance, fresh.joint_covariance, atol=1e-15)


def test_corner_points_known_answer():
    # an L corner, a T junction, a nearly collinear joint (5 deg: not a corner), free ends
    segs = np.array([[0, 0, 4, 0], [4, 0, 4, 3],          # L at (4, 0)
                     [0, 2, 2, 2],                          # ends at (2, 2) on nothing: free end
                     [2, -3, 2, 0],                         # T on the first segment at (2, 0)
                     [10, 0, 14, 0], [14, 0, 18, 4 * np.tan(np.radians(5))]], dtype=float)
    corners = corner_points(segs, 30.0)
    found = {tuple(np.round(c, 6)) for c in corners}
    assert (4.0, 0.0) in found and (2.0, 0.0) in found and (2.0, 2.0) in found
    assert (0.0, 0.0) in found and (0.0, 2.0) in found and (2.0, -3.0) in found  # free ends
    assert (14.0, 0.0) not in found and (10.0, 0.0) in found


def test_line_params_known_answer():
    p = segment_line_params(np.array([[1.0, -5.0, 1.0, 5.0], [5.0, 2.0, -5.0, 2.0], [-3.0, 1.0, -3.0, -1.0]]))
    np.testing.assert_allclose(p, [[1.0, 0.0], [2.0, np.pi / 2], [3.0, np.pi]], atol=1e-12)


def test_feature_pose_jacobian_finite_difference():
    pose = np.array([1.0, -2.0, 0.4])
    point = np.array([3.0, 1.0])
    line = np.array([2.5, 0.7])

    def point_in_map(p):
        z = np.array([np.cos(pose[2]) * (point[0] - pose[0]) + np.sin(pose[2]) * (point[1] - pose[1]),
                      -np.sin(pose[2]) * (point[0] - pose[0]) + np.cos(pose[2]) * (point[1] - pose[1])])
        c, s = np.cos(p[2]), np.sin(p[2])
        return p[:2] + np.array([c * z[0] - s * z[1], s * z[0] + c * z[1]])

    def line_in_map(p):
        a_r = line[1] - pose[2]
        r_r = line[0] - pose[0] * np.cos(line[1]) - pose[1] * np.sin(line[1])
        a = a_r + p[2]
        return np.array([r_r + p[0] * np.cos(a) + p[1] * np.sin(a), a])

    for f, kind, fn in ((point, POINT, point_in_map), (line, LINE, line_in_map)):
        jac = feature_pose_jacobian(kind, f, pose)
        num = np.zeros((2, 3))
        for k in range(3):
            d = np.zeros(3)
            d[k] = 1e-6
            num[:, k] = (fn(pose + d) - fn(pose - d)) / 2e-6
        np.testing.assert_allclose(jac, num, atol=1e-6)


def test_plain_ekf_ignoring_map_correlation_is_overconfident(office):
    """A robot (2-D position) re-observes the 4 uncertain corners around the door for 20 scans.

    The map error is one fixed draw from the joint covariance (like the real prior map).
    A plain EKF that treats each map marginal as white measurement noise ends far outside the
    99 % NEES bounds; the estimator that accounts for the fixed, correlated error is consistent.
    """
    world, result = office
    f = result.stochastic_map.features
    door_mid = world.door('door').segment.reshape(2, 2).mean(axis=0)
    pts = [i for i in range(len(f)) if f.types[i] == POINT and np.hypot(*(result.true_params[i] - door_mid)) < 2.0]
    assert len(pts) == 4  # two jambs, two T-junctions of corridor C
    idx = np.concatenate([[2 * i, 2 * i + 1] for i in pts])
    p_map = result.stochastic_map.joint_covariance[np.ix_(idx, idx)]
    k, scans, sigma, trials = len(pts), 20, 0.01, 300
    rng = np.random.default_rng(2)
    h = np.tile(-np.eye(2), (k, 1))  # z = p - x
    r_plain = np.kron(np.eye(k), np.eye(2)) * sigma ** 2 + np.diag(np.diagonal(p_map))
    for i in range(k):  # keep each feature's own 2x2 block, drop cross-feature terms
        r_plain[2 * i:2 * i + 2, 2 * i:2 * i + 2] = p_map[2 * i:2 * i + 2, 2 * i:2 * i + 2] + sigma ** 2 * np.eye(2)
    nees_plain, nees_correct = [], []
    ones = np.tile(np.eye(2), (1, k)) / k
    p_correct = ones @ p_map @ ones.T + sigma ** 2 / (k * scans) * np.eye(2)
    for _ in range(trials):
        e = rng.multivariate_normal(np.zeros(2 * k), p_map)
        x_true = np.zeros(2)
        x, p = np.zeros(2), np.eye(2) * 100.0
        z_sum = np.zeros(2 * k)
        for _ in range(scans):
            z = -np.tile(x_true, k) + sigma * rng.standard_normal(2 * k)  # true corners at the origin
            z_sum += z
            innovation = z - (e - np.tile(x, k))  # predicted with the map's (erroneous) corners
            s = h @ p @ h.T + r_plain
            gain = p @ h.T @ np.linalg.inv(s)
            x, p = x + gain @ innovation, (np.eye(2) - gain @ h) @ p
        err = x - x_true
        nees_plain.append(err @ np.linalg.solve(p, err))
        x_c = ones @ (e - z_sum / scans)
        nees_correct.append((x_c - x_true) @ np.linalg.solve(p_correct, x_c - x_true))
    lo, hi = stats.chi2.ppf([0.005, 0.995], 2 * trials) / trials
    assert np.mean(nees_plain) > 5 * hi
    assert lo < np.mean(nees_correct) < hi
