"""Issue 6 "Done when" in formation_sim: real processes over DDS, 3 robots, ground truth.

Each test starts, in its own process groups and ROS_DOMAIN_ID (tests/conftest.py),
`ros2 run formation_sim sim` (world, robots:=3), `ros2 run formation_control leader`
and two `follower`s with their config/*.yaml and use_sim_time, and
tests/fixtures/truth_state_bridge.py, which stands in for md_ekf and the local
planner (ground truth -> /formation/state, a fixed /planning/local_path) and records
ground truth, every cmd_vel and /sim/collisions as JSON lines. The assertions below
are computed from that recording (ground truth), never from what the controllers say.

- test_corridor_and_door: world control_narrow_corridor (a 1.6 m corridor for a
  2.3 m wide triangle, then a 1.4 m door): no collision, leader at the goal in time,
  single file in the corridor, one robot at a time in the door, shape recovered
  within RECOVERY_DISTANCE of leader travel after each passage.
- test_person_crossing: world control_person_crossing (a person crosses the path
  out of a side corridor): the shape error rises while the person is near, then
  recovers within PERSON_RECOVERY_DISTANCE; no collision (walls, robots, person).
  The sim's person yields to a robot ahead and gives way after their patience
  (formation_sim core/simulator.py Walkers; replayed here from ground truth).
- Both: before the first state (missing) and after the bridge stops publishing it
  (stale, sim clock) every controller commands exactly zero and the robots stand.
  The follower's stale / NaN / foreign-id / clamp cases are node tests in
  src/formation_control/test/test_follower_node.py (wall clock); here only the
  same behaviour on the sim clock with all nodes together.

Controller parameters are the shipped config/*.yaml. Measured on this shared 2-core
machine at real_time_factor 1 (achieved 1.00, also with a second run in parallel), 6
corridor runs: 93-102 s wall, leader at the goal at t = 83-92 s, 0 collisions, min wall
clearance 0.08-0.23 m (in the door), single file in the corridor (footprint extent
<= 1.07 m), recovery 2.9-3.2 m (corridor) and 3.4-3.8 m (door) of leader travel.
Person crossing with the person giving way (formation_sim Walkers), 7 consecutive runs:
7 passed, 70-80 s wall, achieved real-time factor 1.00, leader at the goal at
t = 60.8-70.2 s, 0 collisions, peak shape error 1.83-2.48 m, min person-robot gap
0.21-0.45 m, min wall clearance 0.20-0.68 m, recovery 1.9-5.1 m of leader travel after
the person was last near; the person gave way 0-2 times per run and stood held up for
2.4-7.4 s in all (before: 9.9 s in a passing run, for ever in the deadlock). Two more
runs in parallel with each other and a corridor run (load ~5): both passed (real-time factor
1.00, peak 1.37 / 1.70 m, min person gap 0.46 / 0.47 m, recovery 2.0 / 2.6 m).
pytest -s prints these per run.
"""
from __future__ import annotations

import json
import math
import pathlib
import sys
import time
from dataclasses import dataclass, field

import numpy as np
import pytest

from conftest import wait_for
from formation_control.core.se2 import relative
from formation_control.core.spring_damper import Formation, shape_error
from formation_sim.core.simulator import Walkers
from formation_sim.core.world import World, load_world

ROOT = pathlib.Path(__file__).resolve().parents[1]
WORLDS = ROOT / 'src' / 'formation_sim' / 'worlds'
CONTROL_CONFIG = ROOT / 'src' / 'formation_control' / 'config'
BRIDGE = ROOT / 'tests' / 'fixtures' / 'truth_state_bridge.py'

ROBOTS = 3
SPACING = 1.5            # formation side = spawn spacing of both worlds [m]
ROBOT_RADIUS = 0.4       # the sim's collision disc [m] (formation_sim config/sim.yaml)
SIM_SEED = 0             # the sim node's default seed (not set here): the people's patience comes from it
REAL_TIME_FACTOR = 1.0   # the sim kept up (achieved ~1.0) with 5 nodes + a second run in parallel
STEP = 0.05              # sim step = ground-truth period [s]
STATE_FROM = 2.0         # no /formation/state before this sim time [s] ...
STATE_AFTER_CMDS = 10    # ... and before every controller sent this many cmd_vel (all must be zero)
STOP_AFTER_GOAL = 4.0    # the bridge stops the state this long after the leader reached the goal [sim s]
GOAL_TOLERANCE = 0.5     # leader "at the goal" for the bridge [m] (the leader itself stops at 0.3 m)
STALE_TIMEOUT = 1.0      # follower.yaml / leader.yaml stale_timeout [s]
STALE_MARGIN = 0.5       # reaction: one control period + DDS + scheduling [sim s]
TAIL = 2.5               # recorded sim time after the stale deadline [s]
RECOVERED_ERROR = 0.2    # shape error (RMS follower distance from its slot) counted as recovered [m]
# Leader travel from the moment the last robot's disc left a passage until the shape error
# is below RECOVERED_ERROR. Measured 2.9-3.2 m (corridor) and 3.4-3.8 m (door), like the
# core simulation's 3.7 / 3.6 m (src/formation_control/README.md).
RECOVERY_DISTANCE = 6.0  # [m]
# After a person: measured 1.9-5.1 m of leader travel after the person was last near (7 runs, person giving way).
PERSON_RECOVERY_DISTANCE = 8.0  # [m]
# History: with reverse (v_reverse_max 0.3) 1 of 5 runs passed (robot2 reversed blind into the standing person);
# without reverse 7 of 8 passed, the 8th (machine load ~30) deadlocked: robot2 stood within 0.5 m ahead of
# the person, who paused for it, and each waited for the other until the wall timeout. People now give way
# after their patience (2-4 s held up: up to 1 m back along their path, formation_sim core/simulator.py), so
# neither can wait for ever; the test is no longer skipped.
PERSON_NEAR_GAP = 1.2    # person "near" a robot: disc gap below the followers' moving_influence [m]
DEFORMED_ERROR = 0.5     # peak shape error that counts as "the formation gave way" [m]
CRUISE_ERROR = 0.2       # shape error before the person arrives (undisturbed formation) [m]

CORRIDOR = {'x': (8.0, 16.0), 'width': 1.6}  # control_narrow_corridor.yaml
DOOR_X = 30.0                                # door line x [m], 1.4 m wide
NOMINAL_WIDTH = SPACING + 2 * ROBOT_RADIUS   # triangle's lateral extent with the discs: 2.3 m


# ------------------------------------------------------------------ running and recording

@dataclass
class Recording:
    """What the bridge recorded (sim time), parsed into arrays."""

    t: np.ndarray                    # (n,) ground-truth step times [s]
    poses: np.ndarray                # (n, robots, 3) [x, y, theta]
    cmds: dict[str, np.ndarray]      # robot -> (m, 3) [t, v, w]
    collisions: list[int]            # every /sim/collisions value received
    state_on: float                  # first state [sim s]
    state_off: float                 # state stopped [sim s]
    goal: float                      # leader within GOAL_TOLERANCE of the goal [sim s]
    achieved_rtf: float              # sim seconds per wall second between state_on and goal
    shape_error: np.ndarray = field(init=False)  # (n,) [m]

    def __post_init__(self) -> None:
        offsets = Formation.regular(ROBOTS, SPACING).offsets
        rel = relative(self.poses[:, :1, :], self.poses)[..., :2]  # every robot in the leader frame
        self.shape_error = np.array([shape_error(r, offsets) for r in rel])

    def leader_travel(self) -> np.ndarray:
        """Return the leader's path length [m] since the first step, (n,)."""
        d = np.hypot(*np.diff(self.poses[:, 0, :2], axis=0).T)
        return np.concatenate([[0.0], np.cumsum(d)])


def _records(path: pathlib.Path) -> list[dict]:
    if not path.exists():
        return []
    lines = path.read_text().splitlines()
    out = []
    for line in lines:
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:  # the last line may be half written
            pass
    return out


def run_mission(spawn, tmp_path: pathlib.Path, world: str, path: list[tuple[float, float]],
                wall_timeout: float, controller_params: tuple[str, ...] = ()) -> Recording:
    """Run sim + leader + 2 followers + bridge until the stale window after the goal is recorded."""
    # -p after --params-file: the later value wins.
    extra = ['-p', 'use_sim_time:=true', *[a for p in controller_params for a in ('-p', p)]]
    procs = [
        spawn(['ros2', 'run', 'formation_sim', 'sim', '--ros-args', '-p', f'world:={world}',
               '-p', f'robots:={ROBOTS}', '-p', f'real_time_factor:={REAL_TIME_FACTOR}'], name='sim'),
        spawn(['ros2', 'run', 'formation_control', 'leader', '--ros-args',
               '--params-file', str(CONTROL_CONFIG / 'leader.yaml'), *extra], name='leader'),
    ]
    for rid in ('robot1', 'robot2'):
        procs.append(spawn(['ros2', 'run', 'formation_control', 'follower', '--ros-args',
                            '--params-file', str(CONTROL_CONFIG / 'follower.yaml'), *extra, '-p', f'robot_id:={rid}'],
                           name=f'follower_{rid}'))
    out = tmp_path / 'recording.jsonl'
    procs.append(spawn([sys.executable, str(BRIDGE), '--out', str(out), '--robots', str(ROBOTS),
                        '--spacing', str(SPACING), '--path', *[f'{x},{y}' for x, y in path],
                        '--state-from', str(STATE_FROM), '--state-after-cmds', str(STATE_AFTER_CMDS),
                        '--stop-after-goal', str(STOP_AFTER_GOAL), '--goal-tolerance', str(GOAL_TOLERANCE),
                        '--duration', str(wall_timeout + 30.0)], name='bridge'))
    done_at = [math.inf]

    def finished() -> bool:
        for proc in procs:
            if proc.poll() is not None:
                pytest.fail(f'{proc.log_path.name} exited with {proc.returncode}:\n'
                            + proc.log_path.read_text()[-2000:])
        recs = _records(out)
        goal = next((r['t'] for r in recs if r['k'] == 'goal'), None)
        if goal is not None:
            done_at[0] = goal + STOP_AFTER_GOAL + STALE_TIMEOUT + STALE_MARGIN + TAIL
        last = next((r['t'] for r in reversed(recs) if r['k'] == 'gt'), 0.0)
        return last >= done_at[0]

    t0 = time.monotonic()
    ok = wait_for(finished, timeout=wall_timeout, period=1.0)
    recs = _records(out)
    gt = [r for r in recs if r['k'] == 'gt']
    where = f'last leader pose {gt[-1]["poses"][0] if gt else None} at t = {gt[-1]["t"] if gt else None} s'
    assert ok, (f'{world}: leader did not reach the goal {path[-1]} and the stale window within '
                f'{wall_timeout} s wall ({where}); sim log:\n' + procs[0].log_path.read_text()[-1500:])
    print(f'\n{world}: run took {time.monotonic() - t0:.0f} s wall')
    cmds = {rid: np.array([[r['t'], r['v'], r['w']] for r in recs if r['k'] == 'cmd' and r['robot'] == rid])
            for rid in (f'robot{i}' for i in range(ROBOTS))}
    states = [r for r in recs if r['k'] == 'state']
    goal = next(r for r in recs if r['k'] == 'goal')
    on = next(r for r in states if r['on'])
    off = next(r for r in states if not r['on'])
    return Recording(t=np.array([r['t'] for r in gt]), poses=np.array([r['poses'] for r in gt]), cmds=cmds,
                     collisions=[r['n'] for r in recs if r['k'] == 'coll'], state_on=on['t'], state_off=off['t'],
                     goal=goal['t'], achieved_rtf=(goal['t'] - on['t']) / (goal['wall'] - on['wall']))


# ------------------------------------------------------------------ measures

def segment_distances(points: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Return the distance [m] of each point (..., 2) to its nearest segment (s, 4), shape (...)."""
    a, b = segments[:, :2], segments[:, 2:]
    ab = b - a
    rel = points[..., None, :] - a
    u = np.clip(np.einsum('...sk,sk->...s', rel, ab) / np.einsum('sk,sk->s', ab, ab), 0.0, 1.0)
    closest = a + u[..., None] * ab
    return np.hypot(*np.moveaxis(points[..., None, :] - closest, -1, 0)).min(axis=-1)


def wall_clearance(rec: Recording, world: World) -> np.ndarray:
    """Return (n, robots) gaps [m] between each robot's disc and the nearest wall (doors as they are)."""
    return segment_distances(rec.poses[..., :2], world.static_segments(0.0)) - ROBOT_RADIUS


def min_robot_distance(rec: Recording) -> float:
    """Return the smallest centre distance [m] between two robots over the run."""
    p = rec.poses[..., :2]
    d = np.hypot(*np.moveaxis(p[:, :, None, :] - p[:, None, :, :], -1, 0))
    d[:, np.arange(ROBOTS), np.arange(ROBOTS)] = np.inf
    return float(d.min())


def recovery_distance(rec: Recording, after: int) -> float:
    """Return the leader travel [m] from step ``after`` until the shape error is below RECOVERED_ERROR."""
    below = np.flatnonzero(rec.shape_error[after:] < RECOVERED_ERROR)
    if not len(below):
        return math.inf
    travel = rec.leader_travel()
    return float(travel[after + below[0]] - travel[after])


def first_step(mask: np.ndarray) -> int:
    """Return the first index where mask is true (fails the test if never)."""
    idx = np.flatnonzero(mask)
    assert len(idx), 'event never happened'
    return int(idx[0])


def replay_person(rec: Recording, world: World) -> tuple[np.ndarray, float]:
    """Return the person's centres (n, 2) [m] at the recorded steps, and its radius [m].

    People are not published; the sim walks them deterministically (formation_sim core/simulator.py
    Walkers: they yield to a robot within PERSON_YIELD_GAP ahead and give way after their patience,
    drawn from the sim's seed). Replayed here with the same Walkers, seed and recorded ground truth:
    step k uses the robots' poses of step k-1, as the sim does.
    """
    walkers = Walkers(world.people, SIM_SEED, ROBOT_RADIUS)
    centres = np.zeros((len(rec.t), 2))
    prev_t, prev_poses = 0.0, rec.poses[0]
    for k, (t, poses) in enumerate(zip(rec.t, rec.poses)):
        for _ in range(int(round((t - prev_t) / STEP))):  # one walk per sim step (a lost record: same poses)
            walkers.step(prev_poses[:, :2], STEP)
        centres[k] = walkers.positions()[0][0]
        prev_t, prev_poses = t, poses
    return centres, world.people[0].radius


def check_missing_and_stale_state(rec: Recording) -> str:
    """Assert zero commands and standing robots without a state (start) and with a stale one (end)."""
    lines = []
    for rid, c in rec.cmds.items():
        before = c[c[:, 0] < rec.state_on - STEP]
        assert len(before) >= STATE_AFTER_CMDS - 2, f'{rid}: only {len(before)} commands before the first state'
        assert np.all(before[:, 1:] == 0.0), f'{rid} moved without any leader state: {before[before[:, 1] != 0][:3]}'
        deadline = rec.state_off + STALE_TIMEOUT + STALE_MARGIN
        late = c[c[:, 0] > deadline]
        assert len(late) >= 10, f'{rid}: only {len(late)} commands after the stale deadline'
        assert np.all(late[:, 1:] == 0.0), f'{rid} kept driving on a stale state: {late[late[:, 1] != 0][:3]}'
        last_moving = c[(c[:, 0] > rec.state_off - 3.0) & np.any(c[:, 1:] != 0.0, axis=1), 0]
        lines.append(f'{rid}: {len(before)} zero cmds before the state; last non-zero cmd '
                     f'{(last_moving.max() - rec.state_off) if len(last_moving) else float("nan"):+.2f} s after '
                     f'the state stopped, then {len(late)} zero cmds')
    start = rec.t < rec.state_on
    assert np.abs(rec.poses[start] - rec.poses[0]).max() == 0.0, 'a robot moved before the first state'
    tail = rec.t > rec.state_off + STALE_TIMEOUT + STALE_MARGIN + 1.0
    assert tail.sum() >= 10
    moved = np.hypot(*(rec.poses[tail][-1, :, :2] - rec.poses[tail][0, :, :2]).T).max()
    assert moved < 0.01, f'a robot moved {moved:.3f} m after the stale deadline'
    return '; '.join(lines)


# ------------------------------------------------------------------ tests

def test_corridor_and_door(spawn, tmp_path):
    world = load_world(WORLDS / 'control_narrow_corridor.yaml')
    goal = tuple(world.goal)
    rec = run_mission(spawn, tmp_path, 'control_narrow_corridor', [(3.0, 0.0), goal], wall_timeout=140.0)
    report = [f'achieved real-time factor {rec.achieved_rtf:.2f}, leader at the goal at t = {rec.goal:.1f} s '
              f'(state from t = {rec.state_on:.1f} s)']

    # Zero collisions from ground truth (the sim's counter, received at least once: transient local).
    assert rec.collisions and max(rec.collisions) == 0, rec.collisions
    clearance = wall_clearance(rec, world)
    assert clearance.min() > 0.0
    report.append(f'min wall clearance {clearance.min():.3f} m, min robot distance {min_robot_distance(rec):.2f} m')
    # Not stalling: ~39 m of path at 0.5 m/s nominal = 78 s; measured 84 s.
    assert rec.goal - rec.state_on < 110.0

    # Corridor: with all three inside, the formation's footprint is narrower than the corridor
    # (2.3 m nominal -> single file), and the shape comes back after the exit.
    x = rec.poses[..., 0]
    x0, x1 = CORRIDOR['x']
    inside = np.all((x > x0 + ROBOT_RADIUS) & (x < x1 - ROBOT_RADIUS), axis=1)
    assert inside.sum() * STEP > 2.0, 'the three robots were never inside the corridor together'
    extent = np.ptp(rec.poses[inside, :, 1], axis=1) + 2 * ROBOT_RADIUS
    assert extent.max() < CORRIDOR['width'] < NOMINAL_WIDTH
    corridor_clearance = clearance[(x > x0) & (x < x1)].min()
    corridor_exit = first_step(np.all(x > x1 + ROBOT_RADIUS, axis=1))
    corridor_recovery = recovery_distance(rec, corridor_exit)
    report.append(f'corridor: all inside for {inside.sum() * STEP:.1f} s, lateral extent with discs max '
                  f'{extent.max():.2f} m (corridor {CORRIDOR["width"]} m, nominal {NOMINAL_WIDTH} m), '
                  f'clearance {corridor_clearance:.3f} m, peak shape error '
                  f'{rec.shape_error[:corridor_exit].max():.2f} m, recovered < {RECOVERED_ERROR} m after '
                  f'{corridor_recovery:.1f} m of leader travel')
    assert corridor_recovery <= RECOVERY_DISTANCE

    # Door: never two discs in the door line at once; crossings in turn, leader first.
    in_door = np.abs(x - DOOR_X) < ROBOT_RADIUS
    assert in_door.sum(axis=1).max() == 1
    crossing = np.array([rec.t[first_step(x[:, i] >= DOOR_X)] for i in range(ROBOTS)])
    assert crossing[0] == crossing.min() and np.min(np.diff(np.sort(crossing))) > 1.0, crossing
    door_exit = first_step(np.all(x > DOOR_X + ROBOT_RADIUS, axis=1))
    door_recovery = recovery_distance(rec, door_exit)
    door_steps = np.any(in_door, axis=1)
    report.append(f'door: crossings at t = {np.round(crossing, 2).tolist()} s, clearance in the door '
                  f'{clearance[door_steps].min():.3f} m, peak shape error '
                  f'{rec.shape_error[corridor_exit + 1:door_exit].max():.2f} m, recovered after '
                  f'{door_recovery:.1f} m of leader travel')
    assert door_recovery <= RECOVERY_DISTANCE
    at_goal = (rec.t > rec.goal) & (rec.t < rec.state_off)
    assert rec.shape_error[at_goal].max() < RECOVERED_ERROR

    report.append(check_missing_and_stale_state(rec))
    print('\n'.join(report))


def test_person_crossing(spawn, tmp_path):
    world = load_world(WORLDS / 'control_person_crossing.yaml')
    goal = tuple(world.goal)
    rec = run_mission(spawn, tmp_path, 'control_person_crossing', [(3.0, 0.0), goal], wall_timeout=140.0)
    report = [f'achieved real-time factor {rec.achieved_rtf:.2f}, leader at the goal at t = {rec.goal:.1f} s']
    assert rec.collisions and max(rec.collisions) == 0, rec.collisions
    clearance = wall_clearance(rec, world)
    assert clearance.min() > 0.0
    assert rec.goal - rec.state_on < 100.0

    person, radius = replay_person(rec, world)
    gap = np.hypot(*np.moveaxis(rec.poses[..., :2] - person[:, None, :], -1, 0)) - radius - ROBOT_RADIUS
    near = gap.min(axis=1) < PERSON_NEAR_GAP
    first, last = first_step(near), int(np.flatnonzero(near)[-1])
    # Undisturbed before (after the start transient), given way while near, recovered after.
    cruise = rec.shape_error[(rec.t > rec.t[first] - 4.0) & (rec.t < rec.t[first])]
    peak = int(first + np.argmax(rec.shape_error[first:last + 1]))
    recovery = recovery_distance(rec, last)
    report.append(f'person near (gap < {PERSON_NEAR_GAP} m) t = {rec.t[first]:.1f} .. {rec.t[last]:.1f} s, '
                  f'min person-robot gap {gap.min():.2f} m, min wall clearance {clearance.min():.3f} m, '
                  f'min robot distance {min_robot_distance(rec):.2f} m')
    report.append(f'shape error before {cruise.max():.2f} m, peak {rec.shape_error[peak]:.2f} m at '
                  f't = {rec.t[peak]:.1f} s, recovered < {RECOVERED_ERROR} m {recovery:.1f} m of leader travel '
                  f'after the person was last near')
    assert cruise.max() < CRUISE_ERROR
    assert rec.shape_error[peak] > DEFORMED_ERROR
    assert gap.min() > 0.0
    assert recovery <= PERSON_RECOVERY_DISTANCE
    report.append(check_missing_and_stale_state(rec))
    print('\n'.join(report))
