"""Regression of the live over-confidence: replay of a recorded door_opens mission (first 20 s).

test/data/door_opens_20s.mcap: /map/features, /clock, /robotN/{odom,observations,ground_truth} of
a `make demo` run (door_opens, 3 robots) recorded before the fix, cut with
`replay --mcap mission.mcap --write-subset test/data/door_opens_20s.mcap --until 20`.
The node's MD-EKF on it then (paper eqs. with the k-1 observation noise left out, corners in the
update, one laser per follower): ANEES 26 per dof, 14 % of steps below the upper bound. The
replay is deterministic (log-time order, /clock as "now"), so the thresholds below are plain
regression bounds, not statistical claims.
"""
import os

import numpy as np
import pytest
import yaml

from formation_localization import replay
from formation_localization.core.pipeline import PipelineConfig

HERE = os.path.dirname(os.path.abspath(__file__))
FIXTURE = os.path.join(HERE, 'data', 'door_opens_20s.mcap')
PARAMS = os.path.join(HERE, '..', 'config', 'md_ekf.yaml')


@pytest.fixture(scope='module')
def recording():
    return replay.read_recording(FIXTURE)


def _config(rec, **overrides) -> PipelineConfig:
    with open(PARAMS) as fh:
        p = yaml.safe_load(fh)['md_ekf']['ros__parameters']
    args = replay._parse(['--mcap', FIXTURE, '--params-file', PARAMS])
    config, _ = replay._config_from_args(args, rec)
    assert config.md_variant == p['md_variant'] and config.update_with_corners == p['update_with_corners']
    for k, v in overrides.items():
        setattr(config, k, v)
    return config


def test_shipped_md_ekf_is_consistent_on_the_recording(recording):
    steps, pipe = replay.replay(recording, _config(recording))
    s = replay.summarise(steps, 9)
    assert s['steps'] >= 75
    assert s['nees_below_upper_fraction'] >= 0.9, s
    assert s['position_rmse_m'] < 0.05, s
    # both lasers of a follower are used: before, the second message of a scan came after its batch
    # was processed and was dropped as stamp_old (204 of 484 follower messages in 30 s)
    messages = sum(1 for e in recording.events if e[1] == 'observations')
    assert pipe.rejected.get('stamp_old', 0) < 0.05 * messages


def test_paper_variant_with_corners_is_over_confident_on_the_recording(recording):
    # the paper's MD-EKF: its Λ differences across robots too, and no differenced-innovation gate
    # (session 16: within robots, the paper variant with corners replays at 87.5 % on this fixture,
    # ANEES 1.32; session 17: with the gate alone, 53.8 %, ANEES 4.77)
    steps, _ = replay.replay(recording, _config(recording, md_variant='paper', update_with_corners=True,
                                                range_bias_sigma={}, difference_within_robot=False,
                                                differenced_gate=0.0))
    s = replay.summarise(steps, 9)
    assert s['nees_below_upper_fraction'] < 0.5 and s['anees'] > 5, s


def test_replay_scores_the_recorded_state_like_the_monitor(recording):
    live = replay.summarise(replay.live_samples(recording, ['robot0', 'robot1', 'robot2']), 9)
    assert live['steps'] == 0  # the fixture has no /formation/state: only inputs and ground truth
    t, poses = recording.truth['robot0']
    assert np.all(np.diff(t) > 0) and poses.shape[1] == 3


def test_map_params_override_keeps_the_covariance_and_checks_the_shape(recording):
    from formation_localization.conversions import stochastic_map_from_msg
    msg = next(e[3] for e in recording.events if e[1] == 'map')
    recorded = stochastic_map_from_msg(msg)
    config = _config(recording)
    same, _ = replay.replay(recording, config, map_params=recorded.features.params)
    plain, _ = replay.replay(recording, config)
    assert [s['nees'] for s in same] == [s['nees'] for s in plain]
    moved = recorded.features.params + np.array([0.05, 0.0])  # every feature 5 cm further in rho/x
    shifted = replay.with_map_params(recorded, moved)
    np.testing.assert_array_equal(shifted.joint_covariance, recorded.joint_covariance)
    np.testing.assert_array_equal(shifted.features.params, moved)
    other, _ = replay.replay(recording, config, map_params=moved)
    assert [s['nees'] for s in other] != [s['nees'] for s in plain]
    with pytest.raises(ValueError, match='map_params has shape'):
        replay.with_map_params(recorded, recorded.features.params[:-1])


def test_robots_without_ground_truth_stop_the_replay_with_one_line(capsys):
    # the shipped params' three robots on a recording of fewer (here: a robot the fixture lacks)
    assert replay.main(['--mcap', FIXTURE, '--params-file', PARAMS, '--robots', 'robot0,robot7']) == 2
    err = capsys.readouterr().err
    assert err.startswith('replay: no ground truth of robot7 in the recording (it has robot0, robot1, robot2)')
    assert err.count('\n') == 1
