"""Record every topic of the running system into an MCAP file (ros2msg schemas, CDR).

rosbag2 is not on PyPI; this node fills in for `ros2 bag record -a -s mcap`:
it discovers topics periodically, subscribes to each in raw (serialized CDR)
form with a QoS compatible with its publishers, and writes the bytes as they
arrive with the standard ROS 2 schemas, so Foxglove Studio opens the file.
"""
from __future__ import annotations

import importlib
import pathlib
import sys

import rclpy
from ament_index_python.packages import get_package_share_directory
from mcap.writer import CompressionType, Writer
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from formation_sim.core.mcap_schema import ros2msg_schema

DISCOVERY_PERIOD = 1.0  # how often new topics are looked for [s, wall]


def get_message_class(type_name: str) -> type:
    """Return the message class of 'pkg/msg/Name'."""
    package, kind, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.{kind}'), name)


class Recorder(Node):
    """Subscribe to every topic raw and write it to MCAP."""

    def __init__(self) -> None:
        super().__init__('recorder')
        self.declare_parameter('output', 'results/recording.mcap',
                               ParameterDescriptor(description='MCAP file to write'))
        self.declare_parameter('exclude', ['/rosout', '/parameter_events'],
                               ParameterDescriptor(description='Topics not to record'))
        path = pathlib.Path(str(self.get_parameter('output').value))
        path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(path, 'wb')
        self._writer = Writer(self._file, compression=CompressionType.NONE)
        self._writer.start(profile='ros2', library='formation_sim recorder')
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self._subs = []
        self.messages = 0
        self._exclude = set(self.get_parameter('exclude').value)
        self.create_timer(DISCOVERY_PERIOD, self.discover_topics)

    def discover_topics(self) -> None:
        """Subscribe to topics that appeared since the last look."""
        for topic, types in self.get_topic_names_and_types():
            if topic in self._channels or topic in self._exclude or not types:
                continue
            type_name = types[0]
            try:
                msg_class = get_message_class(type_name)
                schema = ros2msg_schema(type_name, get_package_share_directory)
            except (ImportError, OSError, ValueError) as exc:
                self.get_logger().warning(f'not recording {topic} ({type_name}): {exc}')
                self._channels[topic] = -1
                continue
            if type_name not in self._schemas:
                self._schemas[type_name] = self._writer.register_schema(
                    name=type_name.replace('/msg/', '/'), encoding='ros2msg', data=schema.encode())
            channel = self._writer.register_channel(topic=topic, message_encoding='cdr',
                                                    schema_id=self._schemas[type_name])
            self._channels[topic] = channel
            self._subs.append(self.create_subscription(
                msg_class, topic, lambda data, c=channel: self.on_message(c, data), self._qos_for(topic), raw=True))

    def _qos_for(self, topic: str) -> QoSProfile:
        """Return a QoS that matches every current publisher of topic."""
        infos = self.get_publishers_info_by_topic(topic)
        latched = infos and all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
        reliable = infos and all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
        return QoSProfile(depth=50,
                          reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)

    def on_message(self, channel: int, data: bytes) -> None:
        """Write one serialized message, stamped with the current (sim) time."""
        now = self.get_clock().now().nanoseconds
        self._writer.add_message(channel_id=channel, log_time=now, data=data, publish_time=now)
        self.messages += 1

    def close(self) -> None:
        """Finish the MCAP file (summary and index)."""
        self._writer.finish()
        self._file.close()


def main(args: list[str] | None = None) -> None:
    """Record until interrupted."""
    rclpy.init(args=args)
    node = None
    try:
        node = Recorder()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except OSError as exc:
        print(f'recorder: {exc}', file=sys.stderr)
        sys.exit(2)
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()


if __name__ == '__main__':
    main()
