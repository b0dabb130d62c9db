"""Restart of the leader's filter: checkpoint round trip, resuming across an outage, bad files."""
import numpy as np
import pytest

from formation_localization.core.checkpoint import Checkpoint, load_checkpoint, save_checkpoint
from formation_localization.core.features import FeatureSet
from formation_localization.core.pipeline import LeaderPipeline, PipelineConfig

from test_pipeline_batching import ROBOTS, ROOM, _obs, room_map

EMPTY = FeatureSet(np.zeros(0, int), np.zeros((0, 2)), np.zeros((0, 2, 2)), np.zeros((0, 4)), np.zeros(0, int))


def _running_pipeline() -> LeaderPipeline:
    pipe = LeaderPipeline(PipelineConfig(ROBOTS, 'md_ekf', initial_state=np.array([0, 0, 0, -1.0, 0, 0])))
    assert pipe.set_map(room_map()) == ''
    for k, t in enumerate((1.0, 1.25, 1.5)):
        for r in ROBOTS:
            assert pipe.add_odometry(r, t, np.array([0.01 * k, 0.0, 0.0])) == ''
        pipe.add_observations('robot0', t, _obs(ROOM[:3]), now=t, sensor='scan')
        pipe.add_observations('robot1', t, _obs(ROOM[:2] + np.array([1.0, 0.0])), now=t, sensor='scan')
        for stamp in pipe.ready_batches(now=t):
            pipe.process(stamp)
    return pipe


def test_checkpoint_round_trip(tmp_path):
    ck = _running_pipeline().checkpoint()
    assert ck is not None and ck.stamp == 1.5 and ck.odom.shape == (2, 3)
    save_checkpoint(tmp_path / 'ck.npz', ck)
    back = load_checkpoint(tmp_path / 'ck.npz')
    assert back.robot_ids == ROBOTS and back.stamp == ck.stamp
    for a, b in ((back.x, ck.x), (back.p, ck.p), (back.p_rm, ck.p_rm), (back.odom, ck.odom)):
        np.testing.assert_array_equal(a, b)
    assert not (tmp_path / 'ck.npz.tmp').exists()


def test_restarted_pipeline_integrates_the_odometry_of_the_outage(tmp_path):
    """A new pipeline restored from the checkpoint predicts over the whole outage from the saved
    odometry poses: the leader moved 0.5 m while the node was down, and so does the estimate."""
    ck = _running_pipeline().checkpoint()
    pipe = LeaderPipeline(PipelineConfig(ROBOTS, 'md_ekf', initial_state=np.zeros(6)))  # wrong on purpose
    assert pipe.restore(ck) == ''
    assert pipe.set_map(room_map()) == ''
    np.testing.assert_array_equal(pipe.filter.x, ck.x)
    assert pipe.add_observations('robot0', 1.4, EMPTY, now=1.4, sensor='scan') == 'stamp_old'  # before the checkpoint
    for r in ROBOTS:
        assert pipe.add_odometry(r, 9.0, ck.odom[0] + np.array([0.5, 0.0, 0.0])) == ''
    pipe.add_observations('robot0', 9.0, EMPTY, now=9.0, sensor='scan')
    pipe.process(9.0)
    assert pipe.filter.x[0] == pytest.approx(ck.x[0] + 0.5, abs=1e-9)
    assert pipe.filter.p[0, 0] > ck.p[0, 0]          # the outage's odometry noise was added
    assert pipe.restore(Checkpoint(['robot0'], 1.0, np.zeros(3), np.eye(3), np.zeros((3, 8)),
                                   np.zeros((1, 3)))).startswith('robots')


@pytest.mark.parametrize('damage', ['not_npz', 'shape', 'nan'])
def test_bad_checkpoint_file_is_named(tmp_path, damage):
    path = tmp_path / 'ck.npz'
    ck = _running_pipeline().checkpoint()
    if damage == 'not_npz':
        path.write_bytes(b'garbage')
    else:
        if damage == 'shape':
            ck.x = ck.x[:4]
        else:
            ck.p[0, 0] = np.nan
        save_checkpoint(path, ck)
    with pytest.raises(ValueError, match=str(path)):
        load_checkpoint(path)


def test_a_checkpoint_from_a_previous_run_is_discarded():
    """Odometry stamped before the checkpoint means sim time started again (a new run, not a
    restart): the pipeline falls back to its configured initial state."""
    ck = _running_pipeline().checkpoint()
    x0 = np.array([0, 0, 0, -1.0, 0, 0])
    pipe = LeaderPipeline(PipelineConfig(ROBOTS, 'md_ekf', initial_state=x0))
    assert pipe.restore(ck) == '' and pipe.set_map(room_map()) == ''
    assert pipe.add_odometry('robot0', 0.05, np.zeros(3)) == ''
    assert pipe.discarded_checkpoint and pipe.last_update is None
    np.testing.assert_array_equal(pipe.filter.x, x0)


def test_no_cycle_before_every_robot_has_odometry():
    """After a restart the observations can arrive before the first odometry: that batch is dropped
    (counted), not predicted with u = 0 (which put the leader 1.1 m behind in one fault-test run)."""
    ck = _running_pipeline().checkpoint()
    pipe = LeaderPipeline(PipelineConfig(ROBOTS, 'md_ekf', initial_state=np.zeros(6)))
    assert pipe.restore(ck) == '' and pipe.set_map(room_map()) == ''
    pipe.add_observations('robot0', 9.0, EMPTY, now=9.0, sensor='scan')
    assert pipe.process(9.0) is None and pipe.rejected['no_odometry'] == 1
    for r in ROBOTS:
        assert pipe.add_odometry(r, 9.2, ck.odom[0] + np.array([0.5, 0.0, 0.0])) == ''
    pipe.add_observations('robot0', 9.25, EMPTY, now=9.25, sensor='scan')
    pipe.process(9.25)
    assert pipe.filter.x[0] == pytest.approx(ck.x[0] + 0.5, abs=1e-9)
