"""MCAP recording (core/mcap_schema.py): ros2msg schemas with their dependencies, readable back."""
import io
import re

import pytest

import mcap.writer as mcap_writer  # pinned in tooling/requirements.txt
from ament_index_python.packages import get_package_share_directory  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402

from formation_sim.core.mcap_schema import SEPARATOR, ros2msg_schema  # noqa: E402

BUILTIN = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16', 'int32', 'uint32',
           'int64', 'uint64', 'string', 'wstring'}


def _sections(schema: str) -> dict[str, str]:
    """Split a ros2msg schema into {type: text}; the root is ''."""
    parts = schema.split(SEPARATOR + '\n')
    out = {'': parts[0]}
    for part in parts[1:]:
        head, _, body = part.partition('\n')
        assert head.startswith('MSG: '), head
        out[head[5:]] = body
    return out


def _used_types(text: str, package: str) -> set[str]:
    used = set()
    for line in text.splitlines():
        tokens = line.split('#', 1)[0].split()
        if len(tokens) < 2 or '=' in tokens[1]:
            continue
        base = re.sub(r'(<=\d+)?(\[[^\]]*\])?$', '', tokens[0])
        if base in BUILTIN:
            continue
        used.add('std_msgs/Header' if base == 'Header' else base if '/' in base else f'{package}/{base}')
    return used


@pytest.mark.parametrize('type_name', ['nav_msgs/msg/Odometry', 'formation_msgs/msg/FormationState',
                                       'formation_msgs/msg/RiskMap', 'sensor_msgs/msg/LaserScan'])
def test_schema_lists_every_dependent_type(type_name):
    schema = ros2msg_schema(type_name, get_package_share_directory)
    sections = _sections(schema)
    package = type_name.split('/')[0]
    closure, pending = set(), [(package, sections[''])]
    while pending:
        pkg, text = pending.pop()
        for dep in _used_types(text, pkg):
            assert dep in sections, f'{type_name}: {dep} used but has no MSG section'
            if dep not in closure:
                closure.add(dep)
                pending.append((dep.split('/')[0], sections[dep]))
    assert set(sections) - {''} == closure  # nothing missing, nothing extra
    if type_name == 'nav_msgs/msg/Odometry':
        assert {'std_msgs/Header', 'builtin_interfaces/Time', 'geometry_msgs/PoseWithCovariance',
                'geometry_msgs/Quaternion', 'geometry_msgs/TwistWithCovariance'} <= closure


def test_mcap_of_a_few_messages_reads_back():
    from nav_msgs.msg import Odometry
    from std_msgs.msg import UInt32
    buffer = io.BytesIO()
    writer = mcap_writer.Writer(buffer)
    writer.start(profile='ros2', library='test')
    channels = {}
    for topic, type_name in [('/robot0/ground_truth', 'nav_msgs/msg/Odometry'), ('/sim/collisions', 'std_msgs/msg/UInt32')]:
        schema_id = writer.register_schema(name=type_name.replace('/msg/', '/'), encoding='ros2msg',
                                           data=ros2msg_schema(type_name, get_package_share_directory).encode())
        channels[topic] = writer.register_channel(topic=topic, message_encoding='cdr', schema_id=schema_id)
    sent = []
    for k in range(3):
        odom = Odometry()
        odom.header.frame_id = 'map'
        odom.header.stamp.sec = k
        odom.pose.pose.position.x = 0.5 * k
        sent.append(odom)
        writer.add_message(channel_id=channels['/robot0/ground_truth'], log_time=k * 10**9,
                           data=serialize_message(odom), publish_time=k * 10**9)
    writer.add_message(channel_id=channels['/sim/collisions'], log_time=5, data=serialize_message(UInt32(data=7)),
                       publish_time=5)
    writer.finish()
    buffer.seek(0)
    reader = make_reader(buffer)
    summary = reader.get_summary()
    assert summary.statistics.message_count == 4
    schemas = {s.name: s for s in summary.schemas.values()}
    assert set(schemas) == {'nav_msgs/Odometry', 'std_msgs/UInt32'}
    assert schemas['nav_msgs/Odometry'].encoding == 'ros2msg'
    assert 'MSG: builtin_interfaces/Time' in schemas['nav_msgs/Odometry'].data.decode()
    got = [(channel.topic, message.data) for _, channel, message in reader.iter_messages()]
    odoms = [deserialize_message(data, Odometry) for topic, data in got if topic == '/robot0/ground_truth']
    assert [o.pose.pose.position.x for o in odoms] == [0.0, 0.5, 1.0]
    assert [o.header.stamp.sec for o in odoms] == [0, 1, 2]
    assert deserialize_message([d for t, d in got if t == '/sim/collisions'][0], UInt32).data == 7
