"""sim: the simulated robots, lasers and world behind ROS topics (formation_sim.core.simulator).

Time: the world advances in fixed steps of ``step`` [s] sim time, driven by a wall-clock
(steady) timer of period step / real_time_factor. Each tick steps the world until sim time
reaches real_time_factor x elapsed wall time (at most MAX_CATCHUP_STEPS per tick); after
every step it publishes /clock, odometry/ground truth and the scans due, all stamped with
the new sim time. The sim never runs ahead of real time x real_time_factor: when the
machine cannot keep up, the lag beyond MAX_CATCHUP_STEPS is dropped and sim time slows
down (achieved factor and lag resets 'late_ticks' in /diagnostics).
With ``lockstep`` true the sim also waits, after every SICK scan cycle, for a barrier (or
``lockstep_timeout`` wall seconds, counted), so a scan -> estimate -> plan pipeline that is
slower than the chosen factor holds the simulation instead of falling behind it. The barrier
is ``lockstep_barrier``: empty = every robot has sent a cmd_vel since that scan (controllers
that answer each scan); a topic name = a formation_msgs/MissionStatus on that topic stamped at or after
the scan (the mission uses /planning/local_status, the end of the leader's per-scan pipeline: its
nodes process on message arrival, so they run while /clock stands still; the controllers'
sim-time timers then act on the fresh plan once time moves on).
With ``lockstep_control_period`` > 0 (the controllers' period; the mission: 0.1 s) the sim also
holds at every multiple of that period until each robot has sent a cmd_vel since the previous
one, so a controller starved of CPU cannot leave its robot driving on a stale command while sim
time runs on (the controllers publish one command per tick of their sim-time timer, and each
period of sim time holds exactly one tick). A robot whose controller missed a wait (timeout:
dead or restarting) is not waited for again until it sends a command.
"""
from __future__ import annotations

import array
import math
import time

import numpy as np
from rclpy.time import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from formation_control.node_runtime import ConfigError, run_node
from formation_msgs.msg import MissionStatus
from formation_msgs.srv import SetDoor
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import LaserScan
from std_msgs.msg import UInt32

from formation_sim.core.raycast import LaserModel, laser_from_config
from formation_sim.core.robot import OdometryNoise, RobotLimits
from formation_sim.core.simulator import Simulator
from formation_sim.core.world import WorldError, load_world
from formation_sim.paths import resolve_world_path

SCAN_QOS = qos_profile_sensor_data
STATE_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
# Commands: best effort, keep last 5, as a base takes them: the newest counts. Over a lossy link a reliable
# reader holds every command behind a lost one until its repair (seconds; the follower's state did so in
# tests/test_two_hosts.py), and the base would stop on its cmd_timeout meanwhile, then replay stale ones.
COMMAND_QOS = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)
CLOCK_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)  # matches rclpy's best-effort clock sub
COUNT_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
DIAGNOSTICS_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
BARRIER_QOS = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)  # any publisher; a loss = one timeout
DIAGNOSTICS_PERIOD = 1.0   # wall [s]
UNUSED_VARIANCE = 1.0e6    # z, roll, pitch of a planar robot in 6x6 covariances [m^2, rad^2]
MAX_CATCHUP_STEPS = 4      # most steps one timer tick may take to catch up with the wall clock [-]

LASER_DEFAULTS = {
    # SICK LMS-200 (SICK LMS200/211/221/291 technical description): 180 deg at 0.5 deg -> 361
    # beams, 8.19 m range at mm resolution (8.0 m used), ~5 mm 1-sigma statistical and +-15 mm
    # systematic error; 4 Hz = the 250 ms refresh used in the paper (Lazaro et al., sec. 4.3).
    'sick': {'fov_deg': 180.0, 'beams': 361, 'range_min': 0.0, 'range_max': 8.0, 'sigma': 0.005,
             'sigma_rel': 0.0, 'rel_from': 1.0e9, 'bias_max': 0.015, 'rate': 4.0, 'scan_time': 0.0133},
    # Hokuyo URG-04LX (Hokuyo URG-04LX specification): 240 deg, 0.3515625 deg steps 44..725 ->
    # 683 beams, 20 mm .. 5.6 m, accuracy +-10 mm below 1 m and 1 % of range beyond (used
    # as 1-sigma), 100 ms per scan (published at 4 Hz to follow the paper's 250 ms cycle).
    'hokuyo': {'fov_deg': 0.3515625 * 682, 'beams': 683, 'range_min': 0.02, 'range_max': 5.6, 'sigma': 0.01,
               'sigma_rel': 0.01, 'rel_from': 1.0, 'bias_max': 0.0, 'rate': 4.0, 'scan_time': 0.1},
}


class StartupError(ConfigError):
    """A bad parameter or world file: the node prints one line and exits non-zero."""


class SimNode(Node):
    """Step the simulator on a wall timer and translate its state to and from ROS messages."""

    def __init__(self) -> None:
        super().__init__('sim')
        p = self._declare
        world_name = p('world', 'office_door', 'world name (worlds/<name>.yaml) or path to a world YAML file')
        count = p('robots', 3, 'number of robots robot0 (leader) .. robotN-1, 1..5')
        spacing = p('spacing', 0.0, 'spawn spacing [m]; 0 = the world file spawn.spacing')
        unmapped_boxes = p('unmapped_boxes', True, "false: leave out the world's boxes that are not in the prior "
                           "map (soak laps: loop_250m's box closes the lap route)")
        self._rtf = p('real_time_factor', 1.0, 'sim seconds per wall second (> 0)')
        self._step = p('step', 0.05, 'simulation step [s] (sim time)')
        seed = p('seed', 0, 'seed of all simulated noise')
        self._lockstep = p('lockstep', False, 'wait after each scan cycle for every robot to send cmd_vel')
        self._lockstep_timeout = p('lockstep_timeout', 1.0, 'longest lockstep wait [wall s]')
        barrier = p('lockstep_barrier', '', "lockstep waits for: '' every robot's cmd_vel, or a "
                    'formation_msgs/MissionStatus topic stamped at or after the scan')
        self._control_period = p('lockstep_control_period', 0.0, 'with lockstep, also hold at every multiple of '
                                 "this [s, sim] until each robot's controller has sent a cmd_vel; 0 = off")
        self._odom_period = p('odom_period', 0.05, 'period of odom and ground_truth [s] (sim time)')
        self._hokuyo_on_leader = p('hokuyo_on_leader', False, 'also give robot0 a Hokuyo (paper: followers only)')
        systematic = p('systematic_laser_error', True, 'add a per-scan range offset uniform in +-bias_max')
        limits = RobotLimits(
            max_linear=p('max_linear', 0.7, 'Pioneer 3-AT top speed [m/s]'),
            max_angular=math.radians(p('max_angular_deg', 140.0, 'Pioneer 3-AT top turn rate [deg/s]')),
            max_linear_accel=p('max_linear_accel', 0.5, 'linear acceleration limit [m/s^2]'),
            max_angular_accel=math.radians(p('max_angular_accel_deg', 100.0, 'angular acceleration limit [deg/s^2]')),
            radius=p('robot_radius', 0.4, 'collision disc radius [m]'),
            scan_radius=p('robot_scan_radius', 0.28, 'disc radius other robots see in their scans [m]'),
            cmd_timeout=p('cmd_timeout', 0.5, 'stop without a fresh cmd_vel for this long [s]'))
        noise = OdometryNoise(
            k_dd=p('odom_k_dd', 4.0e-4, 'odometry distance variance per metre [m^2/m]'),
            k_thd=p('odom_k_thd', 7.6e-5, 'odometry heading variance per metre [rad^2/m]'),
            k_thth=p('odom_k_thth', 1.2e-3, 'odometry heading variance per radian turned [rad^2/rad]'),
            scale_d=p('odom_scale_d', 0.0, 'bound of the per-robot systematic distance scale error [-]'),
            scale_th=p('odom_scale_th', 0.0, 'bound of the per-robot systematic rotation scale error [-]'))
        lasers = {name: {key: p(f'{name}.{key}', value, f'{name} laser {key}') for key, value in cfg.items()}
                  for name, cfg in LASER_DEFAULTS.items()}
        self._check(1 <= count <= 5, f'parameter robots must be 1..5, got {count}')
        for name, value in (('real_time_factor', self._rtf), ('step', self._step),
                            ('lockstep_timeout', self._lockstep_timeout), ('odom_period', self._odom_period)):
            self._check(math.isfinite(value) and value > 0.0, f'parameter {name} must be > 0, got {value}')
        self._check(math.isfinite(self._control_period) and self._control_period >= 0.0,
                    f'parameter lockstep_control_period must be >= 0, got {self._control_period}')
        self._check(self._control_period == 0.0 or self._control_period >= self._step,
                    f'parameter lockstep_control_period ({self._control_period}) must be 0 or >= step ({self._step})')
        self._check(spacing >= 0.0 and math.isfinite(spacing), f'parameter spacing must be >= 0, got {spacing}')
        for name, value in vars(limits).items():
            self._check(math.isfinite(value) and value > 0.0, f'robot limit {name} must be > 0, got {value}')
        for name, value in vars(noise).items():
            self._check(math.isfinite(value) and value >= 0.0, f'odometry noise {name} must be >= 0, got {value}')
        try:
            models: dict[str, LaserModel] = {name: laser_from_config(name, cfg) for name, cfg in lasers.items()}
            world = load_world(resolve_world_path(world_name))
            world = world if unmapped_boxes else world.without_unmapped_boxes()
            self.sim = Simulator(world, count, seed, spacing or None, limits, noise, models['sick'], models['hokuyo'],
                                 systematic)
        except (WorldError, ValueError) as exc:
            raise StartupError(str(exc)) from None

        names = [r.name for r in self.sim.robots]
        self._scan_pub = {n: self.create_publisher(LaserScan, f'/{n}/scan', SCAN_QOS) for n in names}
        hokuyo_names = names if self._hokuyo_on_leader else names[1:]
        self._hokuyo_pub = {n: self.create_publisher(LaserScan, f'/{n}/scan_hokuyo', SCAN_QOS) for n in hokuyo_names}
        self._odom_pub = {n: self.create_publisher(Odometry, f'/{n}/odom', STATE_QOS) for n in names}
        self._truth_pub = {n: self.create_publisher(Odometry, f'/{n}/ground_truth', STATE_QOS) for n in names}
        self._clock_pub = self.create_publisher(ClockMsg, '/clock', CLOCK_QOS)
        self._collision_pub = self.create_publisher(UInt32, '/sim/collisions', COUNT_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS)
        self._cmd_subs = [self.create_subscription(Twist, f'/{n}/cmd_vel',
                                                   lambda msg, i=i: self.handle_cmd_vel(i, msg), COMMAND_QOS)
                          for i, n in enumerate(names)]
        self._door_srv = self.create_service(SetDoor, '/sim/set_door', self.handle_set_door)
        self._barrier_topic = str(barrier)
        self._last_scan_ns = 0
        if self._barrier_topic:
            self._barrier_sub = self.create_subscription(MissionStatus, self._barrier_topic, self.handle_barrier,
                                                         BARRIER_QOS)

        self._cmd_count = [0] * count
        self._awaiting: set[int] = set()
        self._await_since = 0.0
        # Control barrier: robots whose command for the current control period is still due.
        self._awaiting_cmd: set[int] = set()
        self._cmd_await_since = 0.0
        self._commanded: set[int] = set()  # robots that sent a command within the running period
        # Controllers not waited for until they send a command: not started yet, or missed a wait.
        self._silent: set[int] = set(range(count))
        self._control_tick = 0
        self._control_timeouts = 0
        self._lockstep_waits = self._lockstep_timeouts = 0
        self._late_ticks = 0
        self._steps = 0
        self._next_scan = {'sick': 0.0, 'hokuyo': 0.0}
        self._next_odom = 0.0
        self._scan_wall = []  # wall time per scan [s], for diagnostics
        self._diag_window = (time.monotonic(), 0.0)
        self._achieved_rtf = 0.0
        self._period = self._step / self._rtf
        self._pace_wall0, self._pace_sim0 = time.monotonic(), 0.0
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._timer = self.create_timer(self._period, self.handle_tick, clock=steady)
        self._diag_timer = self.create_timer(DIAGNOSTICS_PERIOD, self.publish_diagnostics, clock=steady)
        self._publish_outputs()
        self._collision_pub.publish(UInt32(data=0))
        self.get_logger().info(
            f'world {world.name} ({world.segment_count()} segments), {count} robots at spacing '
            f'{self.sim.spacing:.2f} m, step {self._step} s, real_time_factor {self._rtf}, lockstep {self._lockstep}')

    # ------------------------------------------------------------------ parameters
    def _declare(self, name: str, default, description: str):
        """Declare a parameter; float ones also accept integers (-p real_time_factor:=5)."""
        if isinstance(default, float):
            value = self.declare_parameter(name, default, ParameterDescriptor(
                description=description, dynamic_typing=True)).value
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise StartupError(f'parameter {name} must be a number, got {value!r}')
            return float(value)
        return self.declare_parameter(name, default, ParameterDescriptor(description=description)).value

    @staticmethod
    def _check(ok: bool, message: str) -> None:
        if not ok:
            raise StartupError(message)

    # ------------------------------------------------------------------ callbacks
    def handle_cmd_vel(self, index: int, msg: Twist) -> None:
        """Pass a robot's command to the simulator (NaN/inf rejected, beyond limits clamped)."""
        robot = self.sim.robots[index]
        result = robot.command(msg.linear.x, msg.angular.z, self.sim.time)
        self._cmd_count[index] += 1
        if not self._barrier_topic:
            self._awaiting.discard(index)
        if index in self._awaiting_cmd:
            self._awaiting_cmd.discard(index)    # answers the period the sim is holding at
        else:
            self._commanded.add(index)           # sent within the running period: counts for its end
        self._silent.discard(index)
        if result != 'ok':
            self.get_logger().warning(f'{robot.name}/cmd_vel {result} (v={msg.linear.x}, w={msg.angular.z})',
                                      throttle_duration_sec=2.0)

    def handle_barrier(self, msg: MissionStatus) -> None:
        """Release the lockstep wait once the pipeline's output for the last scan has arrived."""
        stamp_ns = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
        if stamp_ns >= self._last_scan_ns:
            self._awaiting.clear()

    def handle_set_door(self, request: SetDoor.Request, response: SetDoor.Response) -> SetDoor.Response:
        """Open or close a door of the world."""
        response.success, response.message = self.sim.set_door(request.door, request.open)
        self.get_logger().info(f'set_door {request.door} open={request.open}: {response.message}')
        return response

    def handle_tick(self) -> None:
        """Step the world up to real_time_factor x elapsed wall time (unless lockstep waits), publish."""
        now = time.monotonic()
        if self._lockstep and self._awaiting:
            if now - self._await_since < self._lockstep_timeout:
                self._reset_pacing(now)
                return
            self._lockstep_timeouts += 1
            self._awaiting.clear()
        if self._lockstep and self._awaiting_cmd:
            if now - self._cmd_await_since < self._lockstep_timeout:
                self._reset_pacing(now)
                return
            self._control_timeouts += 1
            self._silent |= self._awaiting_cmd
            self.get_logger().warning(f'lockstep: no cmd_vel from {sorted(self._awaiting_cmd)} within '
                                      f'{self._lockstep_timeout} s; not waiting for them until they send one',
                                      throttle_duration_sec=5.0)
            self._awaiting_cmd.clear()
        target = self._pace_sim0 + self._rtf * (now - self._pace_wall0)
        if target - self.sim.time > MAX_CATCHUP_STEPS * self._step:
            # Too far behind (slow machine or long callback): drop the lag rather than burst.
            self._late_ticks += 1
            self._reset_pacing(now)
            target = self.sim.time + self._step
        steps = 0
        while self.sim.time + self._step <= target + 1e-9 and steps < MAX_CATCHUP_STEPS:
            self._advance()
            steps += 1
            if self._lockstep and (self._awaiting or self._awaiting_cmd):
                break

    def _reset_pacing(self, now: float) -> None:
        self._pace_wall0, self._pace_sim0 = now, self.sim.time

    def _advance(self) -> None:
        events = self.sim.step(self._step)
        self._steps += 1
        if self._lockstep and self._control_period > 0.0:
            self._hold_for_commands()
        for name in events.collisions:
            robot = next(r for r in self.sim.robots if r.name == name)
            self.get_logger().error(f'COLLISION: {name} at ({robot.pose[0]:.2f}, {robot.pose[1]:.2f}) '
                                    f't={self.sim.time:.2f} s (total {self.sim.collisions})')
        if events.collisions:
            self._collision_pub.publish(UInt32(data=self.sim.collisions))
        for door, is_open in events.doors_changed:
            self.get_logger().info(f'door {door} {"opened" if is_open else "closed"} at t={self.sim.time:.2f} s')
        self._publish_outputs()

    def _hold_for_commands(self) -> None:
        """At each new control period, wait for every robot that has not commanded since the last hold."""
        tick = int(math.floor(self.sim.time / self._control_period + 1e-6))
        if tick == self._control_tick:
            return
        self._control_tick = tick
        self._awaiting_cmd = set(range(len(self.sim.robots))) - self._commanded - self._silent
        self._commanded = set()
        self._cmd_await_since = time.monotonic()

    # ------------------------------------------------------------------ publishing
    def _stamp(self):
        return Time(nanoseconds=int(round(self.sim.time * 1e9))).to_msg()

    def _publish_outputs(self) -> None:
        stamp = self._stamp()
        self._clock_pub.publish(ClockMsg(clock=stamp))
        t = self.sim.time + 1e-9
        if t >= self._next_odom:
            self._next_odom += self._odom_period
            for robot in self.sim.robots:
                self._odom_pub[robot.name].publish(self._odometry(robot, stamp))
                self._truth_pub[robot.name].publish(self._ground_truth(robot, stamp))
        for laser, pubs in (('sick', self._scan_pub), ('hokuyo', self._hokuyo_pub)):
            model = self.sim.sick if laser == 'sick' else self.sim.hokuyo
            if t >= self._next_scan[laser]:
                self._next_scan[laser] += 1.0 / model.rate
                for i, robot in enumerate(self.sim.robots):
                    if robot.name in pubs:
                        w0 = time.perf_counter()
                        ranges = self.sim.scan(i, laser)
                        self._scan_wall.append(time.perf_counter() - w0)
                        pubs[robot.name].publish(self._scan_msg(model, robot.name, ranges, stamp))
                if laser == 'sick' and self._lockstep:
                    self._last_scan_ns = int(round(self.sim.time * 1e9))
                    self._awaiting = set(range(len(self.sim.robots)))
                    self._await_since = time.monotonic()
                    self._lockstep_waits += 1

    @staticmethod
    def _scan_msg(model: LaserModel, name: str, ranges: np.ndarray, stamp) -> LaserScan:
        msg = LaserScan()
        msg.header.stamp = stamp
        msg.header.frame_id = f'{name}/base_link'  # lasers mounted at the base_link origin (no TF needed)
        msg.angle_min = float(model.angle_min)
        msg.angle_max = float(model.angle_max)
        msg.angle_increment = float(model.angle_increment)
        msg.time_increment = 0.0  # all beams are cast at the stamp
        msg.scan_time = float(1.0 / model.rate)
        msg.range_min = float(model.range_min)
        msg.range_max = float(model.range_max)
        msg.ranges = array.array('f', ranges.astype(np.float32).tobytes())
        return msg

    @staticmethod
    def _pose_covariance(cov3: np.ndarray) -> list[float]:
        cov = np.diag([0.0, 0.0, UNUSED_VARIANCE, UNUSED_VARIANCE, UNUSED_VARIANCE, 0.0])
        idx = [0, 1, 5]
        cov[np.ix_(idx, idx)] = cov3
        return cov.reshape(36).tolist()

    def _odometry(self, robot, stamp) -> Odometry:
        msg = Odometry()
        msg.header.stamp = stamp
        msg.header.frame_id = f'{robot.name}/odom'
        msg.child_frame_id = f'{robot.name}/base_link'
        _fill_pose(msg, robot.odom_pose)
        msg.pose.covariance = self._pose_covariance(robot.odom_cov)
        msg.twist.twist.linear.x = robot.odom_v
        msg.twist.twist.angular.z = robot.odom_w
        # var(v) = var(d_m) / dt^2 with var(d_m) = k_dd |v| dt (same for w): see core/robot.py
        dt, n = self._step, robot.noise
        var_v = n.k_dd * abs(robot.odom_v) / dt
        var_w = (n.k_thd * abs(robot.odom_v) + n.k_thth * abs(robot.odom_w)) / dt
        tw = np.diag([var_v, 1e-9, UNUSED_VARIANCE, UNUSED_VARIANCE, UNUSED_VARIANCE, var_w])
        msg.twist.covariance = tw.reshape(36).tolist()
        return msg

    def _ground_truth(self, robot, stamp) -> Odometry:
        msg = Odometry()
        msg.header.stamp = stamp
        msg.header.frame_id = 'map'
        msg.child_frame_id = f'{robot.name}/base_link'
        _fill_pose(msg, robot.pose)
        msg.twist.twist.linear.x = robot.v
        msg.twist.twist.angular.z = robot.w
        return msg

    def publish_diagnostics(self) -> None:
        """Publish time keeping, command and collision counters at ~1 Hz (wall)."""
        now = time.monotonic()
        w0, s0 = self._diag_window
        if now > w0:
            self._achieved_rtf = (self.sim.time - s0) / (now - w0)
        self._diag_window = (now, self.sim.time)
        scan_ms = np.array(self._scan_wall[-200:]) * 1e3
        self._scan_wall = self._scan_wall[-200:]
        status = DiagnosticStatus(name='sim', hardware_id='formation_sim', level=DiagnosticStatus.OK, message='running')
        values = {
            'sim_time': f'{self.sim.time:.3f}', 'steps': self._steps, 'real_time_factor': self._rtf,
            'achieved_real_time_factor': f'{self._achieved_rtf:.3f}', 'late_ticks': self._late_ticks,
            'lockstep': self._lockstep, 'lockstep_barrier': self._barrier_topic or 'cmd_vel',
            'lockstep_waits': self._lockstep_waits,
            'lockstep_timeouts': self._lockstep_timeouts, 'lockstep_control_period': self._control_period,
            'control_timeouts': self._control_timeouts,
            'control_silent': ','.join(self.sim.robots[i].name for i in sorted(self._silent)),
            'collisions_total': self.sim.collisions,
            'scan_ms_median': f'{np.median(scan_ms):.3f}' if len(scan_ms) else 'nan',
            'scan_ms_p99': f'{np.percentile(scan_ms, 99):.3f}' if len(scan_ms) else 'nan',
        }
        values.update({f'door.{k}': ('open' if v else 'closed') for k, v in self.sim.door_open.items()})
        for i, r in enumerate(self.sim.robots):
            values.update({f'{r.name}.cmd_received': self._cmd_count[i], f'{r.name}.cmd_rejected': r.cmd_rejected,
                           f'{r.name}.cmd_clamped': r.cmd_clamped, f'{r.name}.collisions': r.collisions,
                           f'{r.name}.in_collision': r.in_collision, f'{r.name}.distance': f'{r.distance:.2f}'})
        if self.sim.collisions or any(r.cmd_rejected for r in self.sim.robots):
            status.level = DiagnosticStatus.WARN
            status.message = f'{self.sim.collisions} collisions'
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self._stamp()
        self._diag_pub.publish(msg)


def _fill_pose(msg: Odometry, pose: np.ndarray) -> None:
    msg.pose.pose.position.x = float(pose[0])
    msg.pose.pose.position.y = float(pose[1])
    msg.pose.pose.orientation.z = math.sin(0.5 * float(pose[2]))
    msg.pose.pose.orientation.w = math.cos(0.5 * float(pose[2]))


def main(args: list[str] | None = None) -> None:
    """Run the sim node until shutdown; a bad parameter or file exits 2 with one line on stderr."""
    run_node('sim', SimNode, args)


if __name__ == '__main__':
    main()
