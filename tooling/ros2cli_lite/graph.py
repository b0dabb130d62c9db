"""A short-lived hidden rclpy node for graph queries (the CLI has no daemon)."""
from __future__ import annotations

import contextlib
import os
import time
from typing import Any, Callable, Iterator

# Seconds the CLI spins to discover the graph before answering. ros2cli
# without its daemon spins 0.5 s, but with the loopback Fast DDS profile a new
# participant measured 0-2.7 s before it saw a running node's endpoints
# (uniform-looking, like a 3 s builtin heartbeat period), so wait longer.
DEFAULT_SPIN_TIME = 3.0


@contextlib.contextmanager
def cli_node(suffix: str) -> Iterator[Any]:
    """Yield a hidden node ``_ros2cli_<suffix>_<pid>``; shut rclpy down on exit."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    context = rclpy.Context()
    rclpy.init(args=[], context=context, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = None
    try:
        node = rclpy.create_node(f'_ros2cli_{suffix}_{os.getpid()}', context=context,
                                 start_parameter_services=False)
        node.executor_ = SingleThreadedExecutor(context=context)
        node.executor_.add_node(node)
        yield node
    finally:
        if node is not None:
            node.executor_.shutdown()
            node.destroy_node()
        with contextlib.suppress(Exception):
            rclpy.shutdown(context=context)


def spin_for(node: Any, seconds: float) -> None:
    """Spin the node's executor for a wall-clock duration."""
    deadline = time.monotonic() + seconds
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            return
        node.executor_.spin_once(timeout_sec=min(left, 0.1))


def spin_until(node: Any, predicate: Callable[[], bool], timeout: float | None,
               period: float = 0.1) -> bool:
    """Spin until predicate() is true or timeout [s] (None: forever) passes."""
    deadline = None if timeout is None else time.monotonic() + timeout
    while not predicate():
        if deadline is not None and time.monotonic() >= deadline:
            return predicate()
        node.executor_.spin_once(timeout_sec=period)
    return True


def discover(node: Any, spin_time: float, snapshot: Callable[[], Any],
             done: Callable[[Any], bool] | None = None) -> Any:
    """Spin for spin_time (or until done(snapshot)) and return the last graph snapshot.

    Discovery has no "complete" signal, so a listing spins the whole time, like
    ros2cli without its daemon.
    """
    deadline = time.monotonic() + spin_time
    while True:
        value = snapshot()
        if done is not None and done(value):
            return value
        left = deadline - time.monotonic()
        if left <= 0:
            return value
        node.executor_.spin_once(timeout_sec=min(left, 0.05))


def is_hidden_name(name: str) -> bool:
    """Return True if any token of a ROS name starts with '_' (hidden)."""
    return any(token.startswith('_') for token in name.split('/') if token)
