"""observer: defaults in code equal config/observer.yaml; bad parameters stop it with one line."""
from __future__ import annotations

import os
import pathlib
import subprocess
import sys

import pytest
import yaml

from formation_localization.observer_node import EXTRACTION_PARAMETERS, RANGE_BIAS_SIGMA

CONFIG = pathlib.Path(__file__).resolve().parents[1] / 'config' / 'observer.yaml'


def test_yaml_defaults_equal_code_defaults():
    values = yaml.safe_load(CONFIG.read_text())['/**']['ros__parameters']
    for name, (default, _) in EXTRACTION_PARAMETERS.items():
        assert values[name] == default, name
    assert values['range_bias_sigma'] == [RANGE_BIAS_SIGMA]
    assert values['range_sigma'] == [0.005] and values['range_sigma_relative'] == [0.0]
    assert values['scan_topics'] == ['scan'] and values['laser_mounts'] == [0.0, 0.0, 0.0]
    assert values['use_sim_time'] is True


@pytest.mark.parametrize('args, word', [
    (['-p', 'range_sigma:=-0.1'], 'range_sigma'),
    (['-p', 'min_points:=2'], 'min_points'),
    (['-p', 'min_length:=abc'], 'min_length'),
    (['-p', 'scan_topics:=[scan, scan_hokuyo]', '-p', 'range_sigma:=[0.1, 0.2, 0.3]'], 'range_sigma'),
])
def test_bad_parameter_exits_with_one_line(args, word):
    env = dict(os.environ, ROS_DOMAIN_ID=str(101 + (os.getpid() * 17 + 7) % 130))
    result = subprocess.run([sys.executable, '-m', 'formation_localization.observer_node', '--ros-args',
                             '-r', '__ns:=/robot1', *args],
                            capture_output=True, text=True, timeout=30, env=env, start_new_session=True)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and word in lines[0] and 'Traceback' not in result.stderr, result.stderr
