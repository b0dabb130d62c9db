"""FormationFilter behaviour: failure results instead of NaN, missing robots and changing paired sets."""
import numpy as np

from formation_localization.core import scenario as sc
from formation_localization.core.association import stack_observations
from formation_localization.core.features import StochasticMap
from formation_localization.core.filters import FILTERS, FormationFilter, Pairings, nees


def test_non_spd_result_is_an_error_and_leaves_the_state_unchanged():
    good = sc.synthetic_corridor_map(length=20.0)
    bad_cov = good.joint_covariance.copy()
    bad_cov[:] = np.nan
    traj = sc.formation_trajectory(3, 5)
    rng = np.random.default_rng(0)
    obs = stack_observations(sc.observe(traj.states[1], good.features, rng))
    for name in FILTERS:
        filt = FormationFilter(name, traj.states[1], np.eye(9) * 1e-2, StochasticMap(good.features, bad_cov))
        x, p = filt.x.copy(), filt.p.copy()
        res = filt.update(Pairings.from_association(obs, obs.features.ids.astype(int)))
        assert not res.ok and res.reason
        np.testing.assert_array_equal(filt.x, x)
        np.testing.assert_array_equal(filt.p, p)


def test_md_ekf_survives_missing_robots_and_changing_sets():
    """Robots drop out at random steps, so features enter and leave the paired set; the MD-EKF stays sane."""
    stochastic_map = sc.synthetic_corridor_map(length=40.0)
    traj = sc.formation_trajectory(3, 80)
    q_u = sc.odometry_covariances(3)
    rng = np.random.default_rng(4)
    truth = sc.sample_true_map(stochastic_map, rng)
    p0 = np.diag(np.tile([0.05 ** 2, 0.05 ** 2, 0.02 ** 2], 3))
    filt = FormationFilter('md_ekf', traj.states[0], p0, stochastic_map)
    modes, nees_values = [], []
    for k in range(80):
        odo = traj.increments[k] + rng.normal(0, 1, (3, 3)) * np.sqrt(np.diagonal(q_u, axis1=1, axis2=2))
        assert filt.predict(odo, q_u).ok
        per_robot = sc.observe(traj.states[k + 1], truth, rng)
        for i in range(3):
            if rng.random() < 0.3:
                per_robot[i] = None  # this robot's observations did not arrive
        if k % 7 == 3:
            per_robot = [None, None, None]  # nobody: prediction only, F and Q accumulate
        obs = stack_observations(per_robot)
        res = filt.update(Pairings.from_association(obs, obs.features.ids.astype(int)))
        assert res.ok, res.reason
        modes.append(res.mode)
        nees_values.append(nees(traj.states[k + 1], filt.x, filt.p))
    assert modes[0] == 'plain' and 'differenced' in modes and 'none' in modes
    assert np.all(np.isfinite(nees_values))
    # one run, 9 dof: the time mean of NEES stays far from divergence (chi2(9) mean 9)
    assert np.mean(nees_values) < 30
