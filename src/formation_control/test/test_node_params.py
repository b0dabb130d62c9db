"""Node parameters: YAML files match the declared parameters and defaults; bad values exit 2 with one line."""
import ast
import math
import os
import pathlib
import re
import subprocess
import sys

import pytest
import yaml

from formation_control.ros_common import FRAME_PARAMS, GUARD_PARAMS, SPRING_DAMPER_PARAMS

PKG = pathlib.Path(__file__).resolve().parents[1]
SHARED = {**SPRING_DAMPER_PARAMS, **GUARD_PARAMS, **FRAME_PARAMS}
DECLARE = re.compile(r"declare\(self, '(\w+)', ([^,]+),")


def _declared(module: str) -> dict:
    """Return {name: default} declared in a node module (own parameters) plus the shared controller ones."""
    src = (PKG / 'formation_control' / f'{module}.py').read_text()
    own = {}
    for name, default in DECLARE.findall(src):
        try:
            own[name] = ast.literal_eval(default.strip())
        except (ValueError, SyntaxError):
            own[name] = None  # a default taken from a dataclass: compared through the dataclass below
    own.update({k: v[0] for k, v in SHARED.items()})
    if module == 'follower_node':  # declared in a loop over the table
        from formation_control.follower_node import GIVE_WAY_PARAMS
        own.update({name: default for _, name, default, _ in GIVE_WAY_PARAMS})
    return own


@pytest.mark.parametrize('module,config', [('follower_node', 'follower.yaml'), ('leader_node', 'leader.yaml')])
def test_yaml_declares_the_node_parameters_with_the_code_defaults(module, config):
    content = yaml.safe_load((PKG / 'config' / config).read_text())
    params = content['/**']['ros__parameters']
    declared = _declared(module)
    if module == 'leader_node':
        from formation_control.core.leader_strategy import LeaderParams
        for k, v in vars(LeaderParams()).items():
            declared[k] = v
        # The leader does not use the link/slot gains; its YAML may omit them.
        declared = {k: v for k, v in declared.items() if k in params or k not in SPRING_DAMPER_PARAMS
                    or k in ('k_repulsion', 'influence_radius', 'f_repulsion_max', 'k_moving',
                             'moving_influence', 'robot_radius', 'k_heading', 'v_max', 'v_reverse_max',
                             'omega_max', 'a_max', 'alpha_max')}
    assert set(params) <= set(declared), f'undeclared in {config}: {set(params) - set(declared)}'
    missing = set(declared) - set(params) - set(SPRING_DAMPER_PARAMS if module == 'leader_node' else ())
    assert not missing, f'not in {config}: {missing}'
    for name, value in params.items():
        default = declared[name]
        if isinstance(default, float):
            assert math.isclose(float(value), default, rel_tol=1e-3), (name, value, default)
        elif default is not None:
            assert value == default, (name, value, default)


def _run(module: str, *ros_args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, ROS_DOMAIN_ID=str(92 + os.getpid() % 8))  # 92..99: not the sim tests' 91
    cmd = [sys.executable, '-c', f'from formation_control.{module} import main; main()', '--ros-args', *ros_args]
    return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=30)


@pytest.mark.parametrize('module,args,expect', [
    ('follower_node', ('-p', 'stale_timeout:=-1.0'), 'stale_timeout'),
    ('leader_node', ('-p', 'd_stop:=0.9'), 'd_stop'),
    ('leader_node', ('--params-file', '/nonexistent/leader.yaml'), 'No such file'),
    ('follower_node', ('-p', 'k_link:=abc'), 'k_link'),
])
def test_bad_parameter_exits_with_one_line(module, args, expect):
    result = _run(module, *args)
    assert result.returncode == 2
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and expect in lines[0], result.stderr


class _Logger:
    def __init__(self) -> None:
        self.lines: list[str] = []

    def info(self, text: str) -> None:
        self.lines.append(text)


class _Node:
    def __init__(self) -> None:
        self.logger = _Logger()

    def get_logger(self) -> _Logger:
        return self.logger


def test_startup_timeline_logs_once_when_every_event_happened():
    """node_runtime.StartupTimeline: one line, after the last awaited event, times since the process start."""
    from formation_control.node_runtime import StartupTimeline, seconds_since_process_start
    before = seconds_since_process_start()
    assert 0.0 < before < 1e6  # this pytest process started before this line
    node = _Node()
    timeline = StartupTimeline(node, ('first_tick', 'first_state'))
    timeline.mark('first_tick')
    timeline.mark('first_tick')
    assert node.logger.lines == []
    timeline.mark('first_state')
    timeline.mark('other')
    assert len(node.logger.lines) == 1
    line = node.logger.lines[0]
    assert 'node_built' in line and 'first_tick' in line and 'first_state' in line and 'other' not in line
    marks = [timeline.marks[k] for k in ('node_built', 'first_tick', 'first_state')]
    assert before <= marks[0] <= marks[1] <= marks[2] <= seconds_since_process_start()
