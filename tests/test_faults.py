"""Killed nodes during the running mission (issue 8), as real processes over DDS.

`ros2 launch formation_sim mission.launch.yaml scenario:=door_opens robots:=3 respawn:=true` runs
free (lockstep:=false) at FREE_RTF x real time (so an outage of t wall seconds lasts FREE_RTF x t in
sim time); the test kills one
node by PID (SIGKILL) in the corridor, before the door, and the launch restarts it RESPAWN_DELAY
later. A watcher process (tests/fixtures/topic_watch.py) logs what arrives. These tests do not need
the mission to reach its goal (no scenario does yet, README): they stop it after the recovery.
- a follower's controller: the sim stops the robot by its 0.5 s command timeout; the new controller
  commands within REJOIN_LIMIT of its start;
- a follower's observer: the leader keeps localizing with the others, its diagnostics name robot1
  stale, and robot1's observations are back within REJOIN_LIMIT of the new process's start;
- a follower's controller, mission to its end (lockstep, so the outcome does not depend on the
  load): the sim's control barrier waits once for the dead controller, then runs on without it
  (robot stopped by the command timeout); the restarted controller rejoins and the mission reaches
  its goal with zero collisions;
- the leader's md_ekf: both followers publish only zero commands from stale_timeout (1 s) after the
  kill until its respawn; the restarted md_ekf resumes from its checkpoint (diagnostics), its first
  leader position is within RESUME_ERROR of the ground truth (a cold start would put the leader
  back at the spawn, metres behind), and the followers drive again.
"""
from __future__ import annotations

import json
import os
import pathlib
import signal
import subprocess
import sys
import time

import numpy as np

from conftest import ROOT, live_processes, wait_for
from formation_control.node_runtime import seconds_since_process_start
from mission_common import LOCKSTEP_RTF

ROS2 = str(ROOT / 'tooling' / 'bin' / 'ros2')
RESPAWN_DELAY = 5.0       # [s] launch respawn_delay
# The free-running missions run the sim at 0.7 x real time. At 1.0 the 3-robot mission keeps 1.76 of
# this machine's 2 cores busy (session 6; every node is its own scheduling group), so a restarted
# Python node gets about a third of a core: 0.6 s of import CPU took 2-3 s of wall time, where on a
# follower robot its own computer runs only that robot's two nodes. Session 6, 3 runs each, first
# observation / first command after the new process started: 1.0 -> 0.74-2.07 s / 0.99-1.08 s,
# 0.7 -> 0.87-1.11 s / 0.63-1.02 s, 0.5 -> 0.81-1.89 s / 0.72-0.86 s (scans come slower).
# Sim-time durations below are converted to wall time by wall(). Lockstep runs use
# mission_common.LOCKSTEP_RTF (1.0; at 3.0 the restart test's formation also stalled 2.1 m before the
# goal, not investigated).
FREE_RTF = float(os.environ.get('FAULT_TESTS_RTF', '0.7'))
REJOIN_LIMIT = 2.0        # [s] from the restarted observer's process start to its first message
STALE_TIMEOUT = 1.0       # [s] the followers' stale_timeout (config/follower.yaml)
RESUME_ERROR = 0.3        # [m] first leader position after an md_ekf restart vs ground truth
WATCH = [sys.executable, str(ROOT / 'tests' / 'fixtures' / 'topic_watch.py')]
# FAULT_TESTS_RECORD=true records every topic into <tmp_path>/results/door_opens/mission.mcap, to look
# into a failure (off by default: the recorder is one more busy process).
RECORD = 'true' if os.environ.get('FAULT_TESTS_RECORD', '').lower() in ('1', 'true') else 'false'


def wall(sim_seconds: float) -> float:
    """Return the wall time [s] of a free-running sim-time span."""
    return sim_seconds / FREE_RTF


def start(spawn, tmp_path: pathlib.Path, name: str, lockstep: bool = False) -> subprocess.Popen:
    results = tmp_path / 'results'
    return spawn([ROS2, 'launch', 'formation_sim', 'mission.launch.yaml', 'scenario:=door_opens', 'robots:=3',
                  f'results_dir:={results}', 'wall_timeout:=300.0', f'record:={RECORD}', 'figures:=false',
                  f'lockstep:={str(lockstep).lower()}',
                  f'real_time_factor:={LOCKSTEP_RTF if lockstep else FREE_RTF}',
                  'respawn:=true', f'respawn_delay:={RESPAWN_DELAY}'], name=name)


def lines(watcher: subprocess.Popen, topic: str) -> list[list[str]]:
    """[time, values...] of every line the watcher logged for topic."""
    out = []
    for line in watcher.log_path.read_text().splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[1] == topic:
            out.append([float(parts[0])] + parts[2:])
    return out


def child_pid(launch: subprocess.Popen, *needles: str) -> int | None:
    """PID of the launch's child process whose command line contains every needle."""
    for entry in pathlib.Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            ppid = int((entry / 'stat').read_text().rsplit(')', 1)[1].split()[1])
            cmd = (entry / 'cmdline').read_bytes().replace(b'\0', b' ').decode()
        except (OSError, ValueError, IndexError):
            continue
        if ppid == launch.pid and all(n in cmd for n in needles):
            return int(entry.name)
    return None


def process_start_monotonic(pid: int) -> float:
    """Start time of a process on the time.monotonic() clock."""
    return time.monotonic() - seconds_since_process_start(pid)


def kill(launch: subprocess.Popen, *needles: str) -> tuple[int, float]:
    pid = child_pid(launch, *needles)
    assert pid is not None, f'no child matching {needles}\n' + launch.log_path.read_text()[-3000:]
    os.kill(pid, signal.SIGKILL)
    return pid, time.monotonic()


def machine_load(token: str) -> str:
    """The load average and the formation processes not of this test (a restart measured under what load)."""
    needle = f'FORMATION_TEST_TOKEN={token}'.encode()
    others = sum(1 for _, cmdline, environ in live_processes()
                 if b'formation' in cmdline and needle not in environ.split(b'\0'))
    return f'load average {os.getloadavg()}, {others} formation processes of other runs'


def wait_started(watcher: subprocess.Popen, launch: subprocess.Popen) -> None:
    ok = wait_for(lambda: len(lines(watcher, '/formation/state')) >= 40, 120.0)
    assert ok, 'mission did not start\n' + launch.log_path.read_text()[-3000:]


def restart_follower_controller(launch: subprocess.Popen, watcher: subprocess.Popen) -> tuple[float, float]:
    """Kill robot1's controller, wait for the launch to respawn it and for its first command.

    Returns (kill time, start of the new process), both on the time.monotonic() clock."""
    old_pid, killed = kill(launch, '__node:=follower_robot1')
    assert wait_for(lambda: (child_pid(launch, '__node:=follower_robot1') or old_pid) != old_pid,
                    RESPAWN_DELAY + 10.0), 'controller not respawned'
    restarted = process_start_monotonic(child_pid(launch, '__node:=follower_robot1'))
    assert wait_for(lambda: any(t > restarted for t, *_ in lines(watcher, '/robot1/cmd_vel')), 20.0)
    return killed, restarted


def test_killed_observer_leader_keeps_localizing_and_robot_rejoins(spawn, tmp_path):
    watcher = spawn(WATCH + ['/formation/state:formation_msgs/msg/FormationState',
                             '/robot1/observations:formation_msgs/msg/FeatureObservations',
                             '--diag', 'md_ekf:observations_robot1'], name='watch')
    launch = start(spawn, tmp_path, 'mission_observer_fault')
    wait_started(watcher, launch)
    old_pid, killed = kill(launch, '__node:=observer', '__ns:=/robot1')
    assert wait_for(lambda: (child_pid(launch, '__node:=observer', '__ns:=/robot1') or old_pid) != old_pid,
                    RESPAWN_DELAY + 10.0), 'observer not respawned'
    new_pid = child_pid(launch, '__node:=observer', '__ns:=/robot1')
    restarted = process_start_monotonic(new_pid)
    assert wait_for(lambda: any(t > restarted for t, *_ in lines(watcher, '/robot1/observations')), 20.0)
    time.sleep(1.0)
    states = [t for t, *_ in lines(watcher, '/formation/state')]
    during = [t for t in states if killed + wall(1.5) < t < restarted]
    # >= 2 Hz of sim time, nominal 4
    assert len(during) >= 2 * FREE_RTF * (restarted - killed - wall(1.5)), (len(during), restarted - killed)
    stale = [v for t, name, v in lines(watcher, '/diagnostics') if killed + wall(1.5) < t < restarted]
    assert any(v.startswith('observations_robot1=stale') for v in stale), stale
    back = min(t for t, *_ in lines(watcher, '/robot1/observations') if t > restarted)
    print(f'observer outage {restarted - killed:.2f} s, {len(during)} states meanwhile, '
          f'first observation {back - restarted:.2f} s after the new process started')
    assert back - restarted < REJOIN_LIMIT, back - restarted
    after = [v for t, name, v in lines(watcher, '/diagnostics') if t > back + 1.5]
    assert wait_for(lambda: any(v == 'observations_robot1=ok' for t, name, v in lines(watcher, '/diagnostics')
                                if t > back), 10.0), after


def test_killed_md_ekf_stops_the_followers_and_resumes_from_its_checkpoint(spawn, tmp_path):
    twist = 'geometry_msgs/msg/Twist:linear.x,angular.z'
    watcher = spawn(WATCH + [f'/robot1/cmd_vel:{twist}', f'/robot2/cmd_vel:{twist}',
                             '/formation/state:formation_msgs/msg/FormationState:'
                             'header.stamp.sec,header.stamp.nanosec,state[0],state[1]',
                             '/robot0/ground_truth:nav_msgs/msg/Odometry:'
                             'header.stamp.sec,header.stamp.nanosec,pose.pose.position.x,pose.pose.position.y',
                             '--diag', 'md_ekf:restored_from_checkpoint'], name='watch')
    launch = start(spawn, tmp_path, 'mission_md_ekf_fault')
    wait_started(watcher, launch)
    _, killed = kill(launch, '__node:=md_ekf')
    assert wait_for(lambda: any(t > killed + 0.5 for t, *_ in lines(watcher, '/formation/state')),
                    RESPAWN_DELAY + 30.0), 'md_ekf did not come back\n' + launch.log_path.read_text()[-3000:]
    resumed = min(t for t, *_ in lines(watcher, '/formation/state') if t > killed + 0.5)
    time.sleep(6.0)
    for robot in ('robot1', 'robot2'):
        cmds = [(t, float(v), float(w)) for t, v, w in lines(watcher, f'/{robot}/cmd_vel')]
        # until the respawn (md_ekf cannot publish before it; a follower may get the new state a little
        # before the watcher does, so the watcher's first new state is not the bound)
        stopped = [c for c in cmds if killed + wall(STALE_TIMEOUT + 0.5) < c[0] < killed + RESPAWN_DELAY]
        assert stopped and all(v == 0.0 and w == 0.0 for _, v, w in stopped), (robot, stopped[:5])
        moving = [c for c in cmds if c[0] > resumed + 1.0 and (c[1] != 0.0 or c[2] != 0.0)]
        assert moving, f'{robot} did not drive again after md_ekf came back'
    restored = [v for t, name, v in lines(watcher, '/diagnostics') if t > resumed]
    assert restored and all(v.startswith('restored_from_checkpoint=') and not v.endswith('=no')
                            and 'discarded' not in v for v in restored), restored[:3]
    # the first state after the restart against the ground truth at its stamp
    t_s, sec, nsec, x, y = next(row for row in lines(watcher, '/formation/state') if row[0] >= resumed)
    stamp = int(sec) + 1e-9 * int(nsec)
    truth = np.array([[int(s) + 1e-9 * int(n), float(a), float(b)]
                      for _, s, n, a, b in lines(watcher, '/robot0/ground_truth')])
    k = int(np.argmin(np.abs(truth[:, 0] - stamp)))
    error = float(np.hypot(float(x) - truth[k, 1], float(y) - truth[k, 2]))
    travelled = float(np.hypot(truth[k, 1] - truth[0, 1], truth[k, 2] - truth[0, 2]))
    print(f'md_ekf outage {resumed - killed:.2f} s; first state after it {error:.3f} m from the truth '
          f'(leader {travelled:.2f} m from where the watcher first saw it)')
    assert abs(truth[k, 0] - stamp) < 0.1
    assert error < RESUME_ERROR, error


def test_killed_follower_controller_robot_stops_by_command_timeout_and_rejoins(spawn, tmp_path, ros_env):
    """The sim stops a robot without a fresh cmd_vel for 0.5 s (a real base's watchdog); the restarted
    controller commands again within REJOIN_LIMIT of its process start."""
    watcher = spawn(WATCH + ['/robot1/cmd_vel:geometry_msgs/msg/Twist:linear.x,angular.z',
                             '/robot1/ground_truth:nav_msgs/msg/Odometry:twist.twist.linear.x,twist.twist.angular.z',
                             '/formation/state:formation_msgs/msg/FormationState'], name='watch')
    launch = start(spawn, tmp_path, 'mission_follower_fault')
    wait_started(watcher, launch)
    killed, restarted = restart_follower_controller(launch, watcher)
    time.sleep(1.0)
    # 0.5 s command timeout + braking at the Pioneer's 0.5 m/s^2 from at most 0.7 m/s: 1.9 s
    still = [(t, float(v), float(w)) for t, v, w in lines(watcher, '/robot1/ground_truth')
             if killed + wall(2.0) < t < restarted]
    assert still and all(abs(v) < 1e-6 and abs(w) < 1e-6 for _, v, w in still), still[:5]
    back = min(t for t, *_ in lines(watcher, '/robot1/cmd_vel') if t > restarted)
    # The node's own account (node_runtime.StartupTimeline): which part of the restart took the time.
    timeline = [line for line in launch.log_path.read_text().splitlines() if 'startup after process start' in line]
    load = machine_load(ros_env['FORMATION_TEST_TOKEN'])
    print(f'controller outage {restarted - killed:.2f} s, first command {back - restarted:.2f} s after the new '
          f'process started (the watcher\'s clock); the controllers say: {timeline}; {load}')
    assert back - restarted < REJOIN_LIMIT, (back - restarted, timeline, load)


def test_mission_completes_after_a_follower_controller_restart(spawn, tmp_path):
    """Issue 8: the follower whose controller died rejoins and the mission completes with zero collisions."""
    watcher = spawn(WATCH + ['/robot1/cmd_vel:geometry_msgs/msg/Twist:linear.x,angular.z',
                             '/formation/state:formation_msgs/msg/FormationState'], name='watch')
    launch = start(spawn, tmp_path, 'mission_follower_restart', lockstep=True)
    wait_started(watcher, launch)
    killed, restarted = restart_follower_controller(launch, watcher)
    try:
        launch.wait(timeout=360.0)
    except subprocess.TimeoutExpired:
        raise AssertionError('mission did not end\n' + launch.log_path.read_text()[-3000:]) from None
    summary = json.loads((tmp_path / 'results' / 'door_opens' / 'summary.json').read_text())
    brief = {k: summary.get(k) for k in ('outcome', 'collisions', 'mission_time_s', 'wall_time_s', 'min_clearance_m',
                                         'collision_events')}
    print(f'controller outage {restarted - killed:.2f} s (wall); {brief}')
    assert summary['goal_reached'], {**brief, 'end_state': summary.get('end_state')}
    assert summary['collisions'] == 0, brief
    assert summary['sim_timing']['lockstep']
    assert summary['sim_timing']['control_timeouts'] >= 1   # the barrier waited for the dead controller once
