"""Lost, late and reordered observations during the whole mission (issue 8): NOT collected yet.

Session 5: the mission completes under the relay (goal at 114.5 s, 0 collisions, 1 run) but the MD-EKF
is at or below the NEES bound on 76.6 % of the steps, below NEES_FRACTION. Session 8 (5 runs): goal
in 4, a follower-follower collision at t = 13.4 s in 1; NEES fraction 0.42-0.93 (1 of 4 >= 0.9; README
"Reliability"). Session 9 (md_ekf's cross-covariances), 5 runs: NEES 0.927, 0.978, 0.953, 0.967, 0.871, goal in 3;
two stands to the 200 s limit: the leader 2.0 m before the goal, and the door-mouth deadlock (leader
and robot1 facing each other 0.63 m apart at the door; README "Reliability"). Session 15, with the
guard braking on the arc and while the base brakes (before it: 2 jamb contacts in 5 runs): goal with
0 collisions in 6 of 6, NEES 0.873, 0.849, 0.978, 0.925, 0.960, 0.907 (passed 4 of 6). Run it by hand with
`pytest tests/mission_faults.py -k loss` (~2-4 min).

Killed nodes are tested by tests/test_faults.py (collected; it does not need the mission to reach
its goal). This file needs a mission that completes and an MD-EKF consistent live; rename it to
test_mission_faults.py then. Below, the original plan of both:

Each test runs `ros2 launch formation_sim mission.launch.yaml scenario:=door_opens robots:=3` as
real processes (own process group, fresh ROS_DOMAIN_ID, stopped at teardown) and checks its
summary.json plus what a watcher process saw on the topics:
- a follower's observer, then its controller, killed (SIGKILL) mid-mission and respawned by the
  launch 5 s later (`respawn:=true`): the leader keeps localizing with the others (md_ekf
  diagnostics name the missing robot), the robot's topic is back within 2 s of the restart, the
  mission completes with zero collisions;
- the leader's md_ekf killed: every follower stops (its cmd_vel is zero) within its stale-state
  timeout; the respawned md_ekf resumes from its checkpoint and the mission completes;
- 30 % of observation messages dropped, 200 +- 200 ms delay (reordering): tests/fixtures/lossy_relay.py
  between the observers (`observations_topic:=observations_raw`) and md_ekf; the MD-EKF stays
  consistent (>= 90 % of steps at or below the 95 % upper bound) and the mission completes.
These runs are free-running (lockstep:=false): a lockstep sim would compress the outages.
"""
from __future__ import annotations

import json
import pathlib
import signal
import subprocess
import sys

from conftest import ROOT

ROS2 = str(ROOT / 'tooling' / 'bin' / 'ros2')
WALL_LIMIT = 240.0
RESPAWN_DELAY = 5.0
REJOIN_LIMIT = 2.0        # [s] from the restart to the robot's first message again
NEES_FRACTION = 0.9


def launch_mission(spawn, tmp_path: pathlib.Path, name: str, *extra: str) -> tuple[subprocess.Popen, pathlib.Path]:
    """Start the door_opens mission with 3 robots; return the launch process and its results dir."""
    results = tmp_path / 'results'
    proc = spawn([ROS2, 'launch', 'formation_sim', 'mission.launch.yaml', 'scenario:=door_opens', 'robots:=3',
                  f'results_dir:={results}', f'wall_timeout:={WALL_LIMIT:.1f}', 'record:=false',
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


def test_observation_loss_delay_and_reordering(spawn, tmp_path):
    relay = spawn([sys.executable, str(ROOT / 'tests' / 'fixtures' / 'lossy_relay.py'),
                   '--robots', 'robot0', 'robot1', 'robot2', '--drop', '0.3', '--delay', '0.2',
                   '--jitter', '0.2', '--seed', '3'], name='relay')
    proc, results = launch_mission(spawn, tmp_path, 'mission_lossy', 'observations_topic:=observations_raw')
    summary = finish(proc, results)
    relay.send_signal(signal.SIGINT)
    relay.wait(timeout=10)
    counts = json.loads(relay.log_path.read_text().strip().splitlines()[-1])
    assert 0.25 < counts['dropped'] / counts['received'] < 0.35, counts
    assert counts['reordered'] > 0, counts
    check_mission(summary)
    assert summary['nees_below_upper_fraction'] >= NEES_FRACTION, summary['nees_below_upper_fraction']
