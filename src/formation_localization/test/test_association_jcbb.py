"""JCBB data association on synthetic scenes with known truth: wrong-pairing rate, joint compatibility."""
import numpy as np
from scipy.stats import chi2

from formation_control.core import formation_model as fm
from formation_localization.core import scenario as sc
from formation_localization.core.association import (JC_PROBABILITY, associate, candidate_covariance,
                                                     individual_compatibility, jcbb, joint_nis,
                                                     stack_observations)
from formation_localization.core.features import LINE, FeatureSet

P_R = np.diag(np.tile([0.08 ** 2, 0.08 ** 2, 0.02 ** 2], 3))


def door_observation(pose_true, rng):
    """A closed door across the corridor (not in the map) seen by the leader: a perpendicular line."""
    x_door = pose_true[0] + rng.uniform(2.0, 4.0)
    c, s = np.cos(pose_true[2]), np.sin(pose_true[2])
    dx = x_door - pose_true[0]
    rho, alpha = c * dx, -pose_true[2]
    ends = np.array([[x_door, -1.5], [x_door, 1.5]]) - pose_true[:2]
    rot = np.array([[c, s], [-s, c]])
    e = (rot @ ends.T).T.reshape(-1)
    return FeatureSet([LINE], [[abs(rho), alpha if rho >= 0 else alpha + np.pi]],
                      [np.diag([0.01 ** 2, 0.004 ** 2])], [e], [-1])


def scene(rng, seed):
    stochastic_map = sc.synthetic_corridor_map(length=40.0, seed=seed)
    truth = sc.sample_true_map(stochastic_map, rng)
    traj = sc.formation_trajectory(3, 150)
    k = rng.integers(0, 150)
    x_true = traj.states[k]
    per_robot = sc.observe(x_true, truth, rng)
    per_robot = [FeatureSet(np.r_[fs.types, cl.types], np.r_[fs.params, cl.params],
                            np.r_[fs.covariances, cl.covariances], np.r_[fs.endpoints, cl.endpoints],
                            np.r_[fs.ids, cl.ids])
                 for fs, cl in zip(per_robot, [sc.clutter(rng, 4) for _ in range(3)])]
    door = door_observation(fm.absolute_poses(x_true)[0][0], rng)
    lead = per_robot[0]
    per_robot[0] = FeatureSet(np.r_[lead.types, door.types], np.r_[lead.params, door.params],
                              np.r_[lead.covariances, door.covariances], np.r_[lead.endpoints, door.endpoints],
                              np.r_[lead.ids, door.ids])
    x_est = x_true + np.linalg.cholesky(P_R) @ rng.standard_normal(9)
    return stochastic_map, stack_observations(per_robot), x_est


def test_wrong_pairing_rate_below_one_percent_and_hypotheses_jointly_compatible():
    rng = np.random.default_rng(2024)
    pairs = wrong = spurious = spurious_paired = missed = true_total = 0
    for trial in range(45):
        stochastic_map, obs, x_est = scene(rng, trial)
        cand = individual_compatibility(x_est, P_R, stochastic_map, obs)
        res = jcbb(cand, obs, P_R, stochastic_map)
        sel = res.pairing >= 0
        ids = obs.features.ids
        pairs += int(sel.sum())
        wrong += int(np.count_nonzero(res.pairing[sel] != ids[sel]))
        spurious += int(np.count_nonzero(ids < 0))
        spurious_paired += int(np.count_nonzero(sel & (ids < 0)))
        true_total += int(np.count_nonzero(ids >= 0))
        missed += int(np.count_nonzero(~sel & (ids >= 0)))
        # every accepted hypothesis is jointly compatible (direct evaluation, not the incremental one)
        chosen = np.array([np.nonzero((cand.obs == o) & (cand.feat == res.pairing[o]))[0][0]
                           for o in np.nonzero(sel)[0]], dtype=int)
        s_all = candidate_covariance(cand, obs, P_R, stochastic_map)
        direct = joint_nis(cand, chosen, s_all)
        assert abs(direct - res.joint_nis) < 1e-6 * max(1.0, direct)
        assert direct < chi2.ppf(JC_PROBABILITY, 2 * chosen.size)
    rate = wrong / pairs
    print(f'JCBB: {pairs} pairings, {wrong} wrong ({100 * rate:.2f} %), {spurious_paired}/{spurious} spurious paired, '
          f'{missed}/{true_total} true observations left unpaired')
    assert pairs >= 1000
    assert rate < 0.01
    assert spurious_paired <= 0.05 * spurious
    assert missed <= 0.05 * true_total


def test_door_missing_from_the_map_stays_unpaired():
    rng = np.random.default_rng(5)
    for trial in range(20):
        stochastic_map, obs, x_est = scene(rng, 100 + trial)
        res = associate(x_est, P_R, stochastic_map, obs)
        door = np.nonzero((obs.robot == 0) & (obs.features.ids < 0) & (obs.features.types == LINE))[0][-1]
        assert res.pairing[door] == -1


def test_jcbb_rejects_a_jointly_incompatible_set_that_passes_individually():
    """Two observations each IC with a feature, but shifted in opposite directions: not jointly compatible."""
    rng = np.random.default_rng(9)
    stochastic_map = sc.synthetic_corridor_map(length=20.0, seed=1)
    x = sc.formation_trajectory(1, 10).states[5]
    p_r = np.diag([0.001 ** 2, 0.001 ** 2, 1e-8])
    obs_sets = sc.observe(x, stochastic_map.features, rng)
    fs = obs_sets[0]
    pts = np.nonzero(fs.types == 0)[0][:2]
    fs = fs.subset(pts)
    # map features are correlated almost perfectly; opposite shifts of ~2 sigma each are IC but not JC
    sig = np.sqrt(np.diag(stochastic_map.joint_covariance)).reshape(-1, 2)[fs.ids]
    fs.params[0, 0] += 1.6 * sig[0, 0]
    fs.params[1, 0] -= 1.6 * sig[1, 0]
    fs.covariances[:] = np.eye(2) * 1e-6
    obs = stack_observations([fs])
    cand = individual_compatibility(x, p_r, stochastic_map, obs)
    assert np.unique(cand.obs).size == 2  # both individually compatible
    res = jcbb(cand, obs, p_r, stochastic_map)
    assert res.matched == 1


def test_a_feature_pairs_once_per_robot_or_once_per_scan():
    """Two lasers of one robot see the same walls: per robot only one view pairs, per scan both do."""
    rng = np.random.default_rng(5)
    stochastic_map = sc.synthetic_corridor_map(length=20.0, seed=1)
    x = sc.formation_trajectory(1, 10).states[5]
    p_r = np.diag([0.02 ** 2, 0.02 ** 2, 0.002 ** 2])
    first, second = sc.observe(x, stochastic_map.features, rng)[0], sc.observe(x, stochastic_map.features, rng)[0]
    both = FeatureSet(np.r_[first.types, second.types], np.r_[first.params, second.params],
                      np.r_[first.covariances, second.covariances], np.r_[first.endpoints, second.endpoints],
                      np.r_[first.ids, second.ids])
    obs = stack_observations([both])
    n = len(first)
    scan = np.r_[np.zeros(n, int), np.ones(n, int)]
    per_robot = associate(x, p_r, stochastic_map, obs)
    per_scan = associate(x, p_r, stochastic_map, obs, scan=scan)
    assert per_scan.matched == 2 * n and not per_scan.truncated
    np.testing.assert_array_equal(per_scan.pairing, both.ids)
    assert per_robot.matched == n  # each feature once: one of the two views stays unpaired
    paired = per_robot.pairing[per_robot.pairing >= 0]
    assert np.unique(paired).size == paired.size and set(paired) == set(first.ids)
    assert per_scan.nodes < per_robot.nodes  # no branching over which view of a wall to keep
