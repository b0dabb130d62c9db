"""`ros2 topic list|type|info|echo|hz|pub` with ros2cli's syntax and output format."""
from __future__ import annotations

import argparse
import math
import sys
import time
from typing import Any

from ros2cli_lite import msgutil
from ros2cli_lite.cli import make_parser
from ros2cli_lite.errors import CliError
from ros2cli_lite.graph import DEFAULT_SPIN_TIME, cli_node, discover, is_hidden_name, spin_for, spin_until

# How long `pub --once` waits for matched readers to acknowledge [s].
ACK_TIMEOUT = 5.0
# Seconds between `ros2 topic hz` reports (ros2cli prints once per second).
HZ_PRINT_PERIOD = 1.0
# Default window of `ros2 topic hz` [messages] (ros2cli: 10000).
HZ_DEFAULT_WINDOW = 10000
# Default string/array truncation of `ros2 topic echo` [elements] (ros2cli: 128).
ECHO_TRUNCATE_LENGTH = 128


def _resolve(topic: str) -> str:
    return topic if topic.startswith('/') else '/' + topic


def _add_qos_arguments(parser: argparse.ArgumentParser, verb: str) -> None:
    parser.add_argument('--qos-profile', choices=['system_default', 'sensor_data', 'services_default',
                                                   'parameters', 'parameter_events', 'action_status_default'],
                        help=f'Quality of service preset profile to {verb} with')
    parser.add_argument('--qos-depth', type=int, help=f'Queue size setting to {verb} with')
    parser.add_argument('--qos-history', choices=['system_default', 'keep_last', 'keep_all'],
                        help=f'History of samples setting to {verb} with')
    parser.add_argument('--qos-reliability', choices=['system_default', 'reliable', 'best_effort'],
                        help=f'Quality of service reliability setting to {verb} with')
    parser.add_argument('--qos-durability', choices=['system_default', 'transient_local', 'volatile'],
                        help=f'Quality of service durability setting to {verb} with')


def _apply_qos_overrides(profile: Any, args: argparse.Namespace) -> Any:
    """Return profile with the user's --qos-* settings applied on top."""
    from rclpy.qos import (QoSDurabilityPolicy, QoSHistoryPolicy, QoSPresetProfiles, QoSProfile,
                           QoSReliabilityPolicy)
    if args.qos_profile:
        preset = QoSPresetProfiles.get_from_short_key(args.qos_profile)
        profile = QoSProfile(history=preset.history, depth=preset.depth, reliability=preset.reliability,
                             durability=preset.durability)
    if args.qos_history:
        profile.history = QoSHistoryPolicy.get_from_short_key(args.qos_history)
    if args.qos_depth is not None:
        profile.depth = args.qos_depth
    if args.qos_reliability:
        profile.reliability = QoSReliabilityPolicy.get_from_short_key(args.qos_reliability)
    if args.qos_durability:
        profile.durability = QoSDurabilityPolicy.get_from_short_key(args.qos_durability)
    return profile


def choose_qos(node: Any, topic: str) -> Any:
    """Return a QoS that matches every publisher of topic (ros2cli's choose_qos)."""
    from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy
    profile = QoSProfile(depth=10)
    infos = node.get_publishers_info_by_topic(topic)
    if not infos:
        return profile
    reliable = sum(i.qos_profile.reliability == QoSReliabilityPolicy.RELIABLE for i in infos)
    transient = sum(i.qos_profile.durability == QoSDurabilityPolicy.TRANSIENT_LOCAL for i in infos)
    if reliable == len(infos):
        profile.reliability = QoSReliabilityPolicy.RELIABLE
    else:
        if reliable:
            print('Some, but not all, publishers are offering QoSReliabilityPolicy.RELIABLE. Falling back '
                  'to QoSReliabilityPolicy.BEST_EFFORT as it will connect to all publishers', file=sys.stderr)
        profile.reliability = QoSReliabilityPolicy.BEST_EFFORT
    if transient == len(infos):
        profile.durability = QoSDurabilityPolicy.TRANSIENT_LOCAL
    else:
        if transient:
            print('Some, but not all, publishers are offering QoSDurabilityPolicy.TRANSIENT_LOCAL. Falling '
                  'back to QoSDurabilityPolicy.VOLATILE as it will connect to all publishers', file=sys.stderr)
        profile.durability = QoSDurabilityPolicy.VOLATILE
    return profile


def _topic_types(node: Any, topic: str) -> list[str]:
    return next((types for name, types in node.get_topic_names_and_types() if name == topic), [])


def _wait_for_type(node: Any, topic: str, type_name: str | None) -> type:
    """Return the message class of topic: given, or inferred from the graph (waits like ros2cli)."""
    if type_name:
        return msgutil.import_type(type_name)
    spin_until(node, lambda: bool(_topic_types(node, topic)), timeout=DEFAULT_SPIN_TIME, period=0.05)
    if not _topic_types(node, topic):
        print(f'WARNING: topic [{topic}] does not appear to be published yet', file=sys.stderr, flush=True)
        spin_until(node, lambda: bool(_topic_types(node, topic)), timeout=None)
    types = _topic_types(node, topic)
    if len(types) > 1:
        raise CliError(f"Cannot echo topic '{topic}', as it contains more than one type: [{', '.join(types)}]")
    return msgutil.import_type(types[0])


def _list(args: argparse.Namespace) -> int:
    with cli_node('topic') as node:
        topics = discover(node, args.spin_time, lambda: sorted(
            (n, tuple(t)) for n, t in node.get_topic_names_and_types()))
    if not args.include_hidden_topics:
        topics = [(n, t) for n, t in topics if not is_hidden_name(n)]
    if args.count_topics:
        print(len(topics))
        return 0
    for name, types in topics:
        print(f'{name} [{", ".join(types)}]' if args.show_types else name)
    return 0


def _type(args: argparse.Namespace) -> int:
    topic = _resolve(args.topic_name)
    with cli_node('topic') as node:
        types = discover(node, args.spin_time, lambda: _topic_types(node, topic), done=bool)
    if not types:
        raise CliError(f"Unknown topic '{topic}'")
    for name in types:
        print(name)
    return 0


def _info(args: argparse.Namespace) -> int:
    topic = _resolve(args.topic_name)
    with cli_node('topic') as node:
        types = discover(node, args.spin_time, lambda: _topic_types(node, topic), done=bool)
        if not types:
            raise CliError(f"Unknown topic '{topic}'")
        # A participant's endpoints arrive within a few hundred ms; spin a little more for the counts.
        spin_for(node, 0.5)
        end = '\n\n' if args.verbose else '\n'
        print('Type: %s' % ', '.join(types), end=end)
        print('Publisher count: %d' % node.count_publishers(topic), end=end)
        if args.verbose:
            for info in node.get_publishers_info_by_topic(topic):
                print(info, end=end)
        print('Subscription count: %d' % node.count_subscribers(topic), end=end)
        if args.verbose:
            for info in node.get_subscriptions_info_by_topic(topic):
                print(info, end=end)
    return 0


def _echo(args: argparse.Namespace) -> int:
    topic = _resolve(args.topic_name)
    truncate = None if args.full_length else args.truncate_length
    fields = args.field.split('.') if args.field else []
    filter_fn = None
    if args.filter_expr:
        try:
            code = compile(args.filter_expr, '<filter>', 'eval')
        except SyntaxError as exc:
            raise CliError(f'Invalid filter expression: {exc.msg}') from None
        filter_fn = lambda m: eval(code, {'math': math}, {'m': m})  # noqa: E731  (user's own expression)
    with cli_node('echo') as node:
        cls = _wait_for_type(node, topic, args.message_type)
        if not args.message_type:
            spin_until(node, lambda: node.count_publishers(topic) > 0, timeout=0.5, period=0.05)
        qos = _apply_qos_overrides(choose_qos(node, topic), args)
        state = {'done': False, 'error': None}

        def message_callback(msg: Any) -> None:
            if state['done']:
                return
            value = msg
            for name in fields:
                if not hasattr(value, 'get_fields_and_field_types') or \
                        name not in value.get_fields_and_field_types():
                    owner = msgutil.type_name_of(value) if msgutil.is_message(value) else type(value).__name__
                    state['error'] = f"Invalid field '{args.field}': '{owner}' has no field '{name}'"
                    state['done'] = True
                    return
                value = getattr(value, name)
            if filter_fn is not None:
                try:
                    if not filter_fn(value):
                        return
                except Exception as exc:  # the user's expression failed on this message
                    state['error'] = f'Filter expression failed: {exc}'
                    state['done'] = True
                    return
            if args.csv:
                text = msgutil.value_to_csv(value, truncate, args.no_arr, args.no_str) + '\n'
            else:
                text = msgutil.value_to_yaml(value, truncate, args.no_arr, args.no_str, args.flow_style) + '---\n'
            sys.stdout.write(text)
            sys.stdout.flush()
            if args.once:
                state['done'] = True

        node.create_subscription(cls, topic, message_callback, qos)
        spin_until(node, lambda: state['done'], timeout=None)
    if state['error']:
        raise CliError(state['error'])
    return 0


def _hz(args: argparse.Namespace) -> int:
    from rclpy.qos import qos_profile_sensor_data
    topic = _resolve(args.topic_name)
    stamps: list[float] = []  # arrival times [s] of the last window+1 messages (wall clock, like ros2cli)
    received = [0]
    with cli_node('hz') as node:
        cls = _wait_for_type(node, topic, args.message_type)

        def message_callback(_msg: Any) -> None:
            received[0] += 1
            stamps.append(time.monotonic())
            del stamps[:-(args.window + 1)]

        node.create_subscription(cls, topic, message_callback, qos_profile_sensor_data, raw=True)
        reported = 0
        while True:
            spin_for(node, HZ_PRINT_PERIOD)
            if len(stamps) < 2:
                continue
            if received[0] == reported:
                print('no new messages', flush=True)
                continue
            reported = received[0]
            deltas = [b - a for a, b in zip(stamps[:-1], stamps[1:])]
            n = len(deltas)
            mean = sum(deltas) / n
            rate = 1.0 / mean if mean > 0 else 0.0
            std_dev = math.sqrt(sum((d - mean) ** 2 for d in deltas) / n)
            print('average rate: %.3f\n\tmin: %.3fs max: %.3fs std dev: %.5fs window: %s'
                  % (rate, min(deltas), max(deltas), std_dev, n + 1), flush=True)


def _pub(args: argparse.Namespace) -> int:
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    topic = _resolve(args.topic_name)
    cls = msgutil.import_type(args.message_type)
    values = msgutil.parse_yaml_dict(args.values)
    msgutil.fill_message(cls, values)  # validate before touching DDS
    times = 1 if args.once else args.times
    wait_matching = args.wait_matching_subscriptions
    if wait_matching is None:
        wait_matching = 1 if times else 0
    qos = _apply_qos_overrides(QoSProfile(depth=1), args)
    with cli_node('pub') as node:
        publisher = node.create_publisher(cls, topic, qos)
        if wait_matching > 0 and publisher.get_subscription_count() < wait_matching:
            print(f'Waiting for at least {wait_matching} matching subscription(s)...', flush=True)
            spin_until(node, lambda: publisher.get_subscription_count() >= wait_matching, timeout=None)
        print('publisher: beginning loop', flush=True)
        count = 0
        period = 1.0 / args.rate if args.rate > 0 else None
        next_time = time.monotonic()
        now = lambda: node.get_clock().now().to_msg()  # noqa: E731
        while True:
            msg = msgutil.fill_message(cls, values, now=now)
            publisher.publish(msg)
            count += 1
            if args.print_nth and count % args.print_nth == 0:
                print('publishing #%d: %r\n' % (count, msg), flush=True)
            if times and count >= times:
                # A reader the writer has matched may not have matched the writer yet;
                # for reliable QoS wait until every matched reader acknowledged.
                if qos.reliability == ReliabilityPolicy.RELIABLE:
                    publisher.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT))
                spin_for(node, args.keep_alive)
                return 0
            if period is None:
                spin_until(node, lambda: False, timeout=None)
            next_time += period
            spin_for(node, max(0.0, next_time - time.monotonic()))


def main(argv: list[str]) -> int:
    """Dispatch the topic verbs."""
    parser = make_parser('ros2 topic', 'Various topic related sub-commands')
    sub = parser.add_subparsers(dest='verb', metavar='Commands')

    lst = sub.add_parser('list', help='Output a list of available topics')
    lst.add_argument('-t', '--show-types', action='store_true', help='Additionally show the topic type')
    lst.add_argument('-c', '--count-topics', action='store_true', help='Only display the number of topics discovered')
    lst.add_argument('--include-hidden-topics', action='store_true', help='Consider hidden topics as well')

    typ = sub.add_parser('type', help='Print a topic\'s type')
    typ.add_argument('topic_name')

    info = sub.add_parser('info', help='Print information about a topic')
    info.add_argument('topic_name', help="Name of the ROS topic to get info (e.g. '/chatter')")
    info.add_argument('-v', '--verbose', action='store_true',
                      help='Prints detailed information like the node name, node namespace, topic type, '
                           'GUID and QoS Profile of the publishers and subscribers to this topic')

    echo = sub.add_parser('echo', help='Output messages from a topic')
    echo.add_argument('topic_name', help="Name of the ROS topic to listen to (e.g. '/chatter')")
    echo.add_argument('message_type', nargs='?', help="Type of the ROS message (e.g. 'std_msgs/msg/String')")
    _add_qos_arguments(echo, 'subscribe')
    echo.add_argument('--csv', action='store_true', help='Output all recursive fields separated by commas')
    echo.add_argument('--field', type=str, help='Echo a selected field of a message (e.g. header.stamp)')
    echo.add_argument('-f', '--full-length', action='store_true',
                      help='Output all elements for arrays, bytes, and string')
    echo.add_argument('-l', '--truncate-length', type=int, default=ECHO_TRUNCATE_LENGTH,
                      help='The length to truncate arrays, bytes, and string to (default: 128)')
    echo.add_argument('--no-arr', action='store_true', help="Don't print array fields of messages")
    echo.add_argument('--no-str', action='store_true', help="Don't print string fields of messages")
    echo.add_argument('--flow-style', action='store_true', help='Print collections in the block style')
    echo.add_argument('--filter', dest='filter_expr', help="Python expression to filter messages, the message is 'm'")
    echo.add_argument('--once', action='store_true', help='Print the first message received and then exit')

    hz = sub.add_parser('hz', help='Print the average publishing rate to screen')
    hz.add_argument('topic_name', help="Name of the ROS topic to listen to (e.g. '/chatter')")
    hz.add_argument('message_type', nargs='?', help=argparse.SUPPRESS)
    hz.add_argument('--window', '-w', type=int, default=HZ_DEFAULT_WINDOW,
                    help='window size, in # of messages, for calculating rate (default: 10000)')

    pub = sub.add_parser('pub', help='Publish a message to a topic')
    pub.add_argument('topic_name', help="Name of the ROS topic to publish to (e.g. '/chatter')")
    pub.add_argument('message_type', help="Type of the ROS message (e.g. 'std_msgs/String')")
    pub.add_argument('values', nargs='?', default='{}',
                     help='Values to fill the message with in YAML format (e.g. "data: Hello World")')
    pub.add_argument('-r', '--rate', metavar='N', type=float, default=1.0, help='Publishing rate in Hz (default: 1)')
    pub.add_argument('-p', '--print', metavar='N', dest='print_nth', type=int, default=1,
                     help='Only print every N-th published message (default: 1)')
    pub.add_argument('-1', '--once', action='store_true', help='Publish one message and exit')
    pub.add_argument('-t', '--times', type=int, default=0, help='Publish this number of times and then exit')
    pub.add_argument('-w', '--wait-matching-subscriptions', type=int, default=None,
                     help='Wait until finding the specified number of matching subscriptions. Defaults to 1 '
                          'when using "-1"/"--once"/"--times", otherwise defaults to 0.')
    pub.add_argument('--keep-alive', metavar='N', type=float, default=0.1,
                     help='Keep publishing node alive for N seconds after the last msg (default: 0.1)')
    _add_qos_arguments(pub, 'publish')

    for verb in (lst, typ, info):
        verb.add_argument('--spin-time', type=float, default=DEFAULT_SPIN_TIME,
                          help='Spin time in seconds to wait for discovery')
    args = parser.parse_args(argv)
    handlers = {'list': _list, 'type': _type, 'info': _info, 'echo': _echo, 'hz': _hz, 'pub': _pub}
    if args.verb is None:
        parser.print_help()
        return 0
    return handlers[args.verb](args)
