"""fuseFeatures: follower-only features reach the leader's view; repeated sightings merge jointly."""
import numpy as np

from formation_control.core import formation_model as fm
from formation_localization.core.association import stack_observations
from formation_localization.core.features import LINE, POINT, FeatureSet
from formation_localization.core.fusion import fuse_features, observations_in_leader_frame
from formation_localization.core.measurement import features_in_robot_frame

X_R = np.array([2.0, 1.0, 0.3, -1.0, 0.9, 0.1, -1.0, -0.9, -0.05])
P_R = np.diag([0.04, 0.04, 0.01, 0.01, 0.01, 0.004, 0.01, 0.01, 0.004])
COV_P = np.eye(2) * 0.02 ** 2
COV_L = np.diag([0.01 ** 2, 0.004 ** 2])


def seen_by(robot, types, params_b):
    """Observation (noise-free) by ``robot`` of features given in frame B."""
    poses, _ = fm.absolute_poses(X_R)
    h, _, _ = features_in_robot_frame(np.broadcast_to(poses[robot], (len(types), 3)), np.array(types), params_b)
    cov = np.array([COV_P if t == POINT else COV_L for t in types])
    return FeatureSet(types, h, cov, np.zeros((len(types), 4)), np.full(len(types), -1))


def test_follower_only_feature_appears_in_leader_view_with_pose_uncertainty():
    corner_b = np.array([[6.0, 4.0]])
    obs = stack_observations([FeatureSet.empty(), seen_by(1, [POINT], corner_b), None])
    view = fuse_features(X_R, P_R, obs)
    assert len(view.features) == 1
    poses, _ = fm.absolute_poses(X_R)
    expected, _, _ = features_in_robot_frame(poses[0][None], np.array([POINT]), corner_b)
    np.testing.assert_allclose(view.features.params[0], expected[0], atol=1e-9)
    # the follower's relative-pose uncertainty is propagated: covariance larger than the sensor's alone
    assert np.linalg.eigvalsh(view.features.covariances[0] - COV_P).min() > 1e-4


def test_two_sightings_merge_into_one_with_smaller_covariance():
    corner_b = np.array([[5.0, 1.5]])
    wall_b = np.array([[3.0, np.pi / 2]])  # line y = 3 in B
    obs = stack_observations([seen_by(0, [POINT, LINE], np.r_[corner_b, wall_b]),
                              seen_by(1, [POINT, LINE], np.r_[corner_b, wall_b]), None])
    alone = fuse_features(X_R, P_R, stack_observations([None, seen_by(1, [POINT, LINE], np.r_[corner_b, wall_b])]))
    lead = fuse_features(X_R, P_R, stack_observations([seen_by(0, [POINT, LINE], np.r_[corner_b, wall_b])]))
    view = fuse_features(X_R, P_R, obs)  # unpaired: merged by mutual compatibility
    assert len(view.features) == 2
    for t in (POINT, LINE):
        i = int(np.nonzero(view.features.types == t)[0][0])
        j = int(np.nonzero(alone.features.types == t)[0][0])
        k = int(np.nonzero(lead.features.types == t)[0][0])
        np.testing.assert_allclose(view.features.params[i], lead.features.params[k], atol=1e-9)
        assert np.linalg.eigvalsh(alone.features.covariances[j] - view.features.covariances[i]).min() > -1e-12
        assert np.linalg.eigvalsh(lead.features.covariances[k] - view.features.covariances[i]).min() > -1e-12
    # paired with the same map feature: merged too, and labelled with the map id
    view2 = fuse_features(X_R, P_R, obs, pairing=np.array([7, 9, 7, 9]), map_ids=np.arange(20) + 100)
    assert sorted(view2.features.ids.tolist()) == [107, 109]


def test_merge_is_generalised_least_squares_with_the_joint_covariance():
    rng = np.random.default_rng(3)
    corner_b = np.array([[4.0, -2.0]])
    a, b = seen_by(0, [POINT], corner_b), seen_by(2, [POINT], corner_b)
    a.params += rng.normal(0, 0.02, (1, 2))
    b.params += rng.normal(0, 0.02, (1, 2))
    obs = stack_observations([a, None, b])
    z, sigma, _ = observations_in_leader_frame(X_R, P_R, obs)
    m = np.vstack([np.eye(2), np.eye(2)])
    si = np.linalg.inv(sigma)
    cov = np.linalg.inv(m.T @ si @ m)
    est = cov @ m.T @ si @ z.reshape(-1)
    view = fuse_features(X_R, P_R, obs)
    np.testing.assert_allclose(view.features.params[0], est, atol=1e-12)
    np.testing.assert_allclose(view.features.covariances[0], cov, atol=1e-12)


def test_distinct_features_are_not_merged():
    obs = stack_observations([seen_by(0, [POINT], np.array([[5.0, 1.0]])),
                              seen_by(1, [POINT], np.array([[5.0, 2.5]])), None])
    assert len(fuse_features(X_R, P_R, obs).features) == 2


def test_collinear_wall_pieces_either_side_of_a_door_stay_separate():
    """Same infinite line, disjoint segments 1.4 m apart: two features, not one bridging the door."""
    wall_b = np.array([[3.0, np.pi / 2]])  # y = 3 in B
    poses, _ = fm.absolute_poses(X_R)
    a, b = seen_by(0, [LINE], wall_b), seen_by(1, [LINE], wall_b)
    from formation_control.core import se2
    for fs, robot, (x0, x1) in ((a, 0, (2.0, 4.0)), (b, 1, (5.4, 7.0))):
        e = se2.relative(poses[robot], np.array([[x0, 3.0, 0.0], [x1, 3.0, 0.0]]))[:, :2]
        fs.endpoints[0] = e.reshape(-1)
    view = fuse_features(X_R, P_R, stack_observations([a, b, None]))
    assert len(view.features) == 2
    # overlapping pieces of the same wall do merge
    e = se2.relative(poses[1], np.array([[3.5, 3.0, 0.0], [6.0, 3.0, 0.0]]))[:, :2]
    b.endpoints[0] = e.reshape(-1)
    view = fuse_features(X_R, P_R, stack_observations([a, b, None]))
    assert len(view.features) == 1
    lead = se2.relative(poses[0], np.array([[2.0, 3.0, 0.0], [6.0, 3.0, 0.0]]))[:, :2]
    ends = view.features.endpoints[0].reshape(2, 2)
    assert min(np.linalg.norm(ends - lead[0], axis=1)) < 0.05 and min(np.linalg.norm(ends - lead[1], axis=1)) < 0.05


def _groups_by_pairwise_loop(obs, pairing, z, sigma, endpoints, gate):
    """Reference: the pairwise loop the vectorised grouping replaced (session 8), as a set of frozensets."""
    from formation_control.core.se2 import wrap_angle
    n = len(obs)
    parent = list(range(n))

    def find(i):
        while parent[i] != i:
            i = parent[i]
        return i
    for f in set(pairing[pairing >= 0].tolist()):
        idx = np.nonzero(pairing == f)[0]
        for i in idx[1:]:
            parent[find(int(i))] = find(int(idx[0]))
    free = np.nonzero(pairing < 0)[0]
    s4 = sigma.reshape(n, 2, n, 2)
    types = obs.features.types
    for ii, a in enumerate(free):
        for b in free[ii + 1:]:
            if types[a] != types[b] or obs.robot[a] == obs.robot[b]:
                continue
            d = z[a] - z[b]
            if types[a] == LINE:
                d[1] = wrap_angle(d[1])
            c = s4[a, :, a, :] + s4[b, :, b, :] - s4[a, :, b, :] - s4[b, :, a, :]
            if types[a] == LINE and np.any(endpoints[a] != 0) and np.any(endpoints[b] != 0):
                u = np.array([-np.sin(z[a][1]), np.cos(z[a][1])])
                ta, tb = endpoints[a].reshape(2, 2) @ u, endpoints[b].reshape(2, 2) @ u
                if min(ta.max(), tb.max()) - max(ta.min(), tb.min()) < -0.3:
                    continue
            if d @ np.linalg.solve(c, d) < gate:
                parent[find(int(b))] = find(int(a))
    roots = [find(i) for i in range(n)]
    return {frozenset(np.nonzero(np.array(roots) == r)[0].tolist()) for r in set(roots)}


def test_vectorised_grouping_equals_the_pairwise_loop():
    """Random scenes of three robots seeing corners and wall pieces (some with extents far apart, some
    paired): the fused groups equal those of the pairwise reference loop, scene by scene."""
    from formation_localization.core.association import chi2_gate
    from formation_localization.core.fusion import FUSION_PROBABILITY, _groups
    rng = np.random.default_rng(11)
    merged = 0
    for _ in range(150):
        sets = []
        for robot in range(3):
            k = int(rng.integers(0, 6))
            types = rng.choice([POINT, LINE], size=k)
            params_b = np.where((types == POINT)[:, None], rng.uniform(-3, 6, (k, 2)),
                                np.c_[rng.uniform(0.5, 4, k), rng.choice([0.0, np.pi / 2, 0.3], k)])
            fs = seen_by(robot, list(types), params_b)
            fs.params = fs.params + rng.normal(0, 0.01, fs.params.shape)
            ends = rng.uniform(-4, 4, (k, 4)) * (rng.random((k, 1)) < 0.8)
            fs.endpoints = np.where((types == LINE)[:, None], ends, 0.0)
            sets.append(fs)
        obs = stack_observations(sets)
        if len(obs) == 0:
            continue
        pairing = np.where(rng.random(len(obs)) < 0.3, rng.integers(0, 4, len(obs)), -1)
        z, sigma, endpoints = observations_in_leader_frame(X_R, P_R, obs)
        got = {frozenset(g.tolist()) for g in _groups(obs, pairing, z, sigma, FUSION_PROBABILITY, endpoints)}
        want = _groups_by_pairwise_loop(obs, pairing, z, sigma, endpoints, chi2_gate(FUSION_PROBABILITY, 2))
        assert got == want
        merged += len(obs) - len(got)
    assert merged > 50  # the scenes do exercise merging
