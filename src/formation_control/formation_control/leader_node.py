"""Leader node (paper Algorithm 1, LeaderNavigationStrategy + moveLeader).

Follows /planning/local_path (nav_msgs/Path, map frame) with pure pursuit
(core.leader_strategy.leader_step), slows down when the formation is
stretched (shape error of /formation/state against the admissible shapes),
yields to obstacles of its own /robot0/scan, stops at the goal, and runs the
minimum-clearance guard last. Publishes /robot0/cmd_vel at a fixed rate,
formation_msgs/MissionStatus on /mission/leader_status (REACHED at the goal;
a topic of its own, since the planners publish /mission/status) and
/diagnostics. Stale or invalid state: zero velocity, reported.
"""
from __future__ import annotations

from collections import deque

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from formation_msgs.msg import FormationState, MissionStatus
from geometry_msgs.msg import Twist
from nav_msgs.msg import Path
from std_msgs.msg import Header
from rclpy.node import Node
from sensor_msgs.msg import LaserScan

from formation_control.core import se2
from formation_control.core.give_way import path_ahead, resample
from formation_control.core.leader_strategy import LeaderParams, carrot_point, leader_step, passing_monitor
from formation_control.core.safety import (GuardState, base_speed, carry_points, disc_outline, guard_command,
                                           integrate_commands, pose_at_stamp, scan_geometry_ok, scan_to_points,
                                           passing_distance, teammate_sigma, without_teammates)
from formation_control.core.spring_damper import Formation, MovingMemory, admissible_shape_error, moving_points
from formation_control.core.state_check import StateRejected, check_formation_state
from formation_control.ros_common import (COMMAND_QOS, DIAGNOSTICS_PERIOD, DIAGNOSTICS_QOS, PLAN_QOS, SCAN_QOS,
                                          STATE_QOS, WARN_THROTTLE, ConfigError, declare,
                                          declare_controller_params, declare_formation_frame, diagnostic_array, run,
                                          checked_path, path_msg, stamp_seconds, twist)

POSE_HISTORY = 100  # own poses of recent states, to pose a scan at its stamp [1]
COMMAND_HISTORY = 40  # commands sent (4 s at 10 Hz), to carry a scan newer than the newest state [1]
SCAN_HISTORY = 20  # scans kept for moving-obstacle differencing [1]
AHEAD_PERIOD = 0.25  # the path ahead is published at most this often, the state's 4 Hz [s]
TEAMMATE_MARGIN = 0.15  # scan points within robot_radius + max(this, 2 sigma) of a follower are the follower [m]


class LeaderNode(Node):
    """Leader controller: path following with the formation's stretch slow-down and the guard."""

    def __init__(self) -> None:
        super().__init__('leader')
        self._robot_id = str(declare(self, 'robot_id', 'robot0', 'the leader robot (first id of the state)'))
        self._spacing = float(declare(self, 'spacing', 1.5, 'formation side length [m]'))
        self._rate = float(declare(self, 'rate', 10.0, 'control rate [Hz]'))
        self._stale_timeout = float(declare(self, 'stale_timeout', 1.0,
                                            'formation state older than this stops the leader [s]'))
        self._scan_timeout = float(declare(self, 'scan_timeout', 1.0, 'scan older than this stops the leader [s]'))
        self._moving_lag = float(declare(self, 'moving_lag', 0.4, 'scan differencing baseline [s]'))
        self._laser_x = float(declare(self, 'laser_x', 0.0, 'laser position ahead of base_link [m]'))
        defaults = LeaderParams()
        leader_values = {
            'lookahead': declare(self, 'lookahead', defaults.lookahead, 'pure-pursuit carrot distance [m]'),
            'v_nominal': declare(self, 'v_nominal', defaults.v_nominal, 'cruise speed [m/s]'),
            'goal_tolerance': declare(self, 'goal_tolerance', defaults.goal_tolerance,
                                      'goal reached within this distance [m]'),
            'slowdown_radius': declare(self, 'slowdown_radius', defaults.slowdown_radius,
                                       'speed ramps down within this distance of the goal [m]'),
            'stretch_start': declare(self, 'stretch_start', defaults.stretch_start,
                                     'shape error where slowing starts [m]'),
            'stretch_stop': declare(self, 'stretch_stop', defaults.stretch_stop,
                                    'shape error where the speed reaches stretch_min_factor [m]'),
            'stretch_min_factor': declare(self, 'stretch_min_factor', defaults.stretch_min_factor,
                                          'speed factor at stretch_stop [1]'),
            'stretch_halt': declare(self, 'stretch_halt', defaults.stretch_halt,
                                    'shape error beyond which the leader waits [m]'),
            'turn_in_place': declare(self, 'turn_in_place', defaults.turn_in_place,
                                     'carrot bearing beyond which the leader turns in place [rad]'),
            'b_track': declare(self, 'b_track', defaults.b_track, 'pursuit velocity damper [N s/m]'),
            'pass_gain': declare(self, 'pass_gain', defaults.pass_gain,
                                 'sideways push per metre a teammate ahead is too near the path [N/m] (0: off)'),
            'pass_margin': declare(self, 'pass_margin', defaults.pass_margin,
                                   'lateral room kept beyond what the guard needs to pass a teammate [m]'),
            'pass_window': declare(self, 'pass_window', defaults.pass_window,
                                   'teammates up to this far ahead along the path are passed [m]'),
            'pass_wait': declare(self, 'pass_wait', defaults.pass_wait,
                                 'the leader standing this long sidesteps teammates ahead [s]'),
            'pass_hold': declare(self, 'pass_hold', defaults.pass_hold, '... for this long [s]'),
        }
        path_topic = str(declare(self, 'path_topic', '/planning/local_path', 'path to follow (map frame)'))
        goal_topic = str(declare(self, 'goal_topic', '/planning/global_path',
                                 'global plan whose last point is the mission goal (empty: the local path end)'))
        state_topic = str(declare(self, 'state_topic', '/formation/state', 'formation state topic'))
        scan_topic = str(declare(self, 'scan_topic', '', 'scan topic; empty: /<robot_id>/scan'))
        cmd_topic = str(declare(self, 'cmd_vel_topic', '', 'command topic; empty: /<robot_id>/cmd_vel'))
        status_topic = str(declare(self, 'status_topic', '/mission/leader_status', 'MissionStatus topic'))
        for name in ('spacing', 'rate', 'stale_timeout', 'scan_timeout', 'moving_lag'):
            value = getattr(self, '_' + name)
            if not (np.isfinite(value) and value > 0.0):
                raise ConfigError(f'parameter {name} must be > 0, got {value}')
        try:
            self._leader = LeaderParams(**{k: float(v) for k, v in leader_values.items()})
            self._leader.validate()
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
        self._params, self._guard = declare_controller_params(self)
        self._trail = declare_formation_frame(self, self._spacing)
        self._frame = None  # formation frame (3,) of the last state: the followers' slots are in it
        self._memory = MovingMemory(self._params.moving_memory, self._params.moving_memory_radius)
        self._dt = 1.0 / self._rate

        self._path = None
        self._state = None
        self._state_rx = self._state_stamp = -np.inf
        self._reject_reason = 'missing'
        self._pose_hist: deque = deque(maxlen=POSE_HISTORY)  # (state stamp, own pose (3,))
        self._scans: deque = deque(maxlen=SCAN_HISTORY)
        self._scan_rx = -np.inf
        self._cmd = np.zeros(2)
        self._cmd_hist: deque = deque(maxlen=COMMAND_HISTORY)  # (node time, v, omega) of the commands sent
        self._u = np.zeros(2)
        self._reached_goal = None
        self._goal = None  # (2,) the global plan's last point [m, map]; None: the local path's end is the goal
        self._segment = 0
        self._shape_err = 0.0
        self._shape_n = 0
        self._status_text = 'no path'
        self._counters = {k: 0 for k in (
            'paths_received', 'paths_rejected', 'states_received', 'states_accepted', 'rejected_malformed',
            'rejected_nonfinite', 'rejected_covariance_not_spd', 'rejected_missing_robot_id', 'stopped_missing',
            'stopped_stale', 'stopped_rejected', 'stopped_scan', 'stopped_no_path', 'commands', 'clamped',
            'guard_slow', 'guard_stop', 'goals_reached', 'scans_rejected', 'pass_ticks')}
        self._passing = passing_monitor(self._leader)  # when the leader sidesteps teammates (pass_force)

        self._cmd_pub = self.create_publisher(Twist, cmd_topic or f'/{self._robot_id}/cmd_vel', COMMAND_QOS)
        self._status_pub = self.create_publisher(MissionStatus, status_topic, STATE_QOS)
        ahead_topic = str(declare(self, 'path_ahead_topic', '/formation/path_ahead',
                                  "the first path_ahead_length of the local path from the leader, for the followers' "
                                  'give-way (nav_msgs/Path, map frame); empty: not published'))
        self._ahead_length = float(declare(self, 'path_ahead_length', 3.0, 'length of the published path ahead [m]'))
        self._ahead_step = float(declare(self, 'path_ahead_step', 0.25, 'point spacing of the path ahead [m]'))
        for name in ('ahead_length', 'ahead_step'):
            if not (np.isfinite(getattr(self, '_' + name)) and getattr(self, '_' + name) > 0.0):
                raise ConfigError(f'parameter path_{name} must be > 0, got {getattr(self, "_" + name)}')
        self._ahead_pub = self.create_publisher(Path, ahead_topic, STATE_QOS) if ahead_topic else None
        self._ahead_sent = -np.inf
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS)
        self.create_subscription(Path, path_topic, self._on_path, STATE_QOS)
        if goal_topic:
            self.create_subscription(Path, goal_topic, self._on_global_path, PLAN_QOS)
        self.create_subscription(FormationState, state_topic, self._on_state, STATE_QOS)
        self.create_subscription(LaserScan, scan_topic or f'/{self._robot_id}/scan', self._on_scan, SCAN_QOS)
        self.create_timer(self._dt, self._on_control_tick)
        self.create_timer(DIAGNOSTICS_PERIOD, self._on_diagnostics_tick)

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_path(self, msg: Path) -> None:
        """Keep the local path (map frame, finite points); an empty path stops the leader."""
        xy = checked_path(self, msg, self._counters)
        if xy is None:
            return
        self._path = xy if xy.shape[0] else None
        if self._path is not None and self._reached_goal is not None and \
                np.hypot(*(self._path[-1] - self._reached_goal)) > self._leader.goal_tolerance:
            self._reached_goal = None  # a new goal

    def _on_global_path(self, msg: Path) -> None:
        """Keep the mission goal: the last point of the global plan (map frame)."""
        if msg.header.frame_id not in ('map', '') or not msg.poses:
            return
        goal = np.array([msg.poses[-1].pose.position.x, msg.poses[-1].pose.position.y], dtype=float)
        if np.all(np.isfinite(goal)):
            self._goal = goal

    def _on_state(self, msg: FormationState) -> None:
        """Validate and keep the formation state."""
        self._counters['states_received'] += 1
        try:
            checked = check_formation_state(list(msg.robot_ids), np.asarray(msg.state),
                                            np.asarray(msg.covariance), self._robot_id)
            if checked.robot_ids[0] != self._robot_id:
                raise StateRejected('malformed', f'{self._robot_id} is not the first id of the state')
        except StateRejected as exc:
            self._counters[f'rejected_{exc.reason}'] += 1
            self._reject_reason = exc.reason
            self._state = None
            self.get_logger().warn(f'formation state rejected ({exc}); stopping',
                                   throttle_duration_sec=WARN_THROTTLE)
            return
        # The leader pose: absolute_poses[0] when present (same as state[0:3] by construction).
        if len(msg.absolute_poses) == len(checked.robot_ids):
            p0 = msg.absolute_poses[0]
            if np.all(np.isfinite([p0.x, p0.y, p0.theta])):
                checked.poses[0] = [p0.x, p0.y, p0.theta]
        if self._state is None or self._state.robot_ids != checked.robot_ids:
            self._trail.reset(checked.poses[0])
        self._frame = self._trail.update(checked.poses[0])
        self._state = checked
        self._state_stamp = stamp_seconds(msg.header.stamp)
        self._state_rx = self._now()
        self._counters['states_accepted'] += 1
        own = checked.poses[0]
        if self._pose_hist and self._pose_hist[-1][0] > self._state_stamp:
            self._pose_hist.clear()  # the clock went back (sim restart): start again
        if not self._pose_hist or self._pose_hist[-1][0] < self._state_stamp:
            self._pose_hist.append((self._state_stamp, own.copy()))

    def _on_scan(self, msg: LaserScan) -> None:
        """Keep the scan as points in base_link with the leader pose at the time."""
        if not scan_geometry_ok(msg.angle_min, msg.angle_increment, msg.range_min, msg.range_max):
            self._counters['scans_rejected'] += 1
            self.get_logger().warn('scan rejected (non-finite or implausible angles/ranges)',
                                   throttle_duration_sec=WARN_THROTTLE)
            return
        pts = scan_to_points(np.asarray(msg.ranges), msg.angle_min, msg.angle_increment,
                             msg.range_min, msg.range_max)
        pts[:, 0] += self._laser_x
        own = self._state.poses[0].copy() if self._state is not None else None
        self._scans.append((stamp_seconds(msg.header.stamp), own, pts))
        self._scan_rx = self._now()

    def _stop(self, reason: str, detail: str) -> None:
        self._counters[f'stopped_{reason}'] += 1
        self._status_text = f'stopped: {detail}'
        self._cmd[:] = 0.0
        self._cmd_hist.append((self._now(), 0.0, 0.0))
        self._u[:] = 0.0
        self._passing.reset()  # stopped on purpose: not standing in front of a teammate
        self._cmd_pub.publish(twist(0.0, 0.0))
        if reason != 'no_path':
            self.get_logger().warn(f'leader stopped: {detail}', throttle_duration_sec=WARN_THROTTLE)

    def _on_control_tick(self) -> None:
        """Publish the leader command and the mission status."""
        now = self._now()
        if self._state is None:
            if self._reject_reason == 'missing':
                self._stop('missing', 'no formation state yet')
            else:
                self._stop('rejected', f'last formation state rejected ({self._reject_reason})')
            return self._publish_status(MissionStatus.IDLE)
        age = max(now - self._state_rx, now - self._state_stamp)
        if age > self._stale_timeout:
            self._stop('stale', f'formation state is {age:.2f} s old (> {self._stale_timeout} s)')
            return self._publish_status(MissionStatus.EXECUTING if self._path is not None else MissionStatus.IDLE)
        if self._path is None:
            self._stop('no_path', 'no path')
            return self._publish_status(MissionStatus.IDLE)
        if self._reached_goal is not None:
            self._stop('no_path', 'goal reached')
            return self._publish_status(MissionStatus.REACHED)
        if not self._scans or now - self._scan_rx > self._scan_timeout:
            self._stop('scan', 'no recent scan for the safety guard')
            return self._publish_status(MissionStatus.EXECUTING)
        state = self._state
        n = len(state.robot_ids)
        if n != self._shape_n:
            self._shape = Formation.regular(n, self._spacing)
            self._shape_n = n
        # Shape error in the followers' frame (formation_frame), not the leader's: turning in place
        # towards a door behind it does not stretch the formation (nor stop the leader for it).
        self._shape_err = admissible_shape_error(se2.relative(self._frame, state.poses)[:, :2], self._shape,
                                                 self._trail.track_column(self._spacing, n))
        stamp, pose_then, points = self._scans[-1]
        pose_then = self._pose_at(stamp, pose_then)
        # The scan is up to a SICK period old: carry it into the current pose (guard and forces use it now).
        points = carry_points(points, pose_then, state.poses[0])
        # The guard sees everything: the whole scan plus the followers' discs from the state, from where the
        # leader is now (the state is up to a SICK period old: integrate_commands).
        own_now = integrate_commands(state.poses[0], self._cmd_hist, self._state_stamp, now)
        mates = se2.relative(own_now, state.poses[1:])[:, :2]
        mate_radius = self._params.robot_radius + teammate_sigma(state.covariance, state.relative, 0)
        guard_points = np.concatenate([carry_points(points, state.poses[0], own_now), disc_outline(mates, mate_radius)])
        points = without_teammates(points, state.poses[0], state.poses[1:],
                                   np.maximum(mate_radius, self._params.robot_radius + TEAMMATE_MARGIN))
        moving = self._moving_mask(points, stamp, state.poses[0])
        pts3 = np.zeros((points.shape[0], 3))
        pts3[:, :2] = points
        moving = self._memory.update(now, se2.compose(state.poses[0], pts3)[:, :2], moving,
                                     np.hypot(points[:, 0], points[:, 1]))
        # Pursuit from where the leader is now, not from the state's stamp (0.25-0.75 s old: the followers'
        # reason, safety.carry_state); the same points, seen from there.
        points = carry_points(points, state.poses[0], own_now)
        # Standing for pass_wait: sidestep teammates ahead until the guard's band clears them (pass_force).
        passing = self._passing.update(now, float(self._cmd[0]))  # the last command sent (guard included)
        self._counters['pass_ticks'] += int(passing)
        mate_need = passing_distance(self._guard, mate_radius)
        v, w, reached, clamped, self._u = leader_step(self._path, own_now, self._shape_err, points,
                                                      self._cmd, self._u, self._dt, self._leader, self._params,
                                                      moving, state.poses[1:, :2] if passing else None, mate_need)
        v, w, guard_state, _ = guard_command(v, w, guard_points, self._guard,
                                             base_speed(self._cmd_hist, now, self._guard.decel))
        v_safe = float(np.clip(v, -self._params.v_reverse_max, self._params.v_max))
        w_safe = float(np.clip(w, -self._params.omega_max, self._params.omega_max))
        clamped = clamped or v_safe != v or w_safe != w
        v, w = (v_safe, w_safe) if np.isfinite(v_safe + w_safe) else (0.0, 0.0)
        self._counters['clamped'] += int(clamped)
        self._counters['guard_slow'] += int(guard_state == GuardState.SLOW)
        self._counters['guard_stop'] += int(guard_state == GuardState.STOP)
        self._counters['commands'] += 1
        _, self._segment = carrot_point(self._path, own_now, self._leader.lookahead)
        at_path_end = reached
        # The local path ends at a waypoint of the global plan; only the plan's last one is the goal. Short
        # of it the leader waits at the local path's end for the next local path (never latches there).
        reached = reached and (self._goal is None
                               or np.hypot(*(self._path[-1] - self._goal)) <= self._leader.goal_tolerance)
        if reached:
            self._reached_goal = self._path[-1].copy()
            self._counters['goals_reached'] += 1
        self._cmd[:] = v, w
        self._cmd_hist.append((self._now(), v, w))
        self._status_text = ('goal reached' if reached else 'at the local path end, waiting for a path' if at_path_end
                             else f'following path (guard {guard_state.name})')
        self._cmd_pub.publish(twist(v, w))
        self._publish_status(MissionStatus.REACHED if reached else MissionStatus.EXECUTING)
        if self._ahead_pub is not None and not now - self._ahead_sent < AHEAD_PERIOD:
            self._ahead_sent = now
            ahead = resample(path_ahead(self._path, own_now[:2], self._ahead_length), self._ahead_step)
            self._ahead_pub.publish(path_msg(ahead, Header(frame_id='map', stamp=self.get_clock().now().to_msg())))

    def _publish_status(self, state: int) -> None:
        msg = MissionStatus()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = 'map'
        msg.state = int(state)
        msg.reason = self._status_text
        msg.waypoint_count = 0 if self._path is None else int(self._path.shape[0])
        msg.current_waypoint = int(self._segment)
        if self._path is not None and self._state is not None:
            msg.distance_to_goal = float(np.hypot(*(self._path[-1] - self._state.poses[0, :2])))
        self._status_pub.publish(msg)

    def _pose_at(self, stamp: float, fallback: np.ndarray | None) -> np.ndarray | None:
        """Return this robot's pose at a scan's stamp (core.safety.pose_at_stamp)."""
        return pose_at_stamp(self._pose_hist, stamp, fallback, self._cmd_hist)

    def _moving_mask(self, points: np.ndarray, stamp: float, pose_now: np.ndarray) -> np.ndarray | None:
        for old_stamp, old_pose, old_points in reversed(self._scans):
            old_pose = self._pose_at(old_stamp, old_pose)
            if stamp - old_stamp >= self._moving_lag and old_pose is not None:
                return moving_points(points, old_points, se2.relative(old_pose, pose_now),
                                     stamp - old_stamp, self._params)
        return None

    def _on_diagnostics_tick(self) -> None:
        """Publish counters, shape error and the leader's state."""
        level = DiagnosticStatus.OK if not self._status_text.startswith('stopped') or \
            self._status_text.endswith(('no path', 'goal reached')) else DiagnosticStatus.WARN
        values = dict(self._counters)
        values.update({'shape_error': f'{self._shape_err:.3f}', 'v': f'{self._cmd[0]:.3f}',
                       'omega': f'{self._cmd[1]:.3f}'})
        self._diag_pub.publish(diagnostic_array(self, 'formation_control/leader', level, self._status_text,
                                                values))


def main(args: list[str] | None = None) -> None:
    """Run the leader until shutdown."""
    run('leader', LeaderNode, args)


if __name__ == '__main__':
    main()
