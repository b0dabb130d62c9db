"""Mission configuration: formation files match the sim spawn; scenario files and the launch parse."""
import pathlib

import numpy as np
import pytest
import yaml

from formation_sim import mission_config

PKG = pathlib.Path(__file__).resolve().parents[1]


@pytest.mark.parametrize('world', ['office_door_closed', 'office_door_closed_short', 'office_door_opens', 'loop_250m'])
@pytest.mark.parametrize('robots', [2, 3, 5])
def test_formation_file_is_the_sim_spawn(world, robots):
    data = yaml.safe_load((PKG / 'config' / 'formations' / f'{world}_{robots}.yaml').read_text())
    spawn_spacing, ids, poses = mission_config.formation_params(world, robots)
    md = data['md_ekf']['ros__parameters']
    assert md['robots'] == ids == [f'robot{i}' for i in range(robots)]
    assert np.allclose(md['initial_poses'], poses, atol=1e-4)
    assert data['/**']['ros__parameters']['spacing'] == spawn_spacing <= mission_config.CONTROL_SPACING
    assert isinstance(data['/**']['ros__parameters']['spacing'], float)  # a double parameter, never an int


def test_scenario_files_are_params_files_without_aliases():
    names = sorted(p.stem for p in (PKG / 'config' / 'scenarios').glob('*.yaml'))
    assert {'door_risky', 'door_safe', 'door_opens', 'loop_250m'} <= set(names)
    for name in names:
        text = (PKG / 'config' / 'scenarios' / f'{name}.yaml').read_text()
        assert '&' not in text.split('#')[0] and '*' not in text.replace('/**', '')  # rcl refuses YAML aliases
        data = yaml.safe_load(text)
        for node, section in data.items():
            assert set(section) == {'ros__parameters'}, (name, node)
        monitor = data['mission_monitor']['ros__parameters']
        assert monitor['scenario'] == name
        assert data['global_planner']['ros__parameters']['threshold_mode'] in ('exact', 'fixed', 'stepwise')


def test_thresholds_per_scenario():
    def threshold(name):
        return yaml.safe_load((PKG / 'config' / 'scenarios' / f'{name}.yaml').read_text())[
            'global_planner']['ros__parameters']['threshold']
    # Fig. 3: the door's bottleneck risk (0.07-0.08 at 0.17 m cells) is admitted at 0.1, not at 0.05
    assert threshold('door_risky') == 0.1 and threshold('door_safe') == 0.05


def test_mission_launch_spawns_at_the_control_spacing():
    text = (PKG / 'launch' / 'mission.launch.yaml').read_text()
    assert f"- {{name: spacing, value: '{mission_config.CONTROL_SPACING}'}}" in text


SCENARIOS = sorted((PKG / 'config' / 'scenarios').glob('*.yaml'))


@pytest.mark.parametrize('path', SCENARIOS, ids=lambda p: p.stem)
def test_the_monitor_judges_the_goal_the_global_planner_plans_to(path):
    """The mission monitor's goal (its `goal` parameter, else its world's) is the global planner's goal.

    loop_250m's planner goal (60, 45) differed from its world's goal (0, 10), which lies on the way:
    the monitor declared the goal reached 12.9 m after the start (session 4)."""
    from formation_sim.core.world import load_world
    from formation_sim.paths import resolve_world_path

    scenario = yaml.safe_load(path.read_text())
    planner_goal = scenario['global_planner']['ros__parameters']['goal']
    monitor = scenario['mission_monitor']['ros__parameters']
    goal = monitor.get('goal') or list(load_world(resolve_world_path(monitor['world'])).goal)
    assert goal == pytest.approx(planner_goal), (path.stem, goal, planner_goal)
