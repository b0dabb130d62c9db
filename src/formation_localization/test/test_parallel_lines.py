"""Parallel map lines share their position Jacobian's direction (core.parallel_lines)."""
import numpy as np
import pytest

from formation_localization.core.features import LINE, POINT, FeatureSet, StochasticMap
from formation_localization.core.filters import FormationFilter, Pairings
from formation_localization.core.measurement import linearized_measurement
from formation_localization.core.parallel_lines import jacobian_line_angles, parallel_line_groups

SIGMA_ALPHA = 0.01  # [rad]


def _map(types, params, sigma_alpha=SIGMA_ALPHA, sigma_rho=0.01, correlation=0.0):
    """Map with independent features (angle correlation ``correlation`` between all lines)."""
    n = len(types)
    joint = np.zeros((2 * n, 2 * n))
    for i in range(n):
        joint[2 * i, 2 * i] = sigma_rho ** 2 if types[i] == LINE else 0.01 ** 2
        joint[2 * i + 1, 2 * i + 1] = sigma_alpha ** 2 if types[i] == LINE else 0.01 ** 2
    lines = [i for i in range(n) if types[i] == LINE]
    for i in lines:
        for j in lines:
            if i != j:
                joint[2 * i + 1, 2 * j + 1] = correlation * sigma_alpha ** 2
    covs = np.array([joint[2 * i:2 * i + 2, 2 * i:2 * i + 2] for i in range(n)])
    return StochasticMap(FeatureSet(np.array(types), np.array(params, float), covs), joint)


def test_groups_follow_the_angle_test_mod_pi():
    # 0 and 1: 1.0 sigma apart (their difference has sigma sqrt(2) * 0.01); 2 is perpendicular;
    # 3 is parallel to 0 and 1 with its normal the other way (alpha + pi); 4 is a point
    d = 1.0 * np.sqrt(2) * SIGMA_ALPHA
    m = _map([LINE, LINE, LINE, LINE, POINT],
             [[1.0, 0.5 * np.pi], [2.0, 0.5 * np.pi + d], [3.0, 0.0], [1.5, -0.5 * np.pi + 0.3 * d], [4.0, 5.0]])
    labels = parallel_line_groups(m.features.types, m.features.params, m.joint_covariance, 3.0)
    assert labels[0] == labels[1] == labels[3] != labels[2]
    assert labels[4] == -1
    angles = jacobian_line_angles(m.features.types, m.features.params, m.joint_covariance, 3.0)
    # one direction (mod pi) for the group, each line keeping its own orientation
    mean = 0.5 * np.pi + (d + 0.3 * d) / 3
    np.testing.assert_allclose(angles[[0, 1]], [mean, mean], atol=1e-12)
    np.testing.assert_allclose(angles[3], mean - np.pi, atol=1e-12)
    assert angles[2] == 0.0 and angles[4] == 5.0  # alone: its own; a point: untouched
    # a tighter test separates 0 and 1 (1.0 sigma apart)
    labels = parallel_line_groups(m.features.types, m.features.params, m.joint_covariance, 0.5)
    assert labels[0] != labels[1]


def test_correlated_angles_make_a_small_difference_significant():
    # 0.05 rad apart: indistinguishable with independent 0.05 rad errors, distinguishable when the
    # errors are 0.999 correlated (sigma of the difference 0.0032 rad)
    params = [[1.0, 0.0], [2.0, 0.05]]
    free = _map([LINE, LINE], params, sigma_alpha=0.05)
    tied = _map([LINE, LINE], params, sigma_alpha=0.05, correlation=0.999)
    assert len(set(parallel_line_groups(free.features.types, free.features.params, free.joint_covariance, 3.0))) == 1
    assert len(set(parallel_line_groups(tied.features.types, tied.features.params, tied.joint_covariance, 3.0))) == 2


def test_complete_linkage_does_not_chain_distinguishable_lines():
    # 0-1 and 1-2 are 2.5 sigma apart, 0-2 5 sigma: 0 and 2 never share a group
    step = 2.5 * np.sqrt(2) * SIGMA_ALPHA
    m = _map([LINE] * 3, [[1.0, 0.0], [2.0, step], [3.0, 2 * step]])
    labels = parallel_line_groups(m.features.types, m.features.params, m.joint_covariance, 3.0)
    assert labels[0] != labels[2]


def test_only_the_position_jacobian_changes():
    m = _map([LINE, LINE], [[1.5, 0.5 * np.pi], [1.5, -0.5 * np.pi + 0.01]])
    x = np.array([3.0, 0.2, 0.1])
    obs = np.array([[1.3, 0.5 * np.pi - 0.1], [1.7, -0.5 * np.pi - 0.09]])
    angles = jacobian_line_angles(m.features.types, m.features.params, m.joint_covariance, 3.0)
    nu0, h0, g0, _ = linearized_measurement(x, np.zeros(2, int), m.features.types, m.features.params, obs)
    nu1, h1, g1, _ = linearized_measurement(x, np.zeros(2, int), m.features.types, m.features.params, obs, angles)
    np.testing.assert_array_equal(nu0, nu1)
    np.testing.assert_array_equal(g0, g1)
    np.testing.assert_array_equal(h0[:, 1], h1[:, 1])  # angle rows
    # the rho rows now have exactly opposite normals (the two walls of a corridor), along-wall part 0
    np.testing.assert_allclose(h1[0, 0, :2], -h1[1, 0, :2], atol=1e-15)
    along = np.array([-np.sin(angles[0]), np.cos(angles[0])])  # the walls' shared direction
    assert np.all(np.abs(h0[:, 0, :2] @ along) > 0.004)  # own map angles: a wedge of 0.01 rad reads it
    np.testing.assert_allclose(h1[:, 0, :2] @ along, 0.0, atol=1e-15)


@pytest.mark.parametrize('name', ['ekf', 'md_ekf', 'schmidt'])
def test_a_map_wedge_gives_no_along_wall_information(name):
    """A robot standing in a corridor whose two walls' map angles differ by 1 sigma (a wedge of
    0.014 rad): with its own map angles the filter reads the along-wall position from the wedge;
    with the shared direction the along-wall variance keeps its prior exactly (prior + process
    noise: nothing in the observations holds it)."""
    rng = np.random.default_rng(3)
    wedge = np.sqrt(2) * SIGMA_ALPHA
    m = _map([LINE, LINE], [[1.5, 0.5 * np.pi], [1.5, -0.5 * np.pi + wedge]], sigma_rho=0.002)
    shared = jacobian_line_angles(m.features.types, m.features.params, m.joint_covariance, 3.0)[0]
    along = np.array([-np.sin(shared), np.cos(shared), 0.0])  # the walls' common direction
    p0 = np.diag([0.3, 0.3, 0.02]) ** 2  # isotropic in position: along and across the walls uncorrelated
    q = np.diag([1e-6, 1e-6, 1e-6])
    noise = np.array([0.002, 0.001])  # observed rho, alpha [m, rad]
    out = {}
    for sigma in (0.0, 3.0):
        filt = FormationFilter(name, np.array([0.2, 0.02, 0.01]), p0, m, parallel_line_sigma=sigma)
        for _ in range(40):
            filt.predict(np.zeros((1, 3)), q[None])
            obs = np.array([[1.5, 0.5 * np.pi], [1.5, -0.5 * np.pi]]) + rng.normal(0, noise, (2, 2))
            pr = Pairings(np.zeros(2, int), m.features.types, obs, np.array([np.diag(noise ** 2)] * 2), np.arange(2))
            assert filt.update(pr).ok
        out[sigma] = along @ filt.p @ along
    prior = along @ (p0 + 40 * q) @ along
    assert out[0.0] < 0.6 * prior          # spurious: the wedge takes 40 % of the variance or more
    assert out[3.0] == pytest.approx(prior, rel=1e-9)


def test_bad_sigma_is_refused():
    m = _map([LINE], [[1.0, 0.0]])
    with pytest.raises(ValueError, match='parallel_line_sigma'):
        FormationFilter('md_ekf', np.zeros(3), np.eye(3) * 0.01, m, parallel_line_sigma=-1.0)


def test_family_sigma_known_answers():
    from formation_localization.core.parallel_lines import family_sigma
    # Bonferroni over n(n-1)/2 pairs, two-sided: door_opens' 15 lines, the 250 m loop's 71 (md_ekf.yaml)
    assert family_sigma(15, 0.01) == pytest.approx(3.9024, abs=1e-3)
    assert family_sigma(71, 0.01) == pytest.approx(4.6101, abs=1e-3)
    assert family_sigma(2, 0.05) == pytest.approx(1.95996, abs=1e-4)  # one pair: the plain two-sided test
    assert family_sigma(1, 0.01) == 0.0 and family_sigma(40, 0.0) == 0.0
    with pytest.raises(ValueError, match='false_split'):
        family_sigma(10, 1.0)


def test_family_wise_threshold_keeps_truly_parallel_lines_together():
    # 40 truly parallel lines, independent 0.01 rad angle errors, 400 map draws (seed 3): a fixed 3 sigma
    # over their 780 pairs splits about half of the draws (191 of 400); the family-wise test at 0.01 splits at most 1 % in
    # expectation (Bonferroni is conservative). Bound: P(>= 12 of 400 | p = 0.01) < 1e-3.
    rng = np.random.default_rng(3)
    n, draws = 40, 400
    split_fixed = split_family = 0
    for _ in range(draws):
        params = np.c_[np.arange(n, dtype=float), 0.5 * np.pi + SIGMA_ALPHA * rng.standard_normal(n)]
        m = _map([LINE] * n, params)
        split_fixed += len(set(parallel_line_groups(m.features.types, m.features.params, m.joint_covariance,
                                                    3.0))) > 1
        split_family += len(set(parallel_line_groups(m.features.types, m.features.params, m.joint_covariance,
                                                     3.0, false_split=0.01))) > 1
    assert split_fixed > draws // 3, split_fixed
    assert split_family < 12, split_family


def test_family_wise_threshold_still_separates_distinct_walls():
    # 20 lines at 0 rad and 20 at 0.2 rad (20 sigma apart): two groups with the family-wise test too
    m = _map([LINE] * 40, np.c_[np.arange(40.0), np.repeat([0.0, 0.2], 20)])
    labels = parallel_line_groups(m.features.types, m.features.params, m.joint_covariance, 3.0, false_split=0.01)
    assert len(set(labels[:20])) == 1 and len(set(labels[20:])) == 1 and labels[0] != labels[20]
