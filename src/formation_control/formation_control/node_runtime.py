"""The one `main()` every node of the stack runs through, and the startup error it honours.

formation_control is the package every other formation package already
depends on, so the shared runtime lives here. `run_node` checks the params
files, initialises rclpy, builds the node and spins it; any error raised while
the node is being built (a bad parameter, file or world) prints ONE line on
stderr and exits with code 2, without a traceback. Errors after start-up are
real bugs and propagate.
"""
from __future__ import annotations

import os
import sys
import time
from typing import Callable

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

STARTUP_ERROR_EXIT_CODE = 2
_imports_done_s = float('nan')  # set by run_node: the node module and its imports are loaded by then [s]


def seconds_since_process_start() -> float:
    """Return the wall time since this process started [s] (Linux /proc; NaN where unavailable).

    Issue 8 asks a restarted node to be back within 2 s of its restart: this is the clock that
    counts from the restart, the interpreter's start-up and imports included.
    """
    try:
        with open('/proc/self/stat', encoding='ascii') as handle:
            ticks = int(handle.read().rsplit(')', 1)[1].split()[19])
        return time.clock_gettime(time.CLOCK_BOOTTIME) - ticks / os.sysconf('SC_CLK_TCK')
    except (OSError, ValueError, IndexError, AttributeError):
        return float('nan')


class StartupTimeline:
    """Seconds from the process start to a node's first events, logged once when the last one happens.

    A restart's delay has parts (imports, node construction, discovery, the first clock tick, the first
    input): the one line names which part took the time.
    """

    def __init__(self, node: Node, events: tuple[str, ...]) -> None:
        self._node, self._events = node, events
        self.marks: dict[str, float] = {'imports': _imports_done_s, 'node_built': seconds_since_process_start()}
        self.logged = False

    def mark(self, event: str) -> None:
        """Note the first time event happens; log the timeline once every event has."""
        if event in self.marks:
            return
        self.marks[event] = seconds_since_process_start()
        if not self.logged and all(e in self.marks for e in self._events):
            self.logged = True
            parts = ', '.join(f'{k} {v:.2f} s' for k, v in self.marks.items())
            self._node.get_logger().info(f'startup after process start: {parts}')


class ConfigError(ValueError):
    """A bad parameter or file: the node stops at start with one line on stderr."""


def one_line(exc: BaseException) -> str:
    """Return an exception's message folded onto one line."""
    return ' '.join(str(exc).split()) or type(exc).__name__


def params_file_problem(path: str) -> str:
    """Return why a ROS params file is unusable ('' if it looks fine): missing, bad YAML, bad layout."""
    import yaml
    try:
        with open(path, encoding='utf-8') as handle:
            content = yaml.safe_load(handle)
    except OSError as exc:
        return exc.strerror or 'cannot be read'
    except yaml.YAMLError as exc:
        return f'invalid YAML ({str(exc).splitlines()[0]})'
    if not isinstance(content, dict) or not all(
            isinstance(v, dict) and isinstance(v.get('ros__parameters'), dict) for v in content.values()):
        return 'expected "<node or /**>: ros__parameters: {...}"'
    return ''


def _fail(name: str, message: str) -> None:
    print(f'{name}: {message}', file=sys.stderr)
    sys.exit(STARTUP_ERROR_EXIT_CODE)


def run_node(name: str, factory: Callable[[], Node], args: list[str] | None = None) -> None:
    """Spin the node built by factory until shutdown; a start-up error exits 2 with one line."""
    global _imports_done_s
    _imports_done_s = seconds_since_process_start()
    argv = sys.argv if args is None else args
    for flag, value in zip(argv[:-1], argv[1:]):
        if flag == '--params-file':
            problem = params_file_problem(value)
            if problem:
                _fail(name, f'parameter file {value}: {problem}')
    try:
        rclpy.init(args=args)
    except Exception as exc:  # noqa: BLE001 - rcl reports bad arguments / params files this way
        _fail(name, f'bad arguments or parameter file: {one_line(exc)}')
    node = None
    code = 0
    try:
        node = factory()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as exc:  # noqa: BLE001 - ConfigError, parameter type errors, bad files at start
        if node is not None:
            raise
        detail = one_line(exc) if isinstance(exc, ConfigError) else f'{type(exc).__name__}: {one_line(exc)}'
        print(f'{name}: {detail}', file=sys.stderr)
        code = STARTUP_ERROR_EXIT_CODE
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.try_shutdown()
    if code:
        sys.exit(code)
