"""World files: walls, doors, boxes and people of a simulated building, loaded from YAML.

Frame: world coordinates ARE the map frame B ("map", REP 105); ``base_frame`` is the
pose where the prior mapping run started (zero map uncertainty there).

YAML format (units: metres, seconds, degrees where the key says ``_deg``)::

    name: office_door
    base_frame: {x: 0.0, y: 0.0, yaw_deg: 0.0}   # where the prior mapping run started
    start: {x: 2.0, y: 0.0, yaw_deg: 0.0}        # leader's start pose
    goal: [60.0, -20.0]                          # mission goal [x, y]
    waypoints: [[x, y], ...]                     # optional mission waypoints before the goal
    spawn: {spacing: 1.5}                        # follower spacing behind the leader [m]
    walls:                                       # each item a polyline or an arc
      - {polyline: [[x, y], [x, y], ...]}
      - {arc: {center: [x, y], radius: r, from_deg: a, to_deg: b, segments: n}}
    doors:
      - {name: d1, segment: [[x0, y0], [x1, y1]], open: true,
         mapped_open: true,                     # how the prior mapping run saw it (default: open)
         schedule: [{time: 30.0, open: true}],   # optional, sim time [s]
         trigger: {robot: robot0, within: [x, y, r], open: true}}  # optional, fires once
    boxes:
      - {name: b1, center: [x, y], size: [w, h], yaw_deg: 0, appear_time: 20.0, in_map: false}
    people:
      - {name: p1, radius: 0.25, speed: 0.8, waypoints: [[x, y], ...]}   # walked in a loop
                                                 # (the Simulator lets people yield to robots)
    mapping_route:                               # prior map builder: legs driven from base_frame
      - [[x, y], [x, y], ...]
    prior_map: {sigma_xy: 0.02, sigma_theta: 0.002, ...}   # optional overrides, see prior_map.py

Any problem raises WorldError with one line naming the file and the field.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import yaml

MAX_SEGMENTS = 400  # sanity cap on wall + door + box segments per world [-]


class WorldError(ValueError):
    """A world file that cannot be used; str() is one line naming file and field."""


@dataclass
class Door:
    """A named door segment [x0, y0, x1, y1] [m] with its state schedule."""

    name: str
    segment: np.ndarray
    open: bool
    mapped_open: bool
    schedule: list[tuple[float, bool]] = field(default_factory=list)
    trigger: 'DoorTrigger | None' = None


@dataclass
class DoorTrigger:
    """Set a door to ``open`` once ``robot``'s true position is within ``radius`` [m] of ``center``."""

    robot: str
    center: np.ndarray
    radius: float
    open: bool


@dataclass
class Box:
    """A rectangle (center [m], size [w, h] [m], yaw [rad]) that appears at ``appear_time`` [s]."""

    name: str
    center: np.ndarray
    size: np.ndarray
    yaw: float
    appear_time: float
    in_map: bool

    def segments(self) -> np.ndarray:
        """Return the 4 edges as (4, 4) [x0, y0, x1, y1]."""
        hw, hh = 0.5 * self.size
        corners = np.array([[-hw, -hh], [hw, -hh], [hw, hh], [-hw, hh]])
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        corners = corners @ np.array([[c, s], [-s, c]]) + self.center
        return np.hstack([corners, np.roll(corners, -1, axis=0)])


@dataclass
class Person:
    """A disc of ``radius`` [m] walking its waypoint loop at ``speed`` [m/s]."""

    name: str
    radius: float
    speed: float
    waypoints: np.ndarray

    def position(self, t: float) -> np.ndarray:
        """Return the position [x, y] at time t [s] when walking without pauses."""
        return self.position_at(self.speed * t)

    def position_at(self, s: float) -> np.ndarray:
        """Return the position [x, y] after walking s [m] along the closed waypoint loop."""
        return self._locate(s)[0]

    def heading_at(self, s: float) -> np.ndarray:
        """Return the unit walking direction (2,) after s [m] (zero for a standing person)."""
        return self._locate(s)[1]

    def _locate(self, s: float) -> tuple[np.ndarray, np.ndarray]:
        pts = self.waypoints
        if len(pts) == 1:
            return pts[0].copy(), np.zeros(2)
        seg = np.roll(pts, -1, axis=0) - pts
        lengths = np.hypot(seg[:, 0], seg[:, 1])
        total = float(lengths.sum())
        if total <= 0.0:
            return pts[0].copy(), np.zeros(2)
        s = s % total
        cum = np.concatenate([[0.0], np.cumsum(lengths)])
        i = min(int(np.searchsorted(cum, s, side='right') - 1), len(lengths) - 1)
        frac = (s - cum[i]) / lengths[i] if lengths[i] > 0 else 0.0
        direction = seg[i] / lengths[i] if lengths[i] > 0 else np.zeros(2)
        return pts[i] + frac * seg[i], direction


@dataclass
class World:
    """A loaded, validated world; see the module docstring for the fields."""

    name: str
    path: str
    walls: np.ndarray                 # (m, 4) [x0, y0, x1, y1] static wall segments [m]
    wall_polylines: list[np.ndarray]  # each (k, 2): the polylines the walls came from
    doors: list[Door]
    boxes: list[Box]
    people: list[Person]
    base_frame: np.ndarray            # [x, y, theta] [m, m, rad]
    start: np.ndarray                 # [x, y, theta]
    goal: np.ndarray                  # [x, y]
    waypoints: np.ndarray             # (w, 2)
    spawn_spacing: float              # [m]
    mapping_route: list[np.ndarray]   # legs, each (k, 2), all starting at base_frame
    prior_map: dict[str, float]

    def door(self, name: str) -> Door:
        """Return the door called ``name``; KeyError otherwise."""
        for d in self.doors:
            if d.name == name:
                return d
        raise KeyError(name)

    def door_states_at(self, t: float) -> dict[str, bool]:
        """Return {door: open} from the initial states and the schedules up to time t [s]."""
        states = {}
        for d in self.doors:
            state = d.open
            for time, is_open in d.schedule:
                if time <= t:
                    state = is_open
            states[d.name] = state
        return states

    def static_segments(self, t: float = math.inf, door_open: dict[str, bool] | None = None) -> np.ndarray:
        """Return (s, 4) segments that block at time t [s]: walls, closed doors, appeared boxes.

        Defaults: every box (t = inf) and the doors' initial states.
        """
        door_open = door_open or {}
        parts = [self.walls]
        parts += [d.segment[None, :] for d in self.doors if not door_open.get(d.name, d.open)]
        parts += [b.segments() for b in self.boxes if b.appear_time <= t]
        return np.vstack(parts) if parts else np.zeros((0, 4))

    def people_at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Return people centres (p, 2) [m] and radii (p,) [m] at time t [s]."""
        if not self.people:
            return np.zeros((0, 2)), np.zeros(0)
        return (np.array([p.position(t) for p in self.people]),
                np.array([p.radius for p in self.people]))

    def without_unmapped_boxes(self) -> 'World':
        """Return a copy without the boxes the prior map does not hold (``in_map: false``).

        The soak's laps (tooling/soak.py): loop_250m's unmapped box leaves 1 m each side of the
        3 m north corridor, which a 0.8 m robot disc cannot pass, so no lap could close.
        """
        return replace(self, boxes=[b for b in self.boxes if b.in_map])

    def segment_count(self) -> int:
        """Return the total number of wall, door and box segments."""
        return len(self.walls) + len(self.doors) + 4 * len(self.boxes)


# --------------------------------------------------------------------------- parsing helpers

class _Ctx:
    """Carry the file name to build one-line errors."""

    def __init__(self, path: str) -> None:
        self.path = path

    def fail(self, where: str, what: str) -> WorldError:
        return WorldError(f'world file {self.path}: field {where}: {what}')

    def number(self, value: Any, where: str, minimum: float | None = None, positive: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(where, f'expected a number, got {value!r}')
        v = float(value)
        if not math.isfinite(v):
            raise self.fail(where, f'must be finite, got {value!r}')
        if positive and v <= 0.0:
            raise self.fail(where, f'must be > 0, got {v}')
        if minimum is not None and v < minimum:
            raise self.fail(where, f'must be >= {minimum}, got {v}')
        return v

    def point(self, value: Any, where: str) -> np.ndarray:
        if not isinstance(value, (list, tuple)) or len(value) != 2:
            raise self.fail(where, f'expected [x, y], got {value!r}')
        return np.array([self.number(value[0], f'{where}[0]'), self.number(value[1], f'{where}[1]')])

    def points(self, value: Any, where: str, min_count: int) -> np.ndarray:
        if not isinstance(value, (list, tuple)) or len(value) < min_count:
            raise self.fail(where, f'expected a list of at least {min_count} [x, y] points')
        return np.array([self.point(p, f'{where}[{i}]') for i, p in enumerate(value)])

    def pose(self, value: Any, where: str) -> np.ndarray:
        if not isinstance(value, dict):
            raise self.fail(where, 'expected {x, y, yaw_deg}')
        x = self.number(self.require(value, 'x', where), f'{where}.x')
        y = self.number(self.require(value, 'y', where), f'{where}.y')
        yaw = self.number(value.get('yaw_deg', 0.0), f'{where}.yaw_deg')
        return np.array([x, y, math.radians(yaw)])

    def require(self, mapping: dict, key: str, where: str) -> Any:
        if key not in mapping:
            raise self.fail(f'{where}.{key}' if where else key, 'missing')
        return mapping[key]

    def boolean(self, value: Any, where: str) -> bool:
        if not isinstance(value, bool):
            raise self.fail(where, f'expected true or false, got {value!r}')
        return value

    def items(self, value: Any, where: str) -> list:
        if value is None:
            return []
        if not isinstance(value, list):
            raise self.fail(where, 'expected a list')
        return value

    def mapping(self, value: Any, where: str) -> dict:
        if not isinstance(value, dict):
            raise self.fail(where, 'expected a mapping')
        return value


def arc_points(center: np.ndarray, radius: float, from_deg: float, to_deg: float, segments: int) -> np.ndarray:
    """Return (segments + 1, 2) points of a circular arc from ``from_deg`` to ``to_deg``."""
    ang = np.radians(np.linspace(from_deg, to_deg, segments + 1))
    return center + radius * np.column_stack([np.cos(ang), np.sin(ang)])


def polyline_segments(points: np.ndarray) -> np.ndarray:
    """Return (k-1, 4) segments joining consecutive points of a (k, 2) polyline."""
    return np.hstack([points[:-1], points[1:]])


def _parse_wall(ctx: _Ctx, item: Any, where: str) -> np.ndarray:
    item = ctx.mapping(item, where)
    if 'polyline' in item:
        pts = ctx.points(item['polyline'], f'{where}.polyline', 2)
    elif 'arc' in item:
        arc = ctx.mapping(item['arc'], f'{where}.arc')
        w = f'{where}.arc'
        center = ctx.point(ctx.require(arc, 'center', w), f'{w}.center')
        radius = ctx.number(ctx.require(arc, 'radius', w), f'{w}.radius', positive=True)
        a0 = ctx.number(ctx.require(arc, 'from_deg', w), f'{w}.from_deg')
        a1 = ctx.number(ctx.require(arc, 'to_deg', w), f'{w}.to_deg')
        n = ctx.number(arc.get('segments', 8), f'{w}.segments', positive=True)
        if n != int(n):
            raise ctx.fail(f'{w}.segments', 'must be an integer')
        pts = arc_points(center, radius, a0, a1, int(n))
    else:
        raise ctx.fail(where, "expected 'polyline' or 'arc'")
    seg = np.diff(pts, axis=0)
    if np.any(np.hypot(seg[:, 0], seg[:, 1]) < 1e-6):
        raise ctx.fail(where, 'has a zero-length segment')
    return pts


def _parse_door(ctx: _Ctx, item: Any, where: str) -> Door:
    item = ctx.mapping(item, where)
    name = ctx.require(item, 'name', where)
    if not isinstance(name, str) or not name:
        raise ctx.fail(f'{where}.name', 'expected a non-empty string')
    pts = ctx.points(ctx.require(item, 'segment', where), f'{where}.segment', 2)
    if len(pts) != 2 or np.hypot(*(pts[1] - pts[0])) < 1e-3:
        raise ctx.fail(f'{where}.segment', 'expected two distinct points')
    is_open = ctx.boolean(ctx.require(item, 'open', where), f'{where}.open')
    mapped_open = ctx.boolean(item.get('mapped_open', is_open), f'{where}.mapped_open')
    schedule = []
    for i, ev in enumerate(ctx.items(item.get('schedule'), f'{where}.schedule')):
        w = f'{where}.schedule[{i}]'
        ev = ctx.mapping(ev, w)
        schedule.append((ctx.number(ctx.require(ev, 'time', w), f'{w}.time', minimum=0.0),
                         ctx.boolean(ctx.require(ev, 'open', w), f'{w}.open')))
    schedule.sort(key=lambda e: e[0])
    trigger = None
    if item.get('trigger') is not None:
        w = f'{where}.trigger'
        tr = ctx.mapping(item['trigger'], w)
        robot = ctx.require(tr, 'robot', w)
        if not isinstance(robot, str) or not robot:
            raise ctx.fail(f'{w}.robot', 'expected a robot name such as robot0')
        within = ctx.require(tr, 'within', w)
        if not isinstance(within, list) or len(within) != 3:
            raise ctx.fail(f'{w}.within', 'expected [x, y, radius]')
        center = ctx.point(within[:2], f'{w}.within')
        radius = ctx.number(within[2], f'{w}.within[2]', positive=True)
        trigger = DoorTrigger(robot, center, radius, ctx.boolean(tr.get('open', True), f'{w}.open'))
    return Door(name, pts.reshape(4), is_open, mapped_open, schedule, trigger)


def _parse_box(ctx: _Ctx, item: Any, where: str) -> Box:
    item = ctx.mapping(item, where)
    name = str(item.get('name', where))
    center = ctx.point(ctx.require(item, 'center', where), f'{where}.center')
    size = ctx.point(ctx.require(item, 'size', where), f'{where}.size')
    for k in range(2):
        if size[k] <= 0.0:
            raise ctx.fail(f'{where}.size[{k}]', f'must be > 0, got {size[k]}')
    yaw = math.radians(ctx.number(item.get('yaw_deg', 0.0), f'{where}.yaw_deg'))
    appear = ctx.number(item.get('appear_time', 0.0), f'{where}.appear_time', minimum=0.0)
    in_map = ctx.boolean(item.get('in_map', False), f'{where}.in_map')
    return Box(name, center, size, yaw, appear, in_map)


def _parse_person(ctx: _Ctx, item: Any, where: str) -> Person:
    item = ctx.mapping(item, where)
    name = str(item.get('name', where))
    radius = ctx.number(ctx.require(item, 'radius', where), f'{where}.radius', positive=True)
    speed = ctx.number(ctx.require(item, 'speed', where), f'{where}.speed', minimum=0.0)
    pts = ctx.points(ctx.require(item, 'waypoints', where), f'{where}.waypoints', 1)
    return Person(name, radius, speed, pts)


def parse_world(data: Any, path: str) -> World:
    """Return a World from parsed YAML ``data``; WorldError naming ``path`` and the field."""
    ctx = _Ctx(path)
    if not isinstance(data, dict):
        raise ctx.fail('<top>', 'expected a mapping of world fields')
    name = str(data.get('name', Path(path).stem))
    polylines = [_parse_wall(ctx, w, f'walls[{i}]')
                 for i, w in enumerate(ctx.items(ctx.require(data, 'walls', ''), 'walls'))]
    if not polylines:
        raise ctx.fail('walls', 'needs at least one wall')
    walls = np.vstack([polyline_segments(p) for p in polylines])
    doors = [_parse_door(ctx, d, f'doors[{i}]') for i, d in enumerate(ctx.items(data.get('doors'), 'doors'))]
    names = [d.name for d in doors]
    if len(set(names)) != len(names):
        raise ctx.fail('doors', f'duplicate door names in {names}')
    boxes = [_parse_box(ctx, b, f'boxes[{i}]') for i, b in enumerate(ctx.items(data.get('boxes'), 'boxes'))]
    people = [_parse_person(ctx, p, f'people[{i}]') for i, p in enumerate(ctx.items(data.get('people'), 'people'))]
    base = ctx.pose(data.get('base_frame', {'x': 0.0, 'y': 0.0}), 'base_frame')
    start = ctx.pose(ctx.require(data, 'start', ''), 'start')
    goal = ctx.point(ctx.require(data, 'goal', ''), 'goal')
    wps = ctx.items(data.get('waypoints'), 'waypoints')
    waypoints = ctx.points(wps, 'waypoints', 1) if wps else np.zeros((0, 2))
    spawn = ctx.mapping(data.get('spawn', {}), 'spawn')
    spacing = ctx.number(spawn.get('spacing', 1.5), 'spawn.spacing', positive=True)
    route = [ctx.points(leg, f'mapping_route[{i}]', 1)
             for i, leg in enumerate(ctx.items(data.get('mapping_route'), 'mapping_route'))]
    prior = {}
    for key, value in ctx.mapping(data.get('prior_map', {}) or {}, 'prior_map').items():
        prior[str(key)] = ctx.number(value, f'prior_map.{key}', minimum=0.0)
    world = World(name, path, walls, polylines, doors, boxes, people, base, start, goal, waypoints,
                  spacing, route, prior)
    if world.segment_count() > MAX_SEGMENTS:
        raise ctx.fail('walls', f'{world.segment_count()} segments exceed the cap of {MAX_SEGMENTS}')
    return world


def load_world(path: str | Path) -> World:
    """Load and validate a world YAML file; WorldError (one line) on any problem."""
    path = str(path)
    try:
        with open(path, encoding='utf-8') as f:
            data = yaml.safe_load(f)
    except OSError as exc:
        raise WorldError(f'world file {path}: cannot read: {exc.strerror}') from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark else ''
        problem = getattr(exc, 'problem', None) or 'invalid YAML'
        raise WorldError(f'world file {path}: YAML syntax error{where}: {problem}') from None
    return parse_world(data, path)


def resolve_world_path(name_or_path: str, search_dirs: Sequence[str | Path]) -> Path:
    """Return the file for a world name (``office_door``) or path; WorldError if none exists."""
    candidate = Path(name_or_path)
    if candidate.suffix in ('.yaml', '.yml') or candidate.is_file() or '/' in name_or_path:
        if candidate.is_file():
            return candidate
        raise WorldError(f'world file {name_or_path}: cannot read: no such file')
    for d in search_dirs:
        p = Path(d) / f'{name_or_path}.yaml'
        if p.is_file():
            return p
    raise WorldError(f'world file {name_or_path}.yaml: not found in {", ".join(str(d) for d in search_dirs)}')
