"""The three nodes in one process: map -> risk map -> global path (Fig. 3c) -> local path; bad messages."""
import os
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
import yaml
from rclpy.executors import SingleThreadedExecutor

from formation_localization.conversions import feature_msgs_from_set, stochastic_map_to_msg
from formation_localization.core.features import load_map_npz
from formation_msgs.msg import FeatureObservations, FormationState, MissionStatus, StochasticMap as StochasticMapMsg
from formation_planning.global_planner_node import GlobalPlannerNode
from formation_planning.local_planner_node import LocalPlannerNode
from formation_planning.ros_common import FUSED_QOS, MAP_QOS, STATE_QOS, STATUS_QOS
from formation_planning.risk_map_node import RiskMapNode
from formation_planning.scenes import segment_lines
from nav_msgs.msg import Path as PathMsg

SIM = Path(__file__).resolve().parents[2] / 'formation_sim'
DOMAIN = int(os.environ.get('FORMATION_PLANNING_TEST_DOMAIN', '113'))  # private DDS domain for this test
TIMEOUT = 30.0  # [s]


@pytest.fixture()
def ros(tmp_path):
    params = {'global_planner': {'ros__parameters': {'goal': [26.0, -20.0], 'start': [2.5, 0.0],
                                                     'threshold_mode': 'fixed', 'threshold': 0.1,
                                                     'footprint_radius': 0.5}},
              'risk_map': {'ros__parameters': {'resolution': 0.17, 'samples': 300}}}
    f = tmp_path / 'params.yaml'
    f.write_text(yaml.safe_dump(params))
    context = rclpy.Context()
    rclpy.init(args=['--ros-args', '--params-file', str(f)], context=context, domain_id=DOMAIN)
    yield context
    rclpy.shutdown(context=context)


def spin_until(executor, cond, timeout=TIMEOUT):
    t0 = time.monotonic()
    while not cond() and time.monotonic() - t0 < timeout:
        executor.spin_once(timeout_sec=0.05)
    return cond()


def test_pipeline_and_bad_messages(ros):
    nodes = [cls(context=ros) for cls in (RiskMapNode, GlobalPlannerNode, LocalPlannerNode)]
    probe = rclpy.create_node('probe', context=ros)
    ex = SingleThreadedExecutor(context=ros)
    for n in nodes + [probe]:
        ex.add_node(n)
    got = {'path': [], 'status': [], 'local': []}
    probe.create_subscription(PathMsg, '/planning/global_path', got['path'].append, MAP_QOS)
    probe.create_subscription(MissionStatus, '/mission/status', got['status'].append, STATE_QOS)
    probe.create_subscription(PathMsg, '/planning/local_path', got['local'].append, STATE_QOS)
    map_pub = probe.create_publisher(StochasticMapMsg, '/map/features', MAP_QOS)
    try:
        # A malformed map first (NaN covariance): rejected, counted, node keeps serving.
        m, _, _ = load_map_npz(str(SIM / 'maps' / 'office_door.npz'))
        bad = stochastic_map_to_msg(m)
        bad.joint_covariance[0] = float('nan')
        map_pub.publish(bad)
        assert spin_until(ex, lambda: nodes[0].stats['maps_rejected'] == 1)
        good = stochastic_map_to_msg(m)
        good.header.frame_id = 'map'
        map_pub.publish(good)
        assert spin_until(ex, lambda: len(got['path']) > 0)
        xy = np.array([[p.pose.position.x, p.pose.position.y] for p in got['path'][-1].poses])
        world = yaml.safe_load((SIM / 'worlds' / 'office_door.yaml').read_text())
        door = np.mean(np.array(world['doors'][0]['segment'], float), axis=0)
        assert np.min(np.hypot(*(xy - door).T)) < 1.0  # Fig. 3c: threshold 0.1 goes through the door
        assert spin_until(ex, lambda: any(s.state == MissionStatus.EXECUTING for s in got['status']))
        assert [s for s in got['status'] if s.state == MissionStatus.EXECUTING][-1].risk_threshold == 0.1
        # The status is latched: a subscriber that joins after the plan still gets it (the mission monitor).
        late = []
        probe.create_subscription(MissionStatus, '/mission/status', late.append, STATUS_QOS)
        assert spin_until(ex, lambda: any(s.state == MissionStatus.EXECUTING and s.risk_threshold == 0.1
                                          for s in late))
        # Local planner: a malformed state is rejected; a good state + fused view gives a local path.
        state_pub = probe.create_publisher(FormationState, '/formation/state', STATE_QOS)
        fused_pub = probe.create_publisher(FeatureObservations, '/formation/fused_features', FUSED_QOS)
        st = FormationState()
        st.state = [2.5, 0.0, 0.0, 1.0]  # 4 entries: not 3(r+1)
        state_pub.publish(st)
        assert spin_until(ex, lambda: nodes[2].stats['rejected'] >= 1)
        st.state = [2.5, 0.0, 0.0, -1.3, 0.75, 0.0, -1.3, -0.75, 0.0]
        st.covariance = (np.eye(9) * 1e-4).ravel().tolist()
        fused = FeatureObservations()
        fused.header.frame_id = 'robot0/base_link'
        fused.features = feature_msgs_from_set(segment_lines([(-4.0, 1.475, 5.0, 1.475), (-4.0, -1.475, 5.0, -1.475)]))

        clock = [0]

        def restamp():
            """A fresh stamp on the state and the view: the node pairs each view with its own state."""
            clock[0] += 1
            for msg in (st, fused):
                msg.header.stamp.sec, msg.header.stamp.nanosec = clock[0] // 4, (clock[0] % 4) * 250_000_000

        last_sent = [-1.0]

        def publish_pair():
            """State then view, freshly stamped, at most every 0.2 s (a laser's pace, not the spin loop's)."""
            if time.monotonic() - last_sent[0] >= 0.2:
                last_sent[0] = time.monotonic()
                restamp()
                state_pub.publish(st)
                fused_pub.publish(fused)

        def publish_and_check():
            publish_pair()
            return len(got['local']) > 0
        assert spin_until(ex, publish_and_check)
        local = np.array([[p.pose.position.x, p.pose.position.y] for p in got['local'][-1].poses])
        assert got['local'][-1].header.frame_id == 'map'
        assert np.hypot(*(local[0] - [2.5, 0.0])) < 0.1  # starts at the leader, in map coordinates
        # Dead end (leader boxed in, a follower looks back so the box is seen): the local planner
        # publishes its memory and a replan request; the global planner replans (REPLANNING).
        e = 0.225
        open_view, open_state = list(fused.features), list(st.state)
        fused.features = feature_msgs_from_set(segment_lines([(-e, -e, e, -e), (e, -e, e, e), (e, e, -e, e),
                                                              (-e, e, -e, -e)]))
        st.state = [2.5, 0.0, 0.0, 0.0, 0.0, np.pi, -1.3, -0.75, 0.0]
        # One dead-end cycle alone (a transient of the fused view) requests no replan (dead_end_cycles 3).
        for _ in range(2):  # one view (a second only if the first was lost): 1-2 dead-end cycles < 3
            restamp()
            state_pub.publish(st)
            spin_until(ex, lambda: False, 0.3)
            fused_pub.publish(fused)
            if spin_until(ex, lambda: nodes[2].stats['dead_ends'] >= 1, 3.0):
                break
        assert nodes[2].stats['dead_ends'] >= 1
        box_view, box_state = fused.features, list(st.state)
        fused.features, st.state = open_view, open_state
        paths = len(got['local'])
        assert spin_until(ex, lambda: publish_and_check() and len(got['local']) > paths)
        assert nodes[2].stats['replan_requests'] == 0 and nodes[2].dead_end_run == 0
        fused.features, st.state = box_view, box_state

        def dead_end():
            publish_pair()
            return nodes[1].stats['replans'] >= 1 and nodes[1].stats['plans'] >= 2
        assert spin_until(ex, dead_end)
        assert nodes[2].stats['dead_ends'] >= 1 and nodes[2].stats['replan_requests'] == 1
        assert spin_until(ex, lambda: any(s.state == MissionStatus.REPLANNING for s in got['status']))
        assert nodes[1].observed is not None  # the observed memory reached the global planner
    finally:
        for n in nodes + [probe]:
            ex.remove_node(n)
            n.destroy_node()


def test_local_planner_pairs_fused_features_with_the_state_of_their_stamp(ros):
    """Fused features taken before their state wait for it; the planner never mixes stamps."""
    node = LocalPlannerNode(context=ros)
    seen = []
    node.planner.update = lambda leader, *rest: seen.append(leader.copy()) or node.planner.__class__.update(
        node.planner, leader, *rest)

    def stamped(msg, t):
        msg.header.stamp.sec, msg.header.stamp.nanosec = int(t), int(round((t % 1) * 1e9))
        return msg

    def state(t, x):
        st = FormationState()
        st.state = [x, 0.0, 0.3 * x, -1.3, 0.75, 0.0, -1.3, -0.75, 0.0]
        st.covariance = (np.eye(9) * 1e-4).ravel().tolist()
        return stamped(st, t)

    def fused(t):
        msg = FeatureObservations()
        msg.header.frame_id = 'robot0/base_link'
        msg.features = feature_msgs_from_set(segment_lines([(-4.0, 1.475, 5.0, 1.475)]))
        return stamped(msg, t)
    try:
        node.on_state(state(0.75, 0.0))
        node.on_fused_features(fused(1.0))                # before its state: waits
        assert node.stats['features_before_state'] == 1 and not seen
        node.on_state(state(1.0, 1.0))                    # its state: the cycle runs with it
        assert len(seen) == 1 and seen[0][0] == 1.0 and seen[0][2] == pytest.approx(0.3)
        node.on_state(state(1.25, 2.0))
        node.on_fused_features(fused(1.25))               # after its state: at once, with it
        assert len(seen) == 2 and seen[1][0] == 2.0
        node.on_fused_features(fused(1.5))                # its state is lost ...
        node.on_fused_features(fused(1.75))               # ... the next features replace it
        node.on_state(state(1.75, 3.0))
        assert [s[0] for s in seen] == [1.0, 2.0, 3.0] and node.stats['skipped_unpaired'] == 1
        node.on_fused_features(fused(1.5))                # older than the last state, its own lost: dropped
        assert len(seen) == 3 and node.stats['skipped_unpaired'] == 2 and node.pending is None
        node.on_fused_features(fused(1.0))                # late, but its state is still kept: paired
        assert len(seen) == 4 and seen[3][0] == 1.0
        published = []
        node.diag_pub.publish = published.append
        node.on_diagnostics_timer()                       # the cycle and each of its stages, 4 cycles
        values = {kv.key: float(kv.value) for kv in published[0].status[0].values
                  if kv.key.endswith(('_ms_median', '_ms_p99'))}
        stages = ('local_map', 'fov', 'gate_cost', 'plan')
        assert set(values) == {'cycle_ms_median', 'cycle_ms_p99'} | {
            f'stage_{s}_ms_{q}' for s in stages for q in ('median', 'p99')}
        # each stage of a cycle takes at most the cycle, so its median is at most the cycle's (order statistics)
        assert all(0 < values[f'stage_{s}_ms_median'] <= values['cycle_ms_median'] + 0.01 for s in stages)
    finally:
        node.destroy_node()


def test_a_leader_that_gets_nowhere_with_a_local_path_asks_for_a_replan(ros):
    """core/progress.py in the node: the leader stands in an open corridor with a local path in front of
    it (loop_250m's box: a path it cannot drive); after stall_time the local planner publishes its
    memory and a replan request, once per stall_time, and says so in its status; not with the goal in view."""
    from rclpy.parameter import Parameter
    node = LocalPlannerNode(context=ros, parameter_overrides=[Parameter('stall_time', value=1.0),
                                                              Parameter('replan_cooldown', value=0.0)])
    node.planner.set_global_path(np.column_stack([np.arange(0.0, 20.0, 0.1), np.zeros(200)]))
    statuses = []
    node.publish_status = lambda state, reason, target: statuses.append((state, reason))
    st = FormationState()
    st.state = [2.5, 0.0, 0.0, -1.3, 0.75, 0.0, -1.3, -0.75, 0.0]
    st.covariance = (np.eye(9) * 1e-4).ravel().tolist()
    fused = FeatureObservations()
    fused.header.frame_id = 'robot0/base_link'
    fused.features = feature_msgs_from_set(segment_lines([(-4.0, 1.475, 5.0, 1.475), (-4.0, -1.475, 5.0, -1.475)]))
    sent = [0]

    def stand(seconds):
        """Feed the standing leader's state and view every 0.1 s for ``seconds``; return the cycle times."""
        times, t0 = [], time.monotonic()
        while time.monotonic() - t0 < seconds:
            sent[0] += 1
            for msg in (st, fused):
                msg.header.stamp.sec, msg.header.stamp.nanosec = sent[0] // 4, (sent[0] % 4) * 250_000_000
            node.on_state(st)
            node.on_fused_features(fused)
            times.append(time.monotonic())
            time.sleep(0.1)
        return times
    try:
        cycle_times = stand(3.0)
        assert node.stats['cycles'] == sent[0] and (MissionStatus.EXECUTING, 'local path') in statuses
        # One stall per full second of standing (re-anchored at each): 2 (or, with slow first cycles, fewer
        # seconds spanned: at most as many as whole seconds between the first and the last cycle).
        span = cycle_times[-1] - cycle_times[0]
        assert 2 <= node.stats['stall_replans'] <= int(span), (node.stats['stall_replans'], span)
        assert node.stats['replan_requests'] == node.stats['stall_replans']
        assert (MissionStatus.REPLANNING, 'no progress for 1 s') in statuses
        # With the goal inside the local map (3 m ahead; the map's half side is 5 m): no stall replan.
        stalls = node.stats['stall_replans']
        node.planner.set_global_path(np.column_stack([np.arange(0.0, 3.05, 0.1), np.zeros(31)]))
        stand(1.5)
        assert node.stats['stall_replans'] == stalls
    finally:
        node.destroy_node()


@pytest.mark.parametrize('name,value', [('search_decimation', 0), ('search_decimation', 9), ('path_band', 0.0)])
def test_local_planner_refuses_a_bad_search_setting_naming_it(ros, name, value):
    from formation_control.node_runtime import ConfigError
    from rclpy.parameter import Parameter
    with pytest.raises(ConfigError, match='search_decimation in \\[1, 8\\], path_band > 0'):
        LocalPlannerNode(context=ros, parameter_overrides=[Parameter(name, value=value)])
