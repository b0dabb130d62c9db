"""md_ekf node's /diagnostics name the configured robot whose observations are missing or stale."""
import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.parameter import Parameter

from formation_localization.core import scenario as sc
from formation_localization.core.features import FeatureSet, LINE
from formation_localization.md_ekf_node import MdEkfNode

ROBOTS = ['robot0', 'robot1', 'robot2']


def _lines():
    return FeatureSet(np.full(2, LINE), [[2.0, 0.0], [2.0, 1.5]], np.tile(np.eye(2) * 1e-4, (2, 1, 1)),
                      np.tile([1.0, -1.0, 1.0, 1.0], (2, 1)), [-1, -1])


def test_diagnostics_name_the_missing_robot():
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=139)
    try:
        node = MdEkfNode(context=ctx, parameter_overrides=[
            Parameter('robots', value=ROBOTS), Parameter('initial_poses', value=[0.0, 0.0, 0.0, -1.0, 1.0, 0.0, -1.0, -1.0, 0.0]),
            Parameter('stale_after', value=1.0)])
        sent = []
        node.diag_pub.publish = sent.append  # capture instead of DDS: no timing involved
        node._now = lambda: 100.0
        assert node.pipeline.set_map(sc.synthetic_corridor_map(length=10.0)) == ''
        for r in ROBOTS:
            node.pipeline.add_odometry(r, 98.0, np.zeros(3))
        node.pipeline.add_observations('robot0', 99.8, _lines(), now=99.8, sensor='scan')
        node.pipeline.add_observations('robot1', 98.5, _lines(), now=98.5, sensor='scan')
        node.on_diagnostics_timer()
        st = sent[-1].status[0]
        keys = {kv.key: kv.value for kv in st.values}
        assert st.level == DiagnosticStatus.WARN
        assert 'robot2 (never)' in st.message and 'robot1 (stale 1.5 s)' in st.message and 'robot0' not in st.message
        assert keys['observations_robot2'] == 'never' and keys['observations_robot0'] == 'ok'
        assert keys['stale_robots'] == 'robot1,robot2'
        # a batch processed without robot2 is reported as such too
        for stamp in node.pipeline.ready_batches(now=200.0):
            node.pipeline.process(stamp)
        node.pipeline.add_observations('robot2', 99.9, _lines(), now=99.9, sensor='scan')
        node.pipeline.add_observations('robot1', 99.9, _lines(), now=99.9, sensor='scan')
        node.on_diagnostics_timer()
        st = sent[-1].status[0]
        assert 'robot2' in st.message and 'not in the last batch' in st.message
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
