"""Leader cycle: several lasers per robot, common range offset, corners, stale/missing robots, and
the live over-confidence regression (white observation noise at consecutive MD-EKF steps)."""
import math

import numpy as np
import pytest
from scipy.stats import chi2

from formation_localization.core.features import LINE, POINT, FeatureSet, StochasticMap
from formation_localization.core.filters import FormationFilter, Pairings, nees
from formation_localization.core.pipeline import (LeaderPipeline, PipelineConfig, odometry_increment_covariance,
                                                  odometry_path)

ROBOTS = ['robot0', 'robot1']
ROOM = np.array([[2.0, 0.0], [2.0, np.pi / 2], [2.0, np.pi], [2.0, -np.pi / 2]])  # 4 walls around (0, 0)


def room_map(common=0.05, own=0.005) -> StochasticMap:
    """Four walls, errors sharing a strong common part (a mapping drift) plus a small own part."""
    n = len(ROOM)
    fs = FeatureSet(np.full(n, LINE), ROOM, np.zeros((n, 2, 2)),
                    np.array([[2, -2, 2, 2], [2, 2, -2, 2], [-2, 2, -2, -2], [-2, -2, 2, -2]], float),
                    np.arange(n))
    cov = common ** 2 * np.kron(np.ones((n, n)), np.diag([1.0, 0.1])) + own ** 2 * np.eye(2 * n)
    fs.covariances = np.array([cov[2 * i:2 * i + 2, 2 * i:2 * i + 2] for i in range(n)])
    return StochasticMap(fs, cov)


def observe_room(true_params, pose, rng, sigma=(0.01, 0.004)):
    """Lines of the true room in the robot frame (no flips: the robot stays inside) with white noise."""
    x, y, th = pose
    rho = true_params[:, 0] - x * np.cos(true_params[:, 1]) - y * np.sin(true_params[:, 1])
    alpha = true_params[:, 1] - th
    params = np.stack([rho, np.arctan2(np.sin(alpha), np.cos(alpha))], axis=1)
    params += rng.standard_normal(params.shape) * np.asarray(sigma)
    cov = np.tile(np.diag(np.square(sigma)), (len(params), 1, 1))
    return params, cov


def test_md_ekf_default_is_consistent_when_the_map_noise_differences_out():
    """A robot creeping through a room sees the same walls at every scan: the map error is
    differenced away and r_k = ν_k - Λ ν_{k-1} holds the white observation noise of both scans.

    The default MD-EKF must stay consistent: the mean NEES over 100 runs x the last 8 of 15 steps
    inside the two-sided 99 % bounds of one step's mean over the runs, chi2(100 x 3)/100 (the
    time mean varies less than one step's mean, so these bounds are conservative).
    """
    smap = room_map()
    runs, steps = 100, 15
    q = np.diag([0.002, 0.002, 0.001]) ** 2
    rng = np.random.default_rng(5)
    values = np.zeros((runs, steps))
    for run in range(runs):
        true_map = smap.features.params + (np.linalg.cholesky(smap.joint_covariance)
                                           @ rng.standard_normal(8)).reshape(4, 2)
        p0 = np.diag([0.05, 0.05, 0.02]) ** 2
        x_true = np.linalg.cholesky(p0) @ rng.standard_normal(3)
        filt = FormationFilter('md_ekf', np.zeros(3), p0, smap)
        for k in range(steps):
            u = np.array([0.01, 0.0, 0.005])
            c, s = math.cos(x_true[2]), math.sin(x_true[2])
            noisy = u + np.sqrt(np.diag(q)) * rng.standard_normal(3)
            x_true = x_true + np.array([c * noisy[0] - s * noisy[1], s * noisy[0] + c * noisy[1], noisy[2]])
            assert filt.predict(u[None], q[None]).ok
            params, cov = observe_room(true_map, x_true, rng)
            res = filt.update(Pairings(np.zeros(4, int), np.full(4, LINE), params, cov, np.arange(4)))
            assert res.ok and res.mode == ('plain' if k == 0 else 'differenced')
            values[run, k] = nees(x_true, filt.x, filt.p)
    lo, hi = chi2.ppf([0.005, 0.995], runs * 3) / runs
    assert lo < values[:, -8:].mean() < hi, values[:, -8:].mean()


def _obs(params, sensor_cov=1e-4):
    """Lines (ρ, α) seen from the origin, each as a 2 m segment centred on its perpendicular foot."""
    params = np.asarray(params, dtype=float)
    n = len(params)
    nrm = np.stack([np.cos(params[:, 1]), np.sin(params[:, 1])], axis=1)
    tan = np.stack([-nrm[:, 1], nrm[:, 0]], axis=1)
    foot = params[:, :1] * nrm
    ends = np.concatenate([foot - tan, foot + tan], axis=1)
    return FeatureSet(np.full(n, LINE), params, np.tile(np.eye(2) * sensor_cov, (n, 1, 1)), ends, np.full(n, -1))


def _pipeline(**kw) -> LeaderPipeline:
    pipe = LeaderPipeline(PipelineConfig(ROBOTS, 'md_ekf', initial_state=np.array([0, 0, 0, -1.0, 0, 0]),
                                         gather_deadline=0.3, **kw))
    smap = room_map()
    assert pipe.set_map(smap) == ''
    for r in ROBOTS:
        assert pipe.add_odometry(r, 0.0, np.zeros(3)) == ''
    return pipe


def test_batch_waits_for_every_laser_of_a_robot_and_uses_both():
    pipe = _pipeline()
    leader = _obs(ROOM[:3])
    follower_room = ROOM.copy()
    follower_room[:, 0] += np.array([1.0, 0.0, -1.0, 0.0])  # robot1 stands 1 m behind
    # first scan: robot1 has reported only one laser so far -> complete with it
    assert pipe.add_observations('robot0', 1.0, leader, now=1.0, sensor='scan') == ''
    assert pipe.add_observations('robot1', 1.0, _obs(follower_room[:2]), now=1.0, sensor='scan') == ''
    assert pipe.add_observations('robot1', 1.0, _obs(follower_room[2:]), now=1.0, sensor='scan_hokuyo') == ''
    ready = pipe.ready_batches(now=1.0)
    assert ready == [1.0]
    res = pipe.process(1.0)
    assert res.observations == 3 + 4 and res.missing_robots == [] and res.missing_sensors == []
    # second scan: the Hokuyo message has not arrived -> the batch waits (until the deadline)
    assert pipe.add_observations('robot0', 1.25, leader, now=1.25, sensor='scan') == ''
    assert pipe.add_observations('robot1', 1.25, _obs(follower_room[:2]), now=1.25, sensor='scan') == ''
    assert pipe.ready_batches(now=1.26) == []
    assert pipe.add_observations('robot1', 1.25, _obs(follower_room[2:]), now=1.27, sensor='scan_hokuyo') == ''
    assert pipe.ready_batches(now=1.27) == [1.25]
    assert pipe.process(1.25).observations == 7
    # third scan: the Hokuyo is silent: processed at the deadline, the missing laser is named
    pipe.add_observations('robot0', 1.5, leader, now=1.5, sensor='scan')
    pipe.add_observations('robot1', 1.5, _obs(follower_room[:2]), now=1.5, sensor='scan')
    assert pipe.ready_batches(now=1.6) == []
    assert pipe.ready_batches(now=1.81) == [1.5]
    res = pipe.process(1.5)
    assert res.missing_sensors == ['robot1/scan_hokuyo'] and res.observations == 5
    assert pipe.rejected['stamp_old'] == 0
    # the third went at its deadline; the only odometry is at t = 0, older than every batch's stamp
    assert pipe.batch_counts == {'complete': 2, 'incomplete': 1, 'odometry_behind': 3}
    for r in ROBOTS:                                        # odometry of the next stamp: not behind
        assert pipe.add_odometry(r, 1.75, np.zeros(3)) == ''
    pipe.add_observations('robot0', 1.75, leader, now=1.75, sensor='scan')
    pipe.add_observations('robot1', 1.75, _obs(follower_room[:2]), now=1.75, sensor='scan')
    pipe.add_observations('robot1', 1.75, _obs(follower_room[2:]), now=1.75, sensor='scan_hokuyo')
    assert pipe.ready_batches(now=1.75) == [1.75] and pipe.process(1.75).observations == 7
    assert pipe.batch_counts == {'complete': 3, 'incomplete': 1, 'odometry_behind': 3}


def test_a_waiting_batch_goes_first_incomplete_when_a_newer_one_is_ready():
    """A follower's message of one scan is lost (being resent): when the next scan's batch is
    complete, the waiting one is processed first with what it has (a state for that scan too),
    not dropped; the resent message then comes too late and is rejected as old."""
    pipe = _pipeline()
    leader, follower = _obs(ROOM[:3]), _obs(ROOM[1:])
    for t in (1.0, 1.25):
        for r in ROBOTS:
            assert pipe.add_odometry(r, t, np.zeros(3)) == ''
    assert pipe.add_observations('robot0', 1.0, leader, now=1.0, sensor='scan') == ''
    assert pipe.add_observations('robot1', 1.0, follower, now=1.0, sensor='scan') == ''
    assert pipe.ready_batches(now=1.0) == [1.0] and pipe.process(1.0).observations == 6
    assert pipe.add_observations('robot0', 1.25, leader, now=1.25, sensor='scan') == ''   # robot1's lost
    assert pipe.add_observations('robot0', 1.5, leader, now=1.5, sensor='scan') == ''
    assert pipe.ready_batches(now=1.5) == []                                              # both wait for robot1
    assert pipe.add_observations('robot1', 1.5, follower, now=1.51, sensor='scan') == ''
    assert pipe.ready_batches(now=1.51) == [1.25, 1.5]
    first, second = pipe.process(1.25), pipe.process(1.5)
    assert first.missing_robots == ['robot1'] and first.observations == 3
    assert second.missing_robots == [] and second.observations == 6
    assert pipe.batch_counts['complete'] == 2 and pipe.batch_counts['incomplete'] == 1
    assert pipe.rejected['stamp_old'] == 0
    assert pipe.add_observations('robot1', 1.25, follower, now=1.6, sensor='scan') == 'stamp_old'


def test_robot_status_names_never_seen_and_stale_robots():
    pipe = _pipeline(stale_after=1.0)
    assert pipe.robot_status(now=0.5) == {'robot0': 'never', 'robot1': 'never'}
    pipe.add_observations('robot0', 1.0, _obs(ROOM[:2]), now=1.0, sensor='scan')
    assert pipe.robot_status(now=1.5) == {'robot0': 'ok', 'robot1': 'never'}
    pipe.add_observations('robot1', 1.2, _obs(ROOM[:2]), now=1.2, sensor='scan')
    for t in (1.5, 2.0):
        pipe.add_observations('robot0', t, _obs(ROOM[:2]), now=t, sensor='scan')
    status = pipe.robot_status(now=2.5)
    assert status['robot0'] == 'ok' and status['robot1'].startswith('stale 1.3')
    res = None
    for stamp in pipe.ready_batches(now=10.0):
        res = pipe.process(stamp)
    assert res.missing_robots == ['robot1']


def test_corners_are_fused_but_not_in_the_update_by_default():
    corner = FeatureSet(np.array([POINT]), np.array([[2.0, 2.0]]), np.eye(2)[None] * 1e-4, np.zeros((1, 4)), [-1])
    for with_corners in (False, True):
        pipe = _pipeline(update_with_corners=with_corners)
        pipe.filter.set_map(_room_with_corner())
        pipe.map = pipe.filter.map
        fs = _obs(ROOM[:2])
        both = FeatureSet(np.r_[fs.types, corner.types], np.r_[fs.params, corner.params],
                          np.r_[fs.covariances, corner.covariances], np.r_[fs.endpoints, corner.endpoints],
                          np.r_[fs.ids, corner.ids])
        pipe.add_observations('robot0', 1.0, both, now=1.0, sensor='scan')
        res = pipe.process(pipe.ready_batches(now=2.0)[0])
        assert res.matched == 3  # JCBB pairs the corner either way
        assert res.update.matched == (3 if with_corners else 2)


def _room_with_corner() -> StochasticMap:
    base = room_map()
    fs = base.features
    n = len(fs)
    cov = np.zeros((2 * n + 2, 2 * n + 2))
    cov[:2 * n, :2 * n] = base.joint_covariance
    cov[2 * n:, 2 * n:] = np.eye(2) * 1e-4
    feats = FeatureSet(np.r_[fs.types, [POINT]], np.r_[fs.params, [[2.0, 2.0]]],
                       np.r_[fs.covariances, np.eye(2)[None] * 1e-4], np.r_[fs.endpoints, np.zeros((1, 4))],
                       np.arange(n + 1))
    return StochasticMap(feats, cov)


def test_common_offset_correlates_features_of_one_scan_only():
    from formation_localization.core.filters import _linearise
    smap = room_map()
    cov = np.tile(np.diag([1e-4, 1e-6]), (4, 1, 1))
    offset = np.tile([0.008, 0.0], (4, 1))
    pairs = Pairings(np.zeros(4, int), np.full(4, LINE), ROOM, cov, np.arange(4), offset, np.array([0, 0, 1, 1]))
    r_e = _linearise(np.zeros(3), pairs, smap).r_e
    np.testing.assert_allclose(np.diag(r_e), np.tile([1e-4, 1e-6], 4))  # own blocks untouched
    assert math.isclose(r_e[0, 2], 0.008 ** 2) and r_e[0, 4] == 0.0 and math.isclose(r_e[4, 6], 0.008 ** 2)
    assert np.linalg.eigvalsh(r_e).min() > 0


def test_a_silent_robot_is_not_waited_for_and_is_again_once_heard():
    """A dead follower stops holding the leader's batches after stale_after; a restarted one is waited
    for again from its first message on, even when that message is too old to be used."""
    pipe = _pipeline(stale_after=0.6)
    follower = _obs(ROOM[:2] + np.array([1.0, 0.0]))
    for r, fs in (('robot0', _obs(ROOM[:3])), ('robot1', follower)):  # first scan: both heard
        pipe.add_observations(r, 0.75, fs, now=0.75, sensor='scan')
    for stamp in pipe.ready_batches(now=0.75):
        pipe.process(stamp)
    t = 1.0
    for _ in range(2):  # both robots alive: a batch waits for both
        pipe.add_observations('robot0', t, _obs(ROOM[:3]), now=t, sensor='scan')
        assert pipe.ready_batches(now=t) == []
        pipe.add_observations('robot1', t, follower, now=t, sensor='scan')
        assert pipe.ready_batches(now=t) == [t]
        pipe.process(t)
        t += 0.25
    last_heard = t - 0.25
    # robot1 dies: batches wait for it (deadline) until it has been silent for stale_after
    while t - last_heard <= 0.6:
        pipe.add_observations('robot0', t, _obs(ROOM[:3]), now=t, sensor='scan')
        assert pipe.ready_batches(now=t) == []
        assert pipe.ready_batches(now=t + 0.31) == [t]
        assert pipe.process(t).missing_robots == ['robot1']
        t += 0.25
    pipe.add_observations('robot0', t, _obs(ROOM[:3]), now=t, sensor='scan')
    assert pipe.ready_batches(now=t) == [t]          # not waited for any more
    pipe.process(t)
    # robot1 restarts; its first message is older than the last update (rejected) but heard
    assert pipe.add_observations('robot1', t - 0.1, follower, now=t, sensor='scan') == 'stamp_old'
    t += 0.25
    pipe.add_observations('robot0', t, _obs(ROOM[:3]), now=t, sensor='scan')
    assert pipe.ready_batches(now=t) == []           # waited for again
    pipe.add_observations('robot1', t, follower, now=t, sensor='scan')
    assert pipe.ready_batches(now=t) == [t]
    assert pipe.process(t).missing_robots == []


def test_first_prediction_integrates_odometry_from_the_initial_pose():
    """REP 105: odom starts at the initial pose, so an odometry pose already away from the origin at
    the first cycle moves the estimate (it was lost before: u = 0 at the first cycle)."""
    pipe = LeaderPipeline(PipelineConfig(ROBOTS, 'md_ekf', initial_state=np.array([0, 0, 0, -1.0, 0, 0])))
    assert pipe.set_map(room_map()) == ''
    for r in ROBOTS:
        assert pipe.add_odometry(r, 1.0, np.array([0.3, 0.0, 0.0])) == ''
    pipe.add_observations('robot0', 1.0, FeatureSet(np.zeros(0, int), np.zeros((0, 2)), np.zeros((0, 2, 2)),
                                                    np.zeros((0, 4)), np.zeros(0, int)), now=1.0, sensor='scan')
    pipe.process(1.0)
    assert pipe.filter.x[0] == pytest.approx(0.3, abs=1e-9)


def test_odometry_lookup_is_the_newest_pose_at_or_before_the_stamp():
    """_odom_at (a bisection since session 8) against the linear scan it replaced, on random stamps."""
    rng = np.random.default_rng(5)
    pipe = _pipeline()
    stamps = np.cumsum(rng.uniform(0.01, 0.1, 150))
    for s in stamps:
        assert pipe.add_odometry('robot0', float(s), np.array([s, 0.0, 0.0])) == ''
    for query in np.concatenate([rng.uniform(stamps[0] - 1, stamps[-1] + 1, 300), stamps]):
        before = [p for s, p in pipe._odom[0] if s <= query + 1e-9]
        want = before[-1] if before else pipe._odom[0][0][1]
        np.testing.assert_array_equal(pipe._odom_at(0, float(query)), want)
    fresh = LeaderPipeline(PipelineConfig(ROBOTS, 'md_ekf', initial_state=np.array([0, 0, 0, -1.0, 0, 0])))
    assert fresh._odom_at(1, 1.0) is None  # no odometry yet


def test_odometry_path_sums_a_turn_back_and_forth_that_nets_to_zero():
    """Known answer: 0.1 m and +0.1 rad, then 0.1 m and -0.1 rad: net rotation 0, path 0.2 m, 0.2 rad."""
    hist = [(0.0, np.array([0.0, 0.0, 0.0])), (0.05, np.array([0.1, 0.0, 0.1])), (0.10, np.array([0.2, 0.0, 0.0])),
            (0.15, np.array([0.2, 0.3, 0.0]))]
    assert odometry_path(hist, 0.0, 0.10) == pytest.approx((0.2, 0.2))
    assert odometry_path(hist, 0.05, 0.15) == pytest.approx((0.1 + 0.3, 0.1))
    assert odometry_path(hist, 0.0, 0.12) == pytest.approx((0.2, 0.2))   # up to the newest at or before
    assert odometry_path(hist, None, 0.15) == (0.0, 0.0)                 # no previous cycle: unknown
    assert odometry_path(hist, 0.10, 0.10) == (0.0, 0.0)
    # a heading step across ±π is a small turn, not 2π
    wrap = [(0.0, np.array([0.0, 0.0, np.pi - 0.01])), (0.05, np.array([0.0, 0.0, -np.pi + 0.01]))]
    assert odometry_path(wrap, 0.0, 0.05) == pytest.approx((0.0, 0.02))


def test_odometry_covariance_is_linear_in_distance_and_rotation():
    """var = fixed² + per_metre · d + per_radian · θ, component by component (known answer)."""
    cov = odometry_increment_covariance((0.005, 0.004, 0.003), (0.0004, 0.0001, 0.000076), (0.0, 0.0, 0.0012),
                                        distance=0.5, rotation=0.25)
    np.testing.assert_allclose(np.diag(cov), [0.005 ** 2 + 0.0002, 0.004 ** 2 + 0.00005,
                                              0.003 ** 2 + 0.000038 + 0.0003])
    assert np.count_nonzero(cov - np.diag(np.diag(cov))) == 0


def test_prediction_noise_follows_the_odometry_path_not_the_net_increment():
    """A robot that turns +0.2 rad and back within one cycle (odometry at 20 Hz) gets the heading
    variance of 0.4 rad turned; the leader standing still gets only the floor. Measured on the
    predicted covariance of the leader's heading (the first state's third entry)."""
    pipe = LeaderPipeline(PipelineConfig(ROBOTS, 'md_ekf', initial_state=np.array([0, 0, 0, -1.0, 0, 0])))
    assert pipe.set_map(room_map()) == ''
    empty = FeatureSet(np.zeros(0, int), np.zeros((0, 2)), np.zeros((0, 2, 2)), np.zeros((0, 4)), np.zeros(0, int))
    for r in ROBOTS:
        assert pipe.add_odometry(r, 1.0, np.zeros(3)) == ''
    pipe.add_observations('robot0', 1.0, empty, now=1.0, sensor='scan')
    pipe.process(1.0)
    before = pipe.filter.p[2, 2]
    for k, yaw in enumerate([0.1, 0.2, 0.1, 0.0]):
        assert pipe.add_odometry('robot0', 1.05 + 0.05 * k, np.array([0.0, 0.0, yaw])) == ''
        assert pipe.add_odometry('robot1', 1.05 + 0.05 * k, np.zeros(3)) == ''
    pipe.add_observations('robot0', 1.25, empty, now=1.25, sensor='scan')
    pipe.process(1.25)
    cfg = pipe.config
    want = cfg.odom_sigma_fixed[2] ** 2 + cfg.odom_variance_per_radian[2] * 0.4
    assert pipe.filter.p[2, 2] - before == pytest.approx(want, rel=1e-9)


def _two_robot_runs(within_robot: bool, runs: int = 100, steps: int = 14, seed: int = 11) -> np.ndarray:
    """NEES (runs, steps) of md_ekf (shipped options) for two robots creeping through the room that swap
    the walls they see every scan: every feature paired at k was paired at k-1 by the other robot only."""
    from formation_control.core import formation_model as fm
    smap = room_map()
    q = np.diag([0.002, 0.002, 0.001]) ** 2
    rng = np.random.default_rng(seed)
    values = np.zeros((runs, steps))
    halves = (np.array([0, 1]), np.array([2, 3]))
    for run in range(runs):
        true_map = smap.features.params + (np.linalg.cholesky(smap.joint_covariance)
                                           @ rng.standard_normal(8)).reshape(4, 2)
        p0 = np.diag([0.05, 0.05, 0.02, 0.05, 0.05, 0.02]) ** 2
        x_nominal = np.array([0.5, 0.0, 0.0, -1.0, 0.0, 0.0])
        x_true = x_nominal + np.linalg.cholesky(p0) @ rng.standard_normal(6)
        filt = FormationFilter('md_ekf', x_nominal, p0, smap, md_variant='previous_noise', track_map_cross=True,
                               difference_within_robot=within_robot)
        for k in range(steps):
            u = np.array([[0.01, 0.0, 0.004], [0.01, 0.0, 0.004]])
            noisy = u + np.sqrt(np.diag(q)) * rng.standard_normal((2, 3))
            poses, _ = fm.absolute_poses(x_true)
            for i in range(2):
                c, s = math.cos(poses[i, 2]), math.sin(poses[i, 2])
                poses[i] += np.array([c * noisy[i, 0] - s * noisy[i, 1], s * noisy[i, 0] + c * noisy[i, 1], noisy[i, 2]])
            x_true, _ = fm.leader_centric_from_absolute(poses)
            assert filt.predict(u, np.stack([q, q])).ok
            robot, feature, params, covs = [], [], [], []
            for i in range(2):
                seen = halves[(i + k) % 2]
                pr, cv = observe_room(true_map[seen], poses[i], rng)
                robot += [i] * len(seen)
                feature += list(seen)
                params.append(pr)
                covs.append(cv)
            res = filt.update(Pairings(np.array(robot), np.full(4, LINE), np.concatenate(params),
                                       np.concatenate(covs), np.array(feature)))
            assert res.ok and res.mode == ('consider' if k == 0 else 'differenced')
            values[run, k] = nees(x_true, filt.x, filt.p)
    return values


def test_md_ekf_differenced_within_robots_stays_consistent_when_robots_swap_features():
    """Differencing within robots (the shipped default) leaves each feature's map noise in r_k whenever the
    other robot saw it at k-1; residual_map_noise_covariance must account for all of it. Mean NEES over
    100 runs x the last 7 of 14 steps inside the two-sided 99 % bounds of one step's mean,
    chi2(100 x 6)/100 (conservative for a time mean, as above)."""
    values = _two_robot_runs(within_robot=True)
    lo, hi = chi2.ppf([0.005, 0.995], 100 * 6) / 100
    assert lo < values[:, -7:].mean() < hi, values[:, -7:].mean()
