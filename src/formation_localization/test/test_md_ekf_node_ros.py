"""md_ekf node in-process: map + odometry + observations in, formation state and diagnostics out."""
import time

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from formation_msgs.msg import Feature, FeatureObservations, FormationState  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from formation_control.core import formation_model as fm  # noqa: E402
from formation_control.core import se2  # noqa: E402
from formation_localization.conversions import feature_msgs_from_set, stochastic_map_to_msg  # noqa: E402
from formation_localization.core import scenario as sc  # noqa: E402
from formation_localization.md_ekf_node import MAP_QOS, SENSOR_QOS, MdEkfNode  # noqa: E402

DOMAIN_ID = 12  # this package's domain for manual and test runs
ROBOTS = ['robot0', 'robot1', 'robot2']


def test_node_tracks_and_rejects_bad_input():
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    try:
        stochastic_map = sc.synthetic_corridor_map(length=30.0)
        traj = sc.formation_trajectory(3, 40)
        poses0, _ = fm.absolute_poses(traj.states[0])
        node = MdEkfNode(context=ctx, parameter_overrides=[
            Parameter('robots', value=ROBOTS), Parameter('filter', value='md_ekf'),
            Parameter('initial_poses', value=poses0.reshape(-1).tolist()),
            Parameter('gather_deadline', value=0.2), Parameter('diagnostics_period', value=0.3)])
        probe = rclpy.create_node('md_ekf_probe', context=ctx)
        states, diags = [], []
        probe.create_subscription(FormationState, '/formation/state', states.append, 10)
        probe.create_subscription(DiagnosticArray, '/diagnostics', diags.append, 10)
        map_pub = probe.create_publisher(type(stochastic_map_to_msg(stochastic_map)), '/map/features', MAP_QOS)
        obs_pubs = {r: probe.create_publisher(FeatureObservations, f'/{r}/observations', SENSOR_QOS) for r in ROBOTS}
        odom_pubs = {r: probe.create_publisher(Odometry, f'/{r}/odom', SENSOR_QOS) for r in ROBOTS}
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        ex.add_node(probe)
        map_pub.publish(stochastic_map_to_msg(stochastic_map))
        rng = np.random.default_rng(0)
        t_end = time.monotonic() + 3.0
        while time.monotonic() < t_end and node.pipeline.map is None:
            ex.spin_once(timeout_sec=0.05)
        assert node.pipeline.map is not None
        for k in range(1, 12):
            stamp = node.get_clock().now().to_msg()
            poses, _ = fm.absolute_poses(traj.states[k])
            for i, r in enumerate(ROBOTS):
                odo = se2.relative(poses0[i], poses[i])
                om = Odometry()
                om.header.stamp = stamp
                om.pose.pose.position.x, om.pose.pose.position.y = float(odo[0]), float(odo[1])
                om.pose.pose.orientation.z, om.pose.pose.orientation.w = float(np.sin(odo[2] / 2)), float(np.cos(odo[2] / 2))
                odom_pubs[r].publish(om)
            for r, fs in zip(ROBOTS, sc.observe(traj.states[k], stochastic_map.features, rng)):
                msg = FeatureObservations()
                msg.header.stamp = stamp
                msg.header.frame_id = f'{r}/base_link'
                msg.robot_id = r
                msg.features = feature_msgs_from_set(fs)
                obs_pubs[r].publish(msg)
            bad = FeatureObservations()  # NaN parameters: must be rejected and counted
            bad.header.stamp = stamp
            bad.robot_id = 'robot1'
            f = Feature()
            f.params = [float('nan'), 1.0]
            f.covariance = [1e-4, 0.0, 0.0, 1e-4]
            bad.features = [f]
            obs_pubs['robot1'].publish(bad)
            t_step = time.monotonic() + 0.25
            while time.monotonic() < t_step:
                ex.spin_once(timeout_sec=0.02)
        t_end = time.monotonic() + 1.0
        while time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.05)
        assert len(states) >= 5
        last = states[-1]
        assert last.robot_ids == ROBOTS and len(last.state) == 9 and last.matched_features > 0
        assert np.all(np.isfinite(last.state))
        err = np.asarray(last.state) - traj.states[11]
        assert np.all(np.abs(err[[0, 1, 3, 4, 6, 7]]) < 0.3)
        assert node.pipeline.rejected['non_finite'] >= 1
        keys = {kv.key: kv.value for kv in diags[-1].status[0].values}
        assert int(keys['rejected_non_finite']) >= 1
        assert {'time_gather_ms', 'time_predict_ms', 'time_associate_ms', 'time_update_ms', 'time_fuse_ms'} <= set(keys)
        ex.shutdown()
        node.destroy_node()
        probe.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
