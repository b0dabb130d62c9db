"""Per-robot observer: laser scans -> line and corner features with covariance -> observations.

Run one per robot in its namespace::

    ros2 run formation_localization observer --ros-args -r __ns:=/robot1 -p robot_id:=robot1 \
        --params-file config/observer.yaml

Subscribes ``scan`` (and every topic of ``scan_topics``) with sensor-data QoS and
publishes ``observations`` (formation_msgs/FeatureObservations) in
``<robot_id>/base_link``, stamped with the scan's stamp, ``sensor`` = the topic name.
The algorithm lives in formation_localization.core.extraction.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from functools import partial

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from formation_control.node_runtime import ConfigError, run_node
from formation_msgs.msg import FeatureObservations
from rcl_interfaces.msg import ParameterDescriptor, ParameterType, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)
from sensor_msgs.msg import LaserScan

from formation_localization.conversions import feature_msgs_from_set
from formation_localization.core.extraction import ExtractionParams, extract_features, validate_scan
from formation_localization.core.features import LINE, POINT

# Scans: best effort, keep last 5 (a late scan is worth less than the next one).
SCAN_QOS = qos_profile_sensor_data
# Observations: reliable keep-last-10. A reliable publisher serves both reliable and
# best-effort subscribers (a best-effort one would serve only best-effort), and the
# leader's filter needs every scan's features; on loopback the cost is nil.
OBSERVATIONS_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                              depth=10, durability=DurabilityPolicy.VOLATILE)
DIAGNOSTICS_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=10)
DIAGNOSTICS_PERIOD = 1.0  # wall-clock period of /diagnostics [s] (steady: runs even when /clock stops)
WARN_THROTTLE = 5.0  # shortest interval between repeated warnings [s]
# SICK LMS-200 systematic error about +-15 mm (FACTS, unverified), taken as a uniform
# per-sensor offset: 1 sigma = 15 mm / sqrt(3).
RANGE_BIAS_SIGMA = 0.015 / math.sqrt(3.0)  # [m]

# name: (default, description); angles in degrees for people, radians inside the core.
EXTRACTION_PARAMETERS: dict[str, tuple[object, str]] = {
    'split_threshold': (0.03, 'Largest point-to-chord distance inside one line segment [m].'),
    'split_sigma_factor': (4.0, 'The split threshold is at least this many range sigmas [-].'),
    'min_points': (8, 'Fewest scan points of a line [-].'),
    'min_length': (0.4, 'Shortest extracted line segment [m].'),
    'break_angle_deg': (10.0, 'Lambda of the adaptive breakpoint detector (smaller incidence breaks) [deg].'),
    'break_sigma_factor': (3.0, 'Noise margin of the breakpoint distance, in range sigmas [-].'),
    'max_beam_gap': (3, 'More consecutive invalid beams than this always break a segment [-].'),
    'max_residual_ratio': (3.0, 'RMS fit residual / RMS range sigma above which a segment is clutter [-].'),
    'fit_confidence': (0.999, 'A segment whose residual chi2 exceeds this quantile is split (bend test) [-].'),
    'residual_floor': (0.002, 'Added in quadrature to the residual sigma in the bend test [m].'),
    'merge_max_gap': (0.5, 'Largest gap bridged when merging collinear segments; keep below a door width [m].'),
    'extract_corners': (True, 'Also publish corner points (intersections of consecutive lines).'),
    'corner_min_angle_deg': (60.0, 'Smallest angle between the two lines of a corner [deg].'),
    'corner_max_gap': (0.3, 'Largest distance from a corner to either line end point [m].'),
}


@dataclass
class ObserverStats:
    """Counters reported on /diagnostics."""

    processed: dict[str, int] = field(default_factory=dict)
    rejected: int = 0
    rejected_since_report: int = 0
    last_rejection: str = ''
    lines_last: int = 0
    corners_last: int = 0
    features_total: int = 0
    ms_total: float = 0.0
    ms_max: float = 0.0


def _as_float_list(name: str, value: object) -> list[float]:
    """Return a parameter that may be a number or a number list as a list of floats."""
    values = list(value) if isinstance(value, (list, tuple)) or hasattr(value, 'tolist') else [value]
    if not values or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        raise ConfigError(f'parameter {name} must be a number or a list of numbers, got {value!r}')
    return [float(v) for v in values]


def _per_topic(name: str, values: list[float], topics: list[str], width: int = 1) -> list[list[float]]:
    """Split a flat list into one group of ``width`` per topic (one group broadcasts to all)."""
    if len(values) == width:
        return [values] * len(topics)
    if len(values) != width * len(topics):
        raise ConfigError(f'parameter {name} has {len(values)} values, expected {width} or '
                          f'{width * len(topics)} for scan_topics {topics}')
    return [values[i * width:(i + 1) * width] for i in range(len(topics))]


class ObserverNode(Node):
    """Extract features from this robot's scans and publish them as observations."""

    def __init__(self) -> None:
        super().__init__('observer')
        # use_sim_time defaults to true here (sim and real robot clocks come from /clock);
        # an explicit -p use_sim_time:=false or params-file value still wins.
        if 'use_sim_time' not in getattr(self, '_parameter_overrides', {}):
            self.set_parameters([Parameter('use_sim_time', Parameter.Type.BOOL, True)])
        self.declare_parameter('robot_id', '', ParameterDescriptor(
            description='Robot name, e.g. robot1; empty: the node namespace without slashes.', read_only=True))
        self.declare_parameter('scan_topics', ['scan'], ParameterDescriptor(
            description='LaserScan topics (relative to the namespace) to extract features from.',
            read_only=True, type=ParameterType.PARAMETER_STRING_ARRAY))
        dynamic = {'dynamic_typing': True, 'read_only': True}
        self.declare_parameter('range_sigma', [0.005], ParameterDescriptor(
            description='Range noise 1-sigma floor per scan topic (one value: all) [m].', **dynamic))
        self.declare_parameter('range_sigma_relative', [0.0], ParameterDescriptor(
            description='Range noise proportional to range per scan topic; sigma = max(floor, rel*r) [-].',
            **dynamic))
        self.declare_parameter('range_bias_sigma', [RANGE_BIAS_SIGMA], ParameterDescriptor(
            description='1 sigma of a range offset common to all beams of a scan, per scan topic [m].',
            **dynamic))
        self.declare_parameter('laser_mounts', [0.0, 0.0, 0.0], ParameterDescriptor(
            description='Laser pose in base_link [x m, y m, yaw rad], three values per scan topic (or three).',
            **dynamic))
        for name, (default, description) in EXTRACTION_PARAMETERS.items():
            self.declare_parameter(name, default, ParameterDescriptor(description=description))

        self._robot_id = str(self.get_parameter('robot_id').value) or self.get_namespace().strip('/')
        if not self._robot_id or '/' in self._robot_id:
            raise ConfigError(f'parameter robot_id must name the robot (got {self._robot_id!r}); '
                              'set -p robot_id:=robotN or run in namespace /robotN')
        self._frame_id = f'{self._robot_id}/base_link'
        self._topics = [str(t) for t in self.get_parameter('scan_topics').value]
        if not self._topics or any(not t for t in self._topics):
            raise ConfigError(f'parameter scan_topics must list topic names, got {self._topics!r}')
        self._params = self._extraction_params(self._current_values())
        self._stats = ObserverStats(processed={t: 0 for t in self._topics})
        self.add_on_set_parameters_callback(self._validate_parameter_update)

        self._observations_pub = self.create_publisher(FeatureObservations, 'observations', OBSERVATIONS_QOS)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS)
        self._scan_subs = [self.create_subscription(LaserScan, topic, partial(self.on_scan, topic), SCAN_QOS)
                           for topic in self._topics]
        self._diagnostics_timer = self.create_timer(DIAGNOSTICS_PERIOD, self.publish_diagnostics,
                                                    clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f'observing {self._topics} as {self._robot_id} -> observations')

    def _current_values(self) -> dict[str, object]:
        """Return the extraction-related parameter values by name."""
        names = list(EXTRACTION_PARAMETERS) + ['range_sigma', 'range_sigma_relative', 'range_bias_sigma',
                                               'laser_mounts']
        return {name: self.get_parameter(name).value for name in names}

    def _extraction_params(self, values: dict[str, object]) -> dict[str, ExtractionParams]:
        """Return validated extractor settings per scan topic; ConfigError naming the bad parameter."""
        sigmas = _per_topic('range_sigma', _as_float_list('range_sigma', values['range_sigma']), self._topics)
        rels = _per_topic('range_sigma_relative',
                          _as_float_list('range_sigma_relative', values['range_sigma_relative']), self._topics)
        biases = _per_topic('range_bias_sigma', _as_float_list('range_bias_sigma', values['range_bias_sigma']),
                            self._topics)
        mounts = _per_topic('laser_mounts', _as_float_list('laser_mounts', values['laser_mounts']), self._topics, 3)
        common = {name: values[name] for name in EXTRACTION_PARAMETERS
                  if not name.endswith('_deg')}
        common['break_angle'] = math.radians(float(values['break_angle_deg']))
        common['corner_min_angle'] = math.radians(float(values['corner_min_angle_deg']))
        result = {}
        for topic, sigma, rel, bias, mount in zip(self._topics, sigmas, rels, biases, mounts):
            params = ExtractionParams(range_sigma=sigma[0], range_sigma_relative=rel[0], range_bias_sigma=bias[0],
                                      mount=tuple(mount), **common)  # type: ignore[arg-type]
            try:
                params.validate()
            except ValueError as exc:
                raise ConfigError(f'parameter {exc}') from None
            result[topic] = params
        return result

    def _validate_parameter_update(self, parameters: list[Parameter]) -> SetParametersResult:
        """Accept a runtime parameter change only if the extractor settings stay valid."""
        values = self._current_values()
        values.update({p.name: p.value for p in parameters if p.name in values})
        try:
            new = self._extraction_params(values)
        except (ConfigError, TypeError, ValueError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self._params = new
        return SetParametersResult(successful=True)

    def on_scan(self, topic: str, msg: LaserScan) -> None:
        """Extract features from one scan and publish them; reject a malformed scan."""
        ranges = np.asarray(msg.ranges, dtype=float)
        try:
            validate_scan(ranges.size, msg.angle_min, msg.angle_max, msg.angle_increment,
                          msg.range_min, msg.range_max)
        except ValueError as exc:
            self._reject(topic, str(exc))
            return
        params = self._params[topic]
        t0 = time.perf_counter()
        try:
            features = extract_features(ranges, msg.angle_min, msg.angle_increment, msg.range_min,
                                        msg.range_max, params)
        except (ValueError, FloatingPointError, np.linalg.LinAlgError) as exc:
            self._reject(topic, f'extraction failed: {exc}')
            return
        elapsed_ms = 1e3 * (time.perf_counter() - t0)
        out = FeatureObservations()
        out.header.stamp = msg.header.stamp
        out.header.frame_id = self._frame_id
        out.robot_id = self._robot_id
        out.sensor = topic
        out.features = feature_msgs_from_set(features)
        self._observations_pub.publish(out)
        stats = self._stats
        stats.processed[topic] += 1
        stats.lines_last = int(np.count_nonzero(features.types == LINE))
        stats.corners_last = int(np.count_nonzero(features.types == POINT))
        stats.features_total += len(features)
        stats.ms_total += elapsed_ms
        stats.ms_max = max(stats.ms_max, elapsed_ms)

    def _reject(self, topic: str, reason: str) -> None:
        """Count a malformed scan and warn (throttled); the node's state is unchanged."""
        self._stats.rejected += 1
        self._stats.rejected_since_report += 1
        self._stats.last_rejection = f'{topic}: {reason}'
        self.get_logger().warning(f'rejected scan on {topic}: {reason}', throttle_duration_sec=WARN_THROTTLE)

    def publish_diagnostics(self) -> None:
        """Publish counters, features per scan and extraction time on /diagnostics."""
        stats = self._stats
        processed = sum(stats.processed.values())
        status = DiagnosticStatus()
        status.name = f'{self.get_fully_qualified_name()}: feature extraction'
        status.hardware_id = self._robot_id
        if stats.rejected_since_report:
            status.level = DiagnosticStatus.WARN
            status.message = f'{stats.rejected_since_report} malformed scans rejected'
        elif processed == 0:
            status.level = DiagnosticStatus.WARN
            status.message = 'no scans received yet'
        else:
            status.level = DiagnosticStatus.OK
            status.message = 'ok'
        values = {
            'scans_processed': processed,
            'scans_rejected': stats.rejected,
            'last_rejection': stats.last_rejection,
            'lines_last_scan': stats.lines_last,
            'corners_last_scan': stats.corners_last,
            'features_per_scan_mean': f'{stats.features_total / processed:.2f}' if processed else 'nan',
            'extraction_ms_mean': f'{stats.ms_total / processed:.3f}' if processed else 'nan',
            'extraction_ms_max': f'{stats.ms_max:.3f}',
        }
        values.update({f'scans_processed[{t}]': n for t, n in stats.processed.items()})
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [status]
        self._diagnostics_pub.publish(msg)
        stats.rejected_since_report = 0


def main(args: list[str] | None = None) -> None:
    """Run the observer node until shutdown; a bad parameter or file exits 2 with one line on stderr."""
    run_node('observer', ObserverNode, args)


if __name__ == '__main__':
    main()
