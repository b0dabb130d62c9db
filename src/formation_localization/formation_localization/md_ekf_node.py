"""Leader localization node: gather all robots' observations, predict, associate (JCBB), update, fuse.

    ros2 run formation_localization md_ekf --ros-args --params-file config/md_ekf.yaml

Subscribes /<robot>/observations (sensor QoS), /<robot>/odom (sensor QoS, accepts
reliable publishers too), /map/features (reliable + transient local). Publishes
/formation/state, /<robot>/pose, /formation/fused_features, /diagnostics.
The algorithm lives in formation_localization.core.pipeline; this module only
translates messages, parameters and timers.
"""
from __future__ import annotations

import math
import pathlib

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from formation_control.node_runtime import run_node
from formation_msgs.msg import FeatureObservations, FormationState, StochasticMap as StochasticMapMsg
from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data)

from formation_control.core import formation_model as fm
from formation_localization.conversions import feature_msgs_from_set, pose2d_msg, stochastic_map_from_msg
from formation_localization.core.filters import FILTERS, MD_VARIANTS
from formation_localization.core.checkpoint import load_checkpoint, save_checkpoint
from formation_localization.core.pipeline import BATCH_KINDS, LeaderPipeline, PipelineConfig
from formation_localization.core.validation import InputError, observation_features, odometry_pose

SENSOR_QOS = qos_profile_sensor_data  # observations and odometry: best effort, keep last 5
MAP_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     history=HistoryPolicy.KEEP_LAST)
STATE_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
CYCLE_PERIOD = 0.02  # how often complete batches are looked for [s]
WARN_THROTTLE = 5.0  # [s]

DEFAULTS = {
    'robots': ['robot0', 'robot1', 'robot2'],
    'filter': 'md_ekf',
    'md_variant': 'previous_noise',  # config/md_ekf.yaml: why not consider
    'ic_probability': 0.99,
    'jc_probability': 0.99,
    'initial_poses': [0.0] * 9,
    'initial_sigma': [0.1, 0.1, 0.05],
    'odom_sigma_fixed': [0.005, 0.005, 0.003],
    'odom_variance_per_metre': [0.0004, 0.0001, 0.000076],
    'odom_variance_per_radian': [0.0, 0.0, 0.0012],
    'gather_window': 0.15,
    'gather_deadline': 0.3,
    'max_future': 0.5,
    'diagnostics_period': 1.0,
    'range_bias_sensors': ['scan'],
    'range_bias_sigma': [0.0],
    'update_with_corners': False,
    'pair_once_per': 'robot',
    'stale_after': 1.0,
    'parallel_line_sigma': 3.0,
    'parallel_line_false_split': 0.001,
    'track_map_cross': True,
    'difference_within_robot': True,
    'differenced_gate': 0.999,
    'checkpoint_file': '',
    'checkpoint_period': 1.0,
}
DESCRIPTIONS = {
    'robots': 'robot ids, leader first',
    'filter': 'update: ekf | md_ekf | schmidt | joint (formation + map EKF, beyond the paper)',
    'md_variant': 'MD-EKF noise model: consider | previous_noise | augmented | paper | regularised',
    'ic_probability': 'individual compatibility chi-square confidence [1]',
    'jc_probability': 'joint compatibility chi-square confidence [1]',
    'initial_poses': 'initial absolute poses in map, [x, y, yaw] per robot [m, m, rad]',
    'initial_sigma': 'initial standard deviation of every pose block [m, m, rad]',
    'odom_sigma_fixed': 'odometry increment noise floor per cycle [m, m, rad]',
    'odom_variance_per_metre': 'odometry increment variance per metre driven [m²/m, m²/m, rad²/m]',
    'odom_variance_per_radian': 'odometry increment variance per radian turned [m²/rad, m²/rad, rad²/rad]',
    'gather_window': 'observations whose stamps differ less than this form one batch [s]',
    'gather_deadline': 'process an incomplete batch this long after it opened [s]',
    'max_future': 'reject stamps later than now + this [s]',
    'diagnostics_period': 'period of /diagnostics [s]',
    'range_bias_sensors': 'sensors (observation message sensor field) whose scans share one range offset',
    'range_bias_sigma': '1 sigma of that offset per listed sensor, = the observers\' range_bias_sigma [m]',
    'pair_once_per': "a map feature pairs at most once per 'robot' or per 'scan' (one laser of one robot)",
    'update_with_corners': 'also update with corner observations (they are functions of two lines of the same scan)',
    'stale_after': 'report a robot as stale when its newest observation is older than this [s]',
    'parallel_line_sigma': ("map lines whose angles are parallel within this many sigma share the direction of "
                            "their position Jacobian (0 = each line's own map angle, paper eq. 5) [1]"),
    'parallel_line_false_split': ('the parallel test is at least as wide as the one that splits truly parallel map lines '
                                  'with this probability (Bonferroni over the map\'s line pairs; 0 = off) [1]'),
    'track_map_cross': ("md_ekf: keep the formation's cross-covariance with the map and use it in the "
                        'differenced update (beyond the paper; README "Map cross-covariance")'),
    'difference_within_robot': ("md_ekf differences a feature only against the same robot's previous sighting "
                                '(beyond the paper; README "Differencing within a robot"); false: across robots'),
    'differenced_gate': ("md_ekf: pairings whose differenced innovation fails this chi-square gate are left out of "
                         'the update (beyond the paper; README "Differenced-innovation gate"); 0 = off [1]'),
    'checkpoint_file': "write the filter state here; a (re)started node resumes from it ('' = off)",
    'checkpoint_period': 'write the checkpoint at most this often [s, stamps]',
}


def _stamp(msg_stamp) -> float:
    return float(msg_stamp.sec) + 1e-9 * float(msg_stamp.nanosec)


class MdEkfNode(Node):
    """Leader's formation localization: parameters, topics and timers around LeaderPipeline."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__('md_ekf', **node_kwargs)
        for name, default in DEFAULTS.items():
            self.declare_parameter(name, default, ParameterDescriptor(description=DESCRIPTIONS[name]))
        p = {name: self.get_parameter(name).value for name in DEFAULTS}
        self.robots = [str(r) for r in p['robots']]
        m = len(self.robots)
        if p['filter'] not in FILTERS:
            raise ValueError(f'parameter filter: {p["filter"]!r} is not one of {", ".join(FILTERS)}')
        if p['md_variant'] not in MD_VARIANTS:
            raise ValueError(f'parameter md_variant: {p["md_variant"]!r} is not one of {", ".join(MD_VARIANTS)}')
        poses = np.asarray(p['initial_poses'], dtype=float)
        if poses.size != 3 * m or not np.all(np.isfinite(poses)):
            raise ValueError(f'parameter initial_poses: need {3 * m} finite values for {m} robots, got {poses.size}')
        for key in ('initial_sigma', 'odom_sigma_fixed', 'odom_variance_per_metre', 'odom_variance_per_radian'):
            v = np.asarray(p[key], dtype=float)
            if v.size != 3 or not np.all(np.isfinite(v)) or np.any(v < 0) or (key == 'initial_sigma' and np.any(v <= 0)):
                raise ValueError(f'parameter {key}: need 3 finite non-negative values')
        for key in ('ic_probability', 'jc_probability'):
            if not 0.0 < float(p[key]) < 1.0:
                raise ValueError(f'parameter {key}: must be in (0, 1)')
        bias_sensors = [str(v) for v in p['range_bias_sensors']]
        bias_sigma = [float(v) for v in p['range_bias_sigma']]
        if len(bias_sensors) != len(bias_sigma) or any(not np.isfinite(v) or v < 0 for v in bias_sigma):
            raise ValueError('parameters range_bias_sensors / range_bias_sigma: need equally many names and '
                             'finite non-negative values')
        if p['pair_once_per'] not in ('robot', 'scan'):
            raise ValueError(f'parameter pair_once_per: {p["pair_once_per"]!r} is not robot or scan')
        if not float(p['stale_after']) > 0:
            raise ValueError('parameter stale_after: must be > 0')
        if not (math.isfinite(float(p['parallel_line_sigma'])) and float(p['parallel_line_sigma']) >= 0):
            raise ValueError(f'parameter parallel_line_sigma: {p["parallel_line_sigma"]} is not a finite value >= 0')
        if not 0.0 <= float(p['parallel_line_false_split']) < 1.0:
            raise ValueError(f'parameter parallel_line_false_split: {p["parallel_line_false_split"]} is not in [0, 1)')
        if not 0.0 <= float(p['differenced_gate']) < 1.0:
            raise ValueError(f'parameter differenced_gate: {p["differenced_gate"]} is not in [0, 1)')
        x0, _ = fm.leader_centric_from_absolute(poses.reshape(m, 3))
        self.pipeline = LeaderPipeline(PipelineConfig(
            robot_ids=self.robots, filter_name=p['filter'], md_variant=p['md_variant'], initial_state=x0,
            initial_sigma=tuple(p['initial_sigma']), odom_sigma_fixed=tuple(p['odom_sigma_fixed']),
            odom_variance_per_metre=tuple(p['odom_variance_per_metre']),
            odom_variance_per_radian=tuple(p['odom_variance_per_radian']), ic_probability=float(p['ic_probability']),
            jc_probability=float(p['jc_probability']), gather_window=float(p['gather_window']),
            gather_deadline=float(p['gather_deadline']), max_future=float(p['max_future']),
            range_bias_sigma=dict(zip(bias_sensors, bias_sigma)), update_with_corners=bool(p['update_with_corners']),
            pair_once_per=str(p['pair_once_per']),
            stale_after=float(p['stale_after']), parallel_line_sigma=float(p['parallel_line_sigma']),
            parallel_line_false_split=float(p['parallel_line_false_split']),
            track_map_cross=bool(p['track_map_cross']), difference_within_robot=bool(p['difference_within_robot']),
            differenced_gate=float(p['differenced_gate'])))
        self.md_variant = p['md_variant']
        self.filter_name = p['filter']
        self.checkpoint_file = str(p['checkpoint_file'])
        self.checkpoint_period = float(p['checkpoint_period'])
        self.last_checkpoint = -float('inf')
        self.restored_from = ''
        if self.checkpoint_file and pathlib.Path(self.checkpoint_file).is_file():
            # A restart: resume from the last cycle the previous process finished (core/checkpoint.py).
            ck = load_checkpoint(self.checkpoint_file)  # ValueError: one line at start, exit 2
            problem = self.pipeline.restore(ck)
            if problem:
                raise ValueError(f'checkpoint {self.checkpoint_file}: {problem}')
            self.restored_from = f'{self.checkpoint_file} (stamp {ck.stamp:.2f} s)'
            self.get_logger().warning(f'resuming from checkpoint {self.restored_from}')
        self.cycles = 0
        self.last_error = ''
        self.state_pub = self.create_publisher(FormationState, '/formation/state', STATE_QOS)
        self.fused_pub = self.create_publisher(FeatureObservations, '/formation/fused_features', STATE_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', STATE_QOS)
        self.pose_pubs = {r: self.create_publisher(PoseWithCovarianceStamped, f'/{r}/pose', STATE_QOS)
                          for r in self.robots}
        for r in self.robots:
            self.create_subscription(FeatureObservations, f'/{r}/observations',
                                     lambda msg, r=r: self.on_observations(r, msg), SENSOR_QOS)
            self.create_subscription(Odometry, f'/{r}/odom', lambda msg, r=r: self.on_odometry(r, msg), SENSOR_QOS)
        self.create_subscription(StochasticMapMsg, '/map/features', self.on_map, MAP_QOS)
        self.create_timer(CYCLE_PERIOD, self.on_cycle_timer)
        self.create_timer(float(p['diagnostics_period']), self.on_diagnostics_timer)
        self.get_logger().info(f'md_ekf: filter {self.filter_name}, robots {", ".join(self.robots)}')

    # ------------------------------------------------------------ helpers

    def _now(self) -> float | None:
        t = self.get_clock().now().nanoseconds * 1e-9
        return t if t > 0 else None  # no /clock yet: skip the "from the future" test

    def _rejected(self, topic: str, reason: str) -> None:
        self.get_logger().warn(f'rejected input on {topic}: {reason}', throttle_duration_sec=WARN_THROTTLE)

    # ------------------------------------------------------------ callbacks

    def on_map(self, msg: StochasticMapMsg) -> None:
        """Install a new a-priori map."""
        try:
            if len(msg.features) == 0:
                raise InputError('empty_map')
            if msg.header.frame_id not in ('', 'map'):
                raise InputError('bad_frame', msg.header.frame_id)
            stochastic_map = stochastic_map_from_msg(msg)
        except InputError as exc:
            self._rejected('/map/features', self.pipeline.reject(exc.reason))
            return
        except ValueError as exc:
            self.pipeline.reject('bad_map')
            self._rejected('/map/features', f'bad_map ({exc})')
            return
        reason = self.pipeline.set_map(stochastic_map)
        if reason:
            self._rejected('/map/features', reason)
        else:
            self.get_logger().info(f'map with {len(stochastic_map.features)} features')

    def on_odometry(self, robot: str, msg: Odometry) -> None:
        """Store one robot's odometry pose."""
        try:
            pose = odometry_pose(msg.pose.pose.position.x, msg.pose.pose.position.y,
                                 msg.pose.pose.orientation.z, msg.pose.pose.orientation.w)
        except InputError as exc:
            self._rejected(f'/{robot}/odom', self.pipeline.reject(exc.reason))
            return
        reason = self.pipeline.add_odometry(robot, _stamp(msg.header.stamp), pose, self._now())
        if reason:
            self._rejected(f'/{robot}/odom', reason)

    def on_observations(self, robot: str, msg: FeatureObservations) -> None:
        """Queue one robot's features of one scan."""
        topic = f'/{robot}/observations'
        try:
            if msg.robot_id and msg.robot_id != robot:
                raise InputError('unknown_robot', f'{msg.robot_id} on {topic}')
            if msg.header.frame_id and msg.header.frame_id != f'{robot}/base_link':
                raise InputError('bad_frame', msg.header.frame_id)
            feats = msg.features
            fs = observation_features([f.type for f in feats], [list(f.params) for f in feats],
                                      [list(f.covariance) for f in feats], [list(f.endpoints) for f in feats])
        except InputError as exc:
            self._rejected(topic, self.pipeline.reject(exc.reason))
            return
        reason = self.pipeline.add_observations(robot, _stamp(msg.header.stamp), fs, self._now(), msg.sensor)
        if reason:
            self._rejected(topic, reason)
            return
        # A batch completed by this message is processed now, not at the next cycle tick: less
        # latency, and the pipeline keeps running while /clock stands still (sim lockstep).
        self.on_cycle_timer()

    def on_cycle_timer(self) -> None:
        """Process every batch that is complete or past its deadline, and publish."""
        now = self._now()
        for stamp in self.pipeline.ready_batches(now):
            result = self.pipeline.process(stamp)
            if result is None:
                continue
            self.cycles += 1
            if not result.update.ok:
                self.last_error = result.update.reason
                self.get_logger().error(f'filter update failed: {result.update.reason}',
                                        throttle_duration_sec=WARN_THROTTLE)
            self._publish(result)
            if self.checkpoint_file and result.stamp - self.last_checkpoint >= self.checkpoint_period:
                ck = self.pipeline.checkpoint()
                if ck is not None:
                    save_checkpoint(self.checkpoint_file, ck)
                    self.last_checkpoint = result.stamp

    def _publish(self, result) -> None:
        filt = self.pipeline.filter
        stamp = rclpy.time.Time(seconds=result.stamp).to_msg()
        msg = FormationState()
        msg.header.stamp = stamp
        msg.header.frame_id = 'map'
        msg.robot_ids = list(self.robots)
        msg.filter = self.filter_name
        msg.state = filt.x.astype(float).tolist()
        msg.covariance = filt.p.reshape(-1).astype(float).tolist()
        poses, cov = fm.absolute_poses(filt.x, filt.p)
        msg.absolute_poses = [pose2d_msg(poses[i], cov[3 * i:3 * i + 3, 3 * i:3 * i + 3]) for i in range(len(poses))]
        msg.matched_features = int(result.matched)
        msg.nis = float(result.update.nis)
        msg.nis_dof = int(result.update.dof)
        self.state_pub.publish(msg)
        for i, r in enumerate(self.robots):
            pmsg = PoseWithCovarianceStamped()
            pmsg.header.stamp = stamp
            pmsg.header.frame_id = 'map'
            pmsg.pose.pose.position.x, pmsg.pose.pose.position.y = float(poses[i, 0]), float(poses[i, 1])
            pmsg.pose.pose.orientation.z = float(np.sin(poses[i, 2] / 2))
            pmsg.pose.pose.orientation.w = float(np.cos(poses[i, 2] / 2))
            c6 = np.zeros((6, 6))
            idx = [0, 1, 5]
            c3 = cov[3 * i:3 * i + 3, 3 * i:3 * i + 3]
            c6[np.ix_(idx, idx)] = c3
            pmsg.pose.covariance = c6.reshape(-1).tolist()
            self.pose_pubs[r].publish(pmsg)
        fmsg = FeatureObservations()
        fmsg.header.stamp = stamp
        fmsg.header.frame_id = f'{self.robots[0]}/base_link'
        fmsg.robot_id = self.robots[0]
        fmsg.sensor = 'fused'
        fmsg.features = feature_msgs_from_set(result.fused.features)
        self.fused_pub.publish(fmsg)

    def on_diagnostics_timer(self) -> None:
        """Publish matched features, NIS, rejected inputs per reason, timings, missing robots."""
        st = DiagnosticStatus()
        st.name = 'md_ekf: formation localization'
        st.hardware_id = self.robots[0]
        res = self.pipeline.last_result
        values = {'filter': self.filter_name, 'md_variant': self.md_variant, 'cycles': str(self.cycles),
                  'map_loaded': str(self.pipeline.map is not None), 'last_error': self.last_error}
        if res is not None:
            values.update({'matched_features': str(res.matched), 'observations': str(res.observations),
                           'nis': f'{res.update.nis:.3f}', 'nis_dof': str(res.update.dof),
                           'update_mode': res.update.mode, 'update_ok': str(res.update.ok),
                           'missing_robots': ','.join(res.missing_robots),
                           'missing_sensors': ','.join(res.missing_sensors),
                           'fused_features': str(len(res.fused.features))})
            values.update({f'time_{k}_ms': f'{v:.3f}' for k, v in res.timings_ms.items()})
        values.update({f'rejected_{k}': str(v) for k, v in sorted(self.pipeline.rejected.items())})
        values.update({f'batches_{k}': str(self.pipeline.batch_counts[k]) for k in BATCH_KINDS})
        status = self.pipeline.robot_status(self._now())
        values.update({f'observations_{r}': v for r, v in status.items()})
        absent = [f'{r} ({v})' for r, v in status.items() if v != 'ok']
        if res is not None:
            absent += [f'{r} (not in the last batch)' for r in res.missing_robots if status.get(r) == 'ok']
        values['stale_robots'] = ','.join(r for r, v in status.items() if v != 'ok')
        values['restored_from_checkpoint'] = ('discarded: from an earlier run' if self.pipeline.discarded_checkpoint
                                              else self.restored_from or 'no')
        st.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        if self.pipeline.map is None:
            st.level, st.message = DiagnosticStatus.WARN, 'waiting for /map/features'
        elif self.last_error:
            st.level, st.message = DiagnosticStatus.ERROR, self.last_error
        elif absent:
            st.level, st.message = DiagnosticStatus.WARN, 'missing robots: ' + ', '.join(absent)
        else:
            st.level, st.message = DiagnosticStatus.OK, 'ok'
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [st]
        self.diag_pub.publish(arr)


def main(args: list[str] | None = None) -> None:
    """Run the md_ekf node until shutdown; a bad parameter or file exits 2 with one line on stderr."""
    run_node('md_ekf', MdEkfNode, args)


if __name__ == '__main__':
    main()
