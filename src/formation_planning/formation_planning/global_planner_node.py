"""global_planner node: minimum-risk global path on the risk map (paper section 3.2), replans on dead ends.

Replanning design: the local planner publishes its observed, world-anchored memory on
/planning/observed_risk_map (RiskMap in map, NaN = never seen) and then a std_msgs/Header on
/planning/replan_request; this node overrides the prior risk with the observed cells and plans
again from the leader's current pose (mission status REPLANNING -> EXECUTING, replans + 1).
"""
from __future__ import annotations

from typing import Any

import math
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from formation_msgs.msg import FormationState, MissionStatus, RiskMap as RiskMapMsg
from nav_msgs.msg import Path
from rclpy.node import Node
from rclpy.parameter import Parameter
from rcl_interfaces.msg import ParameterDescriptor
from std_msgs.msg import Header

from formation_control.node_runtime import release_freed_heap
from formation_planning.core.global_planner import PlanResult, merge_observed, plan_on_map
from formation_planning.core.grid import GridSpec
from formation_planning.ros_common import (DIAGNOSTICS_PERIOD, DIAGNOSTICS_QOS, MAP_QOS, STATE_QOS, STATUS_QOS,
                                           WARN_THROTTLE, ConfigError, declare, diagnostics_msg, path_msg,
                                           risk_from_msg, run)

MODES = ('exact', 'fixed', 'stepwise')
DEFAULT_FOOTPRINT = 0.5  # formation footprint radius for inflation [m] (Pioneer 3-AT circumradius 0.40 + 0.10)


class GlobalPlannerNode(Node):
    """Plan the minimum-risk path from the leader (or the start parameter) to the goal."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('global_planner', **kwargs)
        self.goal = self._point_param('goal', 'goal [x, y] in map [m] (unset: wait)')
        self.start = self._point_param('start', 'start [x, y] in map [m] (unset: leader pose from /formation/state)')
        self.mode = str(declare(self, 'threshold_mode', 'exact', 'exact (bottleneck) | fixed | stepwise (paper)'))
        self.threshold = float(declare(self, 'threshold', 0.1, 'fixed mode: traversable iff risk < threshold [1]'))
        self.footprint = float(declare(self, 'footprint_radius', DEFAULT_FOOTPRINT,
                                       'risk inflated by max over a disc of this radius [m]'))
        self.min_replan_interval = float(declare(self, 'min_replan_interval', 2.0,
                                                 'ignore replan requests closer than this [s]'))
        if self.mode not in MODES:
            raise ConfigError(f'parameter threshold_mode must be one of {MODES}, got {self.mode!r}')
        if not (0.0 < self.threshold <= 1.0 + 1e-12):
            raise ConfigError(f'parameter threshold must be in (0, 1], got {self.threshold}')
        if not (0.0 <= self.footprint < 10.0):
            raise ConfigError(f'parameter footprint_radius must be in [0, 10) m, got {self.footprint}')
        self.path_pub = self.create_publisher(Path, '/planning/global_path', MAP_QOS)  # latched plan
        self.status_pub = self.create_publisher(MissionStatus, '/mission/status', STATUS_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS)
        self.create_subscription(RiskMapMsg, '/planning/risk_map', self.on_risk_map, MAP_QOS)
        self.create_subscription(RiskMapMsg, '/planning/observed_risk_map', self.on_observed_map, MAP_QOS)
        self.create_subscription(FormationState, '/formation/state', self.on_state, STATE_QOS)
        self.create_subscription(Header, '/planning/replan_request', self.on_replan_request, STATE_QOS)
        self.create_timer(DIAGNOSTICS_PERIOD, self.on_diagnostics_timer)
        self.prior: tuple[np.ndarray, GridSpec, int] | None = None
        self.observed: tuple[np.ndarray, GridSpec] | None = None
        self.leader: np.ndarray | None = None
        self.planned = False
        self.replans = 0
        self.last_replan = -math.inf
        self.last: PlanResult | None = None
        self.stats = {'risk_maps': 0, 'rejected': 0, 'last_rejection': '', 'plans': 0, 'failures': 0,
                      'last_reason': '', 'plan_ms': float('nan'), 'threshold': float('nan'), 'replans': 0}

    def _point_param(self, name: str, description: str) -> np.ndarray | None:
        """Declare an optional [x, y] parameter; ConfigError if set but malformed."""
        value = self.declare_parameter(name, Parameter.Type.DOUBLE_ARRAY,
                                       ParameterDescriptor(description=description)).value
        if value is None or len(value) == 0:
            return None
        if len(value) != 2 or not all(math.isfinite(v) for v in value):
            raise ConfigError(f'parameter {name} must be [x, y] with finite values, got {list(value)}')
        return np.asarray(value, dtype=float)

    def _reject(self, what: str, exc: Exception) -> None:
        """Count and warn about a malformed message."""
        self.stats['rejected'] += 1
        self.stats['last_rejection'] = f'{what}: {exc}'
        self.get_logger().warn(f'rejected {what}: {exc}', throttle_duration_sec=WARN_THROTTLE)

    def on_risk_map(self, msg: RiskMapMsg) -> None:
        """Store the prior risk map and plan (again) on it."""
        try:
            risk, grid = risk_from_msg(msg)
        except ValueError as exc:
            self._reject('risk map', exc)
            return
        self.stats['risk_maps'] += 1
        self.prior = (risk, grid, int(msg.samples))
        self.planned = False
        self.try_plan()

    def on_observed_map(self, msg: RiskMapMsg) -> None:
        """Store the local planner's observed memory (NaN = unseen)."""
        try:
            risk, grid = risk_from_msg(msg, allow_nan=True)
        except ValueError as exc:
            self._reject('observed risk map', exc)
            return
        self.observed = (risk, grid)

    def on_state(self, msg: FormationState) -> None:
        """Track the leader's absolute pose; plan once it is known."""
        state = np.asarray(msg.state, dtype=float)
        if state.size < 3 or state.size % 3 or not np.all(np.isfinite(state[:3])):
            self._reject('formation state', ValueError(f'state has {state.size} entries or is not finite'))
            return
        self.leader = state[:3].copy()
        if not self.planned:
            self.try_plan()

    def on_replan_request(self, msg: Header) -> None:
        """Replan on the prior map updated with the observed cells (local dead end)."""
        now = self.get_clock().now().nanoseconds * 1e-9  # ROS (sim) time [s]
        if now - self.last_replan < self.min_replan_interval:
            return
        self.last_replan = now
        self.replans += 1
        self.stats['replans'] = self.replans
        self.publish_status(MissionStatus.REPLANNING, 'local dead end: replanning on observed map')
        self.try_plan(replan=True)

    def try_plan(self, replan: bool = False) -> None:
        """Plan if map, start and goal are known; publish the path and the mission status."""
        if self.prior is None or self.goal is None:
            return
        start = self.leader[:2] if (self.leader is not None and (replan or self.start is None)) else self.start
        if start is None:
            return
        risk, grid, samples = self.prior
        counts = np.rint(risk * samples) if samples > 0 else None  # exact integer levels k/M
        if self.observed is not None and replan:
            risk = merge_observed(risk, grid, *self.observed)
            counts = None
        self.publish_status(MissionStatus.PLANNING, 'planning')
        t0 = time.perf_counter()
        result = plan_on_map(risk, grid, tuple(start), tuple(self.goal), self.footprint, self.mode, self.threshold,
                             counts=counts)
        self.stats['plan_ms'] = round(1e3 * (time.perf_counter() - t0), 1)
        release_freed_heap()  # the search's ~21 MiB of arrays, now, not at the next periodic trim
        self.planned = True
        self.last = result
        self.stats['plans'] += 1
        if not result.ok:
            self.stats['failures'] += 1
            self.stats['last_reason'] = result.reason
            self.get_logger().warn(f'no global path: {result.reason}')
            self.publish_status(MissionStatus.FAILED, result.reason)
            return
        self.stats['threshold'] = result.threshold
        header = Header(frame_id='map', stamp=self.get_clock().now().to_msg())
        self.path_pub.publish(path_msg(result.xy, header))
        self.get_logger().info(f'global path: {len(result.xy)} points, {result.cost:.2f} m, '
                               f'threshold {result.threshold:.3f} ({self.mode}) in {self.stats["plan_ms"]} ms')
        self.publish_status(MissionStatus.EXECUTING, f'global path {result.cost:.2f} m')

    def publish_status(self, state: int, reason: str) -> None:
        """Publish the mission status with the current plan's threshold and replan count."""
        msg = MissionStatus()
        msg.header.frame_id = 'map'
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.state = state
        msg.reason = reason
        msg.current_waypoint = 0
        ok = self.last is not None and self.last.ok
        msg.waypoint_count = len(self.last.xy) if ok else 0
        msg.risk_threshold = float(self.last.threshold) if ok else float('nan')
        msg.replans = self.replans
        if self.leader is not None and self.goal is not None:
            msg.distance_to_goal = float(np.hypot(*(self.goal - self.leader[:2])))
        else:
            msg.distance_to_goal = float('nan')
        self.status_pub.publish(msg)

    def on_diagnostics_timer(self) -> None:
        """Publish counters, the last plan time and threshold."""
        if self.last is not None and not self.last.ok:
            level, message = DiagnosticStatus.ERROR, f'no path: {self.last.reason}'
        elif self.last is None:
            level, message = DiagnosticStatus.OK, 'waiting for risk map / start / goal'
        else:
            level = DiagnosticStatus.WARN if self.stats['rejected'] else DiagnosticStatus.OK
            message = 'path published'
        self.diag_pub.publish(diagnostics_msg(self, level, message, self.stats))


def main(args: list[str] | None = None) -> None:
    """Run the global_planner node."""
    run('global_planner', GlobalPlannerNode, args)


if __name__ == '__main__':
    main()
