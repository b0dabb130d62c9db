"""`ros2 run`, `ros2 pkg`, and `ros2 topic pub|echo|list|info|hz` between separate processes."""
from __future__ import annotations

import os
import re
import signal
import sys

import yaml

from conftest import ROOT, run, wait_for

ROS2 = str(ROOT / 'tooling' / 'bin' / 'ros2')


def test_pkg_executables_prefix_list(fixture_package_env):
    env = fixture_package_env
    result = run([ROS2, 'pkg', 'executables', 'formation_sim'], env, timeout=20)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines == sorted(lines) and {'formation_sim sim', 'formation_sim map_server'} <= set(lines)
    assert all(line.startswith('formation_sim ') for line in lines)
    result = run([ROS2, 'pkg', 'executables', 'cli_fixture_pkg'], env, timeout=20)
    assert result.stdout == 'cli_fixture_pkg talker\n'  # the non-executable file is not listed
    prefix = env['AMENT_PREFIX_PATH'].split(os.pathsep)[0]
    assert run([ROS2, 'pkg', 'prefix', 'cli_fixture_pkg'], env).stdout == prefix + '\n'
    assert run([ROS2, 'pkg', 'prefix', '--share', 'cli_fixture_pkg'], env).stdout == \
        os.path.join(prefix, 'share', 'cli_fixture_pkg') + '\n'
    names = run([ROS2, 'pkg', 'list'], env).stdout.splitlines()
    assert {'cli_fixture_pkg', 'formation_msgs', 'formation_sim', 'std_msgs'} <= set(names)
    assert names == sorted(names)


def test_run_execs_installed_executable_with_ros_args(spawn, fixture_package_env):
    """`ros2 run PKG EXE --ros-args ...` replaces itself with the node (same pid) and passes the args."""
    env = fixture_package_env
    talker = spawn([ROS2, 'run', 'cli_fixture_pkg', 'talker', '--ros-args', '-r', '__node:=run_talker',
                    '-p', 'greeting:=salut'], name='talker', env=env)
    result = run([ROS2, 'topic', 'echo', '--once', '/chatter'], env, timeout=40)
    assert re.fullmatch(r'data: salut \d+\n---\n', result.stdout), result.stdout + result.stderr
    assert '/run_talker' in run([ROS2, 'node', 'list'], env, timeout=30).stdout.split()
    with open(f'/proc/{talker.pid}/cmdline', 'rb') as handle:
        argv = handle.read().split(b'\0')
    assert any(part.endswith(b'lib/cli_fixture_pkg/talker') for part in argv), argv  # exec'd, no wrapper
    os.kill(talker.pid, signal.SIGINT)
    assert talker.wait(timeout=15) == 0


def test_run_passes_help_to_executable(fixture_package_env, tmp_path):
    """Flags after PKG EXE belong to the executable, not to `ros2 run`."""
    env = dict(fixture_package_env)
    prefix = env['AMENT_PREFIX_PATH'].split(os.pathsep)[0]
    script = os.path.join(prefix, 'lib', 'cli_fixture_pkg', 'echo_args')
    with open(script, 'w') as handle:
        handle.write(f'#!{sys.executable}\nimport sys\nprint(sys.argv[1:])\nsys.exit(7)\n')
    os.chmod(script, 0o755)
    result = run([ROS2, 'run', 'cli_fixture_pkg', 'echo_args', '--help', '-x', 'a b'], env, timeout=20)
    assert result.returncode == 7
    assert result.stdout == "['--help', '-x', 'a b']\n"
    result = run([ROS2, 'run', '--prefix', 'env FOO=bar', 'cli_fixture_pkg', 'echo_args', 'z'], env, timeout=20)
    assert result.stdout == "['z']\n"


def test_pub_echo_list_info_hz(spawn, ros_env):
    pub = spawn([ROS2, 'topic', 'pub', '-r', '10', '--qos-durability', 'transient_local', '/cli_chatter',
                 'geometry_msgs/msg/Twist', '{linear: {x: 0.5, y: -1}, angular: {z: 0.25}}'], name='pub')
    result = run([ROS2, 'topic', 'echo', '--once', '/cli_chatter'], ros_env, timeout=40)
    assert result.returncode == 0, result.stderr
    assert yaml.safe_load(result.stdout.rstrip()[:-3]) == {
        'linear': {'x': 0.5, 'y': -1.0, 'z': 0.0}, 'angular': {'x': 0.0, 'y': 0.0, 'z': 0.25}}
    listing = run([ROS2, 'topic', 'list', '-t'], ros_env, timeout=30).stdout.splitlines()
    assert '/cli_chatter [geometry_msgs/msg/Twist]' in listing
    info = run([ROS2, 'topic', 'info', '/cli_chatter'], ros_env, timeout=30)
    assert info.stdout.splitlines()[:2] == ['Type: geometry_msgs/msg/Twist', 'Publisher count: 1']
    verbose = run([ROS2, 'topic', 'info', '-v', '/cli_chatter'], ros_env, timeout=30).stdout
    assert 'Endpoint type: PUBLISHER' in verbose and 'Durability: TRANSIENT_LOCAL' in verbose
    hz = spawn([ROS2, 'topic', 'hz', '/cli_chatter'], name='hz')
    rate_re = re.compile(r'average rate: ([\d.]+)\n\tmin: [\d.]+s max: [\d.]+s std dev: [\d.]+s window: (\d+)')
    assert wait_for(lambda: rate_re.search(hz.log_path.read_text()), timeout=30), hz.log_path.read_text()
    rates = [float(r) for r, _ in rate_re.findall(hz.log_path.read_text())]
    assert 7.0 < rates[-1] < 13.0  # 10 Hz nominal on a loaded 2-core machine
    assert 'publishing #1: geometry_msgs.msg.Twist(linear=geometry_msgs.msg.Vector3(x=0.5, y=-1.0, z=0.0)' \
        in pub.log_path.read_text()


def test_pub_once_waits_for_subscriber(spawn, ros_env):
    echo = spawn([ROS2, 'topic', 'echo', '/cli_once', 'std_msgs/msg/String'], name='echo')
    result = run([ROS2, 'topic', 'pub', '--once', '/cli_once', 'std_msgs/msg/String', 'data: one shot'],
                 ros_env, timeout=40)
    assert result.returncode == 0, result.stderr
    assert wait_for(lambda: 'data: one shot\n---\n' in echo.log_path.read_text(), timeout=10)
