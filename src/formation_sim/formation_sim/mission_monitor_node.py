"""Mission monitor: follows a mission against ground truth and writes results/<scenario>/.

Evaluation only (it reads /<robot>/ground_truth, which no estimator, planner or
controller may). It prints progress, ends the mission when the goal is reached,
a collision happens or the time runs out, writes summary.json and figures, and
exits 0 only for "goal reached with zero collisions" — so `make demo` and the
launch file (on_exit: shutdown) use its exit code.
"""
from __future__ import annotations

import json
import pathlib
import sys
import time

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from formation_msgs.msg import FormationState, MissionStatus
from nav_msgs.msg import Odometry, Path
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import UInt32

from formation_control.core import spring_damper
from formation_sim.core import evaluation
from formation_sim.core.world import load_world
from formation_sim.paths import resolve_world_path

STATE_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
LATCHED_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


class MissionMonitor(Node):
    """Record the mission, decide its outcome and write the results."""

    def __init__(self) -> None:
        super().__init__('mission_monitor')
        self._declare('scenario', 'door_opens', 'Scenario name; results go to <results_dir>/<scenario>/')
        self._declare('world', 'office_door_opens', 'World name or path (for the goal and clearance)')
        self._declare('robots', 3, 'Number of robots robot0..robotN-1')
        self._declare('spacing', 1.5, 'Formation spacing [m] (for the shape error)')
        self._declare('results_dir', 'results', 'Directory for results/<scenario>/')
        self._declare('goal_tolerance', 1.0, 'Leader distance to the goal counted as reached [m]')
        self._declare('timeout', 600.0, 'Mission time limit [s, sim time]')
        self._declare('progress_period', 10.0, 'Progress print period [s, sim time]')
        self._declare('figures', True, 'Write PNG figures at the end')
        p = self.get_parameter
        self.scenario = str(p('scenario').value)
        self.robot_ids = [f'robot{i}' for i in range(int(p('robots').value))]
        world_path = resolve_world_path(str(p('world').value))
        self.world = load_world(world_path)
        self.goal = np.asarray(self.world.goal, dtype=float)
        self.offsets = spring_damper.formation_offsets(len(self.robot_ids), float(p('spacing').value))
        self.out_dir = pathlib.Path(str(p('results_dir').value)) / self.scenario
        self.wall_start = time.monotonic()
        self.truth: dict[str, np.ndarray] = {}
        self.samples: list[dict] = []
        self.trajectories: dict[str, list[list[float]]] = {r: [] for r in self.robot_ids}
        self.collisions = 0
        self.replans = 0
        self.risk_threshold = float('nan')
        self.current_waypoint = -1
        self.filter_name = ''
        self.global_path = np.zeros((0, 2))
        self.local_paths: list[np.ndarray] = []
        self.replan_points: list[list[float]] = []
        self.cycle_ms: list[float] = []
        self.messages_dropped = 0
        self.outcome: str | None = None
        self.last_progress = -1e9
        for robot in self.robot_ids:
            self.create_subscription(Odometry, f'/{robot}/ground_truth',
                                     lambda msg, r=robot: self.on_ground_truth(r, msg), STATE_QOS)
        self.create_subscription(FormationState, '/formation/state', self.on_state, STATE_QOS)
        self.create_subscription(UInt32, '/sim/collisions', self.on_collisions, STATE_QOS)
        self.create_subscription(MissionStatus, '/mission/status', self.on_status, STATE_QOS)
        self.create_subscription(Path, '/planning/global_path', self.on_global_path, LATCHED_QOS)
        self.create_subscription(Path, '/planning/local_path', self.on_local_path, STATE_QOS)
        self.create_subscription(DiagnosticArray, '/diagnostics', self.on_diagnostics, STATE_QOS)
        self.create_timer(0.5, self.on_tick)

    def _declare(self, name: str, default, description: str) -> None:
        self.declare_parameter(name, default, ParameterDescriptor(description=description))

    def now_s(self) -> float:
        """Return the current ROS time [s] (sim time under use_sim_time)."""
        return self.get_clock().now().nanoseconds * 1e-9

    def on_ground_truth(self, robot: str, msg: Odometry) -> None:
        """Store the latest true pose of a robot."""
        q = msg.pose.pose.orientation
        yaw = float(np.arctan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z)))
        pose = np.array([msg.pose.pose.position.x, msg.pose.pose.position.y, yaw])
        self.truth[robot] = pose
        traj = self.trajectories[robot]
        if not traj or np.hypot(pose[0] - traj[-1][0], pose[1] - traj[-1][1]) > 0.05:
            traj.append([float(pose[0]), float(pose[1])])

    def on_state(self, msg: FormationState) -> None:
        """Score the estimate against ground truth (NEES, errors)."""
        if list(msg.robot_ids) != self.robot_ids or any(r not in self.truth for r in self.robot_ids):
            return
        self.filter_name = msg.filter
        estimate = np.asarray(msg.state, dtype=float)
        cov = np.asarray(msg.covariance, dtype=float).reshape(estimate.size, estimate.size)
        truth = np.stack([self.truth[r] for r in self.robot_ids])
        error = evaluation.leader_centric_error(estimate, truth)
        try:
            value = evaluation.nees(error, cov)
        except np.linalg.LinAlgError:
            return
        absolute = np.array([[p.x, p.y, p.theta] for p in msg.absolute_poses])
        abs_err = absolute - truth
        abs_err[:, 2] = np.arctan2(np.sin(abs_err[:, 2]), np.cos(abs_err[:, 2]))
        sigma = np.array([np.sqrt(np.diag(np.asarray(p.covariance).reshape(3, 3))) for p in msg.absolute_poses])
        self.samples.append({
            't': msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9, 'nees': value,
            'pos_err2': float(np.mean(np.sum(abs_err[:, :2] ** 2, axis=1))),
            'head_err2': float(np.mean(abs_err[:, 2] ** 2)),
            'err1': abs_err[min(1, len(abs_err) - 1)].tolist(), 'sigma1': sigma[min(1, len(sigma) - 1)].tolist(),
            'shape': evaluation.shape_error(truth, self.offsets[1:]),
        })

    def on_collisions(self, msg: UInt32) -> None:
        """Track the simulator's collision count."""
        self.collisions = max(self.collisions, int(msg.data))

    def on_status(self, msg: MissionStatus) -> None:
        """Track replans, the chosen threshold and the waypoint."""
        if msg.replans > self.replans and 'robot0' in self.truth:
            self.replan_points.append(self.truth['robot0'][:2].tolist())
        self.replans = max(self.replans, int(msg.replans))
        if np.isfinite(msg.risk_threshold) and msg.risk_threshold > 0:
            self.risk_threshold = float(msg.risk_threshold)
        self.current_waypoint = int(msg.current_waypoint)

    def on_global_path(self, msg: Path) -> None:
        """Keep the latest global path."""
        self.global_path = np.array([[p.pose.position.x, p.pose.position.y] for p in msg.poses]).reshape(-1, 2)

    def on_local_path(self, msg: Path) -> None:
        """Keep a thinned history of local paths."""
        path = np.array([[p.pose.position.x, p.pose.position.y] for p in msg.poses]).reshape(-1, 2)
        if not self.local_paths or len(self.local_paths) < 200:
            self.local_paths.append(path)

    def on_diagnostics(self, msg: DiagnosticArray) -> None:
        """Collect the leader's cycle time and message drops from other nodes' diagnostics."""
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            if 'leader_cycle_ms' in values:
                try:
                    self.cycle_ms.append(float(values['leader_cycle_ms']))
                except ValueError:
                    pass
            if 'messages_dropped' in values:
                try:
                    self.messages_dropped = max(self.messages_dropped, int(values['messages_dropped']))
                except ValueError:
                    pass

    def on_tick(self) -> None:
        """Print progress and decide whether the mission is over."""
        if self.outcome is not None or 'robot0' not in self.truth:
            return
        now = self.now_s()
        distance = float(np.hypot(*(self.truth['robot0'][:2] - self.goal)))
        if now - self.last_progress >= float(self.get_parameter('progress_period').value):
            self.last_progress = now
            print(f'[mission] t={now:7.1f} s  distance_to_goal={distance:6.2f} m  waypoint={self.current_waypoint}'
                  f'  replans={self.replans}  collisions={self.collisions}', flush=True)
        if self.collisions > 0:
            self.outcome = 'collision'
        elif distance <= float(self.get_parameter('goal_tolerance').value):
            self.outcome = 'goal_reached'
        elif now >= float(self.get_parameter('timeout').value):
            self.outcome = 'timeout'

    def summary(self) -> dict:
        """Return the summary.json content."""
        nees = np.array([s['nees'] for s in self.samples])
        dof = 3 * len(self.robot_ids)
        _, upper = evaluation.chi2_bounds(dof, 1)
        cycle = np.array(self.cycle_ms)
        leader_path = np.array(self.trajectories['robot0']).reshape(-1, 2)
        clear = [evaluation_clearance(self.world, np.array(self.trajectories[r]).reshape(-1, 2))
                 for r in self.robot_ids]
        return {
            'scenario': self.scenario, 'robots': len(self.robot_ids),
            'goal_reached': self.outcome == 'goal_reached', 'outcome': self.outcome,
            'collisions': self.collisions, 'min_clearance_m': float(min(clear)) if clear else None,
            'mission_time_s': self.now_s(), 'wall_time_s': time.monotonic() - self.wall_start,
            'path_length_m': evaluation.path_length(leader_path), 'replans': self.replans,
            'risk_threshold': self.risk_threshold, 'filter': self.filter_name,
            'anees': float(nees.mean() / dof) * dof if nees.size else None,
            'nees_dof': dof, 'nees_upper_bound_95': upper,
            'nees_below_upper_fraction': float(np.mean(nees <= upper)) if nees.size else None,
            'position_rmse_m': float(np.sqrt(np.mean([s['pos_err2'] for s in self.samples]))) if self.samples else None,
            'heading_rmse_rad': float(np.sqrt(np.mean([s['head_err2'] for s in self.samples]))) if self.samples else None,
            'leader_cycle_ms': {'median': float(np.median(cycle)) if cycle.size else None,
                                'p99': float(np.percentile(cycle, 99)) if cycle.size else None,
                                'samples': int(cycle.size)},
            'messages_dropped': self.messages_dropped,
            'state_samples': len(self.samples),
        }

    def write_results(self) -> dict:
        """Write summary.json (and figures) and return the summary."""
        self.out_dir.mkdir(parents=True, exist_ok=True)
        summary = self.summary()
        (self.out_dir / 'summary.json').write_text(json.dumps(summary, indent=2))
        if bool(self.get_parameter('figures').value):
            from formation_sim import mission_figures
            mission_figures.write_figures(self.out_dir, self.world, self.trajectories, self.global_path,
                                          self.local_paths, self.replan_points, self.samples,
                                          summary['nees_upper_bound_95'], summary['nees_dof'])
        return summary


def evaluation_clearance(world, points: np.ndarray) -> float:
    """Return the smallest distance [m] from trajectory points to any wall (robot centre)."""
    if len(points) == 0:
        return float('inf')
    segments = world.static_segments()
    d = evaluation.points_to_segments_distance(points, segments)
    return float(d.min())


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
        code = 0 if summary['goal_reached'] and summary['collisions'] == 0 else 1
    except (KeyboardInterrupt, ExternalShutdownException):
        if node is not None:
            node.outcome = node.outcome or 'interrupted'
            node.write_results()
    except (ValueError, OSError) as exc:
        print(f'mission_monitor: {exc}', file=sys.stderr)
        code = 2
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    sys.exit(code)


if __name__ == '__main__':
    main()
