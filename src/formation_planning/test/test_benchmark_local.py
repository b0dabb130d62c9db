"""benchmark_local: the local planner's cycle timed on a recording (a small MCAP written here)."""
import json
import os

import numpy as np
import pytest
from mcap.writer import Writer
from rclpy.serialization import serialize_message

from formation_localization.conversions import feature_msgs_from_set
from formation_msgs.msg import FeatureObservations, FormationState
from formation_planning import benchmark_local
from formation_planning.scenes import segment_lines
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path as PathMsg

DOMAIN = int(os.environ.get('FORMATION_PLANNING_TEST_DOMAIN', '113')) + 1  # private DDS domain
CONFIG = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'config', 'local_planner.yaml')
CYCLES = 6


def _stamp(msg, t):
    msg.header.stamp.sec, msg.header.stamp.nanosec = int(t), int(round((t % 1) * 1e9))
    return msg


def _write(path, messages):
    """Write (topic, log time [s], message) as the recorder does (ROS 2 CDR in MCAP)."""
    with open(path, 'wb') as fh:
        w = Writer(fh)
        w.start()
        channels = {}
        for topic, t, msg in messages:
            if topic not in channels:
                name = type(msg).__module__.split('.')[0] + '/msg/' + type(msg).__name__
                schema = w.register_schema(name, 'ros2msg', b'')
                channels[topic] = w.register_channel(topic, 'cdr', schema)
            ns = int(t * 1e9)
            w.add_message(channels[topic], ns, serialize_message(msg), ns)
        w.finish()


def _mission(fused_too=True):
    """A leader driving along a corridor: a global path, then a state and its fused view every 0.25 s."""
    path = PathMsg()
    path.header.frame_id = 'map'
    for x in np.arange(0.0, 20.0, 0.1):
        pose = PoseStamped()
        pose.pose.position.x = float(x)
        path.poses.append(pose)
    out = [('/planning/global_path', 0.0, path)]
    for k in range(CYCLES):
        t = 1.0 + 0.25 * k
        st = FormationState()
        st.state = [0.2 * k, 0.0, 0.0, -1.3, 0.75, 0.0, -1.3, -0.75, 0.0]
        st.covariance = (np.eye(9) * 1e-4).ravel().tolist()
        out.append(('/formation/state', t, _stamp(st, t)))
        if fused_too:
            fused = FeatureObservations()
            fused.header.frame_id = 'robot0/base_link'
            fused.features = feature_msgs_from_set(segment_lines([(-4.0, 1.475, 5.0, 1.475),
                                                                  (-4.0, -1.475, 5.0, -1.475)]))
            out.append(('/formation/fused_features', t + 0.01, _stamp(fused, t)))
    return out


def test_every_paired_cycle_is_timed_per_stage(tmp_path, capsys):
    mcap = tmp_path / 'mission.mcap'
    _write(mcap, _mission())
    code = benchmark_local.main(['--mcap', str(mcap), '--params-file', CONFIG, '--repeats', '2',
                                 '--domain-id', str(DOMAIN), '--out', str(tmp_path / 'out')])
    assert code == 0
    report = json.loads((tmp_path / 'out' / 'local_planner_benchmark.json').read_text())
    assert report['cycles'] == CYCLES and len(report['passes_ms']) == 2
    best = report['best_ms']
    assert set(best) == set(benchmark_local.STAGES)
    for stage, row in best.items():
        assert 0.0 < row['median'] <= row['p90'] <= row['p99'], (stage, row)
    # the stages are consecutive parts of the total, each pass's median of a sum >= no single part's
    for p in report['passes_ms']:
        assert p['total']['median'] >= max(p[s]['median'] for s in ('local_map', 'fov', 'gate_cost', 'plan'))
    assert 'local planner on' in capsys.readouterr().out


def test_a_recording_without_fused_features_is_refused(tmp_path, capsys):
    mcap = tmp_path / 'states_only.mcap'
    _write(mcap, _mission(fused_too=False))
    assert benchmark_local.main(['--mcap', str(mcap), '--domain-id', str(DOMAIN)]) == 2
    assert 'no /formation/fused_features recorded' in capsys.readouterr().err
    assert benchmark_local.main(['--mcap', str(mcap), '--params-file', str(tmp_path / 'missing.yaml')]) == 2
    assert 'missing.yaml: no such file' in capsys.readouterr().err


@pytest.mark.parametrize('values,expected', [([1.0, 2.0, 3.0], 2.0), ([5.0], 5.0)])
def test_summary_medians(values, expected):
    table = benchmark_local.summarise([{'total': v} for v in values])
    assert table['total']['median'] == expected and table['total']['cycles'] == len(values)
    assert 'plan' not in table
