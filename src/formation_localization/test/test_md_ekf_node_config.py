"""md_ekf: the shipped YAML equals the node's defaults (but the start poses); a bad value stops it with one message."""
import os

import pytest
import rclpy
import yaml
from rclpy.parameter import Parameter

from formation_localization.md_ekf_node import DEFAULTS, MdEkfNode

CONFIG = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'config', 'md_ekf.yaml')
DOMAIN_ID = 12


def test_shipped_yaml_equals_the_node_defaults():
    with open(CONFIG) as fh:
        shipped = yaml.safe_load(fh)['md_ekf']['ros__parameters']
    assert set(shipped) <= set(DEFAULTS)
    differ = {k for k in shipped if shipped[k] != DEFAULTS[k]}
    assert differ == {'initial_poses'}  # the office_door start; the node's default is all zeros


@pytest.mark.parametrize('name,value,message', [
    ('pair_once_per', 'sensor', "parameter pair_once_per: 'sensor' is not robot or scan"),
    ('filter', 'ukf', "parameter filter: 'ukf' is not one of"),
    ('range_bias_sigma', [-0.01], 'parameters range_bias_sensors / range_bias_sigma'),
    ('parallel_line_sigma', -1.0, 'parameter parallel_line_sigma: -1.0 is not a finite value >= 0'),
    ('parallel_line_false_split', 1.5, 'parameter parallel_line_false_split: 1.5 is not in'),
    ('odom_variance_per_radian', [0.0, 0.0, -0.001], 'parameter odom_variance_per_radian: need 3 finite non-negative'),
    ('odom_variance_per_metre', [0.0004, 0.0001], 'parameter odom_variance_per_metre: need 3 finite non-negative'),
    ('differenced_gate', 1.0, 'parameter differenced_gate: 1.0 is not in'),
])
def test_bad_parameter_stops_the_node_naming_it(name, value, message):
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    try:
        with pytest.raises(ValueError, match=message.replace('(', r'\(')):
            MdEkfNode(context=ctx, parameter_overrides=[Parameter(name, value=value)])
    finally:
        rclpy.shutdown(context=ctx)
