"""JCBB data association on synthetic scenes with known truth: wrong-pairing rate, joint compatibility."""
import itertools

import numpy as np
from scipy.stats import chi2

from formation_control.core import formation_model as fm
from formation_localization.core import scenario as sc
from formation_localization.core.association import (JC_PROBABILITY, associate, candidate_covariance,
                                                     individual_compatibility, jcbb, joint_nis,
                                                     stack_observations)
from formation_localization.core.features import LINE, FeatureSet, StochasticMap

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


def _reference_jcbb(cand, s_all, gates, keys):
    """Textbook JCBB (Neira & Tardos 2001) with the same greedy seed and visiting order, joint NIS by
    direct evaluation, no bound but the pairing count: the answer the bounded search must reproduce."""
    levels = list(np.unique(cand.obs))
    per_obs = [list(np.nonzero(cand.obs == o)[0]) for o in levels]
    greedy, used = [], set()
    for options in per_obs:
        for c in options:
            if keys[c] not in used and joint_nis(cand, np.array(greedy + [c]), s_all) < gates[len(greedy)]:
                greedy.append(c)
                used.add(keys[c])
                break
    best = {'hyp': list(greedy), 'nis': joint_nis(cand, np.array(greedy, dtype=int), s_all), 'nodes': 0}

    def recurse(level, hyp, used):
        best['nodes'] += 1
        if level == len(levels):
            nis = joint_nis(cand, np.array(hyp, dtype=int), s_all)
            if len(hyp) > len(best['hyp']) or (len(hyp) == len(best['hyp']) and nis < best['nis']):
                best.update(hyp=list(hyp), nis=nis)
            return
        for c in per_obs[level]:
            if keys[c] not in used and joint_nis(cand, np.array(hyp + [c]), s_all) < gates[len(hyp)]:
                recurse(level + 1, hyp + [c], used | {keys[c]})
        if len(hyp) + len(levels) - level - 1 > len(best['hyp']):
            recurse(level + 1, hyp, used)

    recurse(0, [], frozenset())
    return best['hyp'], best['nodes']


def _brute_force_max_pairs(cand, s_all, gates, keys):
    """Largest hypothesis (every prefix jointly compatible, each key once) by full enumeration."""
    levels = list(np.unique(cand.obs))
    per_obs = [[None] + list(np.nonzero(cand.obs == o)[0]) for o in levels]
    best = 0
    for choice in itertools.product(*per_obs):
        hyp = [c for c in choice if c is not None]
        if len(hyp) <= best or len({keys[c] for c in hyp}) < len(hyp):
            continue
        if all(joint_nis(cand, np.array(hyp[:k + 1]), s_all) < gates[k] for k in range(len(hyp))):
            best = len(hyp)
    return best


def test_bounded_search_returns_the_textbook_jcbb_answer_with_fewer_nodes():
    """Two lasers per robot see the same walls (one key offered twice) plus clutter, a perturbed state:
    without a node limit the bounded search returns exactly the textbook JCBB hypothesis (a direct
    re-implementation), whose size is the brute-force maximum, and explores at most a third of the
    textbook search's nodes (the bound counts a key offered twice once)."""
    rng = np.random.default_rng(77)
    stochastic_map = sc.synthetic_corridor_map(length=20.0, seed=3)
    checked = nodes = reference_nodes = 0
    for trial in range(30):
        x = sc.formation_trajectory(2, 40).states[rng.integers(0, 40)]
        views = [sc.observe(x, stochastic_map.features, rng) for _ in range(2)]
        per_robot = []
        for r in range(2):
            parts = [views[0][r].subset(np.arange(min(3, len(views[0][r])))),
                     views[1][r].subset(np.arange(min(3, len(views[1][r])))), sc.clutter(rng, 1)]
            per_robot.append(FeatureSet(*(np.concatenate([getattr(p, f) for p in parts])
                                          for f in ('types', 'params', 'covariances', 'endpoints', 'ids'))))
        obs = stack_observations(per_robot)
        p_r = np.diag(np.tile([0.05 ** 2, 0.05 ** 2, 0.01 ** 2], 2))
        x_est = x + np.linalg.cholesky(p_r) @ rng.standard_normal(6)
        cand = individual_compatibility(x_est, p_r, stochastic_map, obs)
        if cand.obs.size == 0:
            continue
        res = jcbb(cand, obs, p_r, stochastic_map, max_nodes=10 ** 6)
        s_all = candidate_covariance(cand, obs, p_r, stochastic_map)
        levels = np.unique(cand.obs).size
        gates = chi2.ppf(JC_PROBABILITY, 2 * np.arange(1, levels + 2))
        keys = [(int(obs.robot[cand.obs[c]]), int(cand.feat[c])) for c in range(cand.obs.size)]
        expected = np.full(len(obs), -1)
        ref, ref_nodes = _reference_jcbb(cand, s_all, gates, keys)
        expected[cand.obs[ref]] = cand.feat[ref]
        np.testing.assert_array_equal(res.pairing, expected)
        assert res.matched == _brute_force_max_pairs(cand, s_all, gates, keys)
        assert not res.truncated and res.nodes <= ref_nodes
        nodes, reference_nodes, checked = nodes + res.nodes, reference_nodes + ref_nodes, checked + 1
    print(f'{checked} scenes: {nodes} nodes bounded, {reference_nodes} textbook')
    assert checked >= 25
    assert 3 * nodes <= reference_nodes


def test_a_robot_far_from_the_map_origin_keeps_its_walls_despite_a_heading_error():
    """The pre-gate compares in the robot's frame: 60 m from B's origin a 0.04 rad (2 sigma) heading error
    moves a wall's rho in B by 60 m x 0.04 = 2.4 m, past any fixed gate (session 21: a follower of the
    250 m loop lost every pairing this way and drifted 0.9 m off). Near the origin both gates pair it."""
    seen = FeatureSet([LINE, LINE], [[0.75, np.pi / 2], [2.25, -np.pi / 2]],  # from (x0, 0.75, 0)
                      np.tile(np.diag([0.01 ** 2, 0.005 ** 2]), (2, 1, 1)),
                      [[-3.0, 0.75, 3.0, 0.75], [-3.0, -2.25, 3.0, -2.25]], [0, 1])
    p_r = np.diag([0.05 ** 2, 0.05 ** 2, 0.02 ** 2])
    for x0 in (0.0, 60.0):
        walls = FeatureSet([LINE, LINE], [[1.5, np.pi / 2], [1.5, -np.pi / 2]],  # y = +-1.5 in B
                           np.tile(np.diag([0.03 ** 2, 0.002 ** 2]), (2, 1, 1)),
                           [[x0 - 8, 1.5, x0 + 8, 1.5], [x0 - 8, -1.5, x0 + 8, -1.5]], [0, 1])
        stochastic_map = StochasticMap(walls, np.diag(np.tile([0.03 ** 2, 0.002 ** 2], 2)))
        x_est = np.array([x0, 0.75, 0.04])
        res = associate(x_est, p_r, stochastic_map, stack_observations([seen]))
        np.testing.assert_array_equal(res.pairing, [0, 1], err_msg=f'robot at x = {x0} m')
