"""The whole simulated world in one ROS-free object: robots, doors, boxes, people, lasers.

People (``Walkers``) walk their waypoint loops at their speed and yield to robots: a person
stands while a robot's disc is within PERSON_YIELD_GAP ahead of them (disc gap, robot in the
half plane in front). Real people do not wait for ever for a robot that is itself waiting
for them, so a held-up person gives way after their patience (drawn once per person from
the sim's seed, uniform in PERSON_PATIENCE; held-up time adds up over short moves and is
forgotten only after PERSON_RESUME of walking unhindered, so a robot creeping in front of them
counts as holding them up): they turn round and walk back along their own
path (the way they came, so free of walls) up to PERSON_BACKOFF, stopping early for a robot
ahead in that direction, then stand aside until no robot is within PERSON_PASS_GAP ahead of
them on their way, for at most their patience again, and walk on (yielding as before). Every
wait is bounded, so a person and a robot can never wait for each other for ever (issue 6:
robot2 stood in front of a yielding person until the test's wall timeout); the one residual
case is a person boxed in (a robot within PERSON_YIELD_GAP both ahead and behind on their
path): they stand, and move as soon as one side frees. A person never walks towards a robot
within PERSON_YIELD_GAP ahead of them, whatever the phase. Deterministic: same seed and robot
motion, same walk.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from formation_control.core.se2 import compose

from formation_sim.core.raycast import HOKUYO_URG04LX, SICK_LMS200, LaserModel, simulate_scan
from formation_sim.core.robot import OdometryNoise, RobotLimits, SimRobot, clearance
from formation_sim.core.world import Person, World

MIN_SPAWN_SPACING = 0.9  # smallest spacing the spawn shrinks to before giving up [m]
PERSON_YIELD_GAP = 0.5   # a person pauses while a robot is this close ahead of them (disc gap) [m]
PERSON_PATIENCE = (2.0, 4.0)  # a held-up person waits this long before giving way (uniform, per person) [s]
PERSON_BACKOFF = 1.0     # ... then walks this far back along their path [m] ...
PERSON_PASS_GAP = 1.5    # ... and stands aside while a robot is this close ahead (disc gap; at most patience) [m]
PERSON_RESUME = 1.0      # held-up time counts on until the person has walked this long unhindered [s]
PEOPLE_STREAM = 7        # spawn key of the people's random stream (independent of robots' and lasers') [1]
WALK, BACK, ASIDE = 0, 1, 2  # a person's phase: walking on (or yielding), giving way, letting a robot pass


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


class Walkers:
    """The world's people: position along their loops, phase and patience (module docstring)."""

    def __init__(self, people: list[Person], seed: int, robot_radius: float) -> None:
        self.people = people
        self.robot_radius = robot_radius
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(PEOPLE_STREAM,)))
        self.patience = rng.uniform(*PERSON_PATIENCE, size=len(people))  # [s]
        self.walked = np.zeros(len(people))   # distance along each person's loop [m]
        self.phase = np.full(len(people), WALK)
        self.timer = np.zeros(len(people))    # time held up (WALK) or standing aside (ASIDE) [s]
        self.free = np.zeros(len(people))     # time walked unhindered since last held up (WALK) [s]
        self.backed = np.zeros(len(people))   # distance walked back (BACK) [m]

    def positions(self) -> tuple[np.ndarray, np.ndarray]:
        """Return people centres (p, 2) [m] and radii (p,) [m] now."""
        if not self.people:
            return np.zeros((0, 2)), np.zeros(0)
        return (np.array([p.position_at(s) for p, s in zip(self.people, self.walked)]),
                np.array([p.radius for p in self.people]))

    def _robot_ahead(self, k: int, robots: np.ndarray, direction: np.ndarray, gap: float) -> bool:
        """Return True if a robot's disc (centres (r,2)) is within gap [m] of person k, in front along direction."""
        person = self.people[k]
        rel = robots - person.position_at(self.walked[k])
        gaps = np.hypot(rel[:, 0], rel[:, 1]) - person.radius - self.robot_radius
        return bool(np.any((gaps < gap) & (rel @ direction > 0.0)))

    def step(self, robots: np.ndarray, dt: float) -> None:
        """Advance every person by dt [s] given the robots' centres (r, 2) [m]."""
        robots = np.asarray(robots, dtype=float).reshape(-1, 2)
        for k, person in enumerate(self.people):
            forward = person.heading_at(self.walked[k])
            if self.phase[k] == WALK:
                if not self._robot_ahead(k, robots, forward, PERSON_YIELD_GAP):
                    self.free[k] += dt
                    if self.free[k] >= PERSON_RESUME - 1e-9:
                        self.timer[k] = 0.0  # a robot creeping ahead that lets them on for a step does not count
                    self.walked[k] += person.speed * dt
                    continue
                self.timer[k] += dt  # held up
                self.free[k] = 0.0
                if self.timer[k] >= self.patience[k]:
                    self.phase[k], self.timer[k], self.backed[k] = BACK, 0.0, 0.0
            elif self.phase[k] == BACK:
                # Walking back: the direction of the path just behind (the previous segment at a waypoint).
                back = -person.heading_at(self.walked[k] - 1e-6)
                if self.backed[k] >= PERSON_BACKOFF - 1e-9 or self._robot_ahead(k, robots, back, PERSON_YIELD_GAP):
                    self.phase[k], self.timer[k] = ASIDE, 0.0
                    continue
                d = min(person.speed * dt, PERSON_BACKOFF - self.backed[k])
                self.walked[k] -= d
                self.backed[k] += d
            else:  # ASIDE
                self.timer[k] += dt
                if self.timer[k] >= self.patience[k] or not self._robot_ahead(k, robots, forward, PERSON_PASS_GAP):
                    self.phase[k], self.timer[k], self.free[k] = WALK, 0.0, 0.0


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
        self.walkers = Walkers(world.people, seed, limits.radius)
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

    @property
    def people_walked(self) -> np.ndarray:
        """Distance (p,) [m] each person has walked along their loop (writable in place)."""
        return self.walkers.walked

    def people(self) -> tuple[np.ndarray, np.ndarray]:
        """Return people centres (p, 2) [m] and radii (p,) [m] now."""
        return self.walkers.positions()

    def step(self, dt: float) -> StepEvents:
        """Advance the world by dt [s]: people, doors, then every robot (against the others' poses)."""
        self.time += dt
        changed = self._update_doors()
        self.walkers.step(np.array([r.pose[:2] for r in self.robots]), dt)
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
