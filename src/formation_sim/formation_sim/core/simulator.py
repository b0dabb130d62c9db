"""The whole simulated world in one ROS-free object: robots, doors, boxes, people, lasers."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from formation_control.core.se2 import compose

from formation_sim.core.raycast import HOKUYO_URG04LX, SICK_LMS200, LaserModel, simulate_scan
from formation_sim.core.robot import OdometryNoise, RobotLimits, SimRobot, clearance
from formation_sim.core.world import World

MIN_SPAWN_SPACING = 0.9  # smallest spacing the spawn shrinks to before giving up [m]
PERSON_YIELD_GAP = 0.5   # a person pauses while a robot is this close ahead of them (disc gap) [m]


def formation_offsets(count: int, spacing: float) -> np.ndarray:
    """Return (count, 3) spawn poses relative to the leader (robot0 first, at the origin).

    The robots sit on a regular polygon of side ``spacing`` [m] with the leader at the front
    vertex: 2 = line (follower behind), 3 = triangle, 4 = square (diamond), 5 = pentagon.
    """
    if count < 1:
        raise ValueError('robot count must be >= 1')
    if count == 1:
        return np.zeros((1, 3))
    if count == 2:
        return np.array([[0.0, 0.0, 0.0], [-spacing, 0.0, 0.0]])
    radius = spacing / (2.0 * math.sin(math.pi / count))
    ang = 2.0 * math.pi * np.arange(count) / count
    # order the followers left, right, left, ... from the front
    order = [0] + [k for pair in zip(range(1, count), range(count - 1, 0, -1)) for k in pair]
    order = list(dict.fromkeys(order))[:count]
    xy = np.column_stack([radius * (np.cos(ang) - 1.0), radius * np.sin(ang)])[order]
    return np.column_stack([xy, np.zeros(count)])


@dataclass
class StepEvents:
    """What happened in one step: new collisions (robot names) and doors that changed."""

    collisions: list[str]
    doors_changed: list[tuple[str, bool]]


class Simulator:
    """Robots on a world, stepped in fixed time steps; lasers cast on demand."""

    def __init__(self, world: World, count: int, seed: int, spacing: float | None = None,
                 limits: RobotLimits = RobotLimits(), noise: OdometryNoise = OdometryNoise(),
                 sick: LaserModel = SICK_LMS200, hokuyo: LaserModel = HOKUYO_URG04LX,
                 systematic_laser_error: bool = False) -> None:
        self.world = world
        self.time = 0.0
        self.limits = limits
        self.sick, self.hokuyo = sick, hokuyo
        self.rng = np.random.default_rng(seed)
        self.door_open = {d.name: d.open for d in world.doors}
        self._triggered: set[str] = set()
        self._schedule_done = {d.name: 0 for d in world.doors}
        self.people_walked = np.zeros(len(world.people))  # distance along each person's loop [m]
        self.spacing = self._spawn_spacing(count, world.spawn_spacing if spacing is None else spacing)
        poses = compose(world.start, formation_offsets(count, self.spacing))
        seeds = np.random.SeedSequence(seed).spawn(2 * count + 1)
        self.robots = [SimRobot(f'robot{i}', poses[i], limits, noise, np.random.default_rng(seeds[i]))
                       for i in range(count)]
        self._laser_rng = [np.random.default_rng(seeds[count + i]) for i in range(count)]
        # Systematic error: one range offset per scan, uniform in +-bias_max (common to all beams).
        self.systematic_laser_error = systematic_laser_error

    def _spawn_spacing(self, count: int, spacing: float) -> float:
        """Return the largest spacing <= requested whose spawn poses are collision-free; ValueError if none."""
        segs = self.world.static_segments(0.0, self.door_open)
        centers, radii = self.world.people_at(0.0)
        s = spacing
        while s >= MIN_SPAWN_SPACING - 1e-9:
            poses = compose(self.world.start, formation_offsets(count, s))
            if all(clearance(p[:2], self.limits.radius, segs, centers, radii) > 0.0 for p in poses):
                return s
            s *= 0.9
        raise ValueError(f'world {self.world.name}: no collision-free spawn of {count} robots at '
                         f'{self.world.start[:2].tolist()} with spacing >= {MIN_SPAWN_SPACING} m')

    def set_door(self, name: str, is_open: bool) -> tuple[bool, str]:
        """Open or close a door now; return (success, message)."""
        if name not in self.door_open:
            return False, f'no door named {name!r} (doors: {sorted(self.door_open)})'
        if is_open is False and any(self._door_blocked_by_robot(name, r) for r in self.robots):
            return False, f'door {name!r} cannot close: a robot is in the doorway'
        self.door_open[name] = bool(is_open)
        return True, f'door {name!r} is now {"open" if is_open else "closed"}'

    def _door_blocked_by_robot(self, name: str, robot: SimRobot) -> bool:
        seg = self.world.door(name).segment[None, :]
        return clearance(robot.pose[:2], self.limits.radius, seg, np.zeros((0, 2)), np.zeros(0)) < 0.0

    def _update_doors(self) -> list[tuple[str, bool]]:
        changed = []
        for door in self.world.doors:
            k = self._schedule_done[door.name]
            while k < len(door.schedule) and door.schedule[k][0] <= self.time:
                if self.door_open[door.name] != door.schedule[k][1]:
                    changed.append((door.name, door.schedule[k][1]))
                self.door_open[door.name] = door.schedule[k][1]
                k += 1
            self._schedule_done[door.name] = k
            tr = door.trigger
            if tr is not None and door.name not in self._triggered:
                robot = next((r for r in self.robots if r.name == tr.robot), None)
                if robot is not None and np.hypot(*(robot.pose[:2] - tr.center)) <= tr.radius:
                    self._triggered.add(door.name)
                    if self.door_open[door.name] != tr.open:
                        changed.append((door.name, tr.open))
                    self.door_open[door.name] = tr.open
        return changed

    def people(self) -> tuple[np.ndarray, np.ndarray]:
        """Return people centres (p, 2) [m] and radii (p,) [m] now."""
        people = self.world.people
        if not people:
            return np.zeros((0, 2)), np.zeros(0)
        return (np.array([p.position_at(s) for p, s in zip(people, self.people_walked)]),
                np.array([p.radius for p in people]))

    def _walk_people(self, dt: float) -> None:
        """Advance every person along their loop unless a robot is close ahead (people yield)."""
        robots = np.array([r.pose[:2] for r in self.robots]).reshape(-1, 2)
        for k, person in enumerate(self.world.people):
            pos = person.position_at(self.people_walked[k])
            ahead = person.heading_at(self.people_walked[k])
            rel = robots - pos
            gap = np.hypot(rel[:, 0], rel[:, 1]) - person.radius - self.limits.radius
            if np.any((gap < PERSON_YIELD_GAP) & (rel @ ahead > 0.0)):
                continue
            self.people_walked[k] += person.speed * dt

    def step(self, dt: float) -> StepEvents:
        """Advance the world by dt [s]: people, doors, then every robot (against the others' poses)."""
        self.time += dt
        changed = self._update_doors()
        self._walk_people(dt)
        segs = self.world.static_segments(self.time, self.door_open)
        people_c, people_r = self.people()
        collisions = []
        for i, robot in enumerate(self.robots):
            others = np.array([r.pose[:2] for j, r in enumerate(self.robots) if j != i]).reshape(-1, 2)
            centers = np.vstack([people_c, others])
            radii = np.concatenate([people_r, np.full(len(others), self.limits.radius)])
            if robot.step(self.time, dt, (segs, centers, radii)):
                collisions.append(robot.name)
        return StepEvents(collisions, changed)

    def scan(self, index: int, laser: str) -> np.ndarray:
        """Return one noisy scan (beams,) [m] of robot ``index``'s 'sick' or 'hokuyo' laser now."""
        model = self.sick if laser == 'sick' else self.hokuyo
        segs = self.world.static_segments(self.time, self.door_open)
        people_c, people_r = self.people()
        others = np.array([r.pose[:2] for j, r in enumerate(self.robots) if j != index]).reshape(-1, 2)
        centers = np.vstack([people_c, others])
        radii = np.concatenate([people_r, np.full(len(others), self.limits.scan_radius)])
        rng = self._laser_rng[index]
        bias = float(rng.uniform(-model.bias_max, model.bias_max)) if self.systematic_laser_error else 0.0
        return simulate_scan(model, self.robots[index].pose, segs, centers, radii, rng, bias)

    @property
    def collisions(self) -> int:
        """Return the total collision count over all robots."""
        return sum(r.collisions for r in self.robots)
