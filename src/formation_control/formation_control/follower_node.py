"""Follower node (paper Algorithm 2): spring-damper command from the leader's formation state + own scan.

One process per follower (parameter robot_id). Subscribes /formation/state
(the leader's improved localization) and /<robot>/scan; publishes
/<robot>/cmd_vel at a fixed rate and /diagnostics at 1 Hz. A missing,
stale (older than stale_timeout), non-finite, non-SPD or foreign state, or
a stale scan, makes it publish zero velocity and say why: it never drives
on old data.
"""
from __future__ import annotations

from collections import deque

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from formation_msgs.msg import FormationState
from geometry_msgs.msg import Twist
from nav_msgs.msg import Path
from rclpy.node import Node
from sensor_msgs.msg import LaserScan

from formation_control.core import se2
from formation_control.core.give_way import give_way_force, path_ahead
from formation_control.core.formation_frame import shifted_frame
from formation_control.core.recovery import RecoveryParams, StuckMonitor
from formation_control.core.safety import (GuardState, base_speed, carry_points, carry_state, disc_outline,
                                           guard_command, integrate_commands, pose_at_stamp, scan_geometry_ok, scan_to_points,
                                           teammate_sigma, without_teammates)
from formation_control.core.spring_damper import Formation, MovingMemory, cap_norm, follower_step, moving_points
from formation_control.core.state_check import StateRejected, check_formation_state
from formation_control.ros_common import (COMMAND_QOS, DIAGNOSTICS_PERIOD, DIAGNOSTICS_QOS, SCAN_QOS,
                                          STREAM_QOS, WARN_THROTTLE, ConfigError, declare,
                                          declare_controller_params, declare_formation_frame, diagnostic_array,
                                          checked_path, run, stamp_seconds, twist)
from formation_control.node_runtime import StartupTimeline

SIGHT_MEMORY = 2.0  # scans of the last this many seconds feed the follower's sight tests [s]
TEAMMATE_LOOKAHEAD = 0.6  # the guard also sees each teammate where its velocity takes it in this time [s]
POSE_HISTORY = 100  # own poses of recent states, to pose a scan at its stamp [1]
COMMAND_HISTORY = 40  # commands sent (4 s at 10 Hz), to carry a scan newer than the newest state [1]
SCAN_HISTORY = 20  # scans kept for moving-obstacle differencing [1]
VELOCITY_FILTER = 0.5  # weight of the newest finite-difference velocity [1]
MAX_ESTIMATED_SPEED = 1.5  # bound of a finite-difference robot speed [m/s] (2x the Pioneer limit)
# Give way to the leader's path ahead (core.give_way): (key, parameter, default, description).
GIVE_WAY_PARAMS = (
    ('clearance', 'give_way_clearance', 1.0, "a follower closer than this to the leader's path ahead is pushed off "
                                             'it [m]; 0 = off (2 x robot_radius + 0.2)'),
    ('lookahead', 'give_way_lookahead', 3.0, "length of the leader's path ahead that is kept free [m]"),
    ('gain', 'k_give_way', 1.5, 'give-way spring gain [N/m]'),
    ('force_max', 'f_give_way_max', 1.5, 'cap of the give-way force [N] (above f_slot_max: it wins over the slot)'),
    ('path_timeout', 'give_way_path_timeout', 2.0, 'a path ahead older than this (node clock) is not given way to [s]'),
)


class FollowerNode(Node):
    """Decentralised follower controller of one robot."""

    def __init__(self) -> None:
        super().__init__('follower')
        self._robot_id = str(declare(self, 'robot_id', 'robot1', 'this follower, e.g. robot1 (not the leader)'))
        if not self._robot_id:
            raise ConfigError('parameter robot_id must not be empty')
        self._spacing = float(declare(self, 'spacing', 1.5, 'formation side length [m]'))
        self._rate = float(declare(self, 'rate', 10.0, 'control rate [Hz]'))
        self._stale_timeout = float(declare(self, 'stale_timeout', 1.0,
                                            'formation state older than this stops the robot [s]'))
        self._scan_timeout = float(declare(self, 'scan_timeout', 1.0, 'scan older than this stops the robot [s]'))
        self._moving_lag = float(declare(self, 'moving_lag', 0.4,
                                         'scan differencing baseline for moving obstacles [s]'))
        self._laser_x = float(declare(self, 'laser_x', 0.0, 'laser position ahead of base_link [m]'))
        self._robot_margin = float(declare(self, 'robot_filter_margin', 0.15,
                                           'scan points this close to a teammate footprint are the teammate [m]'))
        self._give_way = {}
        for key, name, default, description in GIVE_WAY_PARAMS:
            value = float(declare(self, name, default, description))
            if not (np.isfinite(value) and value >= 0.0):
                raise ConfigError(f'parameter {name} must be finite and >= 0, got {value}')
            self._give_way[key] = value
        recovery = RecoveryParams(
            speed=float(declare(self, 'stuck_speed', RecoveryParams.speed,
                                'a commanded |v| below this counts as standing (core/recovery.py) [m/s]')),
            wait=float(declare(self, 'stuck_time', RecoveryParams.wait,
                               'standing this long is stuck: static obstacles then only centre the robot on '
                               'its way for recovery_time [s]; 0 = off')),
            hold=float(declare(self, 'recovery_time', RecoveryParams.hold, 'a recovery lasts this long [s]')))
        for name, value in (('stuck_speed', recovery.speed), ('stuck_time', recovery.wait),
                            ('recovery_time', recovery.hold)):
            if not (np.isfinite(value) and value >= 0.0):
                raise ConfigError(f'parameter {name} must be finite and >= 0, got {value}')
        self._stuck = StuckMonitor(recovery)
        path_topic = str(declare(self, 'path_topic', '/formation/path_ahead',
                                 "the leader's path ahead (nav_msgs/Path, map frame, the leader node); empty: no give-way"))
        state_topic = str(declare(self, 'state_topic', '/formation/state', 'formation state topic'))
        scan_topic = str(declare(self, 'scan_topic', '', 'scan topic; empty: /<robot_id>/scan'))
        cmd_topic = str(declare(self, 'cmd_vel_topic', '', 'command topic; empty: /<robot_id>/cmd_vel'))
        for name in ('spacing', 'rate', 'stale_timeout', 'scan_timeout', 'moving_lag'):
            value = getattr(self, '_' + name)
            if not (np.isfinite(value) and value > 0.0):
                raise ConfigError(f'parameter {name} must be > 0, got {value}')
        self._params, self._guard = declare_controller_params(self)
        self._trail = declare_formation_frame(self, self._spacing)
        self._frame = None            # formation frame (3,) of the last state (formation_frame)
        self._frame_omega = 0.0       # its turn rate [rad/s]
        self._memory = MovingMemory(self._params.moving_memory, self._params.moving_memory_radius)
        self._dt = 1.0 / self._rate

        self._state = None            # CheckedState of the last valid state
        self._state_rx = -np.inf      # node-clock time of its reception [s]
        self._state_stamp = -np.inf   # its header stamp [s]
        self._reject_reason = 'missing'
        self._velocities = None       # (m,2) finite-difference velocities [m/s]
        self._pose_hist: deque = deque(maxlen=POSE_HISTORY)  # (state stamp, own pose (3,))
        self._scans: deque = deque(maxlen=SCAN_HISTORY)  # (stamp, own pose or None, points (k,2))
        self._guard_scan = np.zeros((0, 2))  # the points of _scans[-1] with its teammate returns (the guard's)
        self._sight_cache: dict[float, np.ndarray] = {}  # scan stamp -> its sight points in the map frame
        self._scan_rx = -np.inf
        self._path = None             # the leader's path ahead (k,2), map frame (/formation/path_ahead)
        self._path_rx = -np.inf
        self._cmd = np.zeros(2)
        self._cmd_hist: deque = deque(maxlen=COMMAND_HISTORY)  # (node time, v, omega) of the commands sent
        self._u = np.zeros(2)
        self._blend = 1.0
        self._shape_n = 0
        self._counters = {k: 0 for k in (
            'states_received', 'states_accepted', 'rejected_malformed', 'rejected_nonfinite',
            'rejected_covariance_not_spd', 'rejected_missing_robot_id', 'stopped_missing', 'stopped_stale',
            'stopped_rejected', 'stopped_scan', 'commands', 'clamped', 'guard_slow', 'guard_stop',
            'scans_received', 'scans_rejected', 'stale_events', 'paths_received', 'paths_rejected',
            'give_way_ticks', 'recovery_ticks')}
        self._stop_reason = 'missing'
        self._was_stopped = True

        self._cmd_pub = self.create_publisher(Twist, cmd_topic or f'/{self._robot_id}/cmd_vel', COMMAND_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS)
        self.create_subscription(FormationState, state_topic, self._on_state, STREAM_QOS)
        self.create_subscription(LaserScan, scan_topic or f'/{self._robot_id}/scan', self._on_scan, SCAN_QOS)
        if path_topic:
            self.create_subscription(Path, path_topic, self._on_path, STREAM_QOS)
        self.create_timer(self._dt, self._on_control_tick)
        self.create_timer(DIAGNOSTICS_PERIOD, self._on_diagnostics_tick)
        self._startup = StartupTimeline(self, ('first_tick', 'first_state', 'first_scan'))

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_state(self, msg: FormationState) -> None:
        """Validate and keep a formation state; a bad one stops the robot until a good one arrives."""
        self._counters['states_received'] += 1
        self._startup.mark('first_state')
        try:
            checked = check_formation_state(list(msg.robot_ids), np.asarray(msg.state),
                                            np.asarray(msg.covariance), self._robot_id)
            if checked.robot_ids[0] == self._robot_id:
                raise StateRejected('malformed', f'{self._robot_id} is the leader in this state')
        except StateRejected as exc:
            self._counters[f'rejected_{exc.reason}'] += 1
            self._reject_reason = exc.reason
            self._state = None
            self.get_logger().warn(f'formation state rejected ({exc}); stopping',
                                   throttle_duration_sec=WARN_THROTTLE)
            return
        stamp = stamp_seconds(msg.header.stamp)
        same_formation = self._state is not None and self._state.robot_ids == checked.robot_ids
        if not same_formation:
            self._trail.reset(checked.poses[0])
        previous_frame = self._trail.frame
        # The slots are in the formation frame: the leader's position, heading along its track.
        self._frame = self._trail.update(checked.poses[0])
        if same_formation:
            dt = stamp - self._state_stamp
            if 1e-3 < dt < self._stale_timeout:
                vel = (checked.poses[:, :2] - self._state.poses[:, :2]) / dt
                # A relocalisation jump is not a velocity: bound what the dampers may see.
                vel = cap_norm(vel, MAX_ESTIMATED_SPEED)
                omega = float(se2.wrap_angle(self._frame[2] - previous_frame[2])) / dt
                prev = self._velocities if self._velocities is not None else vel
                self._velocities = VELOCITY_FILTER * vel + (1.0 - VELOCITY_FILTER) * prev
                self._frame_omega = VELOCITY_FILTER * omega + (1.0 - VELOCITY_FILTER) * self._frame_omega
        else:
            self._velocities = np.zeros((len(checked.robot_ids), 2))
            self._frame_omega = 0.0
        self._state = checked
        self._state_stamp = stamp
        self._state_rx = self._now()
        self._counters['states_accepted'] += 1
        own = checked.poses[checked.robot_ids.index(self._robot_id)]
        if self._pose_hist and self._pose_hist[-1][0] > self._state_stamp:
            self._pose_hist.clear()  # the clock went back (sim restart): start again
            self._sight_cache.clear()
        if not self._pose_hist or self._pose_hist[-1][0] < self._state_stamp:
            self._pose_hist.append((self._state_stamp, own.copy()))

    def _on_path(self, msg: Path) -> None:
        """Keep the leader's path ahead (map frame, finite points) for give-way; reject others."""
        xy = checked_path(self, msg, self._counters)
        if xy is None:
            return
        self._path = xy if xy.shape[0] else None
        self._path_rx = self._now()

    def _give_way_force(self, poses: np.ndarray, index: int, now: float) -> np.ndarray | None:
        """Return the push off the leader's path ahead (core.give_way), None when there is none."""
        g = self._give_way
        if self._path is None or g['clearance'] <= 0.0 or now - self._path_rx > g['path_timeout']:
            return None
        force = give_way_force(poses[index, :2], path_ahead(self._path, poses[0, :2], g['lookahead']),
                               g['clearance'], g['gain'], g['force_max'])
        if not np.any(force):
            return None
        self._counters['give_way_ticks'] += 1
        return force

    def _on_scan(self, msg: LaserScan) -> None:
        """Keep the scan as points in base_link, with this robot's pose at the time."""
        self._counters['scans_received'] += 1
        self._startup.mark('first_scan')
        if not scan_geometry_ok(msg.angle_min, msg.angle_increment, msg.range_min, msg.range_max):
            self._counters['scans_rejected'] += 1
            self.get_logger().warn('scan rejected (non-finite or implausible angles/ranges)',
                                   throttle_duration_sec=WARN_THROTTLE)
            return
        pts = scan_to_points(np.asarray(msg.ranges), msg.angle_min, msg.angle_increment,
                             msg.range_min, msg.range_max)
        pts[:, 0] += self._laser_x
        stamp = stamp_seconds(msg.header.stamp)
        self._guard_scan = pts
        own = None
        if self._state is not None:
            index = self._state.robot_ids.index(self._robot_id)
            own = self._state.poses[index].copy()
            # Teammates leave the scan now (their returns would be differenced as moving points later).
            pts = self._drop_teammates(pts, self._state, index)
        self._scans.append((stamp, own, pts))
        self._scan_rx = self._now()

    def _stop(self, reason: str, detail: str) -> None:
        self._counters[f'stopped_{reason}'] += 1
        if reason == 'stale' and (not self._was_stopped or self._stop_reason != 'stale'):
            self._counters['stale_events'] += 1
        self._was_stopped, self._stop_reason = True, reason
        self._stuck.reset()  # stopped on purpose: not stuck
        self._cmd[:] = 0.0
        self._cmd_hist.append((self._now(), 0.0, 0.0))
        self._u[:] = 0.0
        self._cmd_pub.publish(twist(0.0, 0.0))
        self.get_logger().warn(f'{self._robot_id} stopped: {detail}', throttle_duration_sec=WARN_THROTTLE)

    def _on_control_tick(self) -> None:
        """Publish this follower's command (zero if the state or scan cannot be trusted)."""
        self._startup.mark('first_tick')  # the first /clock step under sim time
        now = self._now()
        if self._state is None:
            if self._reject_reason == 'missing':
                self._stop('missing', 'no formation state yet')
            else:
                self._stop('rejected', f'last formation state rejected ({self._reject_reason})')
            return
        age = max(now - self._state_rx, now - self._state_stamp)
        if age > self._stale_timeout:
            self._stop('stale', f'formation state is {age:.2f} s old (> {self._stale_timeout} s)')
            return
        if not self._scans or now - self._scan_rx > self._scan_timeout:
            self._stop('scan', 'no recent scan for the safety guard')
            return
        state = self._state
        index = state.robot_ids.index(self._robot_id)
        n = len(state.robot_ids)
        if n != self._shape_n:
            self._shape = Formation.regular(n, self._spacing)
            self._shape_n = n
        stamp, pose_then, points = self._scans[-1]
        pose_then = self._pose_at(stamp, pose_then)
        # The scan is up to a SICK period old: carry it into the current pose (guard and forces use it now).
        points = self._drop_teammates(carry_points(points, pose_then, state.poses[index]), state, index)
        # Everything where the robots are now, not at the state's stamp (0.25-0.75 s old: safety.carry_state):
        # this robot by its commands since (integrate_commands), teammates and the formation frame by their
        # velocities. The guard sees the scan (teammate returns dropped) plus the teammates' full discs, each
        # also where it will be in TEAMMATE_LOOKAHEAD s (the guard of one robot alone, for a static obstacle,
        # let two followers driving at each other collide in formation_sim).
        age = now - self._state_stamp
        own_now = integrate_commands(state.poses[index], self._cmd_hist, self._state_stamp, now)
        poses_now = carry_state(state.poses, self._velocities, index, own_now, age)
        frame_now, track_now = shifted_frame(self._frame, self._trail.track(), poses_now[0, :2] - state.poses[0, :2])
        others = np.delete(poses_now, index, axis=0)
        ahead = others.copy()
        ahead[:, :2] += TEAMMATE_LOOKAHEAD * np.delete(self._velocities, index, axis=0)
        mates = se2.relative(own_now, np.concatenate([others, ahead]))[:, :2]
        mate_radius = self._params.robot_radius + np.tile(teammate_sigma(state.covariance, state.relative, index), 2)
        moving = self._moving_mask(points, stamp, state.poses[index])
        pts3 = np.zeros((points.shape[0], 3))
        pts3[:, :2] = points
        moving = self._memory.update(now, se2.compose(state.poses[index], pts3)[:, :2], moving,
                                     np.hypot(points[:, 0], points[:, 1]))
        points = carry_points(points, state.poses[index], own_now)  # the same points, seen from now
        # The guard keeps the teammates' returns: a teammate that has moved since the state's stamp is where
        # the scan shows it, not where the late state (and the velocity it had then) puts its disc. Two
        # followers turning towards each other at the start of a lossy mission touched (two-host test,
        # session 19) while each guard saw the other's disc where it had been. As the leader's guard does.
        seen_now = carry_points(self._guard_scan, state.poses[index] if pose_then is None else pose_then, own_now)
        guard_points = np.concatenate([seen_now, disc_outline(mates, mate_radius)])
        # The column a narrow passage blends towards lies along the leader's track (formation_frame).
        column = self._trail.track_column(self._spacing, n)
        sight = self._recent_points(own_now, now_stamp=stamp)
        recovering = self._stuck.update(now, float(self._cmd[0]))  # the last command sent (guard included)
        self._counters['recovery_ticks'] += int(recovering)
        v, w, clamped, self._u, self._blend = follower_step(
            index, poses_now, self._velocities, self._frame_omega, self._shape, column, points,
            self._cmd, self._u, self._blend, self._dt, self._params, moving, frame_now, track_now,
            np.concatenate([points, sight]), self._give_way_force(poses_now, index, now), recovering)
        v, w, guard_state, _ = guard_command(v, w, guard_points, self._guard,
                                             base_speed(self._cmd_hist, now, self._guard.decel))
        # Last line of defence: whatever the controller returned, never publish beyond the limits.
        v_safe = float(np.clip(v, -self._params.v_reverse_max, self._params.v_max))
        w_safe = float(np.clip(w, -self._params.omega_max, self._params.omega_max))
        clamped = clamped or v_safe != v or w_safe != w or not np.isfinite(v + w)
        v, w = (v_safe, w_safe) if np.isfinite(v_safe + w_safe) else (0.0, 0.0)
        self._counters['clamped'] += int(clamped)
        self._counters['guard_slow'] += int(guard_state == GuardState.SLOW)
        self._counters['guard_stop'] += int(guard_state == GuardState.STOP)
        self._counters['commands'] += 1
        self._cmd[:] = v, w
        self._cmd_hist.append((self._now(), v, w))
        self._was_stopped = False
        self._stop_reason = ''
        self._cmd_pub.publish(twist(v, w))

    def _recent_points(self, pose_now: np.ndarray, now_stamp: float) -> np.ndarray:
        """Return the points of the scans of the last SIGHT_MEMORY s (but the newest) in the current frame.

        The SICK sees the front half only: a follower that has turned away from a wall must still know
        the wall lies between it and a slot (the sight tests of follower_step)."""
        in_map = [np.zeros((0, 2))]
        history = self._pose_hist
        for stamp, pose_then, pts in list(self._scans)[:-1]:
            if now_stamp - stamp > SIGHT_MEMORY:
                continue
            cached = self._sight_cache.get(stamp)
            if cached is None:
                pose_then = self._pose_at(stamp, pose_then)
                if pose_then is None:
                    continue
                cached = carry_points(pts[::2], pose_then, np.zeros(3))  # pose_then ⊕ points: the map frame
                # A pose between two states is final (states only come newer): keep its map points, so
                # each scan is posed once, not at every tick (a fifth of a follower's busy time, py-spy).
                if history and history[0][0] <= stamp <= history[-1][0]:
                    self._sight_cache[stamp] = cached
            in_map.append(cached)
        live = {stamp for stamp, _, _ in self._scans}
        for stamp in [k for k in self._sight_cache if k not in live]:
            del self._sight_cache[stamp]
        return carry_points(np.concatenate(in_map), np.zeros(3), pose_now)  # map -> current frame

    def _drop_teammates(self, points: np.ndarray, state, index: int) -> np.ndarray:
        """Drop scan points on teammates (radius + max(margin, 2 sigma)): they repel through the state, not twice."""
        sigma = teammate_sigma(state.covariance, state.relative, index)
        radius = self._params.robot_radius + np.maximum(sigma, self._robot_margin)
        return without_teammates(points, state.poses[index], np.delete(state.poses, index, axis=0), radius)

    def _pose_at(self, stamp: float, fallback: np.ndarray | None) -> np.ndarray | None:
        """Return this robot's pose at a scan's stamp (core.safety.pose_at_stamp)."""
        return pose_at_stamp(self._pose_hist, stamp, fallback, self._cmd_hist)

    def _moving_mask(self, points: np.ndarray, stamp: float, pose_now: np.ndarray) -> np.ndarray | None:
        """Flag points that moved since the scan about moving_lag earlier (None if no such scan)."""
        for old_stamp, old_pose, old_points in reversed(self._scans):
            old_pose = self._pose_at(old_stamp, old_pose)
            if stamp - old_stamp >= self._moving_lag and old_pose is not None:
                increment = se2.relative(old_pose, pose_now)
                return moving_points(points, old_points, increment, stamp - old_stamp, self._params)
        return None

    def _on_diagnostics_tick(self) -> None:
        """Publish the counters and whether the robot is driving or stopped (and why)."""
        if self._was_stopped:
            level, text = DiagnosticStatus.WARN, f'stopped: {self._stop_reason}'
        else:
            level, text = DiagnosticStatus.OK, 'driving'
        values = dict(self._counters)
        values.update({'robot_id': self._robot_id, 'stop_reason': self._stop_reason,
                       'recoveries': self._stuck.recoveries,
                       'shape_blend': f'{self._blend:.2f}', 'v': f'{self._cmd[0]:.3f}',
                       'omega': f'{self._cmd[1]:.3f}'})
        self._diag_pub.publish(diagnostic_array(self, f'formation_control/follower/{self._robot_id}',
                                                level, text, values))


def main(args: list[str] | None = None) -> None:
    """Run one follower until shutdown."""
    run('follower', FollowerNode, args)


if __name__ == '__main__':
    main()
