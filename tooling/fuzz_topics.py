#!/usr/bin/env python3
"""Generic topic fuzzer for a running formation mission (issue 8, hostile input).

    python tooling/fuzz_topics.py --out fuzz.json [--messages 6000] [--duration 45] [--seed 0]

1. Discovery from the live graph: every node's subscriptions
   (get_subscriber_names_and_types_by_node) give the topics to fuzz, their types and the
   subscribers' QoS (the fuzzer's publisher takes the strictest: RELIABLE, TRANSIENT_LOCAL
   where any subscriber asks for it, so it matches every subscriber).
2. Templates: for a few seconds the fuzzer listens to each fuzzed topic and keeps the last
   real message, the base of "valid-looking message with one field broken".
3. Generation, recursively per field from the rosidl introspection (SLOT_TYPES,
   get_fields_and_field_types()): NaN/inf, huge and negative numbers, integer extremes,
   empty and oversized sequences (<= MAX_ELEMENTS elements), non-symmetric, indefinite and
   NaN covariances (fields named *covariance*), unknown robot ids and frame ids, stamps far in
   the future and the past (and nanosec >= 1e9). Four modes, round robin per topic:
   random (every field hostile), one_broken (live template, one leaf hostile), structural
   (template with a sequence emptied/oversized, a covariance broken, an id or stamp wrong),
   and valid (the template itself with an unknown robot id / frame where it has one).
4. Publishing round robin over the topics, bounded by --messages and --duration.
5. Output check during and after fuzzing: every /formation/state and /<robot>/pose that the
   fuzzer did not publish itself must be finite with a symmetric positive-definite covariance.
   The fuzzer's own messages on /formation/state are told apart by a fingerprint (scalars,
   stamps, strings, sequence lengths and end elements, after a serialize/deserialize round
   trip; md_ekf publishes each stamp once, so a real state never has the fingerprint of a
   fuzzed one). Raw CDR bytes cannot be compared: padding bytes differ between serializations.
6. Diagnostics: per DiagnosticStatus name, the last key/values of a real status (fuzzed
   /diagnostics are dropped by the same fingerprint); after fuzzing the fuzzer waits (at most
   --settle-max) until every node seen before has reported again.

Not fuzzed (and why):
  /clock                    the sim time source; a fuzzed clock only moves every node's time
                            (rclpy's time source takes it as is), it exercises no input check
                            of ours; stamps far in the future/past are fuzzed in the headers.
  /<robot>/ground_truth,    the simulator's evaluation channel to the mission monitor (judge):
  /sim/collisions           not part of the deployed system; a fake collision count or a
                            fake pose at the goal ends the mission by design.
  parameter services,       not topics; parameters are validated at start (another part
  /sim/set_door             of issue 8), the door service is a test hook of the sim.
The report (JSON) lists the topics, the messages sent per topic and mode, the output check
and the diagnostics.
"""
from __future__ import annotations

import argparse
import array
import hashlib
import importlib
import json
import math
import sys
import threading
import time
from collections import Counter, defaultdict

import numpy as np
import rclpy
import rclpy.parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rosidl_parser import definition as d

MAX_ELEMENTS = 10_000          # longest oversized sequence of numbers [-]
MAX_NESTED = 2_000             # longest oversized sequence of messages [-]
MAX_INNER = 16                 # longest sequence inside an element of a sequence (bounds the product) [-]
EXCLUDED = {'/clock', '/sim/collisions', '/parameter_events', '/rosout'}
EXCLUDED_SUFFIXES = ('/ground_truth',)
CHECKED = ('/formation/state',)          # plus /<robot>/pose
ID_FIELDS = ('robot_id', 'robot_ids', 'frame_id', 'child_frame_id', 'sensor', 'filter', 'name', 'hardware_id')
UNKNOWN_IDS = ['robot9', 'robot-1', '', 'ROBOT0', 'robot0/../robot1', 'map ', 'robot01', 'odom',
               'x' * 1000, 'robot\u00e9', 'base_link', 'world']
FLOATS = [math.nan, math.inf, -math.inf, 1e308, -1e308, 1e30, -1e30, 1e9, -1e9, -1.0, 0.0,
          5e-324, -5e-324, 1e-300]
FLOAT32_MAX = 3.4028234e38
INT_RANGES = {'int8': (-2**7, 2**7 - 1), 'uint8': (0, 2**8 - 1), 'int16': (-2**15, 2**15 - 1),
              'uint16': (0, 2**16 - 1), 'int32': (-2**31, 2**31 - 1), 'uint32': (0, 2**32 - 1),
              'int64': (-2**63, 2**63 - 1), 'uint64': (0, 2**64 - 1), 'octet': (0, 255), 'char': (0, 255),
              'byte': (0, 255)}
TYPECODES = {'float': 'f', 'double': 'd', 'long double': 'd', 'int8': 'b', 'uint8': 'B', 'int16': 'h',
             'uint16': 'H', 'int32': 'i', 'uint32': 'I', 'int64': 'q', 'uint64': 'Q'}
OWN_NODES = {'topic_fuzzer', 'topic_fuzzer_watch'}
MODES = ('random', 'one_broken', 'structural', 'valid_unknown_id')


def _is_time(t) -> bool:
    return isinstance(t, d.NamespacedType) and t.namespaces == ['builtin_interfaces'] and t.name == 'Time'


def _msg_class(t: d.NamespacedType):
    return getattr(importlib.import_module('.'.join(t.namespaces)), t.name)


def _type_class(type_str: str):
    pkg, kind, name = type_str.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), name)


def _fields(msg_or_cls):
    return list(zip(msg_or_cls.get_fields_and_field_types().keys(), msg_or_cls.SLOT_TYPES))


class Generator:
    """Hostile values for any rosidl message, recursively per field type."""

    def __init__(self, rng: np.random.Generator, now_s: float) -> None:
        self.rng = rng
        self.now_s = now_s
        self.depth = 0     # nesting inside sequences of messages

    # -- leaves
    def number(self, typename: str):
        if typename in ('float', 'double', 'long double'):
            v = FLOATS[self.rng.integers(len(FLOATS))] if self.rng.random() < 0.8 else float(self.rng.normal(0, 1e4))
            if typename == 'float' and math.isfinite(v):
                v = float(np.clip(v, -FLOAT32_MAX, FLOAT32_MAX))
            return v
        if typename == 'boolean':
            return bool(self.rng.integers(2))
        lo, hi = INT_RANGES.get(typename, (0, 255))
        choice = self.rng.integers(5)
        v = [lo, hi, 0, min(hi, max(lo, -1)), int(self.rng.integers(lo, hi, endpoint=True, dtype=np.int64)
                                                  if hi < 2**63 else self.rng.integers(0, 2**62))][choice]
        return bytes([v]) if typename in ('octet', 'byte') else v

    def string(self, field: str, bound: int | None = None) -> str:
        s = UNKNOWN_IDS[self.rng.integers(len(UNKNOWN_IDS))]
        return s[:bound] if bound else s

    def stamp(self, cls):
        sec, nsec = [(2**31 - 1, 999_999_999), (0, 0), (-2**31, 0), (int(self.now_s) + 10**6, 0),
                     (max(int(self.now_s) - 10**6, -2**31), 0), (int(self.now_s), 4_294_967_295),
                     (int(self.now_s) + 3600, 0), (int(self.now_s) - 3600, 0)][self.rng.integers(8)]
        return cls(sec=sec, nanosec=nsec)

    def covariance(self, n_elems: int, typename: str) -> list[float]:
        """A broken covariance: non-symmetric, indefinite, NaN, singular or huge."""
        k = int(round(math.sqrt(n_elems)))
        if k * k != n_elems or k == 0:
            return [self.number(typename) for _ in range(n_elems)]
        kind = self.rng.integers(5)
        if kind == 0:   # non-symmetric
            m = np.eye(k) + np.triu(self.rng.normal(0, 1, (k, k)), 1)
        elif kind == 1:  # symmetric indefinite
            m = np.diag(self.rng.uniform(0.1, 1.0, k))
            m[self.rng.integers(k), :] *= -1
            m = 0.5 * (m + m.T)
        elif kind == 2:  # NaN entry
            m = np.eye(k)
            m[self.rng.integers(k), self.rng.integers(k)] = math.nan
        elif kind == 3:  # singular (all zero)
            m = np.zeros((k, k))
        else:           # huge
            m = np.eye(k) * (1e38 if typename == 'float' else 1e300)
        return m.reshape(-1).tolist()

    def sequence(self, t, field: str, length: int):
        vt = t.value_type
        if isinstance(vt, d.BasicType) and vt.typename in TYPECODES:
            if 'covariance' in field and self.rng.random() < 0.6:
                values = self.covariance(length, vt.typename)
            elif self.rng.random() < 0.5:
                values = [self.number(vt.typename)] * length   # fast for long sequences
            else:
                values = [self.number(vt.typename) for _ in range(min(length, 64))]
                values = (values * (length // max(len(values), 1) + 1))[:length]
            if isinstance(t, d.Array):
                return np.array(values, dtype=np.dtype(TYPECODES[vt.typename]))
            return array.array(TYPECODES[vt.typename], values)
        if isinstance(vt, d.BasicType):
            return [self.number(vt.typename) for _ in range(length)]
        if isinstance(vt, (d.AbstractString,)):
            return [self.string(field) for _ in range(length)]
        if isinstance(vt, d.NamespacedType):
            cls = _msg_class(vt)
            # copies of a few hostile elements: bounded generation cost for long sequences
            self.depth += 1
            try:
                proto = [self.message(cls) for _ in range(min(length, 8))]
            finally:
                self.depth -= 1
            return [proto[i % len(proto)] for i in range(length)]
        return []

    def length(self, t) -> int:
        if isinstance(t, d.Array):
            return t.size
        vt = t.value_type
        big = MAX_ELEMENTS if isinstance(vt, d.BasicType) else MAX_NESTED
        if self.depth:
            big = MAX_INNER
        if isinstance(t, d.BoundedSequence):
            big = min(big, t.maximum_size)
        return int([0, 1, 2, 3, 7, self.rng.integers(0, 64), big][self.rng.integers(7)])

    def value(self, field: str, t):
        if isinstance(t, d.BasicType):
            return self.number(t.typename)
        if isinstance(t, d.AbstractString):
            return self.string(field, getattr(t, 'maximum_size', None))
        if _is_time(t):
            return self.stamp(_msg_class(t))
        if isinstance(t, d.NamespacedType):
            return self.message(_msg_class(t))
        if isinstance(t, (d.Array, d.AbstractSequence)):
            return self.sequence(t, field, self.length(t))
        raise TypeError(f'unsupported field type {t!r}')

    def message(self, cls):
        msg = cls()
        for field, t in _fields(cls):
            setattr(msg, field, self.value(field, t))
        return msg

    # -- mutations of a (live) template
    def leaves(self, msg, prefix=()) -> list[tuple]:
        """Paths (field names and indices) of the template's leaves, sequences and stamps."""
        out = []
        for field, t in _fields(msg):
            path = prefix + (field,)
            value = getattr(msg, field)
            if _is_time(t) or isinstance(t, (d.BasicType, d.AbstractString)):
                out.append((path, field, t))
            elif isinstance(t, d.NamespacedType):
                out.extend(self.leaves(value, path))
            else:
                out.append((path, field, t))       # the sequence as a whole
                if len(value):
                    i = int(self.rng.integers(len(value)))
                    if isinstance(t.value_type, d.NamespacedType):
                        out.extend(self.leaves(value[i], path + (i,)))
                    else:
                        out.append((path + (i,), field, t.value_type))
        return out

    def _set(self, msg, path, value) -> None:
        obj = msg
        for key in path[:-1]:
            obj = obj[key] if isinstance(key, int) else getattr(obj, key)
        key = path[-1]
        if isinstance(key, int):
            seq = obj
            if isinstance(seq, np.ndarray):
                seq[key] = value
            elif isinstance(seq, array.array):
                seq[key] = value
            else:
                seq[key] = value
        else:
            setattr(obj, key, value)

    def one_broken(self, template):
        msg = deserialize_message(serialize_message(template), type(template))
        leaves = [leaf for leaf in self.leaves(msg)]
        path, field, t = leaves[self.rng.integers(len(leaves))]
        if isinstance(path[-1], int):
            value = self.number(t.typename) if isinstance(t, d.BasicType) else self.string(field)
            if isinstance(t, d.BasicType) and t.typename in ('octet', 'byte') and isinstance(value, bytes):
                value = value[0]
        elif isinstance(t, (d.Array, d.AbstractSequence)):
            value = self.sequence(t, field, self.length(t))
        else:
            value = self.value(field, t)
        self._set(msg, path, value)
        return msg

    def structural(self, template):
        """Template with an id, a stamp, a covariance or a sequence length broken."""
        msg = deserialize_message(serialize_message(template), type(template))
        leaves = self.leaves(msg)
        ids = [lf for lf in leaves if lf[1] in ID_FIELDS and isinstance(lf[2], d.AbstractString)]
        stamps = [lf for lf in leaves if _is_time(lf[2])]
        covs = [lf for lf in leaves if 'covariance' in lf[1] and isinstance(lf[2], (d.Array, d.AbstractSequence))]
        seqs = [lf for lf in leaves if isinstance(lf[2], d.AbstractSequence)]
        groups = [g for g in (ids, stamps, covs, seqs) if g]
        if not groups:
            return self.one_broken(template)
        group = groups[self.rng.integers(len(groups))]
        path, field, t = group[self.rng.integers(len(group))]
        if group is covs:
            n = t.size if isinstance(t, d.Array) else len(getattr(self._get(msg, path[:-1]), path[-1]))
            vals = self.covariance(max(n, 1) if isinstance(t, d.Array) else n, t.value_type.typename)
            value = (np.array(vals, dtype=np.dtype(TYPECODES[t.value_type.typename])) if isinstance(t, d.Array)
                     else array.array(TYPECODES[t.value_type.typename], vals))
        elif group is seqs:
            value = self.sequence(t, field, int(self.rng.choice([0, MAX_ELEMENTS if isinstance(
                t.value_type, d.BasicType) else MAX_NESTED])))
        else:
            value = self.value(field, t)
        self._set(msg, path, value)
        return msg

    def valid_unknown_id(self, template):
        """The live template itself, with one robot id / frame id unknown (else a stamp moved)."""
        msg = deserialize_message(serialize_message(template), type(template))
        leaves = self.leaves(msg)
        ids = [lf for lf in leaves if lf[1] in ('robot_id', 'robot_ids', 'frame_id', 'child_frame_id')
               and isinstance(lf[2], d.AbstractString)]
        if not ids:
            ids = [lf for lf in leaves if _is_time(lf[2])]
        if not ids:
            return self.one_broken(template)
        path, field, t = ids[self.rng.integers(len(ids))]
        value = self.value(field, t)
        self._set(msg, path, value)
        return msg

    @staticmethod
    def _get(msg, path):
        obj = msg
        for key in path:
            obj = obj[key] if isinstance(key, int) else getattr(obj, key)
        return obj


def fingerprint(msg) -> bytes:
    """Cheap content key: scalars, strings and stamps, nested messages, sequence lengths and ends.

    repr() of a whole oversized message costs tens of ms; this costs microseconds.
    """
    parts: list = []

    def walk(m) -> None:
        for field, t in _fields(m):
            v = getattr(m, field)
            if isinstance(t, d.NamespacedType):
                walk(v)
            elif isinstance(t, (d.Array, d.AbstractSequence)):
                parts.append(len(v))
                for e in ((v[0], v[-1]) if len(v) else ()):
                    if isinstance(t.value_type, d.NamespacedType):
                        walk(e)
                    else:
                        parts.append(repr(e))
            else:
                parts.append(repr(v))
    walk(msg)
    return hashlib.sha1(repr(parts).encode()).digest()


def covariance_ok(values, n: int) -> str:
    """'' when an n x n covariance is finite, symmetric and positive definite, else why not."""
    c = np.asarray(values, dtype=float)
    if c.size != n * n:
        return f'{c.size} entries, expected {n * n}'
    c = c.reshape(n, n)
    if not np.all(np.isfinite(c)):
        return 'non-finite'
    if not np.allclose(c, c.T, rtol=1e-9, atol=1e-12 * max(1.0, np.abs(c).max())):
        return 'not symmetric'
    try:
        np.linalg.cholesky(0.5 * (c + c.T))
    except np.linalg.LinAlgError:
        return 'not positive definite'
    return ''


def check_state(msg) -> str:
    x = np.asarray(msg.state, dtype=float)
    if x.size == 0 or not np.all(np.isfinite(x)):
        return 'state empty or non-finite'
    why = covariance_ok(msg.covariance, x.size)
    if why:
        return f'covariance {why}'
    for i, p in enumerate(msg.absolute_poses):
        if not all(math.isfinite(v) for v in (p.x, p.y, p.theta)):
            return f'absolute pose {i} non-finite'
        why = covariance_ok(p.covariance, 3)
        if why:
            return f'absolute pose {i} covariance {why}'
    return ''


def check_pose(msg) -> str:
    p = msg.pose.pose
    vals = [p.position.x, p.position.y, p.position.z, p.orientation.x, p.orientation.y, p.orientation.z,
            p.orientation.w]
    if not all(math.isfinite(v) for v in vals):
        return 'pose non-finite'
    c = np.asarray(msg.pose.covariance, dtype=float).reshape(6, 6)
    idx = [0, 1, 5]   # x, y, yaw: the planar block md_ekf fills (z, roll, pitch are zero)
    why = covariance_ok(c[np.ix_(idx, idx)].reshape(-1), 3)
    if not why and not np.allclose(c, c.T):
        why = 'not symmetric'
    return f'covariance {why}' if why else ''


class Fuzzer:
    def __init__(self, node, args) -> None:
        self.node = node
        self.args = args
        self.rng = np.random.default_rng(args.seed)
        self.sent_hashes: set[bytes] = set()
        self.checked = Counter()
        self.checked_during = Counter()
        self.violations: list[dict] = []
        self.own_echo = Counter()
        self.fuzzing = False
        self.fuzz_end = None           # monotonic time fuzzing stopped
        self.first_state_after = None  # [s] from the end of fuzzing to md_ekf's next valid state
        self.diagnostics: dict[str, dict[str, str]] = {}
        self.diag_names_before: set[str] = set()
        self.diag_names_after: set[str] = set()   # statuses received from 1 s after the end of fuzzing
        self.templates: dict[str, object] = {}
        self.topics: dict[str, dict] = {}

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            rclpy.spin_once(self.node, timeout_sec=0.05)

    # -- discovery
    def discover(self) -> None:
        node = self.node
        subs: dict[str, dict] = {}
        for name, ns in node.get_node_names_and_namespaces():
            if name in OWN_NODES:
                continue
            full = ns.rstrip('/') + '/' + name
            for topic, types in node.get_subscriber_names_and_types_by_node(name, ns):
                entry = subs.setdefault(topic, {'type': types[0], 'subscribers': []})
                entry['subscribers'].append(full)
        self.nodes_before = sorted(ns.rstrip('/') + '/' + n for n, ns in node.get_node_names_and_namespaces()
                                   if n not in OWN_NODES)
        for topic, entry in sorted(subs.items()):
            if topic in EXCLUDED or topic.endswith(EXCLUDED_SUFFIXES):
                entry['excluded'] = True
                continue
            infos = node.get_subscriptions_info_by_topic(topic)
            transient = any(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
            entry['durability'] = 'transient_local' if transient else 'volatile'
            self.topics[topic] = entry
        self.all_subscribed = subs

    def make_publishers(self) -> None:
        for topic, entry in self.topics.items():
            qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL if entry['durability'] == 'transient_local'
                             else DurabilityPolicy.VOLATILE)
            entry['cls'] = _type_class(entry['type'])
            entry['pub'] = self.node.create_publisher(entry['cls'], topic, qos)

    def capture_templates(self, seconds: float) -> None:
        """Keep the last real message of each fuzzed topic as the valid-looking template."""
        subs = []
        for topic, entry in self.topics.items():
            qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT,
                             durability=DurabilityPolicy.VOLATILE)
            if entry['durability'] == 'transient_local':
                qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
            subs.append(self.node.create_subscription(
                entry['cls'], topic, lambda m, t=topic: self.templates.__setitem__(t, m), qos))
        self.spin_for(seconds)
        for sub in subs:
            self.node.destroy_subscription(sub)

    # -- output check
    def watch_outputs(self, robots: list[str]) -> None:
        """Check md_ekf's outputs and keep the diagnostics on a node of their own, spun by a thread.

        The publishing loop never waits for these callbacks, and they never wait for it.
        """
        from rclpy.executors import SingleThreadedExecutor
        self.watch_node = rclpy.create_node('topic_fuzzer_watch', parameter_overrides=[
            rclpy.parameter.Parameter('use_sim_time', rclpy.parameter.Parameter.Type.BOOL, True)])
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.watch_node)
        self.watch_thread = threading.Thread(target=self.executor.spin, daemon=True)
        from formation_msgs.msg import FormationState
        from geometry_msgs.msg import PoseWithCovarianceStamped
        from diagnostic_msgs.msg import DiagnosticArray
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)  # fuzzing floods /formation/state
        watched = [('/formation/state', FormationState, check_state)]
        watched += [(f'/{r}/pose', PoseWithCovarianceStamped, check_pose) for r in robots]
        self.watched = {t for t, _, _ in watched} | {'/diagnostics'}
        for topic, cls, check in watched:
            callback = (lambda m, t=topic, c=cls, f=check: self.on_output(t, c, f, m))
            self.watch_node.create_subscription(cls, topic, callback, qos)
        self.watch_node.create_subscription(DiagnosticArray, '/diagnostics', self.on_diagnostics, qos)
        self.watch_thread.start()

    def on_output(self, topic, cls, check, msg) -> None:
        if fingerprint(msg) in self.sent_hashes:
            self.own_echo[topic] += 1
            return
        self.checked[topic] += 1
        if self.fuzzing:
            self.checked_during[topic] += 1
        why = check(msg)
        if not why and topic == '/formation/state' and self.fuzz_end and self.first_state_after is None:
            self.first_state_after = round(time.monotonic() - self.fuzz_end, 3)
        if why and len(self.violations) < 50:
            self.violations.append({'topic': topic, 'why': why, 'during_fuzz': self.fuzzing})

    def on_diagnostics(self, msg) -> None:
        if fingerprint(msg) in self.sent_hashes:
            return  # one of ours
        if self.fuzz_end is None and not self.fuzzing:
            self.diag_names_before.update(status.name for status in msg.status)
        after = self.fuzz_end is not None and time.monotonic() >= self.fuzz_end + 1.0
        for status in msg.status:
            self.diagnostics[status.name] = {kv.key: kv.value for kv in status.values}
            if after:
                self.diag_names_after.add(status.name)

    # -- fuzzing
    def generate(self, gen: Generator, topic: str, mode: str):
        entry = self.topics[topic]
        template = self.templates.get(topic)
        if template is None:
            template = entry['cls']()
        if mode == 'random':
            return gen.message(entry['cls'])
        return getattr(gen, mode)(template)

    def fuzz(self) -> dict:
        args = self.args
        now = self.node.get_clock().now().nanoseconds * 1e-9
        gen = Generator(self.rng, now if now > 0 else time.time())
        counts: dict[str, Counter] = defaultdict(Counter)
        errors: Counter = Counter()
        topics = sorted(self.topics)
        per_topic = max(1, args.messages // max(len(topics), 1))
        start = time.monotonic()
        self.fuzzing = True
        sent = 0
        round_index = 0
        while sent < args.messages and time.monotonic() - start < args.duration:
            for k, topic in enumerate(topics):
                if sum(counts[topic].values()) >= per_topic:
                    continue
                mode = MODES[(round_index + k) % len(MODES)]
                try:
                    msg = self.generate(gen, topic, mode)
                    data = serialize_message(msg)
                except (AssertionError, TypeError, ValueError, OverflowError, IndexError) as exc:
                    errors[f'{topic}: {type(exc).__name__}: {str(exc)[:80]}'] += 1
                    continue
                if topic in self.watched:
                    self.sent_hashes.add(fingerprint(deserialize_message(data, self.topics[topic]['cls'])))
                self.topics[topic]['pub'].publish(data)   # serialized once
                counts[topic][mode] += 1
                sent += 1
            round_index += 1
            if all(sum(counts[t].values()) >= per_topic for t in topics):
                break
            time.sleep(args.pause)  # let the nodes breathe (the output checks run on their own thread)
        self.fuzzing = False
        self.fuzz_end = time.monotonic()
        return {'messages_sent': sent, 'fuzz_wall_s': round(time.monotonic() - start, 2),
                'per_topic': {t: dict(c) | {'total': sum(c.values())} for t, c in sorted(counts.items())},
                'generation_errors': dict(errors)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--out', required=True, help='JSON report path')
    ap.add_argument('--messages', type=int, default=6000, help='most messages in total')
    ap.add_argument('--duration', type=float, default=45.0, help='longest fuzzing time [wall s]')
    ap.add_argument('--pause', type=float, default=0.002, help='spin between rounds [s]')
    ap.add_argument('--templates', type=float, default=4.0, help='template capture time [s]')
    ap.add_argument('--settle', type=float, default=6.0, help='output check after fuzzing [s]')
    ap.add_argument('--settle-max', type=float, default=30.0,
                    help='longest extra wait for the diagnostics of every node seen before fuzzing [s]')
    ap.add_argument('--robots', type=int, default=3, help='robots robot0..robotN-1 whose /pose is checked')
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--wait-nodes', type=int, default=0, help='wait for this many nodes and a first state')
    ap.add_argument('--wait-timeout', type=float, default=90.0, help='longest wait for the mission [s]')
    args = ap.parse_args(argv)
    rclpy.init()
    # sim time: stamps "now +- x" are relative to the mission's clock
    node = rclpy.create_node('topic_fuzzer', parameter_overrides=[
        rclpy.parameter.Parameter('use_sim_time', rclpy.parameter.Parameter.Type.BOOL, True)])
    try:
        fz = Fuzzer(node, args)
        fz.watch_outputs([f'robot{i}' for i in range(args.robots)])
        deadline = time.monotonic() + args.wait_timeout
        fz.spin_for(2.0)   # discovery
        while args.wait_nodes and time.monotonic() < deadline and (
                len(set(node.get_node_names()) - OWN_NODES) < args.wait_nodes or not fz.checked['/formation/state']):
            fz.spin_for(0.5)
        if args.wait_nodes and not fz.checked['/formation/state']:
            print(f'fuzz: no mission after {args.wait_timeout} s ({len(set(node.get_node_names()) - OWN_NODES)} nodes)',
                  file=sys.stderr)
            return 2
        fz.spin_for(1.0)
        fz.discover()
        fz.make_publishers()
        fz.capture_templates(args.templates)
        before = dict(fz.checked)
        report = fz.fuzz()
        fz.spin_for(args.settle)
        deadline = time.monotonic() + args.settle_max
        while not fz.diag_names_before <= fz.diag_names_after and time.monotonic() < deadline:
            fz.spin_for(0.5)   # a loaded node publishes its diagnostics late: wait for every one seen before
        # a node busy with valid-looking fuzzed input (risk_map: seconds per accepted map) may still be
        # silent: its last status from during the fuzzing is kept (counters only grow)
        report['diagnostics_not_after_fuzz'] = sorted(fz.diag_names_before - fz.diag_names_after)
        nodes_after = sorted(ns.rstrip('/') + '/' + n for n, ns in node.get_node_names_and_namespaces()
                             if n not in OWN_NODES)
        report.update({
            'topics': {t: {k: v for k, v in e.items() if k not in ('pub', 'cls')} for t, e in fz.topics.items()},
            'excluded': sorted(t for t, e in fz.all_subscribed.items() if e.get('excluded')),
            'templates': sorted(fz.templates),
            'outputs_checked_before': before, 'outputs_checked': dict(fz.checked),
            'outputs_checked_during_fuzz': dict(fz.checked_during), 'own_messages_skipped': dict(fz.own_echo),
            'first_state_after_fuzz_s': fz.first_state_after, 'violations': fz.violations,
            'diagnostics': fz.diagnostics,
            'nodes_before': fz.nodes_before, 'nodes_after': nodes_after,
        })
        with open(args.out, 'w') as fh:
            json.dump(report, fh, indent=1, default=str)
        print(f'fuzz: {report["messages_sent"]} messages on {len(fz.topics)} topics in {report["fuzz_wall_s"]} s; '
              f'{sum(fz.checked.values())} outputs checked, {len(fz.violations)} violations')
        return 0
    finally:
        if hasattr(fz, 'executor'):
            # Stop the watch thread before anything is destroyed: a thread still waiting inside rcl
            # while the context shuts down aborted the process at exit (SIGABRT, 1 run in ~10).
            fz.executor.shutdown(timeout_sec=5.0)
            fz.watch_thread.join(timeout=10.0)
            fz.watch_node.destroy_node()
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
