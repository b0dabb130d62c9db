"""Mission monitor: follows a mission against ground truth and writes results/<scenario>/.

Evaluation only (it reads /<robot>/ground_truth, which no estimator, planner or
controller may). It prints progress, ends the mission when the goal is reached,
a collision happens or the time runs out, writes summary.json and figures, and
exits 0 only for "goal reached with zero collisions" — so `make demo` and the
launch file (on_exit: shutdown) use its exit code.

Lap mode (`laps:=true`, soak runs: tooling/soak.py) is the one exception to "evaluation only": the
global planner's goal is a fixed parameter, so to keep the formation driving round a loop for a
given duration the monitor itself publishes the global path, one leg at a time: the straight line
from one `lap_goals` point to the next (the corridor centre line between two corners of the loop).
When the leader is within `lap_goal_tolerance` of the current leg's end (ground truth: a test
harness decision, like "goal reached"), the next leg is published; a global path from anyone else
(the global planner's first plan, its replans) is answered by publishing the current leg again.
The mission then ends only at the time-out (outcome `duration_reached`) or, with
stop_on_collision, at a collision. Off by default: the normal mission is unchanged.
"""
from __future__ import annotations

import array
import collections
import json
import math
import pathlib
import sys
import time

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from formation_msgs.msg import FeatureObservations, FormationState, MissionStatus
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.exceptions import ParameterException, ParameterUninitializedException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import LaserScan
from std_msgs.msg import UInt32

from formation_control.core import spring_damper
from formation_sim.core import evaluation
from formation_sim.core.world import load_world
from formation_sim.paths import resolve_world_path

STATE_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
LATCHED_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
# = formation_planning STATUS_QOS: the global planner's latched status (its last 10).
STATUS_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
SENSOR_QOS = qos_profile_sensor_data
TRUTH_BUFFER = 200            # ground-truth poses kept per robot (10 s at 20 Hz)
PENDING_STATES = 50           # states waiting for ground truth to cover their stamp
ROBOT_RADIUS = 0.4            # sim collision disc [m] (min_clearance_m is disc to wall)
MAX_COLLISION_EVENTS = 20     # collisions described in summary.json (the count goes on) [1]
SHORTCUT_JUMP = 10            # a target waypoint this many waypoints past the previous one is a shortcut [1]
LOCAL_PATH_HISTORY = 400      # local paths kept for the figure
LAP_PATH_SPACING = 0.25       # point spacing of a lap-mode leg path [m] (the local planner decimates to 0.5 m)
END_STATE_VALUES = ('shape_error', 'v', 'omega', 'guard_stop', 'give_way_ticks', 'recoveries', 'target_waypoint')  # kept too
MAX_DIAGNOSTIC_NAMES = 64     # nodes whose last diagnostics message end_state keeps (the fuzzer invents names) [1]


def lap_goals_array(values) -> np.ndarray:
    """Return flattened [x0, y0, x1, y1, ...] lap goals as (n, 2); ValueError unless n >= 2 and finite."""
    goals = np.asarray(list(values), dtype=float)
    if goals.size < 4 or goals.size % 2 or not np.all(np.isfinite(goals)):
        raise ValueError(f'parameter lap_goals: need [x0, y0, x1, y1, ...] with >= 2 finite points, '
                         f'got {goals.tolist()}')
    return goals.reshape(-1, 2)


def leg_path(start: np.ndarray, end: np.ndarray, spacing: float = LAP_PATH_SPACING) -> np.ndarray:
    """Return the straight path (k, 2) from start to end [m], points about spacing apart, both ends included."""
    start, end = np.asarray(start, dtype=float)[:2], np.asarray(end, dtype=float)[:2]
    n = max(1, int(math.ceil(float(np.hypot(*(end - start))) / spacing)))
    w = np.linspace(0.0, 1.0, n + 1)[:, None]
    return start + w * (end - start)


def _stamp_s(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def _yaw(q) -> float:
    return float(math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z)))


def publish_time(info: dict) -> float:
    """Return when the publisher sent a message [s, system clock] (DDS source timestamp), else now.

    Both ends of the leader cycle are taken on the publishers' side, so the monitor's own
    scheduling (how long its executor takes to get to a message) does not enter the measurement.
    """
    stamp = info.get('source_timestamp') if isinstance(info, dict) else None
    return stamp * 1e-9 if stamp else time.time()


STAMP_TIMES_KEPT = 100  # scan stamps a stamp -> wall time table holds before its oldest half goes [1]


MISSION_STATES = frozenset((MissionStatus.IDLE, MissionStatus.PLANNING, MissionStatus.EXECUTING,
                            MissionStatus.REPLANNING, MissionStatus.REACHED, MissionStatus.FAILED))
# The global planner counts its replans one by one. Its status topic keeps the last 10 (STATUS_QOS), so
# a monitor may miss a few (discovery, a burst); more than this at once is not a count it published.
MAX_REPLAN_STEP = 10
MAX_WAYPOINTS = 100_000  # a global path of 0.2 m steps 20 km long: no mission here comes near


def status_problem(msg: MissionStatus, replans_so_far: int | None) -> str | None:
    """Return why a mission status cannot be a planner's (fuzzed, corrupted), or None if plausible.

    The monitor scores the mission, so it keeps only what a planner could have said: a status with an
    unknown state, a waypoint outside its own waypoint count, or (replans_so_far given: the global
    planner's count) a replan count that goes back or leaps is dropped. Issue 8's fuzzer publishes such
    statuses; kept, they faked summary.json's replans and shortcut jump.
    """
    if msg.state not in MISSION_STATES:
        return f'unknown state {msg.state}'
    if msg.waypoint_count > MAX_WAYPOINTS or not -1 <= msg.current_waypoint < max(msg.waypoint_count, 1):
        return f'waypoint {msg.current_waypoint} of {msg.waypoint_count}'
    if replans_so_far is not None and not replans_so_far <= msg.replans <= replans_so_far + MAX_REPLAN_STEP:
        return f'replans {msg.replans} after {replans_so_far}'
    return None


def keep_newest(times_by_stamp: dict[float, float], limit: int = STAMP_TIMES_KEPT) -> None:
    """Drop the older half of a stamp-keyed table once it holds more than limit stamps (bounded memory)."""
    if len(times_by_stamp) > limit:
        for key in sorted(times_by_stamp)[:limit // 2]:
            del times_by_stamp[key]


class MissionMonitor(Node):
    """Record the mission, decide its outcome and write the results."""

    def __init__(self) -> None:
        super().__init__('mission_monitor')
        self._declare('scenario', 'door_opens', 'Scenario name; results go to <results_dir>/<scenario>/')
        self._declare('world', 'office_door_opens', 'World name or path (for the goal and clearance)')
        self._declare('unmapped_boxes', True, "false: the sim left out the world's boxes not in the prior map "
                      '(sim parameter of the same name): so does the clearance')
        self._declare('robots', 3, 'Number of robots robot0..robotN-1')
        self._declare('spacing', 1.5, 'Formation spacing [m] (for the shape error)')
        self._declare('results_dir', 'results', 'Directory for results/<scenario>/')
        self._declare('goal_tolerance', 1.0, 'Leader distance to the goal counted as reached [m]')
        self._declare('timeout', 600.0, 'Mission time limit [s, sim time]')
        self._declare('timeout_override', 0.0, 'If > 0, replaces timeout [s, sim time] (launch arg)')
        self._declare('wall_timeout', 0.0, 'If > 0, ends the mission after this wall time [s]')
        self._declare('progress_period', 10.0, 'Progress print period [s, sim time]')
        self._declare('stop_on_collision', True, 'End the mission at the first collision (false: keep running, '
                      'collisions still counted; the fuzz test uses it)')
        self._declare('figures', True, 'Write PNG figures at the end')
        self._declare('laps', False, 'Lap mode (soak runs): publish the global path leg by leg round lap_goals '
                      'until the timeout (module docstring)')
        self.declare_parameter('lap_goals', Parameter.Type.DOUBLE_ARRAY, ParameterDescriptor(
            description='lap mode: the loop as [x0, y0, x1, y1, ...] in map [m], driven in this order, repeatedly'))
        self._declare('lap_goal_tolerance', 2.0, 'lap mode: leader distance to a leg end that starts the next leg [m]')
        self.declare_parameter('goal', Parameter.Type.DOUBLE_ARRAY, ParameterDescriptor(
            description="the mission's goal [x, y] in map [m] (the global planner's goal); unset: the world's"))
        p = self.get_parameter
        self.scenario = str(p('scenario').value)
        robots = int(p('robots').value)
        if not 1 <= robots <= 5:
            raise ValueError(f'parameter robots: must be 1..5, got {robots}')
        self.robot_ids = [f'robot{i}' for i in range(robots)]
        self.world = load_world(resolve_world_path(str(p('world').value)))
        self.unmapped_boxes = self._switch('unmapped_boxes')
        self.stop_on_collision = self._switch('stop_on_collision')
        self.write_figures = self._switch('figures')
        if not self.unmapped_boxes:
            self.world = self.world.without_unmapped_boxes()
        try:
            goal = p('goal').value
        except ParameterUninitializedException:  # not in the scenario file: the world's goal
            goal = None
        self.goal = np.asarray(self.world.goal if goal is None or len(goal) == 0 else goal, dtype=float)
        if self.goal.shape != (2,) or not np.all(np.isfinite(self.goal)):
            raise ValueError(f'parameter goal: need [x, y] finite, got {list(goal or [])}')
        self.timeout = float(p('timeout_override').value) or float(p('timeout').value)
        self.offsets = spring_damper.formation_offsets(len(self.robot_ids), float(p('spacing').value))
        self.out_dir = pathlib.Path(str(p('results_dir').value)) / self.scenario
        self.wall_start = time.monotonic()
        self.truth: dict[str, collections.deque] = {r: collections.deque(maxlen=TRUTH_BUFFER) for r in self.robot_ids}
        self.pending: collections.deque = collections.deque(maxlen=PENDING_STATES)
        self.samples = evaluation.ScoredSamples()
        # x0, y0, x1, y1, ... [m] unboxed (16 B a point; lists of [x, y] took ~130 B: a 30-minute soak
        # keeps ~38 000 points, +4.4 % of the monitor's memory in session 20's soak)
        self.trajectories: dict[str, array.array] = {r: array.array('d') for r in self.robot_ids}
        self.collisions = 0
        self.collision_events: list[dict] = []  # what each collision was with (contact_gaps at the time)
        self.replans = 0
        self.statuses_rejected: collections.Counter = collections.Counter()  # by topic (status_problem)
        self.risk_threshold = float('nan')
        self.mission_state = -1
        self.mission_reason = ''
        self.current_waypoint = -1
        self.target_waypoint = -1
        self.max_waypoint_jump = 0
        self.shortcut_points: list[list[float]] = []
        self.filter_name = ''
        self.global_path = np.zeros((0, 2))
        self.global_paths: list[np.ndarray] = []
        self.local_paths: list[np.ndarray] = []
        self.replan_points: list[list[float]] = []
        self.risk_grid: tuple[np.ndarray, tuple[float, float, float]] | None = None
        self.scan_wall: dict[float, float] = {}
        self.cycle_ms = array.array('d')  # per scan [ms]: floats unboxed (8 B each; a soak keeps 7 200)
        self.state_wall: dict[float, float] = {}  # scan stamp -> when md_ekf published its state [s]
        self.observations_wall: dict[float, float] = {}  # scan stamp -> when its last observation was sent [s]
        self.scan_to_observations_ms = array.array('d')  # extraction (every robot, every laser), DDS
        self.observations_to_state_ms = array.array('d')  # md_ekf: gather, MD-EKF, fusion, DDS
        self.scan_to_state_ms = array.array('d')  # extraction, gather, MD-EKF, fusion, DDS
        self.state_to_map_ms = array.array('d')  # local planner (waits for the fused features), DDS
        self.stage_ms: dict[str, array.array] = collections.defaultdict(lambda: array.array('d'))
        self.local_cycle = {'median': None, 'p99': None}
        self.local_stages: dict[str, dict[str, float]] = {}  # local planner stages, its latest window [ms]
        self.md_batches: dict[str, int] = {}  # md_ekf's batches_<kind> cycle counts (its last diagnostics)
        self.scan_stamps: set[float] = set()
        self.state_stamps: set[float] = set()
        self.diag_dropped = 0
        # Each node's latest diagnostics message, and the local planner's latest status: a mission that ends
        # at its timeout says in summary.json where every robot stood and why (end_state).
        self.last_diagnostics: dict[str, str] = {}
        self.local_reason = ''
        self.sim_timing: dict = {}  # the sim's lockstep counters and achieved real-time factor (its /diagnostics)
        self.states_received = 0
        self.outcome: str | None = None
        self.end_time = 0.0
        self.last_progress = -1e9
        self.laps = self._switch('laps')
        self.lap_goals = np.zeros((0, 2))
        self.leg = 0                      # index of the current leg's end in lap_goals
        self.legs_completed = 0
        self.leg_times: list[float] = []  # sim time at which each leg end was reached [s]
        self.leg_published = False
        if self.laps:
            try:
                goals = p('lap_goals').value
            except ParameterUninitializedException:
                raise ValueError('parameter lap_goals: required with laps:=true (in the scenario file)') from None
            self.lap_goals = lap_goals_array(goals or [])
            self.lap_tolerance = float(p('lap_goal_tolerance').value)
            if not self.lap_tolerance > 0.0:
                raise ValueError(f'parameter lap_goal_tolerance: must be > 0, got {self.lap_tolerance}')
            self.goal = self.lap_goals[0].copy()
            self.leg_start = np.asarray(self.world.start[:2], dtype=float)
            self.path_pub = self.create_publisher(Path, '/planning/global_path', LATCHED_QOS)
        for robot in self.robot_ids:
            self.create_subscription(Odometry, f'/{robot}/ground_truth',
                                     lambda msg, r=robot: self.on_ground_truth(r, msg), STATE_QOS)
        self.create_subscription(LaserScan, f'/{self.robot_ids[0]}/scan', self.on_leader_scan, SENSOR_QOS)
        self.create_subscription(FormationState, '/formation/state', self.on_state, STATE_QOS)
        for robot in self.robot_ids:
            self.create_subscription(FeatureObservations, f'/{robot}/observations', self.on_observations, SENSOR_QOS)
        self.create_subscription(UInt32, '/sim/collisions', self.on_collisions, LATCHED_QOS)
        self.create_subscription(MissionStatus, '/mission/status', self.on_status, STATUS_QOS)
        self.create_subscription(MissionStatus, '/planning/local_status', self.on_local_status, STATE_QOS)
        self.create_subscription(Path, '/planning/global_path', self.on_global_path, LATCHED_QOS)
        self.create_subscription(Path, '/planning/local_path', self.on_local_path, STATE_QOS)
        self.create_subscription(OccupancyGrid, '/planning/risk_map_grid', self.on_risk_grid, LATCHED_QOS)
        self.create_subscription(OccupancyGrid, '/planning/local_risk_map_grid', self.on_local_grid, LATCHED_QOS)
        self.create_subscription(DiagnosticArray, '/diagnostics', self.on_diagnostics, STATE_QOS)
        self.create_timer(0.5, self.on_tick)

    def _declare(self, name: str, default, description: str) -> None:
        # dynamic typing: a launch argument '150' arrives as an integer where 150.0 is meant
        self.declare_parameter(name, default, ParameterDescriptor(description=description, dynamic_typing=True))

    def _switch(self, name: str) -> bool:
        """Return a true/false parameter; ValueError naming it otherwise (dynamic typing: bool('no') is True)."""
        value = self.get_parameter(name).value
        if not isinstance(value, bool):
            raise ValueError(f'parameter {name}: must be true or false, got {value!r}')
        return value

    def now_s(self) -> float:
        """Return the current ROS time [s] (sim time under use_sim_time)."""
        return self.get_clock().now().nanoseconds * 1e-9

    def on_ground_truth(self, robot: str, msg: Odometry) -> None:
        """Buffer a robot's true pose by stamp and extend its trajectory."""
        pose = np.array([msg.pose.pose.position.x, msg.pose.pose.position.y, _yaw(msg.pose.pose.orientation)])
        self.truth[robot].append((_stamp_s(msg.header.stamp), pose))
        traj = self.trajectories[robot]
        if not traj or math.hypot(pose[0] - traj[-2], pose[1] - traj[-1]) > 0.05:
            traj.extend((float(pose[0]), float(pose[1])))

    def latest_truth(self, robot: str) -> np.ndarray | None:
        """Return the newest true pose of a robot, or None."""
        return self.truth[robot][-1][1] if self.truth[robot] else None

    def truth_at(self, robot: str, t: float) -> np.ndarray | None:
        """Return the true pose at stamp t [s] (linear interpolation), None if not covered yet."""
        buf = self.truth[robot]
        if not buf or t > buf[-1][0] + 1e-6 or t < buf[0][0] - 1e-6:
            return None
        times = np.array([b[0] for b in buf])
        k = int(np.searchsorted(times, t))
        if k == 0 or times[k - 1] == t:
            return buf[max(k - 1, 0)][1] if k else buf[0][1]
        (t0, p0), (t1, p1) = buf[k - 1], buf[k]
        w = (t - t0) / max(t1 - t0, 1e-9)
        out = p0 + w * (p1 - p0)
        out[2] = p0[2] + w * math.remainder(p1[2] - p0[2], 2 * math.pi)
        return out

    def on_leader_scan(self, msg: LaserScan, info: dict) -> None:
        """Note when each leader scan was published (start of the leader cycle, system clock)."""
        t = round(_stamp_s(msg.header.stamp), 3)
        self.scan_wall[t] = publish_time(info)
        self.scan_stamps.add(t)
        keep_newest(self.scan_wall)

    def on_local_grid(self, msg: OccupancyGrid, info: dict) -> None:
        """End of the leader cycle: the local risk map of a scan stamp was planned on (scan → plan latency)."""
        key = round(_stamp_s(msg.header.stamp), 3)
        start, end = self.scan_wall.get(key), publish_time(info)
        if start is not None:
            self.cycle_ms.append(1e3 * (end - start))
        state = self.state_wall.pop(key, None)
        if state is not None:
            self.state_to_map_ms.append(1e3 * (end - state))

    def on_observations(self, msg: FeatureObservations, info: dict) -> None:
        """Note when the last observation of a scan stamp was sent (md_ekf's gather waits for it)."""
        stamp = round(_stamp_s(msg.header.stamp), 3)
        if stamp in self.scan_wall:
            self.observations_wall[stamp] = max(self.observations_wall.get(stamp, 0.0), publish_time(info))
        keep_newest(self.observations_wall)

    def note_state_time(self, stamp: float, info: dict) -> None:
        """Split the leader cycle at md_ekf's state of a scan stamp (first half: scan -> state).

        The first half is split again at the last observation of that stamp that arrived before the
        state (extraction on every robot's lasers, then md_ekf).
        """
        start = self.scan_wall.get(stamp)
        if start is None:
            return
        published = publish_time(info)
        self.scan_to_state_ms.append(1e3 * (published - start))
        observed = self.observations_wall.pop(stamp, None)
        if observed is not None and start <= observed <= published:
            self.scan_to_observations_ms.append(1e3 * (observed - start))
            self.observations_to_state_ms.append(1e3 * (published - observed))
        self.state_wall[stamp] = published
        keep_newest(self.state_wall)

    def on_state(self, msg: FormationState, info: dict) -> None:
        """Queue a state for scoring once ground truth covers its stamp."""
        n = 3 * len(self.robot_ids)
        if list(msg.robot_ids) != self.robot_ids or len(msg.state) != n or len(msg.covariance) != n * n \
                or len(msg.absolute_poses) != len(self.robot_ids):
            return  # not this formation's state, or malformed (scored states come from md_ekf)
        self.states_received += 1
        self.filter_name = msg.filter
        stamp = round(_stamp_s(msg.header.stamp), 3)
        self.state_stamps.add(stamp)
        self.note_state_time(stamp, info)
        self.pending.append(msg)
        self.score_pending()

    def score_pending(self) -> None:
        """Score every queued state whose stamp ground truth now covers (NEES, errors, shape)."""
        keep = collections.deque(maxlen=PENDING_STATES)
        while self.pending:
            msg = self.pending.popleft()
            t = _stamp_s(msg.header.stamp)
            truths = [self.truth_at(r, t) for r in self.robot_ids]
            if any(p is None for p in truths):
                if self.truth[self.robot_ids[0]] and t >= self.truth[self.robot_ids[0]][0][0]:
                    keep.append(msg)  # not covered yet; older than the buffer: dropped
                continue
            self.score(msg, np.stack(truths), t)
        self.pending = keep

    def score(self, msg: FormationState, truth: np.ndarray, t: float) -> None:
        """Append one scored sample."""
        estimate = np.asarray(msg.state, dtype=float)
        cov = np.asarray(msg.covariance, dtype=float).reshape(estimate.size, estimate.size)
        error = evaluation.leader_centric_error(estimate, truth)
        try:
            value = evaluation.nees(error, cov)
        except np.linalg.LinAlgError:
            return
        absolute = np.array([[p.x, p.y, p.theta] for p in msg.absolute_poses]).reshape(-1, 3)
        if absolute.shape != truth.shape:
            return
        abs_err = absolute - truth
        abs_err[:, 2] = np.arctan2(np.sin(abs_err[:, 2]), np.cos(abs_err[:, 2]))
        sigma = np.array([np.sqrt(np.clip(np.diag(np.asarray(p.covariance).reshape(3, 3)), 0, None))
                          for p in msg.absolute_poses])
        k = min(1, len(abs_err) - 1)
        self.samples.append(
            t=t, nees=value, pos_err2=np.mean(np.sum(abs_err[:, :2] ** 2, axis=1)),
            head_err2=np.mean(abs_err[:, 2] ** 2),
            err1_x=abs_err[k, 0], err1_y=abs_err[k, 1], err1_theta=abs_err[k, 2],
            sigma1_x=sigma[k, 0], sigma1_y=sigma[k, 1], sigma1_theta=sigma[k, 2],
            shape=evaluation.shape_error(truth, self.offsets[1:]))

    def on_collisions(self, msg: UInt32) -> None:
        """Track the simulator's collision count; note the smallest gaps when it grows (what was hit)."""
        count = int(msg.data)
        if count > self.collisions and len(self.collision_events) < MAX_COLLISION_EVENTS:
            names = [r for r in self.robot_ids if self.truth[r]]
            positions = np.array([self.latest_truth(r)[:2] for r in names]).reshape(-1, 2)
            # doors as open (their state is the sim's), as for min_clearance_m
            segments = self.world.static_segments(self.now_s(), {d.name: True for d in self.world.doors})
            gaps = evaluation.contact_gaps(names, positions, segments, ROBOT_RADIUS)
            self.collision_events.append({
                't': self.now_s(), 'count': count,
                'positions': {r: [round(float(v), 3) for v in p] for r, p in zip(names, positions)},
                'smallest_gaps_m': [[a, b, round(g, 3)] for a, b, g in gaps[:3]]})
            self.get_logger().error(f'collision {count} at t={self.now_s():.2f} s; smallest gaps '
                                    + ', '.join(f'{a}-{b} {g:.3f} m' for a, b, g in gaps[:3]))
        self.collisions = max(self.collisions, count)

    def reject_status(self, topic: str, msg: MissionStatus, replans_so_far: int | None) -> bool:
        """Count and warn (throttled) about an implausible status; return True if it is to be dropped."""
        problem = status_problem(msg, replans_so_far)
        if problem is None:
            return False
        self.statuses_rejected[topic] += 1
        self.get_logger().warn(f'{topic}: status rejected ({problem}); {self.statuses_rejected[topic]} so far',
                               throttle_duration_sec=5.0)
        return True

    def on_status(self, msg: MissionStatus) -> None:
        """Track replans, the chosen threshold and the global planner's state."""
        if self.reject_status('/mission/status', msg, self.replans):
            return
        leader = self.latest_truth(self.robot_ids[0])
        if msg.replans > self.replans and leader is not None:
            self.replan_points.append(leader[:2].tolist())
        self.replans = max(self.replans, int(msg.replans))
        if math.isfinite(msg.risk_threshold) and msg.risk_threshold > 0:
            self.risk_threshold = float(msg.risk_threshold)
        self.mission_state = int(msg.state)
        self.mission_reason = str(msg.reason)

    def on_local_status(self, msg: MissionStatus) -> None:
        """Track the local planner's target waypoint and its forward jumps (Fig. 4 shortcut)."""
        if self.reject_status('/planning/local_status', msg, None):
            return
        target = int(msg.current_waypoint)
        if msg.state == MissionStatus.EXECUTING and target >= 0:
            if self.target_waypoint >= 0 and target - self.target_waypoint > self.max_waypoint_jump:
                self.max_waypoint_jump = target - self.target_waypoint
                leader = self.latest_truth(self.robot_ids[0])
                if self.max_waypoint_jump >= SHORTCUT_JUMP and leader is not None:
                    self.shortcut_points.append(leader[:2].tolist())
            self.target_waypoint = target
        self.current_waypoint = target
        self.local_reason = str(msg.reason)[:200]

    def on_global_path(self, msg: Path) -> None:
        """Keep the latest and every distinct global path (lap mode: answer another's path with the leg)."""
        self.global_path = np.array([[p.pose.position.x, p.pose.position.y] for p in msg.poses]).reshape(-1, 2)
        self.global_paths.append(self.global_path)
        self.target_waypoint = -1  # waypoint indices restart with a new plan
        if self.laps and self.leg_published and (
                len(self.global_path) == 0 or float(np.hypot(*(self.global_path[-1] - self.goal))) > 1e-3):
            self.publish_leg()  # not our leg (the global planner's plan to its own goal): the leg again

    def publish_leg(self) -> None:
        """Lap mode: publish the current leg (leg_start -> goal) as the global path."""
        msg = Path()
        msg.header.frame_id = 'map'
        msg.header.stamp = self.get_clock().now().to_msg()
        for x, y in leg_path(self.leg_start, self.goal):
            pose = PoseStamped()
            pose.header = msg.header
            pose.pose.position.x, pose.pose.position.y = float(x), float(y)
            pose.pose.orientation.w = 1.0
            msg.poses.append(pose)
        self.path_pub.publish(msg)
        self.leg_published = True

    def advance_lap(self, leader: np.ndarray, now: float) -> None:
        """Lap mode: publish the first leg, and the next one once the leader is near the current leg's end."""
        if not self.leg_published:
            self.publish_leg()
        if float(np.hypot(*(leader[:2] - self.goal))) > self.lap_tolerance:
            return
        self.legs_completed += 1
        self.leg_times.append(now)
        self.leg_start = self.goal.copy()
        self.leg = (self.leg + 1) % len(self.lap_goals)
        self.goal = self.lap_goals[self.leg].copy()
        print(f'[mission] t={now:6.1f} s  leg {self.legs_completed} done (laps {self.laps_completed():.2f}), '
              f'next goal ({self.goal[0]:.1f}, {self.goal[1]:.1f})', flush=True)
        self.publish_leg()

    def laps_completed(self) -> float:
        """Return the laps driven so far (legs completed / legs per lap)."""
        return self.legs_completed / len(self.lap_goals) if len(self.lap_goals) else 0.0

    def on_local_path(self, msg: Path) -> None:
        """Keep a bounded history of local paths."""
        if len(self.local_paths) < LOCAL_PATH_HISTORY:
            path = np.array([[p.pose.position.x, p.pose.position.y] for p in msg.poses]).reshape(-1, 2)
            self.local_paths.append(path)

    def on_risk_grid(self, msg: OccupancyGrid) -> None:
        """Keep the global risk map (0-100) for the trajectory figure."""
        info = msg.info
        if len(msg.data) != info.height * info.width or not math.isfinite(info.resolution):
            return  # malformed grid (figure only)
        grid = np.asarray(msg.data, dtype=float).reshape(info.height, info.width) / 100.0
        self.risk_grid = (np.where(grid < 0, 0.0, grid),
                          (info.origin.position.x, info.origin.position.y, info.resolution))

    def on_diagnostics(self, msg: DiagnosticArray) -> None:
        """Collect the leader's stage timings and message drops from other nodes' diagnostics."""
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            name = str(status.name)[:80]
            if len(self.last_diagnostics) < MAX_DIAGNOSTIC_NAMES or name in self.last_diagnostics:
                extra = ''.join(f'; {k} {str(values[k])[:20]}' for k in END_STATE_VALUES if k in values)
                self.last_diagnostics[name] = str(status.message)[:200] + extra
            try:
                if status.name.startswith('md_ekf'):
                    for key, value in values.items():
                        if key.startswith('time_') and key.endswith('_ms'):
                            self.stage_ms[key[5:-3]].append(float(value))
                    batches = {key[8:]: int(value) for key, value in values.items() if key.startswith('batches_')}
                    if batches:
                        self.md_batches = batches
                if 'cycle_ms_median' in values and 'local' in status.name:
                    self.local_cycle = {'median': float(values['cycle_ms_median']),
                                        'p99': float(values['cycle_ms_p99'])}
                    self.local_stages = {
                        key[6:-10]: {'median': float(value), 'p99': float(values[key[:-6] + 'p99'])}
                        for key, value in values.items()
                        if key.startswith('stage_') and key.endswith('_ms_median')}
                if 'messages_dropped' in values:
                    self.diag_dropped = max(self.diag_dropped, int(values['messages_dropped']))
                if status.name == 'sim' and 'lockstep_waits' in values:
                    self.sim_timing = {'lockstep': values.get('lockstep') == 'True',
                                       'lockstep_waits': int(values['lockstep_waits']),
                                       'lockstep_timeouts': int(values['lockstep_timeouts']),
                                       'achieved_real_time_factor': float(values['achieved_real_time_factor']),
                                       'control_timeouts': int(values.get('control_timeouts', 0))}
            except (ValueError, KeyError):  # a malformed status (fuzzer, session 6: a 'sim' status without
                continue                    # lockstep_timeouts ended the monitor and the mission)

    def on_tick(self) -> None:
        """Print progress and decide whether the mission is over."""
        self.score_pending()
        leader = self.latest_truth(self.robot_ids[0])
        if self.outcome is not None or leader is None:
            return
        now = self.now_s()
        if self.laps:
            self.advance_lap(leader, now)
        distance = float(np.hypot(*(leader[:2] - self.goal)))
        if now - self.last_progress >= float(self.get_parameter('progress_period').value):
            self.last_progress = now
            wall = time.monotonic() - self.wall_start
            print(f'[mission] t={now:6.1f} s (wall {wall:5.0f} s)  distance_to_goal={distance:6.2f} m  '
                  f'waypoint={self.current_waypoint}  replans={self.replans}  collisions={self.collisions}  '
                  f'states={self.states_received}' + (f'  laps={self.laps_completed():.2f}' if self.laps else ''),
                  flush=True)
        wall_timeout = float(self.get_parameter('wall_timeout').value)
        if self.collisions > 0 and self.stop_on_collision:
            self.outcome = 'collision'
        elif not self.laps and distance <= float(self.get_parameter('goal_tolerance').value):
            self.outcome = 'goal_reached'
        elif now >= self.timeout:
            self.outcome = 'duration_reached' if self.laps else 'timeout'
        elif wall_timeout > 0 and time.monotonic() - self.wall_start >= wall_timeout:
            self.outcome = 'wall_timeout'
        if self.outcome is not None:
            self.end_time = now
            print(f'[mission] t={now:6.1f} s  mission over: {self.outcome}', flush=True)

    def door_distances(self) -> dict[str, float]:
        """Return, per door of the world, the leader's closest true approach to the door's centre [m]."""
        leader = np.array(self.trajectories[self.robot_ids[0]]).reshape(-1, 2)
        out = {}
        for door in self.world.doors:
            centre = 0.5 * (np.asarray(door.segment[:2]) + np.asarray(door.segment[2:]))
            out[door.name] = float(np.min(np.linalg.norm(leader - centre, axis=1))) if len(leader) else None
        return out

    def summary(self) -> dict:
        """Return the summary.json content."""
        nees = self.samples.column('nees')
        dof = 3 * len(self.robot_ids)
        _, upper = evaluation.chi2_bounds(dof, 1)
        cycle = np.array(self.cycle_ms)
        leader_path = np.array(self.trajectories[self.robot_ids[0]]).reshape(-1, 2)
        open_doors = {d.name: True for d in self.world.doors}  # doors that open must not count as walls
        segments = self.world.static_segments(math.inf, open_doors)
        clear, closest = [], None  # closest: where a robot's disc came nearest a wall
        for r in self.robot_ids:
            track = np.array(self.trajectories[r]).reshape(-1, 2)
            gap, k = evaluation.closest_approach(track, segments, ROBOT_RADIUS)
            if k >= 0:
                clear.append(gap)
                if gap <= min(clear):
                    closest = {'robot': r, 'x_m': float(track[k, 0]), 'y_m': float(track[k, 1])}
        seen = sorted(self.scan_stamps)
        settled = [s for s in seen if s < (seen[-1] - 1.0)] if seen else []  # the last second may be in flight
        dropped = sum(1 for s in settled if s not in self.state_stamps and s >= min(self.state_stamps, default=0))
        stage = {k: {'median': float(np.median(v)), 'p99': float(np.percentile(v, 99)), 'samples': len(v)}
                 for k, v in self.stage_ms.items() if v}
        return {
            'scenario': self.scenario, 'world': self.world.name,
            'unmapped_boxes': self.unmapped_boxes, 'robots': len(self.robot_ids),
            'goal_reached': self.outcome == 'goal_reached', 'outcome': self.outcome,
            'collisions': self.collisions, 'collision_events': self.collision_events,
            'min_clearance_m': float(min(clear)) if clear else None, 'min_clearance_at': closest,
            'mission_time_s': self.end_time or self.now_s(), 'wall_time_s': time.monotonic() - self.wall_start,
            'path_length_m': evaluation.path_length(leader_path), 'replans': self.replans,
            'replan_points': self.replan_points,
            'risk_threshold': self.risk_threshold, 'filter': self.filter_name,
            'anees': float(nees.mean() / dof) if nees.size else None,
            'nees_dof': dof, 'nees_upper_bound_95': upper,
            'nees_below_upper_fraction': float(np.mean(nees <= upper)) if nees.size else None,
            'position_rmse_m': float(np.sqrt(np.mean(self.samples.column('pos_err2')))) if len(self.samples) else None,
            'heading_rmse_rad': float(np.sqrt(np.mean(self.samples.column('head_err2')))) if len(self.samples) else None,
            'max_shape_error_m': float(np.max(self.samples.column('shape'))) if len(self.samples) else None,
            'leader_cycle_ms': {'median': float(np.median(cycle)) if cycle.size else None,
                                'p99': float(np.percentile(cycle, 99)) if cycle.size else None,
                                'samples': int(cycle.size),
                                'what': 'wall time from the sim publishing the leader scan to the local planner '
                                        'publishing the local risk map of that scan stamp (DDS source timestamps: '
                                        'extraction, gather, MD-EKF, fusion, local map, plan, DDS)'},
            'leader_cycle_split_ms': {
                name: {'median': float(np.median(v)) if v else None,
                       'p99': float(np.percentile(v, 99)) if v else None, 'samples': len(v)}
                for name, v in (('scan_to_state', self.scan_to_state_ms),
                                ('scan_to_last_observation', self.scan_to_observations_ms),
                                ('last_observation_to_state', self.observations_to_state_ms),
                                ('state_to_local_map', self.state_to_map_ms))},
            'md_ekf_stage_ms': stage, 'md_ekf_batches': self.md_batches,
            'local_planner_cycle_ms': self.local_cycle,
            'local_planner_stage_ms': self.local_stages,
            # compute only (no extraction, no DDS): md_ekf's whole update plus the local planner's cycle
            'leader_compute_ms': {
                'median': (stage['total']['median'] + self.local_cycle['median'])
                if 'total' in stage and self.local_cycle['median'] is not None else None,
                'p99': (stage['total']['p99'] + self.local_cycle['p99'])
                if 'total' in stage and self.local_cycle['p99'] is not None else None,
                'what': 'md_ekf time_total_ms (1 Hz samples) + local_planner cycle_ms, median + median and '
                        'p99 + p99 (an upper bound of the p99 of the sum)'},
            'messages_dropped': int(dropped + self.diag_dropped),
            'sim_timing': self.sim_timing,
            'state_samples': len(self.samples), 'states_received': self.states_received,
            'max_waypoint_jump': self.max_waypoint_jump, 'shortcut_points': self.shortcut_points,
            'door_distance_m': self.door_distances(), 'global_plans': len(self.global_paths),
            'statuses_rejected': dict(self.statuses_rejected),
            'last_mission_state': self.mission_state, 'last_mission_reason': self.mission_reason,
            'end_state': self.end_state(),
            'laps': {'enabled': self.laps, 'goals': self.lap_goals.tolist(), 'legs_completed': self.legs_completed,
                     'laps_completed': self.laps_completed(), 'leg_end_times_s': self.leg_times,
                     'current_goal': self.goal.tolist() if self.laps else None},
        }

    def end_state(self) -> dict:
        """Return where every robot stands (truth, map frame) and what each node said last."""
        poses = {r: [round(float(v), 3) for v in pose] for r in self.robot_ids
                 if (pose := self.latest_truth(r)) is not None}
        leader = poses.get(self.robot_ids[0])
        return {'true_poses': poses,
                'leader_distance_to_goal_m': float(np.hypot(leader[0] - self.goal[0], leader[1] - self.goal[1]))
                if leader else None,
                'local_target_waypoint': self.current_waypoint, 'local_reason': self.local_reason,
                'diagnostics': dict(sorted(self.last_diagnostics.items()))}

    def write_results(self) -> dict:
        """Write summary.json (and figures) and return the summary."""
        self.out_dir.mkdir(parents=True, exist_ok=True)
        summary = self.summary()
        (self.out_dir / 'summary.json').write_text(json.dumps(summary, indent=2))
        if self.write_figures:
            from formation_sim import mission_figures
            mission_figures.write_figures(self.out_dir, self.world, self.trajectories, self.global_paths,
                                          self.local_paths, self.replan_points, self.samples,
                                          summary['nees_upper_bound_95'], summary['nees_dof'], self.risk_grid,
                                          self.shortcut_points, goal=self.goal)
        return summary


def main(args: list[str] | None = None) -> None:
    """Run the monitor until the mission ends; exit 0 only on goal reached without collision."""
    rclpy.init(args=args)
    node = None
    code = 1
    try:
        node = MissionMonitor()
        while rclpy.ok() and node.outcome is None:
            rclpy.spin_once(node, timeout_sec=0.1)
        summary = node.write_results()
        print('[mission] summary: ' + json.dumps(summary), flush=True)
        done = summary['goal_reached'] or (node.laps and summary['outcome'] == 'duration_reached')
        code = 0 if done and summary['collisions'] == 0 else 1
    except (KeyboardInterrupt, ExternalShutdownException):
        if node is not None:
            node.outcome = node.outcome or 'interrupted'
            node.write_results()
    except (ValueError, TypeError, OSError, ParameterException) as exc:
        print(f'mission_monitor: {str(exc).splitlines()[0]}', file=sys.stderr)
        code = 2
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    sys.exit(code)


if __name__ == '__main__':
    main()
