"""Nodes as processes: bad input exits non-zero with one line; map_server serves a transient-local map."""
import os
import subprocess
import sys
import time

import numpy as np
import pytest

from conftest import WORLDS

DOMAIN = '91'  # an isolated DDS domain for these tests


def run_node(module, *ros_args, timeout=30):
    env = dict(os.environ, ROS_DOMAIN_ID=DOMAIN)
    cmd = [sys.executable, '-m', module, '--ros-args', *ros_args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)


def start_sim(*params: str) -> subprocess.Popen:
    """Start the sim node on DOMAIN with the given ``name:=value`` parameters."""
    args = [a for value in params for a in ('-p', value)]
    return subprocess.Popen([sys.executable, '-m', 'formation_sim.sim_node', '--ros-args', *args],
                            env=dict(os.environ, ROS_DOMAIN_ID=DOMAIN), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def one_line(stderr):
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, stderr
    return lines[0]


def test_sim_unknown_world_exits_with_one_line():
    r = run_node('formation_sim.sim_node', '-p', 'world:=no_such_world')
    assert r.returncode == 2
    assert 'no_such_world.yaml' in one_line(r.stderr)


def test_sim_bad_world_file_names_file_and_field(tmp_path):
    bad = tmp_path / 'w.yaml'
    bad.write_text((WORLDS / 'office_door.yaml').read_text().replace('goal: [26.0, -20.0]', 'goal: [26.0, .nan]'))
    r = run_node('formation_sim.sim_node', '-p', f'world:={bad}')
    assert r.returncode == 2
    line = one_line(r.stderr)
    assert str(bad) in line and 'field goal[1]' in line


@pytest.mark.parametrize('arg, text', [('robots:=9', 'robots must be 1..5'),
                                       ('real_time_factor:=-1', 'real_time_factor must be > 0'),
                                       ('step:=fast', 'step must be a number'),
                                       ('robots:=three', 'robots')])
def test_sim_bad_parameter(arg, text):
    r = run_node('formation_sim.sim_node', '-p', arg)
    assert r.returncode == 2
    assert text in one_line(r.stderr)


def test_map_server_bad_file(tmp_path):
    bad = tmp_path / 'broken.npz'
    bad.write_bytes(b'not a zip file')
    r = run_node('formation_sim.map_server_node', '-p', f'map_file:={bad}')
    assert r.returncode == 2
    assert str(bad) in one_line(r.stderr)


def test_map_server_serves_transient_local_map(monkeypatch):
    """A subscriber that joins after the single publish still gets the validated map."""
    monkeypatch.setenv('ROS_DOMAIN_ID', DOMAIN)
    import rclpy
    from formation_msgs.msg import StochasticMap
    from rclpy.node import Node

    from formation_localization.conversions import stochastic_map_from_msg
    from formation_sim.map_server_node import MAP_QOS

    env = dict(os.environ, ROS_DOMAIN_ID=DOMAIN)
    proc = subprocess.Popen([sys.executable, '-m', 'formation_sim.map_server_node', '--ros-args',
                             '-p', 'world:=office_door_opens'], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(2.0)  # the map is published before we subscribe
        rclpy.init()
        node = Node('map_probe')
        got = []
        node.create_subscription(StochasticMap, '/map/features', got.append, MAP_QOS)
        t0 = time.monotonic()
        while not got and time.monotonic() - t0 < 15.0:
            rclpy.spin_once(node, timeout_sec=0.2)
        node.destroy_node()
        rclpy.shutdown()
        assert got, 'no map received'
        msg = got[0]
        assert msg.header.frame_id == 'map' and msg.seed == 1 and 'office_door_opens' in msg.source
        m = stochastic_map_from_msg(msg)
        assert len(m.features) == len(msg.features) > 10
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def test_sim_node_topics_door_service_and_bad_commands(monkeypatch):
    """Scans at 4 Hz in sim time, odom/ground truth stamped, set_door works, NaN cmd_vel counted."""
    monkeypatch.setenv('ROS_DOMAIN_ID', DOMAIN)
    import math

    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from formation_msgs.srv import SetDoor
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from rclpy.node import Node
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import LaserScan

    proc = start_sim('robots:=2', 'world:=office_door_opens', 'real_time_factor:=4.0')
    rclpy.init()
    node = Node('sim_probe')
    try:
        scans, hokuyo, odom, diags = [], [], [], []
        node.create_subscription(LaserScan, '/robot1/scan', scans.append, qos_profile_sensor_data)
        node.create_subscription(LaserScan, '/robot1/scan_hokuyo', hokuyo.append, qos_profile_sensor_data)
        node.create_subscription(Odometry, '/robot0/odom', odom.append, 10)
        node.create_subscription(DiagnosticArray, '/diagnostics', diags.append, 10)
        cmd = node.create_publisher(Twist, '/robot0/cmd_vel', 10)
        client = node.create_client(SetDoor, '/sim/set_door')
        t0 = time.monotonic()
        while len(scans) < 12 and time.monotonic() - t0 < 20.0:
            rclpy.spin_once(node, timeout_sec=0.1)
        assert len(scans) >= 12, 'too few scans'
        stamps = [s.header.stamp.sec + 1e-9 * s.header.stamp.nanosec for s in scans]
        assert np.allclose(np.diff(stamps), 0.25, atol=1e-6)  # 4 Hz in sim time
        assert len(scans[0].ranges) == 361 and scans[0].header.frame_id == 'robot1/base_link'
        assert hokuyo and len(hokuyo[0].ranges) == 683
        assert odom and odom[-1].header.frame_id == 'robot0/odom'
        bad = Twist()
        bad.linear.x = math.nan
        for _ in range(3):
            cmd.publish(bad)
            rclpy.spin_once(node, timeout_sec=0.05)
        assert client.wait_for_service(timeout_sec=10.0)
        future = client.call_async(SetDoor.Request(door='door', open=True))
        rclpy.spin_until_future_complete(node, future, timeout_sec=10.0)
        assert future.result().success
        future = client.call_async(SetDoor.Request(door='nope', open=True))
        rclpy.spin_until_future_complete(node, future, timeout_sec=10.0)
        assert not future.result().success
        diags.clear()
        values = {}
        t0 = time.monotonic()
        while time.monotonic() - t0 < 10.0:
            rclpy.spin_once(node, timeout_sec=0.1)
            sim_status = [s for d in diags for s in d.status if s.name == 'sim']
            if sim_status:
                values = {kv.key: kv.value for kv in sim_status[-1].values}
                if values.get('robot0.cmd_rejected') == '3':
                    break
        assert values.get('robot0.cmd_rejected') == '3' and values.get('door.door') == 'open'
    finally:
        node.destroy_node()
        rclpy.shutdown()
        proc.terminate()
        proc.wait(timeout=10)


def test_lockstep_holds_sim_until_commands_arrive(monkeypatch):
    """With lockstep the sim waits after each scan for the robot's cmd_vel (or the timeout)."""
    monkeypatch.setenv('ROS_DOMAIN_ID', DOMAIN)
    import rclpy
    from geometry_msgs.msg import Twist
    from rclpy.node import Node
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import LaserScan

    proc = start_sim('robots:=1', 'world:=office_door_opens', 'real_time_factor:=10.0', 'lockstep:=true',
                     'lockstep_timeout:=0.5')
    rclpy.init()
    node = Node('lockstep_probe')
    try:
        scans = []
        node.create_subscription(LaserScan, '/robot0/scan', scans.append, qos_profile_sensor_data)
        cmd = node.create_publisher(Twist, '/robot0/cmd_vel', 10)
        t0 = time.monotonic()
        while not scans and time.monotonic() - t0 < 15.0:
            rclpy.spin_once(node, timeout_sec=0.05)
        assert scans
        # without commands: one 0.25 s scan cycle per 0.5 s timeout (10x would give 5 s sim in 2 s)
        start = len(scans)
        t0 = time.monotonic()
        while time.monotonic() - t0 < 2.0:
            rclpy.spin_once(node, timeout_sec=0.05)
        idle = len(scans) - start
        assert 2 <= idle <= 6
        # answering every scan with a command: the sim runs at (up to) the requested factor
        start = len(scans)
        t0 = time.monotonic()
        while time.monotonic() - t0 < 2.0:
            n = len(scans)
            rclpy.spin_once(node, timeout_sec=0.05)
            if len(scans) > n:
                cmd.publish(Twist())
        assert len(scans) - start > 3 * idle
    finally:
        node.destroy_node()
        rclpy.shutdown()
        proc.terminate()
        proc.wait(timeout=10)


def test_lockstep_barrier_waits_for_a_status_stamped_at_the_scan(monkeypatch):
    """lockstep_barrier: the sim holds after each scan until a MissionStatus stamped >= the scan arrives."""
    monkeypatch.setenv('ROS_DOMAIN_ID', DOMAIN)
    import rclpy
    from formation_msgs.msg import MissionStatus
    from rclpy.node import Node
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import LaserScan

    proc = start_sim('robots:=1', 'world:=office_door_opens', 'real_time_factor:=10.0', 'lockstep:=true',
                     'lockstep_timeout:=0.5', 'lockstep_barrier:=/test/status')
    rclpy.init()
    node = Node('barrier_probe')
    try:
        scans = []
        node.create_subscription(LaserScan, '/robot0/scan', scans.append, qos_profile_sensor_data)
        status = node.create_publisher(MissionStatus, '/test/status', 10)

        def scans_in(seconds, answer):
            start, t0 = len(scans), time.monotonic()
            while time.monotonic() - t0 < seconds:
                n = len(scans)
                rclpy.spin_once(node, timeout_sec=0.05)
                if answer and len(scans) > n:
                    msg = MissionStatus()
                    msg.header.stamp = answer(scans[-1].header.stamp)
                    status.publish(msg)
            return len(scans) - start

        t0 = time.monotonic()
        while not scans and time.monotonic() - t0 < 15.0:
            rclpy.spin_once(node, timeout_sec=0.05)
        assert scans
        idle = scans_in(2.0, None)                       # one scan per 0.5 s timeout
        assert 2 <= idle <= 6
        stale = scans_in(2.0, lambda s: type(s)(sec=max(0, s.sec - 1), nanosec=s.nanosec))  # older: no release
        assert stale <= 6
        fresh = scans_in(2.0, lambda s: s)               # stamped at the scan: released at once
        assert fresh > 3 * max(idle, stale)
    finally:
        node.destroy_node()
        rclpy.shutdown()
        proc.terminate()
        proc.wait(timeout=10)


def test_lockstep_control_period_holds_sim_for_a_slow_controller(monkeypatch):
    """lockstep_control_period: at every 0.1 s of sim time the sim waits for each robot's cmd_vel.

    The probe answers every scan's barrier at once but sends robot0's command only 0.2 s (wall)
    after each new control period: the sim then advances at most one period per answer
    (<= 0.1 s of sim time per 0.2 s wall, well below the requested factor 10). Once the probe goes
    quiet the sim waits one lockstep_timeout, marks robot0 silent and runs free again."""
    monkeypatch.setenv('ROS_DOMAIN_ID', DOMAIN)
    import rclpy
    from formation_msgs.msg import MissionStatus
    from geometry_msgs.msg import Twist
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import LaserScan

    proc = start_sim('robots:=1', 'world:=office_door_opens', 'real_time_factor:=10.0', 'lockstep:=true',
                     'lockstep_timeout:=0.5', 'lockstep_barrier:=/test/status',
                     'lockstep_control_period:=0.1')
    rclpy.init()
    node = Node('control_barrier_probe')
    try:
        clock = [0.0]
        status = node.create_publisher(MissionStatus, '/test/status', 10)

        def answer_scan(scan):
            msg = MissionStatus()
            msg.header.stamp = scan.header.stamp
            status.publish(msg)

        node.create_subscription(LaserScan, '/robot0/scan', answer_scan, qos_profile_sensor_data)
        node.create_subscription(Clock, '/clock', lambda m: clock.__setitem__(0, m.clock.sec + 1e-9 * m.clock.nanosec),
                                 QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
        cmd = node.create_publisher(Twist, '/robot0/cmd_vel', 10)

        def spin_for(seconds):
            t0 = time.monotonic()
            while time.monotonic() - t0 < seconds:
                rclpy.spin_once(node, timeout_sec=0.02)

        t0 = time.monotonic()
        while clock[0] < 1.0 and time.monotonic() - t0 < 15.0:
            spin_for(0.05)
        assert clock[0] >= 1.0, 'sim did not run before any command (robot0 not waited for yet)'
        cmd.publish(Twist())                               # robot0 joins the control barrier
        spin_for(0.3)
        start, sent = clock[0], 0
        t0 = time.monotonic()
        while time.monotonic() - t0 < 3.0:
            spin_for(0.2)
            cmd.publish(Twist())
            sent += 1
        slow = clock[0] - start
        assert 0.3 <= slow <= 0.1 * (sent + 2), (slow, sent)   # ~1.5 s at 10x would be 30 s
        spin_for(1.0)                                      # quiet: one 0.5 s wait, then robot0 is silent
        start = clock[0]
        spin_for(2.0)
        assert clock[0] - start > 2.0, clock[0] - start   # free again (held: <= 0.4 s; at 10x: ~20 s)
    finally:
        node.destroy_node()
        rclpy.shutdown()
        proc.terminate()
        proc.wait(timeout=10)


def test_mission_monitor_starts_without_a_goal_parameter_and_rejects_a_bad_one(tmp_path):
    """No `goal` parameter: the world's goal, the monitor starts and runs (it died at start in session 4's
    first build: an unset DOUBLE_ARRAY parameter raises); a malformed goal stops it at start with one line."""
    env = dict(os.environ, ROS_DOMAIN_ID=DOMAIN)
    proc = subprocess.Popen([sys.executable, '-m', 'formation_sim.mission_monitor_node', '--ros-args', '-p',
                             'world:=office_door_opens', '-p', f'results_dir:={tmp_path}', '-p', 'figures:=false'],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(4.0)
        assert proc.poll() is None, proc.communicate(timeout=5)
    finally:
        proc.terminate()
        _, err = proc.communicate(timeout=10)
    assert 'not initialized' not in err and 'Traceback' not in err, err[-2000:]
    bad = run_node('formation_sim.mission_monitor_node', '-p', 'world:=office_door_opens', '-p', 'goal:=[1.0, nan]')
    assert bad.returncode == 2 and 'parameter goal' in one_line(bad.stderr)
    for switch in ('unmapped_boxes', 'laps', 'stop_on_collision', 'figures'):  # bool('maybe') would be True
        bad = run_node('formation_sim.mission_monitor_node', '-p', 'world:=office_door_opens', '-p', f'{switch}:=maybe')
        assert bad.returncode == 2 and f'parameter {switch}: must be true or false' in one_line(bad.stderr)


def test_leader_cycle_ends_are_the_publishers_source_timestamps():
    """The monitor times the leader cycle with DDS source timestamps (its own scheduling left out)."""
    from formation_sim.mission_monitor_node import publish_time
    assert publish_time({'source_timestamp': 1_797_000_000_250_000_000}) == pytest.approx(1_797_000_000.25)
    before = time.time()
    assert before <= publish_time({'source_timestamp': 0}) <= time.time()  # no timestamp: now
    assert before <= publish_time(None) <= time.time()


def test_leader_cycle_is_split_at_the_state_of_the_same_scan():
    """scan -> md_ekf state and state -> local map add up to the whole cycle; unmatched stamps are skipped."""
    import types
    from formation_sim.mission_monitor_node import MissionMonitor
    monitor = types.SimpleNamespace(scan_wall={1.0: 100.0, 1.25: 100.25}, state_wall={}, cycle_ms=[],
                                    scan_to_state_ms=[], state_to_map_ms=[], observations_wall={},
                                    scan_to_observations_ms=[], observations_to_state_ms=[])
    header = types.SimpleNamespace(stamp=types.SimpleNamespace(sec=1, nanosec=0))
    observation = types.SimpleNamespace(header=header)

    def src(t):
        return {'source_timestamp': int(round(t * 1e9))}
    MissionMonitor.on_observations(monitor, observation, src(100.012))  # the leader's observation
    MissionMonitor.on_observations(monitor, observation, src(100.020))  # the last follower's: gather done
    MissionMonitor.on_observations(monitor, observation, src(100.004))  # arrives late, sent earlier
    MissionMonitor.note_state_time(monitor, 1.0, src(100.030))
    MissionMonitor.note_state_time(monitor, 7.0, src(100.040))  # no scan of that stamp: not counted
    MissionMonitor.on_local_grid(monitor, types.SimpleNamespace(header=header), src(100.055))
    assert monitor.scan_to_state_ms == pytest.approx([30.0], abs=1e-3)
    assert monitor.scan_to_observations_ms == pytest.approx([20.0], abs=1e-3)
    assert monitor.observations_to_state_ms == pytest.approx([10.0], abs=1e-3)
    assert monitor.state_to_map_ms == pytest.approx([25.0], abs=1e-3)
    assert monitor.cycle_ms == pytest.approx([55.0], abs=1e-3)
    assert monitor.state_wall == {}  # the matched state is used once


def test_mission_monitor_skips_malformed_diagnostics():
    """A status with missing or non-numeric values is skipped; the others still count."""
    import collections
    import types
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from formation_sim.mission_monitor_node import MissionMonitor
    monitor = types.SimpleNamespace(stage_ms=collections.defaultdict(list),
                                    local_cycle={'median': None, 'p99': None}, diag_dropped=0, sim_timing={},
                                    last_diagnostics={}, local_stages={})

    def status(name, message='', **values):
        return DiagnosticStatus(name=name, message=message,
                                values=[KeyValue(key=k, value=v) for k, v in values.items()])
    msg = DiagnosticArray(status=[status('sim', lockstep_waits='3'),                     # lockstep_timeouts missing
                                  status('formation_planning/local_planner', cycle_ms_median='5.0'),  # no p99
                                  status('relay', messages_dropped='many'),
                                  status('relay2', messages_dropped='7'),
                                  status('formation_control/leader', 'stopped: stretched', shape_error='3.2')])
    MissionMonitor.on_diagnostics(monitor, msg)
    assert monitor.sim_timing == {} and monitor.local_cycle['p99'] is None
    staged = status('formation_planning/local_planner', cycle_ms_median='9.0', cycle_ms_p99='12.0',
                    stage_plan_ms_median='3.5', stage_plan_ms_p99='5.0', stage_fov_ms_median='2.0')  # fov: no p99
    MissionMonitor.on_diagnostics(monitor, DiagnosticArray(status=[staged]))
    assert monitor.local_cycle == {'median': 9.0, 'p99': 12.0} and monitor.local_stages == {}  # skipped whole
    staged.values = [kv for kv in staged.values if kv.key != 'stage_fov_ms_median']
    MissionMonitor.on_diagnostics(monitor, DiagnosticArray(status=[staged]))
    assert monitor.local_stages == {'plan': {'median': 3.5, 'p99': 5.0}}
    assert monitor.diag_dropped == 7
    # end_state keeps every node's last message (malformed ones too) with the values that say why it stood
    assert monitor.last_diagnostics['formation_control/leader'] == 'stopped: stretched; shape_error 3.2'
    assert len(monitor.last_diagnostics) == 5
    many = DiagnosticArray(status=[status(f'fuzzed{i}') for i in range(200)])
    MissionMonitor.on_diagnostics(monitor, many)
    assert len(monitor.last_diagnostics) == 64  # MAX_DIAGNOSTIC_NAMES: invented names cannot grow it
    # a name kept truncated (80 characters) is still updated once the cap is reached
    long_name = 'formation_control/follower/' + 'x' * 100
    monitor.last_diagnostics.pop('fuzzed0')
    MissionMonitor.on_diagnostics(monitor, DiagnosticArray(status=[status(long_name, 'driving')]))
    MissionMonitor.on_diagnostics(monitor, DiagnosticArray(status=[status(long_name, 'stopped')]))
    assert monitor.last_diagnostics[long_name[:80]] == 'stopped' and len(monitor.last_diagnostics) == 64


def test_mission_monitor_describes_what_a_collision_was_with():
    """A growing /sim/collisions count is described (time, positions, smallest gaps) in summary.json."""
    import collections
    import types
    from std_msgs.msg import UInt32
    from formation_sim.core.world import load_world
    from formation_sim.mission_monitor_node import MissionMonitor
    world = load_world(WORLDS / 'office_door_opens.yaml')
    wall = world.walls[0]
    on_wall = 0.5 * (wall[:2] + wall[2:])                 # robot0 centred on a wall: gap -0.4 m
    truth = {'robot0': collections.deque([(9.0, np.array([*on_wall, 0.0]))]),
             'robot1': collections.deque([(9.0, np.array([*(on_wall + 30.0), 0.0]))])}
    logged = []
    monitor = types.SimpleNamespace(robot_ids=['robot0', 'robot1'], truth=truth, collisions=0, collision_events=[],
                                    world=world, now_s=lambda: 9.5, latest_truth=lambda r: truth[r][-1][1],
                                    get_logger=lambda: types.SimpleNamespace(error=logged.append))
    MissionMonitor.on_collisions(monitor, UInt32(data=1))
    MissionMonitor.on_collisions(monitor, UInt32(data=1))    # the latched count again: no new event
    assert monitor.collisions == 1 and len(monitor.collision_events) == 1 and len(logged) == 1
    event = monitor.collision_events[0]
    assert event['t'] == 9.5 and event['count'] == 1
    assert event['smallest_gaps_m'][0] == ['robot0', 'wall', pytest.approx(-0.4, abs=1e-3)]


def test_mission_monitor_drops_statuses_no_planner_could_publish():
    """Fuzzed statuses (unknown state, leaping replans, waypoint beyond its count) leave the score alone."""
    import collections
    import types
    from formation_msgs.msg import MissionStatus
    from formation_sim.mission_monitor_node import MissionMonitor, status_problem
    warned = []
    monitor = types.SimpleNamespace(replans=0, replan_points=[], risk_threshold=float('nan'), mission_state=-1,
                                    mission_reason='', statuses_rejected=collections.Counter(),
                                    latest_truth=lambda r: np.array([1.0, 2.0, 0.0]), robot_ids=['robot0'],
                                    target_waypoint=-1, current_waypoint=-1, max_waypoint_jump=0,
                                    shortcut_points=[], local_reason='',
                                    get_logger=lambda: types.SimpleNamespace(
                                        warn=lambda text, **kw: warned.append(text)))
    monitor.reject_status = lambda topic, msg, so_far: MissionMonitor.reject_status(monitor, topic, msg, so_far)

    def status(state=MissionStatus.EXECUTING, replans=0, waypoint=0, count=50):
        return MissionStatus(state=state, replans=replans, current_waypoint=waypoint, waypoint_count=count,
                             risk_threshold=0.1)
    MissionMonitor.on_status(monitor, status(replans=1))                  # a real replan: counted
    assert monitor.replans == 1 and monitor.replan_points == [[1.0, 2.0]]
    for fuzzed in (status(replans=4294967295), status(state=200, replans=2), status(waypoint=50),
                   status(waypoint=-7), status(count=4294967295, waypoint=2**31 - 1)):
        assert status_problem(fuzzed, 1) is not None
        MissionMonitor.on_status(monitor, fuzzed)
    assert monitor.replans == 1 and len(monitor.replan_points) == 1 and monitor.mission_state == MissionStatus.EXECUTING
    assert monitor.statuses_rejected['/mission/status'] == 5 and len(warned) == 5
    MissionMonitor.on_status(monitor, status(replans=1, state=MissionStatus.REACHED))   # the same count again: kept
    assert monitor.mission_state == MissionStatus.REACHED and monitor.replans == 1
    assert status_problem(status(replans=11), 1) is None and status_problem(status(replans=12), 1) is not None
    # the local planner's status: its own replan requests are not the global count, its waypoint is checked
    MissionMonitor.on_local_status(monitor, status(waypoint=10, replans=999))
    MissionMonitor.on_local_status(monitor, status(waypoint=2**31 - 1, count=2**31))   # a fuzzed leap ahead
    assert monitor.current_waypoint == 10 and monitor.max_waypoint_jump == 0
    assert monitor.statuses_rejected['/planning/local_status'] == 1


def test_mission_monitor_keeps_trajectories_unboxed_every_5_cm():
    """A soak keeps ~38 000 trajectory points: 16 bytes each (x, y float64), a point per 5 cm driven."""
    import array
    import collections
    import types
    from nav_msgs.msg import Odometry
    from formation_sim.mission_monitor_node import MissionMonitor
    monitor = types.SimpleNamespace(truth={'robot0': collections.deque(maxlen=10)},
                                    trajectories={'robot0': array.array('d')})
    for x in (0.0, 0.01, 0.04, 0.10, 0.12, 0.30):
        msg = Odometry()
        msg.pose.pose.position.x = x
        msg.pose.pose.orientation.w = 1.0
        MissionMonitor.on_ground_truth(monitor, 'robot0', msg)
    traj = monitor.trajectories['robot0']
    assert list(traj) == [0.0, 0.0, 0.10, 0.0, 0.30, 0.0]
    assert traj.itemsize * len(traj) == 16 * 3 and len(monitor.truth['robot0']) == 6
