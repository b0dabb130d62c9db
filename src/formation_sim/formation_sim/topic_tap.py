"""Subscribe to every topic of the running system in raw (CDR) form: the recorder's and the live view's tap.

Every DISCOVERY_PERIOD the tap looks for topics it has not seen, resolves each type's
message class and its ros2msg schema text (core/mcap_schema.py), asks its owner for a sink
(`open_sink(topic, type_name, schema_text)`; None = skip the topic) and subscribes with a QoS
compatible with every current publisher; each serialized message goes to
`on_message(sink, data)`. One implementation for both the MCAP recorder and the Foxglove
WebSocket live view.
"""
from __future__ import annotations

import importlib
from typing import Any, Callable

from ament_index_python.packages import get_package_share_directory
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from formation_sim.core.mcap_schema import ros2msg_schema

DISCOVERY_PERIOD = 1.0  # how often new topics are looked for [s, wall]


def get_message_class(type_name: str) -> type:
    """Return the message class of 'pkg/msg/Name'."""
    package, kind, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.{kind}'), name)


def compatible_qos(node: Node, topic: str) -> QoSProfile:
    """Return a QoS that matches every current publisher of topic (latched maps stay latched)."""
    infos = node.get_publishers_info_by_topic(topic)
    latched = infos and all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
    reliable = infos and all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
    return QoSProfile(depth=50,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


class TopicTap:
    """Discover topics on a node and forward their serialized messages to per-topic sinks."""

    def __init__(self, node: Node, exclude: set[str], open_sink: Callable[[str, str, str], Any],
                 on_message: Callable[[Any, bytes], None], clock=None) -> None:
        self.node = node
        self.exclude = set(exclude)
        self.open_sink = open_sink
        self.on_message = on_message
        self.seen: set[str] = set()
        self.subscriptions = []
        node.create_timer(DISCOVERY_PERIOD, self.discover, clock=clock)

    def discover(self) -> None:
        """Subscribe to topics that appeared since the last look."""
        for topic, types in self.node.get_topic_names_and_types():
            if topic in self.seen or topic in self.exclude or not types:
                continue
            self.seen.add(topic)
            type_name = types[0]
            try:
                msg_class = get_message_class(type_name)
                schema = ros2msg_schema(type_name, get_package_share_directory)
            except (ImportError, OSError, ValueError) as exc:
                self.node.get_logger().warning(f'not tapping {topic} ({type_name}): {exc}')
                continue
            sink = self.open_sink(topic, type_name, schema)
            if sink is None:
                continue
            self.subscriptions.append(self.node.create_subscription(
                msg_class, topic, lambda data, s=sink: self.on_message(s, data),
                compatible_qos(self.node, topic), raw=True))
