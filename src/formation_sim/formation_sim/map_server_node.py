"""map_server: load the a-priori stochastic map (.npz) and publish it once on /map/features.

Reliable + transient-local depth 1: late subscribers get the map without a republish timer.
"""
from __future__ import annotations


from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from formation_control.node_runtime import ConfigError, run_node
from formation_msgs.msg import StochasticMap as StochasticMapMsg
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from formation_localization.conversions import stochastic_map_to_msg
from formation_localization.core.features import load_map_npz

from formation_sim.paths import resolve_map_path

MAP_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
DIAGNOSTICS_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
DIAGNOSTICS_PERIOD = 1.0  # [s]


class StartupError(ConfigError):
    """A bad parameter or file: the node prints one line and exits non-zero."""


class MapServer(Node):
    """Serve one stochastic map file on /map/features."""

    def __init__(self) -> None:
        super().__init__('map_server')
        self.declare_parameter('world', 'office_door', ParameterDescriptor(
            description='world name; the map is maps/<world>.npz of formation_sim (used when map_file is empty)'))
        self.declare_parameter('map_file', '', ParameterDescriptor(
            description='path of a .npz map written by build_prior_map (overrides world)'))
        self.declare_parameter('frame_id', 'map', ParameterDescriptor(description='frame of the map features'))
        map_file = str(self.get_parameter('map_file').value)
        world = str(self.get_parameter('world').value)
        try:
            path = map_file if map_file else str(resolve_map_path(world))
        except FileNotFoundError as exc:
            raise StartupError(str(exc)) from None
        try:
            stochastic_map, seed, source = load_map_npz(path)
        except (OSError, KeyError, ValueError) as exc:
            raise StartupError(f'map file {path}: {exc}') from None
        msg = stochastic_map_to_msg(stochastic_map)
        msg.header.frame_id = str(self.get_parameter('frame_id').value)
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.seed = int(seed) & 0xFFFFFFFF
        msg.source = source
        self._path, self._count = path, len(stochastic_map.features)
        self._publisher = self.create_publisher(StochasticMapMsg, '/map/features', MAP_QOS)
        self._publisher.publish(msg)
        self._diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS)
        self._timer = self.create_timer(DIAGNOSTICS_PERIOD, self.publish_diagnostics)
        self.get_logger().info(f'serving {self._count} features from {path} ({source}) on /map/features')

    def publish_diagnostics(self) -> None:
        """Publish the served file and feature count."""
        status = DiagnosticStatus(level=DiagnosticStatus.OK, name='map_server', message='map served',
                                  hardware_id='formation_sim')
        status.values = [KeyValue(key='file', value=self._path), KeyValue(key='features', value=str(self._count)),
                         KeyValue(key='subscribers', value=str(self._publisher.get_subscription_count()))]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics.publish(array)


def main(args: list[str] | None = None) -> None:
    """Run the map_server node until shutdown; a bad parameter or file exits 2 with one line on stderr."""
    run_node('map_server', MapServer, args)


if __name__ == '__main__':
    main()
