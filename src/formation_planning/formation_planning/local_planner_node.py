"""local_planner node: leader-centric local risk map, probabilistic FOV, eq. 15-16 local path (paper 3.3).

Runs once per /formation/fused_features message, with the /formation/state of the same stamp (the
fused features are in the leader frame of that state; a message that arrives before its state
waits for it). Publishes the local path in map (for the
leader controller), the local risk map in robot0/base_link, and its status on
/planning/local_status. On a dead end it publishes its observed memory on
/planning/observed_risk_map (map frame, NaN = never seen) and a /planning/replan_request.
"""
from __future__ import annotations

from typing import Any

import collections
import math
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from formation_msgs.msg import FeatureObservations, FormationState, MissionStatus, RiskMap as RiskMapMsg
from nav_msgs.msg import OccupancyGrid, Path
from rclpy.node import Node
from std_msgs.msg import Header

from formation_localization.conversions import observations_from_msg
from formation_control.core.se2 import MAX_COORD
from formation_control.node_runtime import release_freed_heap
from formation_planning.core.local_planner import LocalParams, LocalPlanner
from formation_planning.core.progress import ProgressWatch
from formation_planning.core.rasterise import covariance_factor
from formation_planning.ros_common import (DIAGNOSTICS_PERIOD, DIAGNOSTICS_QOS, FUSED_QOS, MAP_QOS, STATE_QOS,
                                           WARN_THROTTLE, ConfigError, declare, diagnostics_msg, occupancy_msg,
                                           path_msg, path_xy, percentile_ms, risk_from_msg, risk_map_msg, run)

TIMING_WINDOW = 200  # recent cycles kept for median / p99 [1]
STATE_BUFFER = 8  # recent states kept by stamp, to pair fused features with their own state [1]
MAX_PATH_LENGTH = 1.0e4  # longest global path accepted [m] (the 250 m loop 40 times)
MAX_FEATURE_DISTANCE = 100.0  # fused features are observed (<= 8 m laser + formation); beyond: garbage [m]


class LocalPlannerNode(Node):
    """Leader's local planner (Algorithm 1: buildLocalRiskmap, computeLocalPath)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('local_planner', **kwargs)
        d = LocalParams()
        p = LocalParams(
            size=float(declare(self, 'size', d.size, 'local grid side [m]')),
            resolution=float(declare(self, 'resolution', d.resolution, 'local grid cell [m]')),
            samples=int(declare(self, 'samples', d.samples, 'feature samples per local map [1]')),
            fov_samples=int(declare(self, 'fov_samples', d.fov_samples, 'robot pose samples for P(seen) [1]')),
            fov_decimation=int(declare(self, 'fov_decimation', d.fov_decimation, 'P(seen) grid coarsening [1]')),
            laser_range=float(declare(self, 'laser_range', d.laser_range, 'SICK range [m]')),
            laser_half_fov=math.radians(float(declare(self, 'laser_fov_deg', 180.0, 'SICK field of view [deg]')) / 2),
            follower_laser_range=float(declare(self, 'follower_laser_range', d.follower_laser_range,
                                               "followers' second laser (Hokuyo) range, 0 = none [m]")),
            follower_laser_half_fov=math.radians(float(declare(
                self, 'follower_laser_fov_deg', math.degrees(2 * d.follower_laser_half_fov),
                "followers' second laser field of view [deg]")) / 2),
            bearing_bins=int(declare(self, 'bearing_bins', d.bearing_bins, 'occlusion bearing bins over 360 deg [1]')),
            gap_bins=int(declare(self, 'gap_bins', d.gap_bins,
                                 'occluder ranges min-filtered over +-gap_bins bins (closes feature gaps) [1]')),
            occlusion_margin=float(declare(self, 'occlusion_margin', d.occlusion_margin,
                                           'cells are seen free only this much before the first occluder [m]')),
            occlusion_risk=float(declare(self, 'occlusion_risk', d.occlusion_risk,
                                         'observed cells with risk above this occlude the lasers [1]')),
            robot_radius=float(declare(self, 'robot_radius', d.robot_radius, 'teammates occlude as discs of this [m]')),
            footprint_radius=float(declare(self, 'footprint_radius', d.footprint_radius,
                                           "obstacles inflated by the leader's half-width + margin [m]")),
            seen_probability=float(declare(self, 'seen_probability', d.seen_probability,
                                           'update a cell only if P(seen) >= this [1]')),
            obstacle_risk=float(declare(self, 'obstacle_risk', d.obstacle_risk,
                                        'observed cell with risk above this is an obstacle (eq. 16 inf) [1]')),
            waypoint_spacing=float(declare(self, 'waypoint_spacing', d.waypoint_spacing,
                                           'global path decimation into waypoints [m]')),
            memory_size=float(declare(self, 'memory_size', d.memory_size,
                                      'persistent map side when no global map is known [m]')),
            clearance_radius=float(declare(self, 'clearance_radius', d.clearance_radius,
                                           'cells nearer an obstacle than this cost more [m]')),
            clearance_weight=float(declare(self, 'clearance_weight', d.clearance_weight,
                                           'extra cost factor at the footprint edge (0: off) [1]')),
            teammate_radius=float(declare(self, 'teammate_radius', d.teammate_radius,
                                          "cells nearer a teammate's centre than this cost more [m]")),
            teammate_weight=float(declare(self, 'teammate_weight', d.teammate_weight,
                                          "extra cost factor at a teammate's centre (0: off) [1]")),
            teammate_waypoint_radius=float(declare(
                self, 'teammate_waypoint_radius', d.teammate_waypoint_radius,
                "a waypoint this near a teammate's centre is no target (0: off) [m]")),
            target_tie=float(declare(self, 'target_tie', d.target_tie,
                                     'waypoints within this of the least cost-to-go: the furthest is the target [m]')),
            search_decimation=int(declare(self, 'search_decimation', d.search_decimation,
                                          'target search on cells this many times coarser, the path in a band '
                                          'around the coarse one (1: all at full resolution) [1]')),
            path_band=float(declare(self, 'path_band', d.path_band,
                                    'half-width of the full-resolution band around the coarse path [m]')),
            seed=int(declare(self, 'seed', d.seed, 'sampling seed')))
        self.leader_frame = str(declare(self, 'leader_frame', 'robot0/base_link', 'frame of the fused features'))
        self.replan_cooldown = float(declare(self, 'replan_cooldown', 5.0, 'min time between replan requests [s]'))
        # One cycle's dead end can be a transient of the fused view (session 4: the leader in the door of
        # door_opens, one scan without a reachable waypoint, then paths again): replan only if it persists.
        self.dead_end_cycles = int(declare(self, 'dead_end_cycles', 3,
                                           'consecutive dead-end cycles before a replan request [1]'))
        self.dead_end_run = 0
        try:
            self.stall = ProgressWatch(
                float(declare(self, 'stall_time', 30.0, 'the leader within stall_radius this long with a local '
                              'path: replan as on a dead end (core/progress.py; 0: off) [s]')),
                float(declare(self, 'stall_radius', 0.5, 'how far the leader must get to count as progress [m]')))
        except ValueError as exc:
            raise ConfigError(f'bad parameter: {exc}') from None
        checks = [(p.size > 0 and p.resolution > 0 and p.size / p.resolution <= 2000, 'size/resolution'),
                  (p.samples >= 1 and p.fov_samples >= 1, 'samples, fov_samples >= 1'),
                  (p.fov_decimation >= 1, 'fov_decimation >= 1'), (p.laser_range > 0, 'laser_range > 0'),
                  (0 < p.laser_half_fov <= math.pi, 'laser_fov_deg in (0, 360]'),
                  (0 <= p.seen_probability <= 1, 'seen_probability in [0, 1]'),
                  (0 <= p.obstacle_risk < 1, 'obstacle_risk in [0, 1)'),
                  (p.waypoint_spacing > 0, 'waypoint_spacing > 0'),
                  (p.follower_laser_range >= 0 and 0 <= p.follower_laser_half_fov <= math.pi,
                   'follower_laser_range >= 0, follower_laser_fov_deg in [0, 360]'),
                  (p.bearing_bins >= 8 and 0 <= p.gap_bins < p.bearing_bins // 4,
                   'bearing_bins >= 8, 0 <= gap_bins < bearing_bins / 4'),
                  (p.occlusion_margin >= 0 and p.robot_radius >= 0 and p.footprint_radius >= 0,
                   'occlusion_margin, robot_radius, footprint_radius >= 0'),
                  (0 <= p.occlusion_risk < 1, 'occlusion_risk in [0, 1)'),
                  (math.isfinite(p.target_tie) and p.target_tie >= 0, 'target_tie >= 0'),
                  (1 <= p.search_decimation <= 8 and math.isfinite(p.path_band) and p.path_band > 0,
                   'search_decimation in [1, 8], path_band > 0'),
                  (self.dead_end_cycles >= 1, 'dead_end_cycles >= 1'),
                  (math.isfinite(p.clearance_weight) and p.clearance_weight >= 0 and math.isfinite(p.clearance_radius),
                   'clearance_weight >= 0, clearance_radius finite'),
                  (math.isfinite(p.teammate_weight) and p.teammate_weight >= 0 and math.isfinite(p.teammate_radius)
                   and p.teammate_radius >= 0 and math.isfinite(p.teammate_waypoint_radius)
                   and p.teammate_waypoint_radius >= 0,
                   'teammate_weight >= 0, teammate_radius and teammate_waypoint_radius >= 0 and finite')]
        for ok, what in checks:
            if not ok:
                raise ConfigError(f'bad parameter: need {what}')
        self.planner = LocalPlanner(p)
        self.path_pub = self.create_publisher(Path, '/planning/local_path', STATE_QOS)
        self.map_pub = self.create_publisher(RiskMapMsg, '/planning/local_risk_map', MAP_QOS)
        self.grid_pub = self.create_publisher(OccupancyGrid, '/planning/local_risk_map_grid', MAP_QOS)
        self.observed_pub = self.create_publisher(RiskMapMsg, '/planning/observed_risk_map', MAP_QOS)
        self.replan_pub = self.create_publisher(Header, '/planning/replan_request', STATE_QOS)
        self.status_pub = self.create_publisher(MissionStatus, '/planning/local_status', STATE_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS)
        self.create_subscription(FormationState, '/formation/state', self.on_state, STATE_QOS)
        self.create_subscription(FeatureObservations, '/formation/fused_features', self.on_fused_features, FUSED_QOS)
        self.create_subscription(Path, '/planning/global_path', self.on_global_path, MAP_QOS)
        self.create_subscription(RiskMapMsg, '/planning/risk_map', self.on_risk_map, MAP_QOS)
        self.create_timer(DIAGNOSTICS_PERIOD, self.on_diagnostics_timer)
        self.leader: np.ndarray | None = None  # the last state's leader pose (status distance to goal)
        # (leader, rel_poses, rel_cov) by state stamp [ns]: md_ekf publishes a state and then the fused
        # features of the same stamp on another topic, and the features may be taken first (0 of 298 in
        # a live door_opens run; an offline replay in the recorder's order did so 414 times). With the
        # previous state's leader pose (0.25 s older) the features of a leader turning in the door went
        # 0.23 rad rotated into the map, and the memory kept the phantom walls across the corridor.
        self.states: collections.OrderedDict[int, tuple] = collections.OrderedDict()
        self.pending: FeatureObservations | None = None  # fused features waiting for their state
        self.last_replan = -math.inf
        self.timings: collections.deque[float] = collections.deque(maxlen=TIMING_WINDOW)
        # per stage of LocalPlanner.update (local_map, fov, gate_cost, plan): where a slow cycle went
        self.stage_timings: collections.defaultdict[str, collections.deque[float]] = collections.defaultdict(
            lambda: collections.deque(maxlen=TIMING_WINDOW))
        self.stats = {'cycles': 0, 'rejected': 0, 'last_rejection': '', 'skipped_no_state': 0,
                      'dead_ends': 0, 'replan_requests': 0, 'last_reason': '', 'target_waypoint': -1,
                      'features_before_state': 0, 'skipped_unpaired': 0, 'stall_replans': 0}

    def _reject(self, what: str, exc: Exception) -> None:
        """Count and warn about a malformed message (state is kept)."""
        self.stats['rejected'] += 1
        self.stats['last_rejection'] = f'{what}: {exc}'
        self.get_logger().warn(f'rejected {what}: {exc}', throttle_duration_sec=WARN_THROTTLE)

    def on_state(self, msg: FormationState) -> None:
        """Keep the leader pose and the robots' leader-centric poses with their covariance."""
        x = np.asarray(msg.state, dtype=float)
        n = x.size
        cov = np.asarray(msg.covariance, dtype=float)
        if n < 3 or n % 3 or cov.size != n * n or not (np.all(np.isfinite(x)) and np.all(np.isfinite(cov))):
            self._reject('formation state', ValueError(f'{n} state / {cov.size} covariance entries or not finite'))
            return
        cov = cov.reshape(n, n)
        rel = x.reshape(-1, 3).copy()
        rel[0] = 0.0  # the leader is the local map's origin
        rel_cov = cov.copy()
        rel_cov[:3, :] = 0.0
        rel_cov[:, :3] = 0.0
        rel_cov = 0.5 * (rel_cov + rel_cov.T)
        try:
            covariance_factor(rel_cov)  # reject here, not at the next fused-features cycle
        except ValueError as exc:
            self._reject('formation state', exc)
            return
        self.leader = x[:3].copy()
        key = stamp_ns(msg.header)
        self.states[key] = (self.leader, rel, rel_cov)
        while len(self.states) > STATE_BUFFER:
            self.states.popitem(last=False)
        if self.pending is not None and stamp_ns(self.pending.header) == key:
            features, self.pending = self.pending, None
            self.on_fused_features(features)

    def on_global_path(self, msg: Path) -> None:
        """Take the global path's points as waypoints."""
        try:
            xy = path_xy(msg)
            if xy is None:
                raise ValueError(f'frame {msg.header.frame_id!r} is not map, or a point is not finite or beyond '
                                 f'{MAX_COORD:g} m')
            length = float(np.sum(np.hypot(*np.diff(xy, axis=0).T))) if len(xy) > 1 else 0.0
            if not length <= MAX_PATH_LENGTH:  # waypoints every 0.5 m: a 1e9 m path would need 2e9 of them
                raise ValueError(f'path length {length:.3g} m exceeds {MAX_PATH_LENGTH} m')
        except ValueError as exc:
            self._reject('global path', exc)
            return
        self.planner.set_global_path(xy)

    def on_risk_map(self, msg: RiskMapMsg) -> None:
        """Use the global risk map for cells the formation has not seen."""
        try:
            risk, grid = risk_from_msg(msg)
        except ValueError as exc:
            self._reject('risk map', exc)
            return
        self.planner.set_prior(risk, grid)

    def on_fused_features(self, msg: FeatureObservations) -> None:
        """Build the local map, gate it by the formation's FOV, plan and publish (one cycle)."""
        if self.leader is None:
            self.stats['skipped_no_state'] += 1
            return
        key = stamp_ns(msg.header)
        paired = self.states.get(key)
        if paired is None:
            if self.pending is not None:  # the waiting features' state never came (rejected or lost)
                self.stats['skipped_unpaired'] += 1
                self.pending = None
            if key < next(reversed(self.states), -1):  # older than the last state: its own will not come
                self.stats['skipped_unpaired'] += 1
                return
            self.stats['features_before_state'] += 1
            self.pending = msg
            return
        leader, rel_poses, rel_cov = paired
        try:
            if msg.header.frame_id != self.leader_frame:
                raise ValueError(f'frame {msg.header.frame_id!r} is not {self.leader_frame}')
            features = observations_from_msg(msg)
            if len(features) and max(np.abs(features.endpoints).max(), np.abs(features.params[:, 0]).max()) \
                    > MAX_FEATURE_DISTANCE:
                raise ValueError(f'a fused feature lies beyond {MAX_FEATURE_DISTANCE} m of the leader')
            t0 = time.perf_counter()
            result = self.planner.update(leader, features, rel_poses, rel_cov)
        except ValueError as exc:
            self._reject('fused features', exc)
            return
        self.timings.append(1e3 * (time.perf_counter() - t0))
        for stage, ms in result.timing_ms.items():
            if stage != 'total':
                self.stage_timings[stage].append(ms)
        self.stats['cycles'] += 1
        self.stats['target_waypoint'] = result.target
        self.stats['last_reason'] = result.reason
        now = self.get_clock().now().to_msg()
        if result.grid is not None and result.risk is not None:
            local_header = Header(frame_id=self.leader_frame, stamp=msg.header.stamp)
            se = np.sqrt(np.clip(result.risk * (1 - result.risk), 0, None) / self.planner.p.samples)
            self.map_pub.publish(risk_map_msg(result.risk, se, result.grid, self.planner.p.samples, local_header))
            self.grid_pub.publish(occupancy_msg(result.risk, result.grid, local_header))
        if not result.dead_end:
            self.dead_end_run = 0
        if result.ok:
            self.path_pub.publish(path_msg(result.polyline(), Header(frame_id='map', stamp=now)))
            self.publish_status(MissionStatus.EXECUTING, result.reason or 'local path', result.target)
        elif result.dead_end:
            self.stats['dead_ends'] += 1
            self.dead_end_run += 1
            if self.dead_end_run >= self.dead_end_cycles:
                self.publish_status(MissionStatus.REPLANNING, result.reason, result.target)
                self.request_replan()
            else:
                self.publish_status(MissionStatus.IDLE, f'{result.reason} ({self.dead_end_run} of '
                                    f'{self.dead_end_cycles} before replanning)', result.target)
        else:
            self.publish_status(MissionStatus.IDLE, result.reason, result.target)
        self._watch_progress(result.ok, leader)

    def _watch_progress(self, has_path: bool, leader: np.ndarray) -> None:
        """Replan when the leader has a local path but has not got anywhere for stall_time (core/progress.py)."""
        # With the goal inside its own map the local planner sees the whole way there, so a global replan
        # cannot help: the leader waits for its formation (door_opens, 2 m before the goal: two stall
        # replans to the same 2 m plan in a fresh clone's test_mission run) or stands at the goal.
        waypoints = self.planner.waypoints
        goal_in_view = len(waypoints) and np.hypot(*(waypoints[-1] - leader[:2])) < 0.5 * self.planner.p.size
        if not has_path or goal_in_view:
            self.stall.reset()  # a dead end replans by itself
            return
        if self.stall.update(self.get_clock().now().nanoseconds * 1e-9, float(leader[0]), float(leader[1])):
            self.stats['stall_replans'] = self.stall.stalls
            self.get_logger().warn(f'leader within {self.stall.radius} m for {self.stall.window} s with a local '
                                   'path: asking for a replan on the observed map')
            self.publish_status(MissionStatus.REPLANNING, f'no progress for {self.stall.window:g} s', -1)
            self.request_replan()

    def request_replan(self) -> None:
        """Publish the observed memory (LocalPlanner.observed_memory), then a replan request."""
        now_s = self.get_clock().now().nanoseconds * 1e-9  # ROS (sim) time [s]
        if now_s - self.last_replan < self.replan_cooldown or self.planner.memory is None:
            return
        self.last_replan = now_s
        observed = self.planner.observed_memory()
        if observed is not None:
            header = Header(frame_id='map', stamp=self.get_clock().now().to_msg())
            risk, grid = observed
            self.observed_pub.publish(risk_map_msg(risk, np.zeros_like(risk), grid, self.planner.p.samples, header))
        self.replan_pub.publish(Header(frame_id='map', stamp=self.get_clock().now().to_msg()))
        self.stats['replan_requests'] += 1
        release_freed_heap()  # the observed memory's message, built and freed just now

    def publish_status(self, state: int, reason: str, target: int) -> None:
        """Publish the local planner's status."""
        msg = MissionStatus()
        msg.header.frame_id = 'map'
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.state, msg.reason = state, reason
        msg.current_waypoint = int(target)
        msg.waypoint_count = len(self.planner.waypoints)
        msg.risk_threshold = float('nan')
        msg.replans = self.stats['replan_requests']
        if self.leader is not None and len(self.planner.waypoints):
            msg.distance_to_goal = float(np.hypot(*(self.planner.waypoints[-1] - self.leader[:2])))
        else:
            msg.distance_to_goal = float('nan')
        self.status_pub.publish(msg)

    def on_diagnostics_timer(self) -> None:
        """Publish counters and the cycle time (median, p99) against the 250 ms laser period."""
        values = dict(self.stats)
        values['cycle_ms_median'] = round(percentile_ms(list(self.timings), 50), 2)
        values['cycle_ms_p99'] = round(percentile_ms(list(self.timings), 99), 2)
        for stage, window in self.stage_timings.items():
            values[f'stage_{stage}_ms_median'] = round(percentile_ms(list(window), 50), 2)
            values[f'stage_{stage}_ms_p99'] = round(percentile_ms(list(window), 99), 2)
        level = DiagnosticStatus.WARN if (self.stats['rejected'] or self.stats['dead_ends']) else DiagnosticStatus.OK
        self.diag_pub.publish(diagnostics_msg(self, level, self.stats['last_reason'] or 'ok', values))


def stamp_ns(header: Header) -> int:
    """Return a header's stamp [ns]."""
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def main(args: list[str] | None = None) -> None:
    """Run the local_planner node."""
    run('local_planner', LocalPlannerNode, args)


if __name__ == '__main__':
    main()
