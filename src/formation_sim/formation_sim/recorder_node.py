"""Record every topic of the running system into an MCAP file (ros2msg schemas, CDR).

rosbag2 is not on PyPI; this node fills in for `ros2 bag record -a -s mcap`:
it discovers topics periodically, subscribes to each in raw (serialized CDR)
form with a QoS compatible with its publishers, and writes the bytes as they
arrive with the standard ROS 2 schemas, so Foxglove Studio opens the file.
"""
from __future__ import annotations

import pathlib
import sys

import rclpy
from mcap.writer import CompressionType, Writer
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from formation_sim.topic_tap import TopicTap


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
        self._schemas: dict[str, int] = {}
        self.messages = 0
        self._tap = TopicTap(self, set(self.get_parameter('exclude').value), self.open_channel, self.on_message)

    def open_channel(self, topic: str, type_name: str, schema: str) -> int:
        """Register the topic's MCAP channel (and its type's schema once)."""
        if type_name not in self._schemas:
            self._schemas[type_name] = self._writer.register_schema(
                name=type_name.replace('/msg/', '/'), encoding='ros2msg', data=schema.encode())
        return self._writer.register_channel(topic=topic, message_encoding='cdr', schema_id=self._schemas[type_name])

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
