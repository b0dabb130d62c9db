"""Bad `ros2` input gives ONE line on stderr, a non-zero exit and no traceback."""
from __future__ import annotations

import pytest

from conftest import ROOT, run

ROS2 = str(ROOT / 'tooling' / 'bin' / 'ros2')

CASES = [
    # (argv, exact stderr line)
    (['run', 'no_such_pkg', 'talker'], "Package 'no_such_pkg' not found"),
    (['run', 'cli_fixture_pkg', 'no_such_exe'], "No executable found: 'no_such_exe' in package 'cli_fixture_pkg'"),
    (['run', 'cli_fixture_pkg', 'not_executable.txt'],
     "No executable found: 'not_executable.txt' in package 'cli_fixture_pkg'"),
    (['pkg', 'executables', 'no_such_pkg'], 'Package not found'),
    (['pkg', 'prefix', 'no_such_pkg'], 'Package not found'),
    (['launch', 'no_such_pkg', 'a.launch.yaml'], "Package 'no_such_pkg' not found"),
    (['topic', 'info', '/no_such_topic', '--spin-time', '1.5'], "Unknown topic '/no_such_topic'"),
    (['topic', 'type', '/no_such_topic', '--spin-time', '1.5'], "Unknown topic '/no_such_topic'"),
    (['topic', 'echo', '/x', 'no_such_pkg/msg/Nope'], 'The passed message type is invalid'),
    (['topic', 'echo', '/x', 'std_msgs/msg/Nope'], 'The passed message type is invalid'),
    (['topic', 'echo', '/x', 'not a type'], 'The passed message type is invalid'),
    (['topic', 'pub', '/x', 'std_msgs/msg/Nope', '{}'], 'The passed message type is invalid'),
    (['topic', 'hz', '/x', 'nope/msg/Nope'], 'The passed message type is invalid'),
    (['interface', 'show', 'formation_msgs/msg/Nope'], "Unknown interface 'formation_msgs/msg/Nope'"),
    (['interface', 'show', 'no_such_pkg/msg/Nope'], "Unknown package 'no_such_pkg'"),
    (['topic', 'pub', '/x', 'std_msgs/msg/String', '{data: [1'],
     "The passed value needs to be a dictionary in YAML format: expected ',' or ']', but got '<stream end>' "
     '(line 1, column 10)'),
    (['topic', 'pub', '/x', 'std_msgs/msg/String', '[1, 2]'],
     'The passed value needs to be a dictionary in YAML format'),
    (['topic', 'pub', '/x', 'std_msgs/msg/String', 'data: "a'],
     "The passed value needs to be a dictionary in YAML format: found unexpected end of stream (line 1, column 9)"),
    (['topic', 'pub', '/x', 'std_msgs/msg/String', '{nope: 1}'],
     "Failed to populate field: 'std_msgs/msg/String' has no field 'nope'"),
    (['topic', 'pub', '/x', 'std_msgs/msg/Int8', '{data: 300}'],
     "Failed to populate field 'data': 300 out of range [-128, 127] of int8"),
    (['topic', 'pub', '/x', 'geometry_msgs/msg/Twist', '{linear: {x: abc}}'],
     "Failed to populate field 'linear.x': expected a number, got 'abc'"),
    (['topic', 'pub', '/x', 'formation_msgs/msg/Feature', '{params: [1.0, 2.0, 3.0]}'],
     "Failed to populate field 'params': expected 2 values, got 3"),
]


@pytest.mark.parametrize('argv,message', CASES, ids=[' '.join(c[0][:3]) + f' #{i}' for i, c in enumerate(CASES)])
def test_one_line_error(argv, message, fixture_package_env):
    result = run([ROS2] + argv, fixture_package_env, timeout=30)
    assert result.returncode != 0
    assert 'Traceback' not in result.stderr + result.stdout
    assert result.stderr.splitlines() == [message]
    assert result.stdout == ''
