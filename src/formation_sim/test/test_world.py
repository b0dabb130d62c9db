"""World loader: shipped worlds are valid, bad files give one line naming file and field."""
from pathlib import Path

import numpy as np
import pytest

from formation_sim.core.evaluation import points_to_segments_distance
from formation_sim.core.world import WorldError, load_world, parse_world, resolve_world_path

from conftest import SHIPPED, WORLDS

MINIMAL = """
start: {x: 0.0, y: 0.0}
goal: [5.0, 0.0]
walls:
  - {polyline: [[-1, -2], [10, -2]]}
"""


@pytest.mark.parametrize('name', SHIPPED)
def test_shipped_worlds_load_and_stay_small(name):
    world = load_world(WORLDS / f'{name}.yaml')
    assert world.name == name
    assert 0 < world.segment_count() <= 300
    assert world.mapping_route, 'every shipped world needs a mapping route for its prior map'


def test_office_door_geometry():
    world = load_world(WORLDS / 'office_door.yaml')
    door = world.door('door')
    width = np.hypot(*(door.segment[2:] - door.segment[:2]))
    assert 1.2 <= width <= 1.6
    assert door.open and door.mapped_open
    closed = load_world(WORLDS / 'office_door_closed.yaml')
    assert not closed.door('door').open and closed.door('door').mapped_open
    np.testing.assert_array_equal(world.walls, closed.walls)
    # the door is far from the base frame (poorly mapped)
    assert np.hypot(*(door.segment[:2] - world.base_frame[:2])) > 20.0


def test_office_door_opens_schedule_and_trigger():
    world = load_world(WORLDS / 'office_door_opens.yaml')
    door = world.door('door')
    assert not door.open and not door.mapped_open
    assert world.door_states_at(59.9) == {'door': False}
    assert world.door_states_at(60.0) == {'door': True}
    assert door.trigger is not None and door.trigger.robot == 'robot0' and door.trigger.open


def test_closed_door_and_boxes_block_only_when_active():
    world = load_world(WORLDS / 'loop_250m.yaml')
    n_walls = len(world.walls)
    assert len(world.static_segments(59.0, {})) == n_walls
    assert len(world.static_segments(60.0, {})) == n_walls + 4
    office = load_world(WORLDS / 'office_door_opens.yaml')
    assert len(office.static_segments(0.0, {'door': False})) == len(office.walls) + 1
    assert len(office.static_segments(0.0, {'door': True})) == len(office.walls)


def test_without_unmapped_boxes_opens_the_soak_lap_route():
    """The soak drives loop_250m's lap legs (corridor centre lines); the unmapped box sits on one."""
    import yaml
    scenario = yaml.safe_load((WORLDS.parent / 'config' / 'scenarios' / 'loop_250m.yaml').read_text())
    corners = np.reshape(scenario['mission_monitor']['ros__parameters']['lap_goals'], (-1, 2))
    ends = np.roll(corners, -1, axis=0)
    s = np.linspace(0.0, 1.0, 400)[:, None]
    route = np.vstack([c + s * (e - c) for c, e in zip(corners, ends)])
    world = load_world(WORLDS / 'loop_250m.yaml')
    lapped = world.without_unmapped_boxes()
    assert [b.name for b in world.boxes] == ['box'] and lapped.boxes == []
    assert lapped.people == world.people and np.array_equal(lapped.walls, world.walls)
    # the box (1 m square on the centre line) leaves the 0.8 m robot disc 0.1 m each side: no lap
    assert points_to_segments_distance(route, world.static_segments(np.inf)).min() < 0.5 + 1e-9
    assert points_to_segments_distance(route, lapped.static_segments(np.inf)).min() >= 1.5 - 1e-6
    # an in-map box stays (the map holds it, the planners route round it)
    boxed = load_world(WORLDS / 'loop_250m_box.yaml')
    assert [b.name for b in boxed.without_unmapped_boxes().boxes] == ['box']


def test_person_walks_loop_at_speed():
    world = parse_world(yaml_data(MINIMAL + """
people:
  - {name: p, radius: 0.3, speed: 1.0, waypoints: [[0, 0], [4, 0], [4, 3]]}
"""), 'mem.yaml')
    person = world.people[0]
    # loop length 4 + 3 + 5 = 12 m at 1 m/s
    np.testing.assert_allclose(person.position(2.0), [2.0, 0.0])
    np.testing.assert_allclose(person.position(5.5), [4.0, 1.5])
    np.testing.assert_allclose(person.position(9.5), [2.0, 1.5])  # half way back along the hypotenuse
    np.testing.assert_allclose(person.position(14.0), [2.0, 0.0])  # wrapped
    centers, radii = world.people_at(2.0)
    assert centers.shape == (1, 2) and radii[0] == 0.3


def test_arc_walls_are_polylines():
    world = parse_world(yaml_data("""
start: {x: 0, y: 0}
goal: [1, 1]
walls:
  - {arc: {center: [0, 0], radius: 2.0, from_deg: 0, to_deg: 90, segments: 4}}
"""), 'mem.yaml')
    assert world.walls.shape == (4, 4)
    ends = world.walls.reshape(-1, 2)
    np.testing.assert_allclose(np.hypot(ends[:, 0], ends[:, 1]), 2.0)


def yaml_data(text):
    import yaml
    return yaml.safe_load(text)


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / 'bad_world.yaml'
    p.write_text(text)
    return p


@pytest.mark.parametrize('text, field', [
    (MINIMAL.replace('goal: [5.0, 0.0]', 'goal: [5.0, .nan]'), 'goal[1]'),
    (MINIMAL.replace('start: {x: 0.0, y: 0.0}\n', ''), 'start'),
    (MINIMAL + 'boxes:\n  - {center: [1, 1], size: [-0.5, 1]}\n', 'boxes[0].size[0]'),
    (MINIMAL + 'people:\n  - {radius: -0.2, speed: 1, waypoints: [[0, 0]]}\n', 'people[0].radius'),
    (MINIMAL + 'doors:\n  - {name: d, segment: [[0, 0], [1, 0]]}\n', 'doors[0].open'),
    (MINIMAL + 'doors:\n  - {name: d, segment: [[0, 0], [1, 0]], open: yes_please}\n', 'doors[0].open'),
    (MINIMAL + 'spawn: {spacing: 0}\n', 'spawn.spacing'),
    (MINIMAL.replace('[10, -2]', '[10, inf]'), 'walls[0].polyline[1][1]'),
    ('start: {x: 0, y: 0}\ngoal: [1, 1]\n', 'walls'),
])
def test_bad_field_names_file_and_field(tmp_path, text, field):
    path = write(tmp_path, text)
    with pytest.raises(WorldError) as info:
        load_world(path)
    message = str(info.value)
    assert '\n' not in message
    assert str(path) in message
    assert f'field {field}:' in message


def test_yaml_syntax_error_names_file_and_line(tmp_path):
    path = write(tmp_path, 'start: {x: 0, y: 0\ngoal: [1, 1]\nwalls: [\n')
    with pytest.raises(WorldError) as info:
        load_world(path)
    message = str(info.value)
    assert str(path) in message and 'YAML syntax error at line' in message and '\n' not in message


def test_missing_file_and_unknown_name():
    with pytest.raises(WorldError, match='cannot read'):
        load_world('/nonexistent/world.yaml')
    with pytest.raises(WorldError, match='not found'):
        resolve_world_path('no_such_world', [WORLDS])
    assert resolve_world_path('office_door', [WORLDS]) == WORLDS / 'office_door.yaml'
