"""`ros2 launch`: the ROS 2 YAML launch format (a subset) and a process supervisor like launch's.

Parsing turns the file into a flat list of ProcessSpec (commands with their
environment); the supervisor runs each in its own process group, prefixes its
output with ``[name-N]``, reports deaths, and on SIGINT/SIGTERM stops all
children with SIGINT, escalating to SIGTERM and SIGKILL after timeouts.
"""
from __future__ import annotations

import ctypes
import dataclasses
import datetime
import os
import shlex
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from typing import Any, IO

import yaml

from ros2cli_lite import ament
from ros2cli_lite.cli import make_parser
from ros2cli_lite.errors import CliError
from ros2cli_lite.substitutions import SubstitutionContext, condition_holds, substitute

# launch's defaults: seconds after SIGINT before SIGTERM, and after SIGTERM before SIGKILL.
SIGTERM_TIMEOUT = 5.0
SIGKILL_TIMEOUT = 5.0
# Supervisor poll period [s].
POLL_PERIOD = 0.05
_PR_SET_PDEATHSIG = 1


@dataclasses.dataclass
class ProcessSpec:
    """One process to run: its label base (e.g. the executable name) and full command."""

    label: str
    cmd: list[str]
    env: dict[str, str]
    output: str = 'log'
    cwd: str | None = None
    shell: bool = False
    respawn: bool = False
    respawn_delay: float = 0.0
    sigterm_timeout: float = SIGTERM_TIMEOUT
    sigkill_timeout: float = SIGKILL_TIMEOUT
    on_exit_shutdown: bool = False  # `on_exit: shutdown`: this process ending ends the launch


@dataclasses.dataclass
class Scope:
    """What a group scopes: launch configurations, pushed ROS namespace, environment."""

    sub: SubstitutionContext
    namespace: str = ''
    env: dict[str, str | None] = dataclasses.field(default_factory=dict)

    def child(self, file_path: str | None = None) -> 'Scope':
        return Scope(self.sub.child(file_path), self.namespace, dict(self.env))


_COMMON = {'if': 'str', 'unless': 'str'}
_PROCESS = {'cwd': 'str', 'name': 'str', 'launch-prefix': 'str', 'output': 'str', 'shell': 'bool',
            'emulate_tty': 'bool', 'sigterm_timeout': 'str', 'sigkill_timeout': 'str', 'respawn': 'bool',
            'respawn_delay': 'float', 'respawn_max_retries': 'int', 'env': 'list', 'args': 'str',
            'on_exit': 'str'}
# Attributes (and their YAML types) the real launch / launch_ros YAML parsers read; launch_yaml
# rejects any other key ("Unexpected key(s) found") and a non-string where it wants 'str'.
ATTRIBUTES: dict[str, dict[str, str]] = {
    'arg': {'name': 'str', 'default': 'str', 'description': 'str', 'choice': 'list'},
    'let': {'name': 'str', 'value': 'str'},
    'set_env': {'name': 'str', 'value': 'str'},
    'unset_env': {'name': 'str'},
    'log': {'message': 'str'},
    'push-ros-namespace': {'namespace': 'str'},
    'push_ros_namespace': {'namespace': 'str'},
    'group': {'scoped': 'bool', 'forwarding': 'bool', 'keep': 'list', 'children': 'list'},
    'include': {'file': 'str', 'arg': 'list'},
    'executable': dict(_PROCESS, cmd='str'),
    'node': dict(_PROCESS, pkg='str', exec='str', namespace='str', ros_args='str', exec_name='str',
                 param='list', remap='list'),
}
_YAML_TYPES = {'str': (str,), 'bool': (bool, str), 'float': (int, float, str), 'int': (int, str),
               'list': (list,)}


def check_attributes(kind: str, attrs: dict, file_path: str) -> None:
    """Reject keys and value types the real YAML launch parser would reject (keeps files portable)."""
    schema = ATTRIBUTES.get(kind)
    if schema is None:
        return  # unknown entity: reported by the caller
    allowed = dict(schema, **_COMMON)
    unknown = sorted(set(map(str, attrs)) - set(allowed))
    if unknown:
        hint = " (use a 'push-ros-namespace' child for a group namespace)" if kind == 'group' and \
            'namespace' in unknown else ''
        raise CliError(f"Unexpected key(s) found in `{kind}`: {unknown} in '{file_path}'{hint}")
    for key, value in attrs.items():
        wanted = allowed[key]
        if not isinstance(value, _YAML_TYPES[wanted]) or (isinstance(value, bool) and wanted in ('str', 'int', 'float')):
            raise CliError(f"Attribute '{key}' of Entity '{kind}' expected to be of type "
                           f"'{allowed[key]}', got '{type(value).__name__}' in '{file_path}' (quote it)")


_SUB_KEYS = {'remap': {'from', 'to'}, 'env': {'name', 'value'}, 'include arg': {'name', 'value'},
             'param': {'name', 'value', 'from', 'param'}, 'choice': {'value'}}


def _sub_entity(item: Any, what: str) -> dict:
    """Return a checked nested entity (remap/env/param/include arg) with normalised keys."""
    if not isinstance(item, dict):
        raise CliError(f'Invalid {what} entry {item!r}: expected a mapping')
    unknown = sorted(set(map(str, item)) - _SUB_KEYS[what])
    if unknown:
        raise CliError(f'Unexpected key(s) found in `{what}`: {unknown}')
    return _norm(item)


def _norm(mapping: dict) -> dict:
    """Accept both `launch-prefix` and `launch_prefix` spellings of attributes."""
    return {str(k).replace('-', '_'): v for k, v in mapping.items()}


def _join_ns(base: str, ns: str) -> str:
    if not ns:
        return base
    full = ns if ns.startswith('/') else (base.rstrip('/') + '/' + ns)
    parts = [p for p in full.split('/') if p]
    return '/' + '/'.join(parts)


def _as_bool(value: Any, what: str) -> bool:
    if isinstance(value, bool):
        return value
    text = str(value).strip().lower()
    if text in ('true', '1'):
        return True
    if text in ('false', '0'):
        return False
    raise CliError(f"Invalid boolean '{value}' for {what}")


def _text(value: Any, scope: Scope) -> str:
    result = substitute(value, scope.sub)
    if isinstance(result, bool):
        return 'true' if result else 'false'
    return str(result)


def _scalar_yaml(value: Any) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value)
    return str(value)


_SAFE_CHARS = set('abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-./+~@')


class LaunchBuilder:
    """Turn YAML launch entities into ProcessSpecs."""

    def __init__(self) -> None:
        self.processes: list[ProcessSpec] = []
        self.temp_files: list[str] = []
        self.messages: list[str] = []

    # -- files --
    def load_file(self, path: str, scope: Scope) -> None:
        """Parse one launch file into self.processes, in the given (already scoped) scope."""
        if not os.path.isfile(path):
            raise CliError(f"Launch file '{path}' does not exist")
        if not path.endswith(('.yaml', '.yml')):
            raise CliError(f"Unsupported launch file '{path}': ros2cli_lite runs only YAML launch files")
        try:
            with open(path, encoding='utf-8') as handle:
                data = yaml.safe_load(handle)
        except yaml.YAMLError as exc:
            mark = getattr(exc, 'problem_mark', None)
            where = f' at line {mark.line + 1}' if mark else ''
            raise CliError(f"Invalid YAML in launch file '{path}'{where}: "
                           f"{getattr(exc, 'problem', None) or exc}") from None
        if not isinstance(data, dict) or 'launch' not in data or not isinstance(data['launch'], list):
            raise CliError(f"Invalid launch file '{path}': expected a top-level 'launch:' list")
        scope.sub.file_path = os.path.abspath(path)
        self.entities(data['launch'], scope)

    def entities(self, items: list, scope: Scope) -> None:
        for item in items:
            if not isinstance(item, dict) or len(item) != 1:
                raise CliError(f'Invalid launch entity {item!r}: expected a mapping with one key')
            (kind, attrs), = item.items()
            kind = str(kind)
            if kind == 'group' and isinstance(attrs, list):
                attrs = {'children': attrs}  # launch_yaml also takes a group's children list directly
            if not isinstance(attrs, dict):
                raise CliError(f"Invalid '{kind}' entity: expected a mapping, got {attrs!r}")
            check_attributes(kind, attrs, scope.sub.file_path)
            attrs = _norm(attrs)
            kind = kind.replace('-', '_')
            if not condition_holds(attrs, scope.sub, f"'{kind}'"):
                continue
            handler = getattr(self, f'_entity_{kind}', None)
            if handler is None:
                raise CliError(f"Unsupported launch entity '{kind}' in '{scope.sub.file_path}'")
            handler(attrs, scope)

    # -- entities --
    def _entity_arg(self, attrs: dict, scope: Scope) -> None:
        name = self._required(attrs, 'name', 'arg')
        if name not in scope.sub.variables:  # else given on the command line or by an include
            if 'default' not in attrs:
                desc = attrs.get('description', 'no description given')
                raise CliError(f"Included launch description missing required argument '{name}' "
                               f"(description: '{desc}'), given: [{', '.join(sorted(scope.sub.variables))}]")
            scope.sub.variables[name] = _text(attrs['default'], scope)
        choices = [_text(_sub_entity(c, 'choice')['value'], scope) for c in attrs.get('choice', []) or []]
        if choices and scope.sub.variables[name] not in choices:
            raise CliError(f"Argument '{name}' provided value '{scope.sub.variables[name]}' is not valid. "
                           f"Valid options are: {choices}")

    def _entity_let(self, attrs: dict, scope: Scope) -> None:
        name = self._required(attrs, 'name', 'let')
        scope.sub.variables[name] = _text(self._required(attrs, 'value', 'let'), scope)

    def _entity_set_env(self, attrs: dict, scope: Scope) -> None:
        scope.env[self._required(attrs, 'name', 'set_env')] = _text(self._required(attrs, 'value', 'set_env'), scope)

    def _entity_unset_env(self, attrs: dict, scope: Scope) -> None:
        scope.env[self._required(attrs, 'name', 'unset_env')] = None

    def _entity_log(self, attrs: dict, scope: Scope) -> None:
        self.messages.append(_text(self._required(attrs, 'message', 'log'), scope))

    def _entity_push_ros_namespace(self, attrs: dict, scope: Scope) -> None:
        namespace = _text(self._required(attrs, 'namespace', 'push-ros-namespace'), scope)
        scope.namespace = _join_ns(scope.namespace, namespace)

    def _entity_group(self, attrs: dict, scope: Scope) -> None:
        scoped = _as_bool(_text(attrs.get('scoped', True), scope), "group 'scoped'")
        inner = scope.child() if scoped else scope
        children = attrs.get('children', [])
        if not isinstance(children, list):
            raise CliError("group 'children' must be a list of entities")
        self.entities(children, inner)

    def _entity_include(self, attrs: dict, scope: Scope) -> None:
        path = _text(self._required(attrs, 'file', 'include'), scope)
        if not os.path.isabs(path) and not os.path.exists(path):
            path = os.path.join(os.path.dirname(scope.sub.file_path), path)
        inner = scope.child(os.path.abspath(path))
        for arg in attrs.get('arg', []) or []:
            arg = _sub_entity(arg, 'include arg')
            inner.sub.variables[self._required(arg, 'name', 'include arg')] = _text(
                self._required(arg, 'value', 'include arg'), scope)
        self.load_file(path, inner)

    def _entity_node(self, attrs: dict, scope: Scope) -> None:
        pkg = _text(self._required(attrs, 'pkg', 'node'), scope)
        exe = _text(self._required(attrs, 'exec', 'node'), scope)
        try:
            ament.package_prefix(pkg)
        except CliError:
            raise CliError(f"Package '{pkg}' not found (node '{exe}')") from None
        path = ament.find_executable(pkg, exe)
        cmd = self._prefix(attrs, scope) + [path] + shlex.split(_text(attrs.get('args', ''), scope))
        ros_args: list[str] = []
        if 'name' in attrs:
            ros_args += ['-r', f"__node:={_text(attrs['name'], scope)}"]
        namespace = _join_ns(scope.namespace, _text(attrs.get('namespace', attrs.get('ros_namespace', '')), scope))
        if namespace:
            ros_args += ['-r', f'__ns:={namespace}']
        typed: dict[str, Any] = {}  # consecutive typed params share one temp file
        for param in attrs.get('param', []) or []:
            for item in self._param_args(param, scope, ''):
                if isinstance(item, tuple):
                    typed[item[0]] = item[1]
                    continue
                if typed:
                    ros_args += self._typed_params_file(typed)
                    typed = {}
                ros_args.append(item)
        if typed:
            ros_args += self._typed_params_file(typed)
        for remap in attrs.get('remap', []) or []:
            remap = _sub_entity(remap, 'remap')
            ros_args += ['-r', f"{_text(self._required(remap, 'from', 'remap'), scope)}:="
                               f"{_text(self._required(remap, 'to', 'remap'), scope)}"]
        ros_args += shlex.split(_text(attrs.get('ros_args', ''), scope))
        if ros_args:
            cmd += ['--ros-args'] + ros_args
        label = _text(attrs.get('exec_name', os.path.basename(exe)), scope)
        self._add(label, cmd, attrs, scope)

    def _entity_executable(self, attrs: dict, scope: Scope) -> None:
        cmd_text = _text(self._required(attrs, 'cmd', 'executable'), scope)
        shell = _as_bool(attrs.get('shell', False), "executable 'shell'")
        args_text = _text(attrs.get('args', ''), scope)
        if shell:
            cmd = [' '.join(self._prefix(attrs, scope) + [cmd_text, args_text]).strip()]
        else:
            cmd = self._prefix(attrs, scope) + shlex.split(cmd_text) + shlex.split(args_text)
        if not cmd or not cmd[0]:
            raise CliError("executable 'cmd' is empty")
        label = _text(attrs['name'], scope) if 'name' in attrs else os.path.basename(shlex.split(cmd_text)[0])
        spec = self._add(label, cmd, attrs, scope)
        spec.shell = shell
        if 'cwd' in attrs:
            spec.cwd = _text(attrs['cwd'], scope)

    # -- helpers --
    @staticmethod
    def _required(attrs: dict, key: str, what: str) -> Any:
        if key not in attrs:
            raise CliError(f"'{what}' entity is missing its '{key}' attribute")
        return attrs[key]

    @staticmethod
    def _prefix(attrs: dict, scope: Scope) -> list[str]:
        return shlex.split(_text(attrs.get('launch_prefix', ''), scope))

    def _add(self, label: str, cmd: list[str], attrs: dict, scope: Scope) -> ProcessSpec:
        env = dict(os.environ)
        for key, value in scope.env.items():
            if value is None:
                env.pop(key, None)
            else:
                env[key] = value
        for item in attrs.get('env', []) or []:
            item = _sub_entity(item, 'env')
            env[_text(self._required(item, 'name', 'env'), scope)] = _text(self._required(item, 'value', 'env'), scope)
        env.setdefault('PYTHONUNBUFFERED', '1')  # so child output is line-timely through our pipes
        output = _text(attrs.get('output', 'log'), scope)
        if output not in ('log', 'screen', 'both'):
            raise CliError(f"Invalid output '{output}' for '{label}': expected log, screen or both")
        spec = ProcessSpec(
            label=label, cmd=cmd, env=env, output=output,
            respawn=_as_bool(_text(attrs.get('respawn', False), scope), f"'respawn' of '{label}'"),
            respawn_delay=float(_text(attrs.get('respawn_delay', 0.0), scope)),
            sigterm_timeout=float(_text(attrs.get('sigterm_timeout', SIGTERM_TIMEOUT), scope)),
            sigkill_timeout=float(_text(attrs.get('sigkill_timeout', SIGKILL_TIMEOUT), scope)))
        if 'on_exit' in attrs:
            on_exit = _text(attrs['on_exit'], scope)
            if on_exit != 'shutdown':  # the only on_exit value launch's frontend accepts as an attribute
                raise CliError(f"Invalid on_exit '{on_exit}' for '{label}': expected shutdown")
            spec.on_exit_shutdown = True
        self.processes.append(spec)
        return spec

    def _param_args(self, param: Any, scope: Scope, prefix: str) -> list[Any]:
        """Return the ros args of one `param` item: '-p', 'n:=v' / '--params-file', F / (name, typed value)."""
        param = _sub_entity(param, 'param')
        if 'from' in param:
            path = _text(param['from'], scope)
            if not os.path.isfile(path):
                raise CliError(f"Parameter file '{path}' does not exist")
            return ['--params-file', path]
        name = prefix + _text(self._required(param, 'name', 'param'), scope)
        if 'param' in param:  # nested: {name: group, param: [...]}
            out: list[Any] = []
            for sub in param['param'] or []:
                out += self._param_args(sub, scope, name + '.')
            return out
        raw = self._required(param, 'value', 'param')
        value = substitute(raw, scope.sub)
        if isinstance(raw, str):
            # launch_ros reads a substituted string as YAML, so '10' is an int and 'true' a bool.
            text = value
            try:
                value = yaml.safe_load(text) if text.strip() else text
            except yaml.YAMLError:
                value = text
            if isinstance(value, dict):
                value = text
            if not isinstance(value, (list, dict)) and text and set(text) <= _SAFE_CHARS:
                return ['-p', f'{name}:={text}']
        elif not isinstance(value, (list, dict)):
            return ['-p', f'{name}:={_scalar_yaml(value)}']
        # Lists, and strings rcl would misread on the command line: a typed temp params file.
        return [(name, value)]

    def _typed_params_file(self, params: dict[str, Any]) -> list[str]:
        """Write {dotted name: value} to a temp params file; return its --params-file args."""
        tree: dict[str, Any] = {}
        for name, value in params.items():
            node = tree
            keys = name.split('.')
            for key in keys[:-1]:
                node = node.setdefault(key, {})
            node[keys[-1]] = value
        handle = tempfile.NamedTemporaryFile('w', prefix='launch_params_', suffix='.yaml', delete=False)
        with handle:
            yaml.safe_dump({'/**': {'ros__parameters': tree}}, handle, default_flow_style=False)
        self.temp_files.append(handle.name)
        return ['--params-file', handle.name]


# --- supervisor -------------------------------------------------------------

try:  # resolved in the parent: the forked child must not load libraries (other threads may hold locks)
    _PRCTL = ctypes.CDLL(None, use_errno=True).prctl
except (OSError, AttributeError):
    _PRCTL = None


def _set_pdeathsig() -> None:
    """In the child: get SIGTERM if the launcher dies, so no child outlives a killed launcher."""
    if _PRCTL is not None:
        _PRCTL(_PR_SET_PDEATHSIG, int(signal.SIGTERM))


class _Child:
    def __init__(self, spec: ProcessSpec, name: str) -> None:
        self.spec = spec
        self.name = name
        self.proc: subprocess.Popen | None = None
        self.threads: list[threading.Thread] = []
        self.respawn_at: float | None = None
        self.signal_stage = 0  # 0 none, 1 SIGINT sent, 2 SIGTERM sent, 3 SIGKILL sent
        self.signal_time = 0.0
        self.done = False


class Supervisor:
    """Run ProcessSpecs like launch does: prefixed output, death reports, staged shutdown."""

    def __init__(self, specs: list[ProcessSpec], log_dir: str | None) -> None:
        self.lock = threading.Lock()
        self.log: IO[str] | None = None
        if log_dir:
            try:
                os.makedirs(log_dir, exist_ok=True)
                self.log = open(os.path.join(log_dir, 'launch.log'), 'a', encoding='utf-8')
            except OSError:
                self.log = None
        counts: dict[str, int] = {}
        self.children = []
        for spec in specs:
            counts[spec.label] = counts.get(spec.label, 0) + 1
            self.children.append(_Child(spec, f'{spec.label}-{counts[spec.label]}'))
        self.shutdown_reason: str | None = None
        self.shutdown_signals = 0
        self.failed = False
        self.exit_code: int | None = None  # of the first `on_exit: shutdown` process that ended

    def say(self, level: str, who: str, text: str) -> None:
        self.write(sys.stdout, f'[{level}] [{who}]: {text}')

    def write(self, stream: IO[str], line: str, screen: bool = True) -> None:
        with self.lock:
            if screen:
                try:
                    stream.write(line + '\n')
                    stream.flush()
                except (BrokenPipeError, ValueError):
                    pass
            if self.log is not None:
                self.log.write(line + '\n')
                self.log.flush()

    def _reader(self, child: _Child, pipe: IO[bytes], stream: IO[str], screen: bool) -> None:
        for raw in iter(pipe.readline, b''):
            self.write(stream, f'[{child.name}] ' + raw.decode('utf-8', 'replace').rstrip('\n'), screen)
        pipe.close()

    def start(self, child: _Child) -> None:
        spec = child.spec
        try:
            child.proc = subprocess.Popen(
                spec.cmd, env=spec.env, cwd=spec.cwd, shell=spec.shell, stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True,
                preexec_fn=_set_pdeathsig)
        except OSError as exc:
            self.say('ERROR', child.name, f"failed to start '{shlex.join(spec.cmd)}': {exc.strerror}")
            child.done = True
            self.failed = True
            return
        child.signal_stage = 0
        child.threads = [
            threading.Thread(target=self._reader, daemon=True,
                             args=(child, child.proc.stdout, sys.stdout, spec.output != 'log')),
            threading.Thread(target=self._reader, daemon=True, args=(child, child.proc.stderr, sys.stderr, True)),
        ]
        for thread in child.threads:
            thread.start()
        self.say('INFO', child.name, f'process started with pid [{child.proc.pid}]')

    def request_shutdown(self, reason: str) -> None:
        self.shutdown_signals += 1
        if self.shutdown_reason is not None:
            if self.shutdown_signals == 2:
                self.say('WARNING', 'launch', f'{reason} again, ignoring...')
            return
        self.shutdown_reason = reason
        self.say('WARNING', 'launch', reason)

    def _signal(self, child: _Child, sig: signal.Signals) -> None:
        assert child.proc is not None
        try:
            os.killpg(child.proc.pid, sig)
        except ProcessLookupError:
            pass
        except PermissionError:
            child.proc.send_signal(sig)

    def _escalate(self, child: _Child, now: float) -> None:
        if child.proc is None or child.proc.poll() is not None:
            return
        spec = child.spec
        if child.signal_stage == 0:
            self.say('INFO', child.name, f"sending signal 'SIGINT' to process[{child.name}]")
            self._signal(child, signal.SIGINT)
            child.signal_stage, child.signal_time = 1, now
        elif child.signal_stage == 1 and now - child.signal_time > spec.sigterm_timeout:
            self.say('ERROR', child.name, f"process[{child.name}] failed to terminate '{spec.sigterm_timeout}' "
                                          "seconds after receiving 'SIGINT', escalating to 'SIGTERM'")
            self._signal(child, signal.SIGTERM)
            child.signal_stage, child.signal_time = 2, now
        elif child.signal_stage == 2 and now - child.signal_time > spec.sigkill_timeout:
            self.say('ERROR', child.name, f"process[{child.name}] failed to terminate '{spec.sigkill_timeout}' "
                                          "seconds after receiving 'SIGTERM', escalating to 'SIGKILL'")
            self._signal(child, signal.SIGKILL)
            child.signal_stage, child.signal_time = 3, now

    def _reap(self, child: _Child, now: float) -> None:
        assert child.proc is not None
        code = child.proc.returncode
        for thread in child.threads:
            thread.join(timeout=1.0)
        if child.signal_stage > 0 and child.signal_stage < 3:
            # A leftover grandchild in the group would otherwise outlive the launch.
            try:
                os.killpg(child.proc.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
        if code == 0:
            self.say('INFO', child.name, f'process has finished cleanly [pid {child.proc.pid}]')
        else:
            self.say('ERROR', child.name, f"process has died [pid {child.proc.pid}, exit code {code}, "
                                          f"cmd '{' '.join(p for p in child.spec.cmd if p.strip())}'].")
            if self.shutdown_reason is None and not child.spec.on_exit_shutdown:
                self.failed = True
        if child.spec.on_exit_shutdown and self.shutdown_reason is None:
            self.exit_code = code
            self.request_shutdown(f"process[{child.name}] exited with code {code} (on_exit: shutdown), "
                                  'shutting down')
            child.done = True
            return
        if child.spec.respawn and self.shutdown_reason is None:
            child.respawn_at = now + child.spec.respawn_delay
        else:
            child.done = True

    def run(self) -> int:
        for child in self.children:
            if self.shutdown_reason is None:
                self.start(child)
        while True:
            now = time.monotonic()
            alive = False
            for child in self.children:
                if child.done:
                    continue
                if child.respawn_at is not None:
                    if self.shutdown_reason is not None:
                        child.done = True
                        continue
                    if now >= child.respawn_at:
                        child.respawn_at = None
                        self.start(child)
                    alive = True
                    continue
                if child.proc is None:
                    if self.shutdown_reason is not None:
                        child.done = True
                        continue
                    self.start(child)
                if child.proc is not None and child.proc.poll() is not None:
                    self._reap(child, now)
                    alive = alive or not child.done
                    continue
                alive = True
                if self.shutdown_reason is not None:
                    self._escalate(child, now)
            if not alive:
                break
            time.sleep(POLL_PERIOD)
        if self.log is not None:
            self.log.close()
        if self.failed:
            return 1
        # Unlike launch (which returns 0 after a Shutdown action), the launcher's exit code
        # follows the on_exit: shutdown process, so a script can use the launch as one command.
        return self.exit_code if self.exit_code is not None and self.exit_code >= 0 else \
            (0 if self.exit_code is None else 1)


# --- command line -----------------------------------------------------------

def _find_in_share(package: str, file_name: str) -> str:
    share = ament.package_share(package)
    direct = os.path.join(share, file_name)
    if os.path.isfile(direct):
        return direct
    matches = []
    for dirpath, _dirs, files in os.walk(share):
        if os.path.basename(file_name) in files:
            candidate = os.path.join(dirpath, os.path.basename(file_name))
            if candidate.endswith(file_name):
                matches.append(candidate)
    if not matches:
        raise CliError(f"file '{file_name}' was not found in the share directory of package '{package}' "
                       f"which is at '{share}'")
    if len(matches) > 1:
        raise CliError(f"multiple files named '{file_name}' found in the share directory of package "
                       f"'{package}': {', '.join(sorted(matches))}")
    return matches[0]


def _log_dir() -> str:
    base = os.environ.get('ROS_LOG_DIR') or os.path.join(
        os.environ.get('ROS_HOME') or os.path.join(os.path.expanduser('~'), '.ros'), 'log')
    stamp = datetime.datetime.now().strftime('%Y-%m-%d-%H-%M-%S-%f')
    return os.path.join(base, f'{stamp}-{socket.gethostname()}-{os.getpid()}')


def build(path: str, launch_args: dict[str, str]) -> LaunchBuilder:
    """Parse a launch file with `name:=value` arguments into a LaunchBuilder (no process started)."""
    builder = LaunchBuilder()
    builder.load_file(path, Scope(SubstitutionContext(launch_args, os.path.abspath(path))))
    return builder


def declared_args(path: str) -> list[dict]:
    """Return the top-level `arg` entities of a launch file (for --show-args)."""
    with open(path, encoding='utf-8') as handle:
        data = yaml.safe_load(handle) or {}
    return [_norm(item['arg']) for item in data.get('launch', []) if isinstance(item, dict) and 'arg' in item]


def main(argv: list[str]) -> int:
    """Run a YAML launch file: `ros2 launch PKG FILE [n:=v ...]` or `ros2 launch PATH [n:=v ...]`."""
    parser = make_parser('ros2 launch', 'Run a launch file')
    parser.add_argument('-s', '--show-args', '--show-arguments', action='store_true',
                        help='Show arguments that may be given to the launch file.')
    parser.add_argument('-p', '--print', '--print-description', dest='print_description', action='store_true',
                        help='Print the commands the launch file would run, then exit (ros2cli_lite prints '
                             'commands rather than the launch description tree).')
    parser.add_argument('package_name', help='Name of the ROS package which contains the launch file')
    parser.add_argument('launch_file_name', nargs='?', help='Name of the launch file')
    parser.add_argument('launch_arguments', nargs='*', help="Arguments to the launch file; '<name>:=<value>'")
    args = parser.parse_args(argv)
    rest = ([args.launch_file_name] if args.launch_file_name else []) + list(args.launch_arguments)
    if os.path.isfile(args.package_name) or args.package_name.endswith(('.yaml', '.yml', '.py', '.xml')):
        path = args.package_name
        if not os.path.isfile(path):
            raise CliError(f"Launch file '{path}' does not exist")
    else:
        if not args.launch_file_name:
            raise CliError('A launch file name is required after the package name')
        try:
            ament.package_prefix(args.package_name)
        except CliError:
            raise CliError(f"Package '{args.package_name}' not found") from None
        path = _find_in_share(args.package_name, args.launch_file_name)
        rest = rest[1:]
    launch_args: dict[str, str] = {}
    for item in rest:
        if ':=' not in item:
            raise CliError(f"malformed launch argument '{item}', expected format '<name>:=<value>'")
        name, value = item.split(':=', 1)
        launch_args[name] = value
    if args.show_args:
        items = declared_args(path)
        if not items:
            print('No arguments.')
        else:
            print("Arguments (pass arguments as '<name>:=<value>'):")
            for item in items:
                print(f"\n    '{item.get('name')}':")
                print(f"        {item.get('description', 'no description given')}")
                if 'default' in item:
                    print(f"        (default: '{item['default']}')")
        return 0
    builder = build(path, launch_args)
    try:
        if args.print_description:
            for spec in builder.processes:
                print(f'{spec.label}: {shlex.join(spec.cmd)}')
            return 0
        return _supervise(builder)
    finally:
        for name in builder.temp_files:
            try:
                os.unlink(name)
            except OSError:
                pass


def _supervise(builder: LaunchBuilder) -> int:
    log_dir = _log_dir()
    supervisor = Supervisor(builder.processes, log_dir)
    supervisor.say('INFO', 'launch', f'All log files can be found below {log_dir}')
    supervisor.say('INFO', 'launch', 'Default logging verbosity is set to INFO')
    for message in builder.messages:
        supervisor.say('INFO', 'launch.user', message)

    def on_signal(signum: int, _frame: Any) -> None:
        if signum == signal.SIGINT:
            supervisor.request_shutdown('user interrupted with ctrl-c (SIGINT)')
        else:
            supervisor.request_shutdown(f'received {signal.Signals(signum).name}, shutting down')

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGHUP, on_signal)
    return supervisor.run()
