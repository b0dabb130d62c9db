"""Workspace test: the generic topic fuzzer against the running mission (issue 8, hostile input).

tooling/fuzz_topics.py discovers every topic the mission's nodes subscribe to from the live
graph and publishes a bounded number of hostile messages built from each type's rosidl
introspection (see its docstring for the value classes and what it does not fuzz: /clock,
the simulator's evaluation channel, services). Afterwards:
  * every node process is alive (the launch still runs, its log shows no death and no
    traceback, the graph still has every node);
  * every /formation/state and /<robot>/pose md_ekf published during and after fuzzing is
    finite with a symmetric positive-definite covariance;
  * every node with a fuzzed subscription counts rejections in /diagnostics.
The mission itself need not succeed: it runs with stop_on_collision:=false and a long
timeout, so a collision (the mission does not reach its goal yet, and fuzzed commands within
the limits do move the robots) does not end the launch while the fuzzer runs.
"""
from __future__ import annotations

import json
import os
import sys
import time

import pytest

from conftest import ROOT, run

ROBOTS = 3
MESSAGES = 6000          # total fuzzed messages (bounded)
DURATION = 50.0          # longest fuzzing time [wall s] (the count is reached first unless the machine is loaded)
NODES = 13               # sim, map_server, 3 observers, md_ekf, risk_map, 2 planners, leader, 2 followers, monitor

# Diagnostics status name -> predicate over its key/values that says "rejections were counted".
def _sum(values: dict, keys) -> int:
    return sum(int(values.get(k, 0)) for k in keys)


REJECTION_COUNTERS = {
    'md_ekf: formation localization': lambda v: sum(int(x) for k, x in v.items() if k.startswith('rejected_')),
    'formation_planning/risk_map': lambda v: _sum(v, ['maps_rejected']),
    'formation_planning/global_planner': lambda v: _sum(v, ['rejected']),
    'formation_planning/local_planner': lambda v: _sum(v, ['rejected']),
    'formation_control/leader': lambda v: sum(int(x) for k, x in v.items() if k.startswith('rejected_')
                                              or k in ('paths_rejected', 'scans_rejected')),
    'sim': lambda v: sum(int(x) for k, x in v.items() if k.endswith('.cmd_rejected')),
}
for _i in range(ROBOTS):
    REJECTION_COUNTERS[f'/robot{_i}/observer: feature extraction'] = lambda v: _sum(v, ['scans_rejected'])
for _i in range(1, ROBOTS):
    REJECTION_COUNTERS[f'formation_control/follower/robot{_i}'] = (
        lambda v: sum(int(x) for k, x in v.items() if k.startswith('rejected_') or k == 'scans_rejected'))


@pytest.fixture
def ros_env(ros_env):
    """The conftest environment; FORMATION_TEST_DOMAIN_ID (if set) pins the domain for hand runs."""
    if os.environ.get('FORMATION_TEST_DOMAIN_ID'):
        ros_env['ROS_DOMAIN_ID'] = os.environ['FORMATION_TEST_DOMAIN_ID']
    return ros_env


def test_fuzzed_topics_crash_no_node_and_outputs_stay_valid(spawn, ros_env, tmp_path):
    t0 = time.monotonic()
    # Half real time: the mission must outlast the fuzzer. In a fresh-clone `make test` (session 6)
    # door_opens reached its goal at 90 s of sim time (85 s wall), the launch ended with the monitor,
    # and the fuzzer, done at 122 s, found every node gone.
    launch = spawn(['ros2', 'launch', 'formation_sim', 'mission.launch.yaml', 'scenario:=door_opens',
                    f'robots:={ROBOTS}', 'record:=false', 'figures:=false', f'results_dir:={tmp_path}/results',
                    'timeout:=3000', 'stop_on_collision:=false', 'real_time_factor:=0.5'], name='mission')
    report_path = tmp_path / 'fuzz.json'
    result = run([sys.executable, str(ROOT / 'tooling' / 'fuzz_topics.py'), '--out', str(report_path),
                  '--messages', str(MESSAGES), '--duration', str(DURATION), '--robots', str(ROBOTS),
                  '--wait-nodes', str(NODES), '--wait-timeout', '60', '--settle-max', '20', '--seed', '0'],
                 env=ros_env, timeout=170)
    log = launch.log_path.read_text(errors='replace')
    assert result.returncode == 0, f'fuzzer failed:\n{result.stdout}\n{result.stderr}\nlaunch log tail:\n{log[-3000:]}'
    report = json.loads(report_path.read_text())
    print(result.stdout.strip(), f'(test wall so far {time.monotonic() - t0:.0f} s)')

    # every node alive
    assert launch.poll() is None, f'launch ended (code {launch.returncode}):\n{log[-3000:]}'
    bad = [i for i in (log.find('Traceback'), log.find('process has died')) if i >= 0]
    assert not bad, log[max(min(bad) - 300, 0):min(bad) + 5000]
    assert len(report['nodes_before']) == NODES, report['nodes_before']
    assert set(report['nodes_before']) <= set(report['nodes_after']), report['nodes_after']

    # bounded and thorough: thousands of messages over every subscribed topic but /clock
    topics = report['topics']
    assert '/clock' not in topics and '/clock' in report['excluded']
    for expected in ('/formation/state', '/map/features', '/robot0/observations', '/robot1/scan_hokuyo',
                     '/robot2/odom', '/robot0/cmd_vel', '/planning/global_path', '/planning/risk_map'):
        assert expected in topics, f'{expected} not discovered: {sorted(topics)}'
    assert 1000 <= report['messages_sent'] <= MESSAGES
    for topic, counts in report['per_topic'].items():
        assert counts['total'] >= 20 and len([m for m in counts if m != 'total']) == 4, (topic, counts)
    assert not report['generation_errors'], report['generation_errors']

    # outputs: states and poses during and after fuzzing, all finite with SPD covariance
    assert not report['violations'], report['violations'][:5]
    checked, before = report['outputs_checked'], report['outputs_checked_before']
    assert report['outputs_checked_during_fuzz'].get('/formation/state', 0) >= 1, report['outputs_checked_during_fuzz']
    for topic in ['/formation/state'] + [f'/robot{i}/pose' for i in range(ROBOTS)]:
        assert checked.get(topic, 0) > before.get(topic, 0), (topic, checked, before)

    # every node with a fuzzed input counts rejections in /diagnostics
    diagnostics = report['diagnostics']
    counted = {}
    for name, rejected in REJECTION_COUNTERS.items():
        assert name in diagnostics, f'no /diagnostics status {name!r}: {sorted(diagnostics)}'
        counted[name] = rejected(diagnostics[name])
    print('rejections per node:', json.dumps(counted))
    assert all(v > 0 for v in counted.values()), counted
