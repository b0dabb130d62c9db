"""Live view: every topic of the running system on a Foxglove WebSocket server (off by default).

    ros2 run formation_sim live_view --ros-args -p port:=8765     # then Foxglove: ws://127.0.0.1:8765

The same tap as the recorder (topic_tap.py): topics are discovered every second, subscribed in
raw CDR form and forwarded unchanged on channels with the standard ros2msg schemas, so Foxglove
decodes them like a rosbridge/foxglove_bridge stream. The server binds 127.0.0.1 unless `host`
says otherwise (issue 8: every server the project opens is local by default). Needs the
foxglove-sdk wheel (tooling/requirements.txt); messages are stamped with the node's (sim) clock.
"""
from __future__ import annotations

import ipaddress

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from formation_control.node_runtime import ConfigError, run_node
from formation_sim.topic_tap import TopicTap


class LiveView(Node):
    """Forward every topic to a Foxglove WebSocket server."""

    def __init__(self) -> None:
        super().__init__('live_view')
        host = self.declare_parameter('host', '127.0.0.1', ParameterDescriptor(
            description='address the WebSocket server binds (loopback by default)')).value
        port = self.declare_parameter('port', 8765, ParameterDescriptor(
            description='WebSocket port; 0 = any free port (printed at start)')).value
        exclude = self.declare_parameter('exclude', ['/rosout', '/parameter_events'], ParameterDescriptor(
            description='topics not to forward')).value
        try:
            ipaddress.ip_address(str(host))
        except ValueError:
            raise ConfigError(f'parameter host must be an IP address, got {host!r}') from None
        if not isinstance(port, int) or not 0 <= port <= 65535:
            raise ConfigError(f'parameter port must be 0..65535, got {port!r}')
        try:
            import foxglove
        except ImportError:
            raise ConfigError('live_view needs the foxglove-sdk package (pip install -r tooling/requirements.txt)') from None
        self._foxglove = foxglove
        try:
            self.server = foxglove.start_server(name='formation', host=str(host), port=int(port))
        except Exception as exc:  # noqa: BLE001 - the SDK raises its own error types (port in use, ...)
            raise ConfigError(f'cannot start the WebSocket server on {host}:{port}: {exc}') from None
        self.forwarded = 0
        self._tap = TopicTap(self, set(exclude), self.open_channel, self.on_message)
        self.get_logger().info(f'Foxglove WebSocket server on ws://{host}:{self.server.port}')
        print(f'live_view: ws://{host}:{self.server.port}', flush=True)

    def open_channel(self, topic: str, type_name: str, schema: str):
        """Create the topic's channel with its ros2msg schema."""
        fox = self._foxglove
        return fox.Channel(topic, message_encoding='cdr',
                           schema=fox.Schema(name=type_name.replace('/msg/', '/'), encoding='ros2msg',
                                             data=schema.encode()))

    def on_message(self, channel, data: bytes) -> None:
        """Forward one serialized message, stamped with the node's clock."""
        channel.log(bytes(data), log_time=self.get_clock().now().nanoseconds)
        self.forwarded += 1

    def destroy_node(self) -> None:
        self.server.stop()
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    """Serve until interrupted; a bad parameter or a busy port exits 2 with one line."""
    run_node('live_view', LiveView, args)


if __name__ == '__main__':
    main()
