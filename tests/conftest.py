"""Fixtures for workspace tests: real nodes as separate processes over DDS.

Every test gets its own ROS_DOMAIN_ID and the loopback-only Fast DDS profile;
every process it starts runs in its own process group and is stopped (SIGINT,
then SIGKILL) by PID when the test ends, pass or fail.
"""
from __future__ import annotations

import itertools
import os
import pathlib
import signal
import subprocess
import time
import uuid
from typing import Callable, Iterator

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
_domain_counter = itertools.count()


def _fresh_domain_id() -> int:
    """Return a domain id unlikely to be used by another test or run (1..200)."""
    return 1 + (os.getpid() * 7 + next(_domain_counter) * 13) % 200


@pytest.fixture
def ros_env() -> dict[str, str]:
    """Return an environment for child processes with a fresh ROS_DOMAIN_ID."""
    env = dict(os.environ)
    profile = str(ROOT / 'tooling' / 'fastdds_loopback.xml')
    env['FASTRTPS_DEFAULT_PROFILES_FILE'] = profile
    env['FASTDDS_DEFAULT_PROFILES_FILE'] = profile
    env['ROS_DOMAIN_ID'] = str(_fresh_domain_id())
    env['PYTHONUNBUFFERED'] = '1'
    env['FORMATION_TEST_TOKEN'] = uuid.uuid4().hex  # marks every process of this test (stray reaping)
    return env


def live_processes():
    """Yield (pid, command line, environment) [bytes, NUL-separated] of every readable process but this one."""
    for entry in pathlib.Path('/proc').iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            yield int(entry.name), (entry / 'cmdline').read_bytes(), (entry / 'environ').read_bytes()
        except OSError:
            continue


def stray_processes(token: str) -> list[int]:
    """PIDs of live processes whose environment carries this test's FORMATION_TEST_TOKEN."""
    needle = f'FORMATION_TEST_TOKEN={token}'.encode()
    return [pid for pid, _, environ in live_processes() if needle in environ.split(b'\0')]


def reap_strays(token: str, timeout: float = 5.0) -> None:
    """Stop processes a test left behind outside the groups it spawned (e.g. a node a launch respawned
    while it was shutting down, re-parented to init): SIGINT, then SIGKILL, by PID."""
    for sig in (signal.SIGINT, signal.SIGKILL):
        pids = stray_processes(token)
        if not pids:
            return
        for pid in pids:
            try:
                os.kill(pid, sig)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and stray_processes(token):
            time.sleep(0.1)


def stop_process_group(proc: subprocess.Popen, timeout: float = 5.0) -> None:
    """Stop a child started with start_new_session=True: SIGINT its group, then SIGKILL."""
    if proc.poll() is not None:
        return
    for sig, wait in ((signal.SIGINT, timeout), (signal.SIGKILL, timeout)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(timeout=wait)
            return
        except subprocess.TimeoutExpired:
            continue


@pytest.fixture
def spawn(ros_env: dict[str, str], tmp_path: pathlib.Path) -> Iterator[Callable[..., subprocess.Popen]]:
    """Start processes in their own group; all are stopped at teardown.

    ``spawn(cmd, name=..., env=...)`` returns the Popen; its stdout+stderr go to
    ``tmp_path/<name>.log`` (path in ``proc.log_path``).
    """
    procs: list[subprocess.Popen] = []

    def _spawn(cmd: list[str], name: str | None = None, env: dict[str, str] | None = None,
               **kwargs) -> subprocess.Popen:
        name = name or pathlib.Path(cmd[0]).name + f'_{len(procs)}'
        log_path = tmp_path / f'{name}.log'
        log = open(log_path, 'wb')
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env or ros_env,
                                start_new_session=True, cwd=kwargs.pop('cwd', ROOT), **kwargs)
        proc.log_path = log_path  # type: ignore[attr-defined]
        log.close()
        procs.append(proc)
        return proc

    yield _spawn
    for proc in reversed(procs):
        stop_process_group(proc)
    reap_strays(ros_env['FORMATION_TEST_TOKEN'])


def wait_for(predicate: Callable[[], bool], timeout: float, period: float = 0.2) -> bool:
    """Poll predicate until it is true or timeout [s] elapses; return its last value."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(period)
    return predicate()


def run(cmd: list[str], env: dict[str, str], timeout: float = 60.0, **kwargs) -> subprocess.CompletedProcess:
    """Run a short command to completion (its own group, killed on timeout)."""
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env,
                            start_new_session=True, text=True, cwd=kwargs.pop('cwd', ROOT), **kwargs)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        stop_process_group(proc)
        out, err = proc.communicate()
        raise AssertionError(f'{cmd} timed out after {timeout} s\nstdout:\n{out}\nstderr:\n{err}')
    return subprocess.CompletedProcess(cmd, proc.returncode, out, err)


@pytest.fixture
def fixture_package_env(ros_env: dict[str, str], tmp_path: pathlib.Path) -> dict[str, str]:
    """Return ros_env with an extra ament prefix holding the test package ``cli_fixture_pkg``.

    It installs lib/cli_fixture_pkg/talker (tests/fixtures/talker.py), the launch
    file share/cli_fixture_pkg/launch/ns_talker.launch.yaml and a params file.
    """
    prefix = tmp_path / 'fixture_prefix'
    package = 'cli_fixture_pkg'
    index = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages'
    index.mkdir(parents=True)
    (index / package).write_text('')
    lib = prefix / 'lib' / package
    lib.mkdir(parents=True)
    talker = lib / 'talker'
    source = (ROOT / 'tests' / 'fixtures' / 'talker.py').read_text().split('\n', 1)[1]
    talker.write_text(f'#!{os.environ.get("VIRTUAL_ENV", "/usr")}/bin/python\n' + source)
    talker.chmod(0o755)
    (lib / 'not_executable.txt').write_text('data')
    share = prefix / 'share' / package
    (share / 'launch').mkdir(parents=True)
    (share / 'config').mkdir()
    (share / 'launch' / 'ns_talker.launch.yaml').write_text(
        (ROOT / 'tests' / 'fixtures' / 'ns_talker.launch.yaml').read_text())
    (share / 'config' / 'talker.yaml').write_text('/**:\n  ros__parameters:\n    from_file: 42\n')
    env = dict(ros_env)
    env['AMENT_PREFIX_PATH'] = f'{prefix}{os.pathsep}{ros_env.get("AMENT_PREFIX_PATH", "")}'
    return env
