"""Core-side validation of the md_ekf node's inputs, with generated (hypothesis) messages."""
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from formation_control.core import formation_model as fm
from formation_localization.core import scenario as sc
from formation_localization.core.features import FeatureSet, StochasticMap, validate_feature_set
from formation_localization.core.pipeline import LeaderPipeline, PipelineConfig
from formation_localization.core.validation import InputError, observation_features, odometry_pose

ROBOTS = ['robot0', 'robot1', 'robot2']
MAP = sc.synthetic_corridor_map(length=20.0)
TRAJ = sc.formation_trajectory(3, 20)
floats = st.floats(allow_nan=True, allow_infinity=True, width=64)


def make_pipeline():
    pipe = LeaderPipeline(PipelineConfig(ROBOTS, 'md_ekf', initial_state=TRAJ.states[0], gather_deadline=0.0))
    assert pipe.set_map(MAP) == ''
    for i, r in enumerate(ROBOTS):
        assert pipe.add_odometry(r, 0.0, np.zeros(3)) == ''
    return pipe


def good_observations(rng, k=1):
    return sc.observe(TRAJ.states[k], MAP.features, rng)


@st.composite
def raw_features(draw):
    """Arbitrary observation arrays: random sizes, NaN/inf, non-SPD covariances, bad types."""
    n = draw(st.integers(0, 6))
    types = draw(st.lists(st.sampled_from([0, 1, 2, -1, 0.5, np.nan]), min_size=n, max_size=n))
    extra = draw(st.sampled_from([0, 0, 0, 1, -1]))
    params = draw(hnp.arrays(float, max(0, 2 * n + extra), elements=floats))
    cov = draw(hnp.arrays(float, 4 * n, elements=floats))
    ends = draw(hnp.arrays(float, 4 * n, elements=st.floats(-10, 10)))
    return types, params, cov, ends


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(raw_features())
def test_observation_arrays_are_valid_or_rejected_with_a_reason(raw):
    try:
        fs = observation_features(*raw)
    except InputError as exc:
        assert exc.reason in ('bad_size', 'non_finite', 'bad_type', 'non_spd', 'bad_line', 'out_of_range')
        return
    validate_feature_set(fs)  # accepted sets are usable: finite, SPD, proper lines


@st.composite
def bad_input(draw):
    """One bad input of any kind for the pipeline."""
    kind = draw(st.sampled_from(['robot', 'future', 'old', 'odom_nan', 'odom_old', 'map_empty', 'map_nan',
                                 'map_nonspd', 'features']))
    return kind, draw(raw_features()), draw(st.floats(-1e3, 1e3)), draw(st.text(max_size=6))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(bad_input())
def test_bad_input_is_rejected_counted_and_leaves_the_state_unchanged(case):
    kind, raw, value, text = case
    rng = np.random.default_rng(0)
    pipe = make_pipeline()
    # one good cycle first, so there is a last update stamp
    for r, fs in zip(ROBOTS, good_observations(rng)):
        assert pipe.add_observations(r, 1.0, fs, now=1.0) == ''
    for s in pipe.ready_batches(now=2.0):
        assert pipe.process(s).update.ok
    x, p = pipe.filter.x.copy(), pipe.filter.p.copy()
    before = sum(pipe.rejected.values())
    fs = good_observations(rng)[0]
    if kind == 'robot':
        reason = pipe.add_observations('robot9' + text, 2.0, fs, now=2.0)
    elif kind == 'future':
        reason = pipe.add_observations('robot0', 10.0 + abs(value), fs, now=2.0)
    elif kind == 'old':
        reason = pipe.add_observations('robot0', 1.0 - abs(value), fs, now=2.0)
    elif kind == 'odom_nan':
        reason = pipe.add_odometry('robot1', 2.0, np.array([np.nan, value, 0.0]), now=2.0)
    elif kind == 'odom_old':
        reason = pipe.add_odometry('robot1', -abs(value), np.zeros(3), now=2.0)
    elif kind == 'map_empty':
        reason = pipe.set_map(StochasticMap(FeatureSet.empty(), np.zeros((0, 0))))
    elif kind == 'map_nan':
        cov = MAP.joint_covariance.copy()
        cov[0, 1] = cov[1, 0] = np.nan
        reason = pipe.set_map(StochasticMap(MAP.features, cov))
    elif kind == 'map_nonspd':
        cov = MAP.joint_covariance.copy() - (1.0 + abs(value)) * np.eye(MAP.joint_covariance.shape[0])
        reason = pipe.set_map(StochasticMap(MAP.features, cov))
    else:
        try:
            observation_features(*raw)
            return  # generated arrays happened to be valid: nothing to reject
        except InputError as exc:
            reason = pipe.reject(exc.reason)
    assert reason != ''
    assert sum(pipe.rejected.values()) == before + 1
    for s in pipe.ready_batches(now=3.0):  # nothing queued by a rejected input
        pipe.process(s)
    np.testing.assert_array_equal(pipe.filter.x, x)
    np.testing.assert_array_equal(pipe.filter.p, p)
    assert np.all(np.isfinite(pipe.filter.x))


@settings(max_examples=100, deadline=None)
@given(st.tuples(floats, floats, floats, floats))
def test_odometry_pose_valid_or_rejected(v):
    try:
        pose = odometry_pose(*v)
    except InputError:
        return
    assert np.all(np.isfinite(pose)) and abs(pose[2]) <= 2 * np.pi


def test_missing_robot_is_skipped_and_reported():
    rng = np.random.default_rng(1)
    pipe = make_pipeline()
    obs = good_observations(rng)
    assert pipe.add_observations('robot0', 1.0, obs[0], now=1.0) == ''
    assert pipe.add_observations('robot2', 1.02, obs[2], now=1.0) == ''
    assert pipe.ready_batches(now=1.0) == [1.0] or pipe.ready_batches(now=1.5) == [1.0]
    res = pipe.process(1.0)
    assert res.update.ok and res.missing_robots == ['robot1']
    assert res.matched > 0 and set(res.timings_ms) >= {'gather', 'predict', 'associate', 'update', 'fuse'}


def test_pipeline_tracks_a_moving_formation():
    rng = np.random.default_rng(2)
    pipe = make_pipeline()
    poses_prev = fm.absolute_poses(TRAJ.states[0])[0]
    for k in range(1, 15):
        poses, _ = fm.absolute_poses(TRAJ.states[k])
        for i, r in enumerate(ROBOTS):
            # odometry frames start at the true initial poses: odom pose = initial⁻¹ ⊕ pose
            from formation_control.core import se2
            odo = se2.relative(fm.absolute_poses(TRAJ.states[0])[0][i], poses[i])
            assert pipe.add_odometry(r, float(k), odo) == ''
        for r, fs in zip(ROBOTS, sc.observe(TRAJ.states[k], MAP.features, rng)):
            assert pipe.add_observations(r, float(k), fs, now=float(k)) == ''
        for s in pipe.ready_batches(now=float(k)):
            assert pipe.process(s).update.ok
        poses_prev = poses
    err = pipe.filter.x - TRAJ.states[14]
    assert np.all(np.abs(err[[0, 1, 3, 4, 6, 7]]) < 0.3)
