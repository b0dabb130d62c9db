"""The one `main()` every node of the stack runs through, and the startup error it honours.

formation_control is the package every other formation package already
depends on, so the shared runtime lives here. `run_node` checks the params
files, initialises rclpy, builds the node and spins it; any error raised while
the node is being built (a bad parameter, file or world) prints ONE line on
stderr and exits with code 2, without a traceback. Errors after start-up are
real bugs and propagate.
"""
from __future__ import annotations

import functools
import os
import sys
import threading
import time
from typing import Callable

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

STARTUP_ERROR_EXIT_CODE = 2
_imports_done_s = float('nan')  # set by run_node: the node module and its imports are loaded by then [s]


def seconds_since_process_start(pid: int | str = 'self') -> float:
    """Return the wall time since a process (default: this one) started [s] (Linux /proc; NaN where unavailable).

    Issue 8 asks a restarted node to be back within 2 s of its restart: this is the clock that
    counts from the restart, the interpreter's start-up and imports included.
    """
    try:
        with open(f'/proc/{pid}/stat', encoding='ascii') as handle:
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


MALLOC_TRIM_PERIOD_S = 30.0  # wall time between two malloc_trim(0) calls [s] (README "Soak run")
MALLOC_TRIM_PERIOD_ENV = 'FORMATION_MALLOC_TRIM_PERIOD'  # overrides it; 0 = off


def start_malloc_trim(environ: dict | None = None) -> threading.Thread | None:
    """Return pages glibc keeps after numpy frees its arrays to the OS, every MALLOC_TRIM_PERIOD_S.

    glibc keeps freed heap memory for reuse and gives back only the top of the heap, so a node that
    allocates and frees multi-megabyte arrays every cycle (the planners) shows an RSS that climbs in
    steps although what it uses does not: soak run of session 11, local planner, malloc_stats in use
    flat at 53.9 MB while RSS rose 162 -> 178 MB in 4 minutes; malloc_trim(0) gave 16 MB back and
    the RSS after each trim stayed at 162-169 MB. A daemon thread; ctypes releases the GIL for the
    call. None where there is no glibc or the period is 0.
    """
    env = os.environ if environ is None else environ
    value = env.get(MALLOC_TRIM_PERIOD_ENV, str(MALLOC_TRIM_PERIOD_S))
    try:
        period = float(value)
    except ValueError:
        period = float('nan')
    if not period >= 0.0:
        raise ConfigError(f'environment {MALLOC_TRIM_PERIOD_ENV}: expected seconds >= 0 (0 = off), got {value!r}')
    if period == 0.0 or _malloc_trim() is None:
        return None
    return _every(period, release_freed_heap, 'malloc_trim')


@functools.cache
def _malloc_trim():
    """glibc's malloc_trim, looked up once; None where there is no glibc."""
    try:
        import ctypes
        return ctypes.CDLL('libc.so.6').malloc_trim
    except (OSError, AttributeError):
        return None


def release_freed_heap() -> bool:
    """malloc_trim(0) now: give the heap pages a rare, large computation just freed back to the OS.

    The periodic trim (start_malloc_trim) returns them only up to MALLOC_TRIM_PERIOD_S later, so a
    node that replans several times within one period holds each replan's peak: soak of session 20,
    global planner +18.8 % at the end of a jam, ~21 MiB per replan; 60 global plans on loop_250m's
    risk map in one process, RSS 95.2 MiB without, 78.4 MiB with a trim after each plan. The planners
    call it after each replan (rare: seconds apart at the most). False where there is no glibc.
    """
    trim = _malloc_trim()
    if trim is None:
        return False
    trim(0)
    return True


MEMORY_TRACE_DIR_ENV = 'FORMATION_TRACEMALLOC_DIR'  # soak diagnosis: where traced nodes write their reports
MEMORY_TRACE_NODES_ENV = 'FORMATION_TRACEMALLOC_NODES'  # comma-separated node names to trace (empty: none)
MEMORY_TRACE_PERIOD_S = 60.0  # wall time between two reports [s]
MEMORY_TRACE_TOP = 25  # allocation sites per report [1]


def start_memory_trace(name: str, environ: dict | None = None) -> threading.Thread | None:
    """Trace this node's Python allocations (tracemalloc) if the environment asks for it; else None.

    With FORMATION_TRACEMALLOC_DIR=DIR and the node named in FORMATION_TRACEMALLOC_NODES, a daemon
    thread writes DIR/<name>-<pid>.txt every MEMORY_TRACE_PERIOD_S: the traced total, and the
    allocation sites that grew most since the first report (the warm-up baseline). numpy arrays
    count (numpy reports its buffers to tracemalloc); allocator high-water marks and native (DDS)
    memory do not, so RSS growing while the traced total stays flat points below Python.
    """
    env = os.environ if environ is None else environ
    directory = env.get(MEMORY_TRACE_DIR_ENV, '')
    if not directory or name not in [n.strip() for n in env.get(MEMORY_TRACE_NODES_ENV, '').split(',')]:
        return None
    import tracemalloc
    tracemalloc.start(8)
    path = os.path.join(directory, f'{name}-{os.getpid()}.txt')
    os.makedirs(directory, exist_ok=True)

    baseline = []
    started = time.monotonic()

    def report() -> bool:
        if not tracemalloc.is_tracing():
            return False  # stopped (a test): the thread ends
        snapshot = tracemalloc.take_snapshot().filter_traces(
            [tracemalloc.Filter(False, tracemalloc.__file__)])
        current, peak = tracemalloc.get_traced_memory()
        lines = [f'--- wall {time.monotonic() - started:.0f} s: traced {current / 2**20:.2f} MiB '
                 f'(peak {peak / 2**20:.2f} MiB)']
        if not baseline:
            baseline.append(snapshot)
        else:
            for stat in snapshot.compare_to(baseline[0], 'traceback')[:MEMORY_TRACE_TOP]:
                frames = ' <- '.join(f'{f.filename.rsplit("/", 2)[-1]}:{f.lineno}'
                                     for f in list(stat.traceback)[::-1][:4])  # the allocating frame first
                lines.append(f'{stat.size_diff / 1024:+10.1f} KiB {stat.count_diff:+7d} blocks  {frames}')
        with open(path, 'a', encoding='utf-8') as handle:
            handle.write('\n'.join(lines) + '\n')
        return True

    return _every(MEMORY_TRACE_PERIOD_S, report, 'memory_trace')


def _every(period: float, action: Callable[[], object], name: str) -> threading.Thread:
    """Start and return a daemon thread calling ``action`` every ``period`` seconds of wall time until it
    returns False (None and numbers go on)."""
    def loop() -> None:
        while True:
            time.sleep(period)
            if action() is False:
                return

    thread = threading.Thread(target=loop, name=name, daemon=True)
    thread.start()
    return thread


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
        start_memory_trace(name)
        start_malloc_trim()
        node = factory()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as exc:  # noqa: BLE001 - ConfigError, parameter type errors, bad files at start
        if node is not None:
            if rclpy.ok():
                raise
            # The context was shut down (SIGINT) while the executor was taking a message; rclpy then
            # raises from take_message (RuntimeError 'Unable to convert call argument', md_ekf at the
            # end of a launch, exit code 1). A stop on request, not a failure.
        else:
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
