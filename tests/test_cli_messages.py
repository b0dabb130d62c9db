"""`ros2 topic echo --once` receives every formation_msgs message from a separate process.

A fixture node publishes SAMPLES (every formation_msgs message with non-trivial
content); each topic is echoed by its own `ros2 topic echo --once` process and
the printed YAML is compared field by field with the published values.
"""
from __future__ import annotations

import importlib
import math
import pathlib
import subprocess
import sys

import pytest
import yaml

from conftest import ROOT, wait_for

sys.path.insert(0, str(pathlib.Path(__file__).parent / 'fixtures'))
from formation_msg_samples import SAMPLES  # noqa: E402

ROS2 = str(ROOT / 'tooling' / 'bin' / 'ros2')
PUBLISHER = str(ROOT / 'tests' / 'fixtures' / 'publish_all_formation_msgs.py')
# float32 fields (RiskMap risk/standard_error, MapMetaData resolution) carry ~7 digits.
FLOAT_REL_TOL = 1e-6
FLOAT_ABS_TOL = 1e-12


def assert_same(expected, actual, path: str = '') -> None:
    """Compare nested dicts/lists: floats with tolerance, everything else exactly."""
    if isinstance(expected, dict):
        assert isinstance(actual, dict), f'{path}: expected a mapping, got {actual!r}'
        for key, value in expected.items():
            assert key in actual, f'{path}.{key} missing from echo output'
            assert_same(value, actual[key], f'{path}.{key}')
    elif isinstance(expected, list):
        assert isinstance(actual, list) and len(actual) == len(expected), \
            f'{path}: expected {len(expected)} items, got {actual!r}'
        for i, (e, a) in enumerate(zip(expected, actual)):
            assert_same(e, a, f'{path}[{i}]')
    elif isinstance(expected, float):
        assert isinstance(actual, float), f'{path}: expected a float, got {actual!r}'
        assert math.isclose(actual, expected, rel_tol=FLOAT_REL_TOL, abs_tol=FLOAT_ABS_TOL), \
            f'{path}: {actual!r} != {expected!r}'
    else:
        assert type(actual) is type(expected) and actual == expected, f'{path}: {actual!r} != {expected!r}'


def field_names(type_name: str) -> list[str]:
    """Return the field names of a message type, in definition order."""
    package, _, name = type_name.split('/')
    return list(getattr(importlib.import_module(f'{package}.msg'), name).get_fields_and_field_types())


def test_echo_every_formation_message(spawn, ros_env):
    publisher = spawn([sys.executable, PUBLISHER], name='publisher')
    assert wait_for(lambda: 'publishing samples' in publisher.log_path.read_text(), timeout=20), \
        publisher.log_path.read_text()
    # All echoes at once: each waits for discovery (0-3 s here), so in parallel the test stays short.
    echoes = {topic: subprocess.Popen([ROS2, 'topic', 'echo', '--once', topic], env=ros_env,
                                      stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                      start_new_session=True)
              for topic in SAMPLES}
    outputs = {}
    try:
        for topic, proc in echoes.items():
            out, err = proc.communicate(timeout=40)
            assert proc.returncode == 0, f'{topic}: exit {proc.returncode}\n{err}'
            outputs[topic] = out
    finally:
        for proc in echoes.values():
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    assert publisher.poll() is None, 'publisher died'
    for topic, (type_name, expected) in SAMPLES.items():
        text = outputs[topic]
        assert text.rstrip().endswith('---'), f'{topic}: no --- separator:\n{text}'
        document = yaml.safe_load(text.rstrip()[:-3])
        assert list(document) == field_names(type_name), f'{topic}: fields {list(document)}'
        assert_same(expected, document, topic)


def test_echo_field_and_csv(spawn, ros_env):
    """--field selects a nested value; --csv flattens; a bad field is a one-line error."""
    from conftest import run
    publisher = spawn([sys.executable, PUBLISHER], name='publisher')
    assert wait_for(lambda: 'publishing samples' in publisher.log_path.read_text(), timeout=20)
    result = run([ROS2, 'topic', 'echo', '--once', '/cli_test/formation_state',
                  '--field', 'absolute_poses'], ros_env, timeout=40)
    assert result.returncode == 0, result.stderr
    poses = yaml.safe_load(result.stdout.rstrip()[:-3])
    assert_same(SAMPLES['/cli_test/formation_state'][1]['absolute_poses'], poses)
    result = run([ROS2, 'topic', 'echo', '--once', '--csv', '--field', 'params', '/cli_test/feature'],
                 ros_env, timeout=40)
    assert result.returncode == 0, result.stderr
    assert [float(v) for v in result.stdout.strip().split(',')] == SAMPLES['/cli_test/feature'][1]['params']
    result = run([ROS2, 'topic', 'echo', '--once', '/cli_test/feature', '--field', 'header.stamp'],
                 ros_env, timeout=40)
    assert result.returncode == 1
    assert result.stderr.strip().splitlines() == [
        "Invalid field 'header.stamp': 'formation_msgs/msg/Feature' has no field 'header'"], result.stderr


@pytest.mark.parametrize('name', ['Feature', 'FeatureObservations', 'StochasticMap', 'Pose2DWithCovariance',
                                  'FormationState', 'RiskMap', 'MissionStatus'])
def test_interface_show(name, ros_env):
    """`ros2 interface show` prints the .msg file (comments included) and expands nested types."""
    from conftest import run
    result = run([ROS2, 'interface', 'show', f'formation_msgs/msg/{name}'], ros_env, timeout=20)
    assert result.returncode == 0, result.stderr
    source = (ROOT / 'src' / 'formation_msgs' / 'msg' / f'{name}.msg').read_text().rstrip().splitlines()
    top_level = [line for line in result.stdout.rstrip('\n').splitlines() if not line.startswith('\t')]
    assert top_level == [line.rstrip() for line in source]
    if any(line.startswith('std_msgs/Header') for line in source):
        assert '\tbuiltin_interfaces/Time stamp' in result.stdout.splitlines()
        assert '\t\tuint32 nanosec' in result.stdout.splitlines()


def test_interface_list_has_every_formation_message(ros_env):
    from conftest import run
    result = run([ROS2, 'interface', 'list'], ros_env, timeout=20)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[0] == 'Messages:'
    for name in ('Feature', 'FeatureObservations', 'StochasticMap', 'Pose2DWithCovariance', 'FormationState',
                 'RiskMap', 'MissionStatus'):
        assert f'    formation_msgs/msg/{name}' in lines
    assert '    formation_msgs/srv/SetDoor' in lines
