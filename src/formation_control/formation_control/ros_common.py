"""ROS-side helpers shared by the leader and follower nodes: QoS, parameters, diagnostics, main()."""
from __future__ import annotations

import math
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import Path
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

from formation_control.core.formation_frame import COLUMN_FOLLOWERS, TRACK_MARGIN, TrailFrame
from formation_control.core.safety import GuardParams
from formation_control.core.se2 import MAX_COORD
from formation_control.node_runtime import ConfigError, run_node as run  # noqa: F401 - re-exported
from formation_control.core.spring_damper import SpringDamperParams

# Formation state, paths, commands: reliable, a short queue (the newest matters, none may be corrupted).
STATE_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=10)
COMMAND_QOS = STATE_QOS
# A follower's view of the 4 Hz state and path-ahead streams: best effort, keep last 5. Over a lossy link
# (tests/test_two_hosts.py, 10 % loss) a reliable reader delivers in order, so one lost sample held every
# later one back until the writer's next heartbeat repaired it: states reached the followers' host in
# bursts, up to 2.5-3.5 s apart (p99 of the gaps 2.1-2.5 s, session 22), the followers stopped on their
# 1 s stale timeout again and again, in the door too. A repaired old state is stale anyway; best effort
# hands over the next one 0.25 s later (a reliable writer serves a best-effort reader).
STREAM_QOS = QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST, depth=5)
# The latched global plan (formation_planning MAP_QOS): a leader started late still gets it.
PLAN_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                      history=HistoryPolicy.KEEP_LAST, depth=1)
DIAGNOSTICS_QOS = STATE_QOS
# Lasers: best effort, keep last 5 (REP 2003 sensor data).
SCAN_QOS = qos_profile_sensor_data
DIAGNOSTICS_PERIOD = 1.0  # [s]
WARN_THROTTLE = 2.0  # [s]


def declare(node: Node, name: str, default: Any, description: str) -> Any:
    """Declare a parameter with a description and return its value."""
    return node.declare_parameter(name, default, ParameterDescriptor(description=description)).value


# Controller parameters shared by both nodes: name -> (default, description). Defaults from the core.
_SD = SpringDamperParams()
_GUARD = GuardParams()
SPRING_DAMPER_PARAMS: dict[str, tuple[float, str]] = {
    'k_link': (_SD.k_link, 'linear link stiffness [N/m]'),
    'b_link': (_SD.b_link, 'linear link damping [N s/m]'),
    'k_torsion': (_SD.k_torsion, 'torsional link stiffness [N m/rad]'),
    'b_torsion': (_SD.b_torsion, 'torsional link damping [N m s/rad]'),
    'k_slot': (_SD.k_slot, 'attraction to the formation slot [N/m]'),
    'b_slot': (_SD.b_slot, 'damping relative to the slot velocity [N s/m]'),
    'f_slot_max': (_SD.f_slot_max, 'cap of the slot + link spring force [N]'),
    'k_repulsion': (_SD.k_repulsion, 'obstacle repulsion gain [N m]'),
    'influence_radius': (_SD.influence_radius, 'obstacle clearance beyond which no repulsion [m]'),
    'f_repulsion_max': (_SD.f_repulsion_max, 'cap of the obstacle repulsion [N]'),
    'k_moving': (_SD.k_moving, 'moving-obstacle (person) repulsion gain [N m]'),
    'moving_influence': (_SD.moving_influence, 'clearance of a moving obstacle beyond which no repulsion [m]'),
    'moving_memory': (_SD.moving_memory, 'a point seen moving keeps its place flagged this long [s]'),
    'moving_memory_radius': (_SD.moving_memory_radius, 'radius of a remembered moving point [m]'),
    'robot_radius': (_SD.robot_radius, 'robot footprint radius [m]'),
    'k_robot_repulsion': (_SD.k_robot_repulsion, 'teammate repulsion gain [N m]'),
    'robot_influence': (_SD.robot_influence,
                        'teammate disc gap beyond which no repulsion [m] (centres 2 robot_radius + this)'),
    'v_max': (_SD.v_max, 'forward speed limit [m/s] (Pioneer 3-AT 0.7, FACTS.md)'),
    # 0, not the core's 0.3: the nodes' SICK sees the front 180 deg only, reversing would be blind.
    'v_reverse_max': (0.0, 'reverse speed limit [m/s]; 0: never reverse (the SICK does not see behind)'),
    'omega_max': (_SD.omega_max, 'yaw-rate limit [rad/s] (Pioneer 3-AT 140 deg/s)'),
    'a_max': (_SD.a_max, 'linear acceleration limit [m/s^2]'),
    'alpha_max': (_SD.alpha_max, 'angular acceleration limit [rad/s^2]'),
    'k_heading': (_SD.k_heading, 'heading gain towards the virtual velocity [1/s]'),
}
GUARD_PARAMS: dict[str, tuple[float, str]] = {
    'd_slow': (_GUARD.d_slow, 'guard: clearance ahead below which the speed is scaled down [m]'),
    'd_stop': (_GUARD.d_stop, 'guard: clearance ahead below which translation stops [m]'),
    'brake_decel': (_GUARD.decel, 'guard: braking deceleration of the base [m/s^2] (speed capped to stop in time)'),
    'brake_latency': (_GUARD.latency, 'guard: delay from command to braking [s]'),
}


def declare_controller_params(node: Node) -> tuple[SpringDamperParams, GuardParams]:
    """Declare the spring-damper and guard parameters and return them validated (ConfigError if not)."""
    values = {name: float(declare(node, name, default, text))
              for name, (default, text) in {**SPRING_DAMPER_PARAMS, **GUARD_PARAMS}.items()}
    for name, value in values.items():
        if not math.isfinite(value) or value < 0.0:
            raise ConfigError(f'parameter {name} must be finite and >= 0, got {value}')
    for name in ('robot_radius', 'v_max', 'omega_max', 'a_max', 'alpha_max', 'influence_radius',
                 'moving_influence', 'k_heading'):
        if values[name] <= 0.0:
            raise ConfigError(f'parameter {name} must be > 0, got {values[name]}')
    guard = GuardParams(robot_radius=values['robot_radius'], d_slow=values['d_slow'], d_stop=values['d_stop'],
                        decel=values['brake_decel'], latency=values['brake_latency'])
    try:
        guard.validate()
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    sd_values = {k: v for k, v in values.items() if k in SPRING_DAMPER_PARAMS}
    return SpringDamperParams(**sd_values), guard


def twist(v: float, omega: float) -> Twist:
    """Return a Twist with forward speed v [m/s] and yaw rate omega [rad/s]."""
    msg = Twist()
    msg.linear.x = float(v)
    msg.angular.z = float(omega)
    return msg


def diagnostic_array(node: Node, name: str, level: bytes, message: str, values: dict[str, Any]) -> DiagnosticArray:
    """Return a DiagnosticArray with one status of key/values."""
    status = DiagnosticStatus(level=level, name=name, message=message, hardware_id=node.get_name())
    status.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
    out = DiagnosticArray()
    out.header.stamp = node.get_clock().now().to_msg()
    out.status = [status]
    return out


def stamp_seconds(stamp: Any) -> float:
    """Return a builtin_interfaces/Time as seconds."""
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def path_xy(msg: Any) -> np.ndarray | None:
    """Return a nav_msgs/Path's points (k,2) in the map frame; None if its frame is not map or a point is not
    finite or beyond MAX_COORD."""
    xy = np.array([[p.pose.position.x, p.pose.position.y] for p in msg.poses], dtype=float).reshape(-1, 2)
    if msg.header.frame_id not in ('map', '') or not np.all(np.abs(xy) <= MAX_COORD):  # NaN fails too
        return None
    return xy


def yaw_quaternion(yaw: float) -> tuple[float, float]:
    """Return (z, w) of a yaw rotation."""
    return math.sin(0.5 * yaw), math.cos(0.5 * yaw)


def path_msg(xy: np.ndarray, header: Any) -> Path:
    """Return a nav_msgs/Path through points (k, 2) [m], each pose facing the next point."""
    msg = Path()
    msg.header = header
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    d = np.diff(xy, axis=0)
    yaw = np.arctan2(d[:, 1], d[:, 0]) if len(d) else np.zeros(0)
    yaw = np.append(yaw, yaw[-1] if len(yaw) else 0.0)
    for (x, y), a in zip(xy, yaw):
        p = PoseStamped()
        p.header = header
        p.pose.position.x, p.pose.position.y = float(x), float(y)
        p.pose.orientation.z, p.pose.orientation.w = yaw_quaternion(float(a))
        msg.poses.append(p)
    return msg


def checked_path(node: Node, msg: Any, counters: dict) -> np.ndarray | None:
    """Return a received path's points (k,2) (path_xy), counting it; None (counted, warned, throttled) if rejected."""
    counters['paths_received'] += 1
    xy = path_xy(msg)
    if xy is None:
        counters['paths_rejected'] += 1
        node.get_logger().warn(f'path rejected (frame "{msg.header.frame_id}", or points non-finite or '
                               f'beyond {MAX_COORD:g} m)', throttle_duration_sec=WARN_THROTTLE)
    return xy


def finite_xy(points: np.ndarray) -> np.ndarray:
    """Return the finite rows of (k,2)."""
    return points[np.all(np.isfinite(points), axis=1)]


# The formation frame's parameter, shared by the leader and every follower: name -> (default, description).
FRAME_PARAMS = {'frame_chord': (1.0, 'the formation frame heading is the chord over this much leader track [m] '
                                     '(> 0.2); the same value on the leader and every follower')}


def declare_formation_frame(node: Node, spacing: float) -> TrailFrame:
    """Declare frame_chord and return the formation frame keeper (formation_frame) of leader and followers alike."""
    default, description = FRAME_PARAMS['frame_chord']
    chord = float(declare(node, 'frame_chord', default, description))
    try:
        return TrailFrame(chord, keep=COLUMN_FOLLOWERS * spacing + TRACK_MARGIN)
    except ValueError as exc:
        raise ConfigError(f'parameter frame_chord: {exc}') from None
