"""Mission evaluation (core/evaluation.py): NEES, chi-square bounds, errors, clearance, shape."""
import math

import numpy as np
import pytest

from formation_control.core import formation_model, se2
from formation_sim.core import evaluation


def test_nees_of_a_known_error():
    cov = np.diag([0.04, 0.01, 0.0025])          # sigma 0.2 m, 0.1 m, 0.05 rad
    error = np.array([0.2, -0.2, 0.1])           # 1, 2 and 2 sigma
    assert evaluation.nees(error, cov) == pytest.approx(1.0 + 4.0 + 4.0)


def test_nees_uses_the_correlation():
    cov = np.array([[1.0, 0.9], [0.9, 1.0]])
    along = evaluation.nees(np.array([1.0, 1.0]), cov)    # along the correlation: cheap
    across = evaluation.nees(np.array([1.0, -1.0]), cov)  # against it: expensive
    assert along == pytest.approx(2.0 / 1.9)
    assert across == pytest.approx(2.0 / 0.1)


def test_chi2_bounds_match_facts():
    # FACTS.md: n=3, N=50 -> [2.360, 3.716]; n=3, N=20 -> [2.024, 4.165]; n=2, N=50 -> [1.484, 2.591]
    for dof, runs, lo, hi in [(3, 50, 2.360, 3.716), (3, 20, 2.024, 4.165), (2, 50, 1.484, 2.591)]:
        low, high = evaluation.chi2_bounds(dof, runs)
        assert low == pytest.approx(lo, abs=1e-3) and high == pytest.approx(hi, abs=1e-3)
    # one run of a 9-dimensional state (3 robots): the 97.5 % quantile of chi2(9)
    assert evaluation.chi2_bounds(9, 1)[1] == pytest.approx(19.023, abs=1e-3)


def test_nees_of_consistent_gaussian_errors_is_inside_the_bounds():
    rng = np.random.default_rng(3)
    a = rng.normal(size=(6, 6))
    cov = a @ a.T + 0.1 * np.eye(6)
    errors = rng.multivariate_normal(np.zeros(6), cov, size=200)
    mean = np.mean([evaluation.nees(e, cov) for e in errors])
    low, high = evaluation.chi2_bounds(6, 200)   # 95 % two-sided: fails 5 % of seeds, fixed seed here
    assert low <= mean <= high
    # an over-confident filter (covariance 4x too small) is outside
    assert np.mean([evaluation.nees(e, cov / 4) for e in errors]) > high


def test_leader_centric_error_recovers_a_known_offset():
    truth = np.array([[3.0, 1.0, 0.5], [1.5, 2.0, 0.4], [2.0, -0.5, 3.1]])
    x_true, _ = formation_model.leader_centric_from_absolute(truth)
    delta = np.array([0.1, -0.05, 0.02, 0.03, 0.01, -0.01, -0.02, 0.04, 0.2])
    estimate = x_true + delta
    estimate[8] = se2.wrap_angle(estimate[8])   # 3.1 + 0.2 wraps to about -2.98
    assert np.allclose(evaluation.leader_centric_error(estimate, truth), delta)


def test_shape_error_zero_in_slots_and_known_when_displaced():
    offsets = np.array([[-1.3, 0.75], [-1.3, -0.75]])
    leader = np.array([5.0, 2.0, math.pi / 3])
    slots = np.c_[offsets, np.zeros(2)]
    followers = se2.compose(leader, slots)
    poses = np.vstack([leader, followers])
    assert evaluation.shape_error(poses, offsets) == pytest.approx(0.0, abs=1e-12)
    moved = se2.compose(leader, slots + np.array([[0.3, 0.0, 0.0], [0.0, -0.4, 0.0]]))
    rms = math.sqrt((0.3 ** 2 + 0.4 ** 2) / 2)
    assert evaluation.shape_error(np.vstack([leader, moved]), offsets) == pytest.approx(rms)


def test_distances_length_and_clearance():
    segments = np.array([[0.0, 0.0, 10.0, 0.0], [0.0, 3.0, 10.0, 3.0]])
    points = np.array([[5.0, 1.0], [-3.0, 0.0], [5.0, 2.5]])
    assert np.allclose(evaluation.points_to_segments_distance(points, segments), [1.0, 3.0, 0.5])
    assert evaluation.min_clearance(points, segments, 0.4) == pytest.approx(0.1)
    assert evaluation.path_length(np.array([[0, 0], [3, 4], [3, 5]])) == pytest.approx(6.0)
    assert evaluation.path_length(np.zeros((1, 2))) == 0.0
    assert evaluation.min_clearance(np.zeros((0, 2)), segments, 0.4) == math.inf
    gap, k = evaluation.closest_approach(points, segments, 0.4)
    assert k == 2 and gap == pytest.approx(0.1)
    assert evaluation.closest_approach(np.zeros((0, 2)), segments, 0.4) == (math.inf, -1)


def test_contact_gaps_name_the_wall_and_the_pair_in_contact():
    wall = np.array([[0.0, 1.0, 10.0, 1.0]])                     # y = 1
    names = ['robot0', 'robot1', 'robot2']
    positions = np.array([[1.0, 0.55], [5.0, -2.0], [5.7, -2.0]])  # robot0 0.05 from the wall, 1 and 2 overlapping
    gaps = evaluation.contact_gaps(names, positions, wall, 0.4)
    assert gaps[0][:2] == ('robot1', 'robot2') and gaps[0][2] == pytest.approx(0.7 - 0.8)
    assert gaps[1][:2] == ('robot0', 'wall') and gaps[1][2] == pytest.approx(0.45 - 0.4)
    assert len(gaps) == 3 + 3 and [g[2] for g in gaps] == sorted(g[2] for g in gaps)


def test_scored_samples_keep_every_field_of_every_state_in_88_bytes():
    from formation_sim.core.evaluation import SAMPLE_FIELDS, ScoredSamples
    samples = ScoredSamples()
    assert len(samples) == 0 and samples.column('nees').shape == (0,)
    for k in range(5):
        samples.append(**{name: 100 * k + i for i, name in enumerate(SAMPLE_FIELDS)})
    assert len(samples) == 5
    np.testing.assert_array_equal(samples.column('t'), [0, 100, 200, 300, 400])
    np.testing.assert_array_equal(samples.columns('sigma1_theta', 'nees')[3], [309, 301])
    assert samples._data.buffer_info()[1] * samples._data.itemsize == 5 * 88
    with pytest.raises(KeyError):
        samples.append(t=1.0)  # a state missing its other fields is not half stored
    assert len(samples) == 5
