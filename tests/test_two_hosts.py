"""Two hosts for real (issue 8): the formation split over a lossy, slow link between network namespaces.

Host ``a`` (leader host): sim, map_server, observer robot0, md_ekf, risk_map, global and local
planner, leader, mission_monitor. Host ``b`` (followers' host): observers and follower controllers
of robot1 and robot2. The hosts are two network namespaces joined by a veth pair
(tests/netns_hosts.py); each end drops 10 % of the packets it receives at random (iptables
statistic match) and shapes its egress to 2 Mbit/s (tbf). Each host has its own Fast DDS profile:
UDPv4 over its veth address only, the peer's address as initial peer, no shared memory (/dev/shm is
shared between namespaces and would bypass the link).

Compromise: the sim runs on the leader host, so the followers' scans cross the link (on real robots
the laser is on the follower itself and only observations, commands and the formation state would
cross). The reported bytes per second are therefore an upper bound of what a real formation needs.

The test runs the mission to its end and asserts: traffic really crosses the veth, the followers
receive /formation/state at >= 3 Hz of sim time, md_ekf gets every follower's observations, the
followers move, and the goal is reached with zero collisions (summary.json). With
``TWO_HOSTS_SHORT=1`` in the environment it stops after 70 s of wall time instead and asserts the
link and progress only (leader travel), as it did before session 20.
"""
from __future__ import annotations

import json
import os
import pathlib
import subprocess
import sys
import time

import pytest
import yaml

import netns_hosts as nh
from conftest import ROOT, stop_process_group, wait_for

FULL_MISSION = os.environ.get('TWO_HOSTS_SHORT', '0') != '1'
SCENARIO, ROBOTS = 'door_opens', 3
WORLD = 'office_door_opens'
LINK_RATE = '2mbit'              # tbf on both veth ends
DROP_PROBABILITY = 0.1           # random loss of every packet received over the link, each way
WINDOW = 200.0 if FULL_MISSION else 70.0   # [wall s] the monitor ends the mission after this (FULL: ~ the scenario's 200 s sim limit)
STARTUP_LIMIT = 60.0             # [wall s] for the first formation state to reach the followers' host
LEADER_PARTICIPANTS = 12         # DDS participants discovery expects on the leader host (9 nodes, probe, margin)
FOLLOWER_PARTICIPANTS = 7        # on the followers' host (4 nodes, probe, margin)
ANNOUNCE_PERIOD = 3.0            # [s] participant announcements (Fast DDS default; 1 s cost ~3x the discovery bytes)
STEADY_AFTER = 15.0              # [wall s] after the first state reaches the followers: steady-state traffic from here
TRANSPORT_FAILURE = 'All whitelist interfaces were filtered out'
MIN_STATE_RATE = 3.0             # [Hz, sim time] formation states reaching the followers' host
MIN_STATE_DELIVERED = 0.95       # of the states seen on the leader host in the same window (measured 99.6-100 %)
MIN_OBSERVED_FRACTION = 0.8      # md_ekf diagnostics saying a follower's observations are 'ok'
MIN_LEADER_TRAVEL = 1.0          # [m] the mission makes progress (leader ground truth)
MIN_FOLLOWER_TRAVEL = 0.5        # [m] the followers' commands cross the link and move them

LEADER_TOPICS = ['/clock:rosgraph_msgs/msg/Clock', '/formation/state:formation_msgs/msg/FormationState',
                 '/diagnostics:diagnostic_msgs/msg/DiagnosticArray',
                 '/robot0/ground_truth:nav_msgs/msg/Odometry:sensor',
                 '/robot1/ground_truth:nav_msgs/msg/Odometry:sensor',
                 '/robot2/ground_truth:nav_msgs/msg/Odometry:sensor']
LEADER_TOPICS += [f'/robot{k}/{s}:sensor_msgs/msg/LaserScan:sensor' for k in (1, 2) for s in ('scan', 'scan_hokuyo')]
FOLLOWER_TOPICS = ['/formation/state:formation_msgs/msg/FormationState']
FOLLOWER_TOPICS += [f'/robot{k}/observations:formation_msgs/msg/FeatureObservations:sensor' for k in (1, 2)]
FOLLOWER_TOPICS += [f'/robot{k}/cmd_vel:geometry_msgs/msg/Twist:sensor' for k in (1, 2)]
# nodes of the followers' host, as the graph names them (for the cross-link estimate)
FOLLOWER_NODES = {'/robot1/observer', '/robot2/observer', '/follower_robot1', '/follower_robot2'}


# ---------------------------------------------------------------- fixtures
@pytest.fixture(scope='session')
def iptables_binary() -> str:
    """An iptables that works inside a namespace; installs Debian's iptables if none is there."""
    reason = nh.namespace_support()
    if reason:
        pytest.skip(f'two-host test needs network namespaces: {reason}')
    check = nh.TwoHosts(tag=f'fm{os.getpid()}i')
    check.create()
    try:
        binary = nh.working_iptables(check.a.ns)
        if binary is None:
            failure = nh.install_iptables()
            binary = nh.working_iptables(check.a.ns)
            if binary is None:
                pytest.skip(f'no working iptables for the packet loss: {failure or "installed but unusable"}')
    finally:
        check.remove()
    return binary


@pytest.fixture
def two_hosts(iptables_binary: str):
    """The two namespaces with the lossy 2 Mbit/s link; removed at teardown, pass or fail."""
    hosts = nh.TwoHosts()
    hosts.remove()             # leftovers of a killed run with the same pid
    try:
        hosts.create()
    except RuntimeError as err:
        pytest.skip(f'cannot create network namespaces: {err}')
    try:
        hosts.limit_rate(LINK_RATE)
        hosts.drop_randomly(iptables_binary, DROP_PROBABILITY)
        assert hosts.wait_up(), 'the veth pair did not come up'
        yield hosts
    finally:
        hosts.remove()
        assert not hosts.exists(), 'namespaces left behind'


@pytest.fixture
def host_spawn(two_hosts, spawn):
    """``spawn`` set up after (so torn down before) the namespaces its processes run in."""
    return spawn


# ---------------------------------------------------------------- launch files
def _split_launch(tmp_path: pathlib.Path) -> tuple[pathlib.Path, pathlib.Path]:
    """Split mission.launch.yaml into a leader-host and a followers'-host launch file."""
    share = ROOT / 'src' / 'formation_sim' / 'launch'
    mission = yaml.safe_load((share / 'mission.launch.yaml').read_text())['launch']
    sim = yaml.safe_load((share / 'sim.launch.yaml').read_text())['launch']

    def follower_side(entry: dict) -> bool:
        node = entry.get('node', {})
        return (node.get('exec') == 'follower'
                or (node.get('exec') == 'observer' and node.get('namespace') != 'robot0'))

    sim_leader = [e for e in sim if not follower_side(e)]
    sim_leader_file = tmp_path / 'sim_leader_host.launch.yaml'
    sim_leader_file.write_text(yaml.safe_dump({'launch': sim_leader}, sort_keys=False))
    leader = []
    for entry in mission:
        if follower_side(entry) or entry.get('node', {}).get('exec') == 'recorder':
            continue
        if 'include' in entry:
            entry = {'include': dict(entry['include'], file=str(sim_leader_file))}
        leader.append(entry)
    followers = [e for e in mission if 'arg' in e or 'let' in e]
    # sim.launch.yaml's arguments as the include sets them (the followers' observers use them)
    mission_args = {e['arg']['name'] for e in mission if 'arg' in e}
    include = next(e['include'] for e in mission if 'include' in e)
    passed = {a['name']: str(a['value']) for a in include.get('arg', [])}
    for entry in sim:
        if 'arg' not in entry:
            continue
        name = entry['arg']['name']
        value = passed.get(name, entry['arg'].get('default', ''))
        if name not in mission_args or value != f'$(var {name})':
            followers.append({'let': {'name': name, 'value': value}})
    followers += [e for e in sim if follower_side(e)] + [e for e in mission if follower_side(e)]
    leader_file, followers_file = tmp_path / 'leader_host.launch.yaml', tmp_path / 'followers_host.launch.yaml'
    leader_file.write_text(yaml.safe_dump({'launch': leader}, sort_keys=False))
    followers_file.write_text(yaml.safe_dump({'launch': followers}, sort_keys=False))
    return leader_file, followers_file


# ---------------------------------------------------------------- helpers
def _read_json(path: pathlib.Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _sim_rate(stamps: list[float]) -> tuple[float, float]:
    """Distinct stamps per second of their span, and the span [s]."""
    uniq = sorted(set(stamps))
    if len(uniq) < 2:
        return 0.0, 0.0
    span = uniq[-1] - uniq[0]
    return (len(uniq) - 1) / span if span > 0 else 0.0, span


def _graph_subscribers(env: dict[str, str], host: nh.Host, topics: list[str]) -> dict[str, list[str]]:
    """Per topic, the fully qualified names of the nodes subscribing to it (seen from ``host``)."""
    code = ('import json, sys, time, rclpy\n'
            'rclpy.init(); n = rclpy.create_node("_netns_graph")\n'
            f'want = {sorted(FOLLOWER_NODES)!r}\n'
            'end, seen = time.monotonic() + 20.0, None\n'
            'while time.monotonic() < end and (seen is None or time.monotonic() < seen + 3.0):\n'
            '    rclpy.spin_once(n, timeout_sec=0.1)\n'
            '    names = {(ns.rstrip("/") + "/" + nm) for nm, ns in n.get_node_names_and_namespaces()}\n'
            '    if seen is None and set(want) <= names: seen = time.monotonic()\n'
            'out = {}\n'
            'for t in sys.argv[1:]:\n'
            '    out[t] = sorted((i.node_namespace.rstrip("/") + "/" + i.node_name) for i in n.get_subscriptions_info_by_topic(t)'
            ' if not i.node_name.startswith("_"))\n'
            'print(json.dumps(out))\n')
    res = subprocess.run([*host.prefix(), sys.executable, '-c', code, *topics], env=env, capture_output=True,
                         text=True, timeout=60)
    return json.loads(res.stdout.strip().splitlines()[-1]) if res.returncode == 0 and res.stdout.strip() else {}


# ---------------------------------------------------------------- the test
def test_formation_over_a_lossy_two_host_link(two_hosts, host_spawn, ros_env, tmp_path, capsys):
    hosts: nh.TwoHosts = two_hosts
    domain = int(ros_env['ROS_DOMAIN_ID'])
    leader_host, follower_host = hosts.a, hosts.b
    env_a = nh.host_env(ros_env, nh.write_profile(tmp_path / 'fastdds_leader_host.xml', leader_host.address,
                                                  follower_host.address, domain, LEADER_PARTICIPANTS,
                                                  FOLLOWER_PARTICIPANTS, ANNOUNCE_PERIOD))
    env_b = nh.host_env(ros_env, nh.write_profile(tmp_path / 'fastdds_followers_host.xml', follower_host.address,
                                                  leader_host.address, domain, FOLLOWER_PARTICIPANTS,
                                                  LEADER_PARTICIPANTS, ANNOUNCE_PERIOD))
    assert 'tbf' in hosts.qdisc(leader_host) and 'tbf' in hosts.qdisc(follower_host)
    leader_file, followers_file = _split_launch(tmp_path)
    results = tmp_path / 'results'
    ros2 = str(ROOT / 'tooling' / 'bin' / 'ros2')
    mission_args = [f'scenario:={SCENARIO}', f'robots:={ROBOTS}', f'results_dir:={results}', 'figures:=false']
    probe_script = str(ROOT / 'tests' / 'netns_hosts.py')
    probe_a, probe_b = tmp_path / 'probe_leader_host.json', tmp_path / 'probe_followers_host.json'
    probe_time = WINDOW + STARTUP_LIMIT + 30.0

    counters0 = leader_host.counters()
    t0 = time.monotonic()
    # followers first: they wait for /clock and /formation/state
    followers = host_spawn([*follower_host.prefix(), ros2, 'launch', str(followers_file), *mission_args],
                           name='followers_host', env=env_b)
    def start_probe_b(attempt: int):
        return host_spawn([*follower_host.prefix(), sys.executable, probe_script, 'probe', str(probe_b),
                           str(probe_time), *FOLLOWER_TOPICS], name=f'probe_followers_host{attempt}', env=env_b)

    probe_b_proc = start_probe_b(0)
    probe_a_proc = host_spawn([*leader_host.prefix(), sys.executable, probe_script, 'probe', str(probe_a),
                               str(probe_time), *LEADER_TOPICS], name='probe_leader_host', env=env_a)
    stop_on_collision = 'true' if FULL_MISSION else 'false'
    leader = host_spawn([*leader_host.prefix(), ros2, 'launch', str(leader_file), *mission_args,
                         f'wall_timeout:={WINDOW:.1f}', f'stop_on_collision:={stop_on_collision}'],
                        name='leader_host', env=env_a)

    restarts = []

    def first_state_on_followers_host() -> bool:
        nonlocal probe_b_proc
        # Seen once in 4 runs: the probe's UDP transport found no whitelisted interface at start
        # (Fast DDS error below) and never received anything; the nodes were fine. Restart it once.
        if not restarts and TRANSPORT_FAILURE in probe_b_proc.log_path.read_text(errors='replace'):
            stop_process_group(probe_b_proc)
            restarts.append(time.monotonic() - t0)
            probe_b_proc = start_probe_b(1)
        data = _read_json(probe_b)
        return bool(data and data['topics']['/formation/state']['count'] > 0)

    assert wait_for(first_state_on_followers_host, STARTUP_LIMIT), (
        'no /formation/state reached the followers\' host\n' + leader.log_path.read_text()[-3000:]
        + followers.log_path.read_text()[-2000:])
    t_first = time.monotonic()
    # graph snapshot (who subscribes to what, seen from the leader host) for the traffic estimate
    topics = [s.split(':')[0] for s in LEADER_TOPICS + FOLLOWER_TOPICS] + ['/parameter_events', '/rosout']
    wait_for(lambda: leader.poll() is not None, max(0.0, t_first + STEADY_AFTER - time.monotonic()))
    t_steady, counters_steady = time.monotonic(), leader_host.counters()
    subscribers = _graph_subscribers(env_a, leader_host, topics)
    try:
        leader.wait(timeout=WINDOW + 60.0)      # the monitor ends the leader host's launch (wall_timeout)
    except subprocess.TimeoutExpired:
        pytest.fail('leader host launch did not end\n' + leader.log_path.read_text()[-3000:])
    t_end = time.monotonic()
    counters1 = leader_host.counters()
    drops = {h.ns: h.dropped_by_iptables(hosts.iptables) for h in (leader_host, follower_host)}
    for proc in (probe_a_proc, probe_b_proc, followers):
        stop_process_group(proc)
    a, b = _read_json(probe_a), _read_json(probe_b)
    summary = _read_json(results / SCENARIO / 'summary.json')
    assert a and b, 'probes wrote nothing'
    assert summary is not None, 'no summary.json\n' + leader.log_path.read_text()[-3000:]

    # ---- report: bytes per second on the link, each way, and the topics that dominate
    elapsed, steady = t_end - t0, t_end - t_steady
    a_to_b = (counters1['tx_bytes'] - counters0['tx_bytes']) / elapsed
    b_to_a = (counters1['rx_bytes'] - counters0['rx_bytes']) / elapsed
    a_to_b_steady = (counters1['tx_bytes'] - counters_steady['tx_bytes']) / steady
    b_to_a_steady = (counters1['rx_bytes'] - counters_steady['rx_bytes']) / steady
    lines = [f'link {LINK_RATE}, {DROP_PROBABILITY:.0%} loss each way, {elapsed:.0f} s wall '
             f'(first state on the followers\' host after {t_first - t0:.0f} s); '
             f'packets dropped by iptables {drops}; probe restarts {restarts}',
             f'  whole run: leader->followers {a_to_b / 1e3:.1f} kB/s, followers->leader {b_to_a / 1e3:.1f} kB/s',
             f'  steady (last {steady:.0f} s): leader->followers {a_to_b_steady / 1e3:.1f} kB/s, '
             f'followers->leader {b_to_a_steady / 1e3:.1f} kB/s',
             '  payload estimate (serialized size x rate x subscribers on the other host):']
    estimate = []
    for probe, probe_host_nodes in ((a, 'leader'), (b, 'followers')):
        for topic, st in probe['topics'].items():
            published_on_followers_host = topic.endswith(('/observations', '/cmd_vel'))
            if st['count'] == 0 or published_on_followers_host != (probe_host_nodes == 'followers'):
                continue
            span = max(st['wall'][-1] - st['wall'][0], 1e-9) if st['count'] > 1 else probe['duration']
            rate = (st['count'] - 1) / span if st['count'] > 1 else 0.0
            size = st['bytes'] / st['count']
            subs = [n for n in subscribers.get(topic, [])]
            remote = [n for n in subs if (n in FOLLOWER_NODES) == (probe_host_nodes == 'leader')]
            estimate.append((size * rate * len(remote), topic, size, rate, len(remote)))
    for bps, topic, size, rate, remote in sorted(estimate, reverse=True):
        if remote:
            lines.append(f'    {topic}: {size:.0f} B x {rate:.1f} Hz x {remote} remote subscriber(s) = {bps / 1e3:.1f} kB/s')
    state_rate, state_span = _sim_rate(b['topics']['/formation/state']['stamps'])
    diags = a['md_ekf_diagnostics']
    observed = {}
    for robot in ('robot1', 'robot2'):
        flags = [d['values'].get(f'observations_{robot}') == 'ok' for d in diags]
        tail = flags[flags.index(True):] if True in flags else []
        observed[robot] = (sum(tail), len(tail))
    sent = set(a['topics']['/formation/state']['stamps'])       # published on the leader host
    got = set(b['topics']['/formation/state']['stamps'])
    window = {t for t in sent if got and min(got) <= t <= max(got)}
    delivered = len(window & got) / max(len(window), 1)
    travel = {r: a['topics'][f'/{r}/ground_truth'].get('path_m', 0.0) for r in ('robot0', 'robot1', 'robot2')}
    lines.append(f'  /formation/state on the followers\' host: {state_rate:.2f} Hz over {state_span:.1f} s of sim time, '
                 f'{delivered:.1%} of the {len(window)} the leader host saw; '
                 f'md_ekf diagnostics with the follower\'s observations ok: {observed}; '
                 f'ground-truth path [m]: {", ".join(f"{r} {v:.1f}" for r, v in travel.items())}; '
                 f'summary: outcome {summary.get("outcome")}, collisions {summary.get("collisions")}, '
                 f'leader path {summary.get("path_length_m", 0):.1f} m, mission time {summary.get("mission_time_s")} s')
    report = '\n'.join(lines)
    (tmp_path / 'link_report.txt').write_text(report + '\n' + json.dumps(subscribers, indent=1))
    with capsys.disabled():
        print('\n' + report)

    # ---- traffic really crossed the veth (no shared-memory bypass): scans alone are > 10 kB/s
    assert a_to_b > 10e3 and b_to_a > 1e3, report
    # ---- the formation state keeps reaching the followers' host over the lossy link
    assert state_span > 10.0, f'states over only {state_span:.1f} s of sim time'
    assert state_rate >= MIN_STATE_RATE, f'/formation/state at {state_rate:.2f} Hz (sim) on the followers\' host'
    assert delivered >= MIN_STATE_DELIVERED, report   # reliable QoS: retransmitted through the loss
    # ---- the leader gets the followers' observations (md_ekf diagnostics, after its first 'ok')
    for robot, (ok, total) in observed.items():
        assert total > 0, f'md_ekf never had observations of {robot}: {diags[-1:]}'
        assert ok / total >= MIN_OBSERVED_FRACTION, (robot, ok, total)
    # ---- the mission makes progress: the monitor sampled states, the leader and the followers moved
    assert summary['state_samples'] > 20, summary
    if FULL_MISSION:
        assert summary['goal_reached'] and summary['collisions'] == 0, summary
    else:
        assert summary['path_length_m'] >= MIN_LEADER_TRAVEL, summary
    for robot in ('robot1', 'robot2'):     # their commands crossed the link and moved them
        assert travel[robot] >= MIN_FOLLOWER_TRAVEL, f'{robot} moved only {travel[robot]:.2f} m'
