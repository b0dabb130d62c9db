"""Stuck detection and recovery (core/recovery.py): the monitor's timing, and a recorded deadlock it resolves."""
import pathlib

import numpy as np
import pytest
import yaml

from formation_control.core.recovery import RecoveryParams, StuckMonitor
from formation_control.core.spring_damper import Formation, SpringDamperParams, follower_step

PKG = pathlib.Path(__file__).resolve().parents[1]
FIXTURE = pathlib.Path(__file__).resolve().parent / 'fixtures' / 'door_jamb_deadlock.npz'


def test_standing_for_wait_seconds_starts_a_recovery_of_hold_seconds():
    monitor = StuckMonitor(RecoveryParams(speed=0.05, wait=3.0, hold=5.0))
    ticks = np.arange(0.0, 20.0, 0.1)
    recovering = np.array([monitor.update(t, 0.0) for t in ticks])
    started = ticks[np.flatnonzero(recovering)]
    assert started[0] == pytest.approx(3.0)                       # after 3 s standing
    assert np.all(recovering[(ticks >= 3.0 - 1e-9) & (ticks < 8.0 - 1e-9)])  # for 5 s
    assert not np.any(recovering[(ticks > 8.05) & (ticks < 11.0 - 1e-9)])   # then 3 s of standing again
    assert recovering[np.argmin(np.abs(ticks - 11.0))]
    assert monitor.recoveries == 3                                 # 3, 11, 19 s


def test_driving_or_a_deliberate_stop_restarts_the_count_and_zero_wait_is_off():
    monitor = StuckMonitor(RecoveryParams(speed=0.05, wait=3.0, hold=5.0))
    for t in np.arange(0.0, 2.95, 0.1):
        assert not monitor.update(t, 0.0)
    assert not monitor.update(3.0, 0.2)          # driving: not stuck
    assert not monitor.update(5.9, 0.0)          # standing again from 5.9 s
    monitor.reset()                              # stopped on purpose (stale state)
    assert not monitor.update(8.0, 0.0)          # 2.1 s since 5.9 s, but the count restarted at 8 s
    assert not monitor.update(10.9, 0.0)
    assert monitor.update(11.0, 0.0)
    off = StuckMonitor(RecoveryParams(wait=0.0))
    assert not any(off.update(t, 0.0) for t in np.arange(0.0, 30.0, 0.5))
    with pytest.raises(ValueError, match='hold'):
        StuckMonitor(RecoveryParams(hold=float('nan')))


def _node_params() -> SpringDamperParams:
    """The follower node's spring-damper parameters (config/follower.yaml)."""
    config = yaml.safe_load((PKG / 'config' / 'follower.yaml').read_text())['/**']['ros__parameters']
    names = SpringDamperParams.__dataclass_fields__
    return SpringDamperParams(**{k: float(v) for k, v in config.items() if k in names})


def test_a_recorded_door_jamb_deadlock_is_left_only_when_recovering():
    """door_opens, session 10: robot2 in the doorway at (8.57, 1.16), its target the leader's track
    round the west jamb into the north corridor. The follower node's inputs of t = 80 s (recorded
    live, tests/../fixtures) held at that pose for 4 s: without recovery the jamb corner's repulsion
    keeps u pointing back into the door and the command at v = 0 (it stood there 15 s live); while
    recovering, the robot drives north out of the door."""
    d = np.load(FIXTURE)
    base = Formation.regular(3, 1.5)
    assert np.allclose(base.offsets, d['offsets'])
    params = _node_params()
    results = {}
    for recovering in (False, True):
        cmd, u, blend = d['previous'].copy(), d['virtual_velocity'].copy(), float(d['previous_blend'])
        speeds = []
        for _ in range(40):
            v, w, _, u, blend = follower_step(
                int(d['index']), d['poses'], d['velocities'], float(d['leader_omega']), base, d['column'],
                d['scan_points'], cmd, u, blend, float(d['dt']), params, d['moving'], d['frame'],
                (d['track_points'], d['track_arc']), d['sight_points'], d['extra_force'], recovering)
            cmd = np.array([v, w])
            speeds.append(v)
        results[recovering] = (np.array(speeds), u)
    stuck_speeds, stuck_u = results[False]
    assert np.max(stuck_speeds) < 0.02, stuck_speeds
    assert stuck_u[1] < 0.1, stuck_u                 # not north: the pull round the corner loses
    free_speeds, free_u = results[True]
    assert free_speeds[-1] > 0.3, free_speeds
    assert free_u[1] > 0.5 and free_u[1] > 3 * abs(free_u[0]), free_u   # north, out of the door
