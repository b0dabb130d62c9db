"""Lost, late and reordered observations during the whole mission (issue 8), free-running.

tests/fixtures/lossy_relay.py sits between the observers (`observations_topic:=observations_raw`) and
md_ekf: it drops 30 % of the observation messages at random and delays the rest 200 +- 200 ms, so
consecutive scans of one robot arrive out of order. The production nodes are unchanged. The door_opens
mission with 3 robots (free-running: a lockstep sim would hide the delay) must reach its goal with zero
collisions, and the MD-EKF must stay consistent: NEES at or below the 95 % upper bound on >= 90 % of
the scored steps.

Collected since session 19, when the controllers started steering on the state carried to the present
(formation_control README, "Steering on the present"): before, the followers weaved on the late state
and touched each other at the mission's start in about 1 run of 8 (sessions 8, 10 and 19). The history
of this test (sessions 4-19: NEES 0.42-1.00, the control-layer stands and collisions it found) is in
the README, "Reliability". FAULT_TESTS_RECORD=true records every topic (mission.mcap in the test's
results directory). ~2 min.
"""
from __future__ import annotations

import json
import os
import pathlib
import signal
import subprocess
import sys

from conftest import ROOT

ROS2 = str(ROOT / 'tooling' / 'bin' / 'ros2')
RECORD = 'true' if os.environ.get('FAULT_TESTS_RECORD', '').lower() in ('1', 'true') else 'false'
WALL_LIMIT = 240.0
NEES_FRACTION = 0.9


def launch_mission(spawn, tmp_path: pathlib.Path, name: str, *extra: str) -> tuple[subprocess.Popen, pathlib.Path]:
    """Start the door_opens mission with 3 robots; return the launch process and its results dir."""
    results = tmp_path / 'results'
    proc = spawn([ROS2, 'launch', 'formation_sim', 'mission.launch.yaml', 'scenario:=door_opens', 'robots:=3',
                  f'results_dir:={results}', f'wall_timeout:={WALL_LIMIT:.1f}', f'record:={RECORD}',
                  'figures:=false', 'lockstep:=false', *extra], name=name)
    return proc, results / 'door_opens'


def finish(proc: subprocess.Popen, results: pathlib.Path) -> dict:
    """Wait for the mission's end and return summary.json."""
    try:
        proc.wait(timeout=WALL_LIMIT + 60)
    except subprocess.TimeoutExpired:
        raise AssertionError('launch did not end\n' + proc.log_path.read_text()[-4000:]) from None
    summary_file = results / 'summary.json'
    assert summary_file.is_file(), 'no summary\n' + proc.log_path.read_text()[-4000:]
    return json.loads(summary_file.read_text())


def check_mission(summary: dict) -> None:
    brief = {k: summary.get(k) for k in ('outcome', 'collisions', 'mission_time_s', 'nees_below_upper_fraction')}
    assert summary['goal_reached'], {**brief, 'end_state': summary.get('end_state')}
    assert summary['collisions'] == 0, brief


def test_observation_loss_delay_and_reordering(spawn, tmp_path, capsys):
    relay = spawn([sys.executable, str(ROOT / 'tests' / 'fixtures' / 'lossy_relay.py'),
                   '--robots', 'robot0', 'robot1', 'robot2', '--drop', '0.3', '--delay', '0.2',
                   '--jitter', '0.2', '--seed', '3'], name='relay')
    proc, results = launch_mission(spawn, tmp_path, 'mission_lossy', 'observations_topic:=observations_raw')
    summary = finish(proc, results)
    relay.send_signal(signal.SIGINT)
    relay.wait(timeout=10)
    lines = [line for line in relay.log_path.read_text().splitlines() if line.startswith('{')]
    assert lines, 'the relay printed no counters\n' + relay.log_path.read_text()[-2000:]
    counts = json.loads(lines[-1])
    with capsys.disabled():
        print(f"\nlossy mission: relay {counts}; outcome {summary['outcome']} at {summary['mission_time_s']:.1f} s, "
              f"collisions {summary['collisions']}, min clearance {summary['min_clearance_m']:.3f} m, "
              f"NEES <= upper on {summary['nees_below_upper_fraction']:.3f} of the steps, "
              f"md_ekf batches {summary.get('md_ekf_batches')}")
    assert 0.25 < counts['dropped'] / counts['received'] < 0.35, counts
    assert counts['reordered'] > 0, counts
    check_mission(summary)
    assert summary['nees_below_upper_fraction'] >= NEES_FRACTION, summary['nees_below_upper_fraction']
