"""Offline replay of a recorded mission through the leader's pipeline, with NEES against ground truth.

    replay --mcap results/door_opens/mission.mcap --filter md_ekf,schmidt,ekf [--out DIR]

Reads the MCAP written by formation_sim's recorder (``mcap`` package, rclpy's CDR
deserialiser) and feeds /map/features, /<robot>/odom and /<robot>/observations,
in log-time order, through exactly the code the md_ekf node runs: the same
message checks (core.validation), core.pipeline.LeaderPipeline (gather,
predict, JCBB, update, fuse), with /clock as the node's "now" and a cycle after
every message (the node polls every 20 ms of sim time). Every processed batch is
scored against /<robot>/ground_truth interpolated at its stamp: NEES of the
leader-centric state (the mission monitor's definition), position error. The
recorded /formation/state is scored the same way for comparison.

Deterministic: the same file and options give the same numbers.
"""
from __future__ import annotations

import os

for _var in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_var, '1')

import argparse  # noqa: E402
import bisect  # noqa: E402
import importlib  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import re  # noqa: E402
import sys  # noqa: E402
from dataclasses import dataclass, field  # noqa: E402

import numpy as np  # noqa: E402
from scipy.stats import chi2  # noqa: E402

from formation_control.core import formation_model as fm  # noqa: E402
from formation_control.core.se2 import wrap_angle  # noqa: E402
from formation_localization.core.features import FeatureSet  # noqa: E402
from formation_localization.core.filters import FILTERS, MD_VARIANTS  # noqa: E402
from formation_localization.core.pipeline import LeaderPipeline, PipelineConfig  # noqa: E402
from formation_localization.core.validation import InputError, observation_features, odometry_pose  # noqa: E402

ROBOT_TOPIC = re.compile(r'^/(?P<robot>[^/]+)/(?P<kind>odom|observations|ground_truth)$')
TYPE_CORNER = 1  # formation_msgs/Feature.CORNER


@dataclass
class Recording:
    """The messages of a mission the replay needs, in log-time order."""

    events: list = field(default_factory=list)  # (log_time_s, kind, robot, payload)
    truth: dict = field(default_factory=dict)  # robot -> (times (n,), poses (n, 3))
    states: list = field(default_factory=list)  # (stamp, robot_ids, state, covariance)
    robots: list = field(default_factory=list)


def _stamp(s) -> float:
    return float(s.sec) + 1e-9 * float(s.nanosec)


def _yaw(q) -> float:
    return 2.0 * math.atan2(q.z, q.w)


def message_class(schema_name: str) -> type:
    """Return the ROS 2 message class of an MCAP schema name ('pkg/msg/Type', or 'pkg/Type' as the recorder writes)."""
    pkg, _, cls = schema_name.partition('/msg/') if '/msg/' in schema_name else schema_name.partition('/')
    return getattr(importlib.import_module(f'{pkg}.msg'), cls)


def read_recording(path: str) -> Recording:
    """Read and deserialise the topics the leader uses (plus ground truth and the live state)."""
    from mcap.reader import make_reader
    from rclpy.serialization import deserialize_message

    rec = Recording()
    truth: dict[str, list] = {}
    types: dict[str, type] = {}
    robots: set[str] = set()
    with open(path, 'rb') as fh:
        reader = make_reader(fh)
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            topic = channel.topic
            m = ROBOT_TOPIC.match(topic)
            wanted = topic in ('/clock', '/map/features', '/formation/state') or m is not None
            if not wanted or schema is None:
                continue
            if schema.name not in types:
                types[schema.name] = message_class(schema.name)
            msg = deserialize_message(message.data, types[schema.name])
            t = message.log_time * 1e-9
            if topic == '/clock':
                rec.events.append((t, 'clock', '', _stamp(msg.clock)))
            elif topic == '/map/features':
                rec.events.append((t, 'map', '', msg))
            elif topic == '/formation/state':
                rec.states.append((_stamp(msg.header.stamp), list(msg.robot_ids), np.asarray(msg.state, float),
                                   np.asarray(msg.covariance, float)))
            else:
                robot, kind = m.group('robot'), m.group('kind')
                if kind == 'ground_truth':
                    p = msg.pose.pose
                    truth.setdefault(robot, []).append((_stamp(msg.header.stamp),
                                                        [p.position.x, p.position.y, _yaw(p.orientation)]))
                    continue
                robots.add(robot)
                rec.events.append((t, kind, robot, msg))
    for robot, samples in truth.items():
        samples.sort(key=lambda s: s[0])
        rec.truth[robot] = (np.array([s[0] for s in samples]), np.array([s[1] for s in samples]))
    rec.robots = sorted(robots, key=lambda r: (len(r), r))
    return rec


def write_subset(src: str, dst: str, until: float | None = None) -> int:
    """Copy the topics the replay reads (log time ≤ ``until`` s after the first message) into ``dst``; return the count.

    Used to make small test fixtures from a mission recording (test/data/).
    """
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer

    count = 0
    with open(src, 'rb') as fin, open(dst, 'wb') as fout:
        reader = make_reader(fin)
        writer = Writer(fout, compression=CompressionType.ZSTD)
        writer.start()
        schemas, channels, t0 = {}, {}, None
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            t0 = message.log_time if t0 is None else t0
            if until is not None and message.log_time - t0 > until * 1e9:
                break
            if not (channel.topic in ('/clock', '/map/features') or ROBOT_TOPIC.match(channel.topic)):
                continue
            if schema.id not in schemas:
                schemas[schema.id] = writer.register_schema(schema.name, schema.encoding, schema.data)
            if channel.id not in channels:
                channels[channel.id] = writer.register_channel(channel.topic, channel.message_encoding,
                                                               schemas[schema.id], channel.metadata)
            writer.add_message(channels[channel.id], message.log_time, message.data, message.publish_time)
            count += 1
        writer.finish()
    return count


def truth_at(rec: Recording, robot: str, t: float) -> np.ndarray | None:
    """Return the true pose at t (linear interpolation, heading on the circle); None outside the record."""
    if robot not in rec.truth:
        return None
    times, poses = rec.truth[robot]
    if t < times[0] - 1e-6 or t > times[-1] + 1e-6:
        return None
    k = bisect.bisect_left(times.tolist(), t)
    if k == 0:
        return poses[0].copy()
    if k >= len(times) or times[k] == t:
        return poses[min(k, len(times) - 1)].copy()
    w = (t - times[k - 1]) / max(times[k] - times[k - 1], 1e-9)
    out = poses[k - 1] + w * (poses[k] - poses[k - 1])
    out[2] = poses[k - 1][2] + w * math.remainder(poses[k][2] - poses[k - 1][2], 2 * math.pi)
    return out


def score(rec: Recording, robots: list[str], t: float, x: np.ndarray, p: np.ndarray) -> dict | None:
    """Return NEES (leader-centric, as the mission monitor) and errors of one estimate at stamp t."""
    truths = [truth_at(rec, r, t) for r in robots]
    if any(v is None for v in truths):
        return None
    true_abs = np.stack(truths)
    x_true, _ = fm.leader_centric_from_absolute(true_abs)
    e = np.asarray(x, float) - x_true
    e[2::3] = wrap_angle(e[2::3])
    try:
        value = float(e @ np.linalg.solve(p, e))
    except np.linalg.LinAlgError:
        return None
    est_abs, _ = fm.absolute_poses(np.asarray(x, float))
    abs_err = est_abs - true_abs
    return {'t': t, 'nees': value, 'error': e.tolist(),
            'pos_err2': float(np.mean(np.sum(abs_err[:, :2] ** 2, axis=1))),
            'head_err2': float(np.mean(wrap_angle(abs_err[:, 2]) ** 2))}


def summarise(samples: list[dict], dim: int) -> dict:
    """Return ANEES, fraction of steps below the one-run 95 % upper bound, RMSEs."""
    if not samples:
        return {'steps': 0}
    nees = np.array([s['nees'] for s in samples])
    upper = float(chi2.ppf(0.975, dim))
    return {'steps': int(nees.size), 'anees': float(nees.mean() / dim), 'nees_median': float(np.median(nees)),
            'nees_upper_bound_95': upper, 'nees_below_upper_fraction': float(np.mean(nees <= upper)),
            'position_rmse_m': float(math.sqrt(np.mean([s['pos_err2'] for s in samples]))),
            'heading_rmse_rad': float(math.sqrt(np.mean([s['head_err2'] for s in samples])))}


def with_map_params(stochastic_map, map_params: np.ndarray | None):
    """Return ``stochastic_map`` with its feature estimate replaced by ``map_params`` (n, 2); ValueError on a shape mismatch."""
    if map_params is None:
        return stochastic_map
    from formation_localization.core.features import StochasticMap
    fs = stochastic_map.features
    params = np.asarray(map_params, dtype=float)
    if params.shape != fs.params.shape:
        raise ValueError(f'map_params has shape {params.shape}, the recorded map {fs.params.shape}')
    return StochasticMap(FeatureSet(fs.types, params.copy(), fs.covariances, fs.endpoints, fs.ids),
                         stochastic_map.joint_covariance)


def _keep_features(fs: FeatureSet, keep: np.ndarray) -> FeatureSet:
    return FeatureSet(fs.types[keep], fs.params[keep], fs.covariances[keep], fs.endpoints[keep], fs.ids[keep])


def replay(rec: Recording, config: PipelineConfig, drop_corners: bool = False,
           sensors: set[str] | None = None, map_params: np.ndarray | None = None) -> tuple[list[dict], LeaderPipeline]:
    """Run one filter over the recording; return the scored steps and the pipeline (rejections).

    ``map_params`` (n, 2), optional: replaces the recorded map's feature estimate (its covariance is
    kept), e.g. another draw of the same prior map (formation_sim's ``map_draws``): the recorded
    observations come from the true world, so every draw is a valid Monte Carlo run of the map error.
    """
    from formation_localization.conversions import stochastic_map_from_msg

    pipe = LeaderPipeline(config)
    now: float | None = None
    steps: list[dict] = []

    def cycle() -> None:
        for stamp in pipe.ready_batches(now):
            result = pipe.process(stamp)
            if result is None or pipe.filter is None:
                continue
            row = score(rec, config.robot_ids, result.stamp, pipe.filter.x, pipe.filter.p)
            if row is None:
                continue
            row.update({'nis': result.update.nis, 'dof': result.update.dof, 'mode': result.update.mode,
                        'ok': result.update.ok, 'matched': result.matched, 'observations': result.observations,
                        'missing': result.missing_robots})
            steps.append(row)

    for _, kind, robot, payload in rec.events:
        if kind == 'clock':
            now = payload if payload > 0 else None
        elif kind == 'map':
            try:
                pipe.set_map(with_map_params(stochastic_map_from_msg(payload), map_params))
            except (InputError, ValueError):
                pipe.reject('bad_map')
        elif kind == 'odom':
            p = payload.pose.pose
            try:
                pose = odometry_pose(p.position.x, p.position.y, p.orientation.z, p.orientation.w)
            except InputError as exc:
                pipe.reject(exc.reason)
                continue
            pipe.add_odometry(robot, _stamp(payload.header.stamp), pose, now)
        elif kind == 'observations':
            if sensors is not None and payload.sensor not in sensors:
                continue
            feats = payload.features
            try:
                fs = observation_features([f.type for f in feats], [list(f.params) for f in feats],
                                          [list(f.covariance) for f in feats], [list(f.endpoints) for f in feats])
            except InputError as exc:
                pipe.reject(exc.reason)
                continue
            if drop_corners:
                fs = _keep_features(fs, fs.types != TYPE_CORNER)
            pipe.add_observations(robot, _stamp(payload.header.stamp), fs, now, payload.sensor)
        cycle()
    if now is not None:
        now += 10.0  # flush: every pending batch is past its deadline
        cycle()
    return steps, pipe


def live_samples(rec: Recording, robots: list[str]) -> list[dict]:
    """Score the recorded /formation/state messages."""
    out = []
    for stamp, ids, x, cov in rec.states:
        if ids != robots:
            continue
        row = score(rec, robots, stamp, x, cov.reshape(x.size, x.size))
        if row is not None:
            out.append(row)
    return out


def _parse(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog='replay', description=__doc__.split('\n\n')[0])
    ap.add_argument('--mcap', required=True, help='mission.mcap written by formation_sim recorder')
    ap.add_argument('--filter', default='md_ekf', help=f'comma list of {",".join(FILTERS)}')
    ap.add_argument('--robots', default='', help='comma list, leader first (default: the recorded robots)')
    ap.add_argument('--initial-poses', default='', help='x,y,yaw per robot (default: ground truth at the first odom)')
    ap.add_argument('--params-file', default='', help='md_ekf params YAML (e.g. config/md_ekf.yaml) for the config')
    ap.add_argument('--md-variant', default=None, choices=MD_VARIANTS, help='default: the params file\'s, else the pipeline default')
    ap.add_argument('--gather-window', type=float, default=None)
    ap.add_argument('--gather-deadline', type=float, default=None)
    ap.add_argument('--drop-corners', action='store_true', help='diagnosis: ignore corner observations')
    ap.add_argument('--range-bias', default=None,
                    help='sensor=sigma,... common range offset per sensor (default: the params file\'s); "none" = off')
    ap.add_argument('--corners-in-update', choices=('true', 'false'), default=None,
                    help='use corner observations in the update (default: the params file\'s)')
    ap.add_argument('--pair-once-per', choices=('robot', 'scan'), default=None,
                    help='a map feature pairs once per robot or per scan (default: the params file\'s)')
    ap.add_argument('--sensors', default='', help='diagnosis: only observations of these sensors (e.g. scan)')
    ap.add_argument('--odom-sigma-fixed', default=None, help='x,y,yaw per cycle (default: the params file\'s)')
    ap.add_argument('--odom-variance-per-metre', default=None, help='x,y,yaw (default: the params file\'s)')
    ap.add_argument('--odom-variance-per-radian', default=None, help='x,y,yaw (default: the params file\'s)')
    ap.add_argument('--parallel-line-sigma', type=float, default=None,
                    help="lines parallel within this many sigma share their Jacobian's direction (0 = off; default: the params file's)")
    ap.add_argument('--parallel-line-false-split', type=float, default=None,
                    help='family-wise split probability of parallel lines (0 = off; default: the params file\'s)')
    ap.add_argument('--difference-within-robot', choices=('true', 'false'), default=None,
                    help='md_ekf: difference a feature against the same robot only (default: the params file\'s)')
    ap.add_argument('--differenced-gate', type=float, default=None,
                    help="md_ekf differenced-innovation gate probability, 0 = off (default: the params file's)")
    ap.add_argument('--track-map-cross', choices=('true', 'false'), default=None,
                    help="md_ekf keeps the state-map cross-covariance (default: the params file's)")
    ap.add_argument('--steps', action='store_true', help='print every step')
    ap.add_argument('--out', default='', help='directory for replay.json')
    ap.add_argument('--write-subset', default='', help='only copy the replayed topics into this MCAP (a fixture)')
    ap.add_argument('--until', type=float, default=None, help='with --write-subset: first this many seconds')
    return ap.parse_args(argv)


def _config_from_args(args: argparse.Namespace, rec: Recording) -> tuple[PipelineConfig, list[str]]:
    params: dict = {}
    if args.params_file:
        import yaml
        with open(args.params_file) as fh:
            spec = yaml.safe_load(fh) or {}
        for section in spec.values():
            if isinstance(section, dict):
                params.update(section.get('ros__parameters', {}))
    robots = ([r for r in args.robots.split(',') if r] or list(params.get('robots', [])) or rec.robots)
    unknown = [r for r in robots if r not in rec.truth]
    if unknown:  # e.g. the shipped md_ekf.yaml's three robots on a 2-robot recording
        raise ValueError(f'no ground truth of {", ".join(unknown)} in the recording (it has {", ".join(rec.robots)}); '
                         'pass --robots')
    if args.initial_poses:
        poses = np.array([float(v) for v in args.initial_poses.split(',')]).reshape(-1, 3)
    else:
        first = min(e[0] for e in rec.events if e[1] == 'odom')
        t0 = min(_stamp(e[3].header.stamp) for e in rec.events if e[1] == 'odom' and e[0] == first)
        poses = np.stack([truth_at(rec, r, max(t0, rec.truth[r][0][0])) for r in robots])
    x0, _ = fm.leader_centric_from_absolute(poses)
    kw = {k: tuple(params[k]) for k in ('initial_sigma', 'odom_sigma_fixed', 'odom_variance_per_metre',
                                        'odom_variance_per_radian') if k in params}
    kw.update({k: float(params[k]) for k in ('ic_probability', 'jc_probability', 'gather_window',
                                             'gather_deadline', 'max_future') if k in params})
    if 'range_bias_sensors' in params:
        kw['range_bias_sigma'] = dict(zip(params['range_bias_sensors'], map(float, params['range_bias_sigma'])))
    if args.range_bias is not None:
        kw['range_bias_sigma'] = ({} if args.range_bias == 'none' else
                                  {k: float(v) for k, v in (item.split('=') for item in args.range_bias.split(','))})
    if 'update_with_corners' in params:
        kw['update_with_corners'] = bool(params['update_with_corners'])
    if args.corners_in_update is not None:
        kw['update_with_corners'] = args.corners_in_update == 'true'
    if 'pair_once_per' in params:
        kw['pair_once_per'] = str(params['pair_once_per'])
    if args.pair_once_per is not None:
        kw['pair_once_per'] = args.pair_once_per
    if 'md_variant' in params:
        kw['md_variant'] = str(params['md_variant'])
    if args.md_variant is not None:
        kw['md_variant'] = args.md_variant
    if 'parallel_line_sigma' in params:
        kw['parallel_line_sigma'] = float(params['parallel_line_sigma'])
    if args.parallel_line_sigma is not None:
        kw['parallel_line_sigma'] = args.parallel_line_sigma
    if 'parallel_line_false_split' in params:
        kw['parallel_line_false_split'] = float(params['parallel_line_false_split'])
    if args.parallel_line_false_split is not None:
        kw['parallel_line_false_split'] = args.parallel_line_false_split
    if 'track_map_cross' in params:
        kw['track_map_cross'] = bool(params['track_map_cross'])
    if 'difference_within_robot' in params:
        kw['difference_within_robot'] = bool(params['difference_within_robot'])
    if args.difference_within_robot is not None:
        kw['difference_within_robot'] = args.difference_within_robot == 'true'
    if 'differenced_gate' in params:
        kw['differenced_gate'] = float(params['differenced_gate'])
    if args.differenced_gate is not None:
        kw['differenced_gate'] = args.differenced_gate
    if args.track_map_cross is not None:
        kw['track_map_cross'] = args.track_map_cross == 'true'
    for key in ('odom_sigma_fixed', 'odom_variance_per_metre', 'odom_variance_per_radian'):
        if getattr(args, key) is not None:
            kw[key] = tuple(float(v) for v in getattr(args, key).split(','))
    if args.gather_window is not None:
        kw['gather_window'] = args.gather_window
    if args.gather_deadline is not None:
        kw['gather_deadline'] = args.gather_deadline
    return PipelineConfig(robot_ids=robots, initial_state=x0, **kw), robots


def main(argv: list[str] | None = None) -> int:
    """Replay a recording with every requested filter and print the NEES summary."""
    args = _parse(argv)
    filters = [f for f in args.filter.split(',') if f]
    bad = [f for f in filters if f not in FILTERS]
    if bad:
        print(f'replay: unknown filter {bad[0]!r}; expected {", ".join(FILTERS)}', file=sys.stderr)
        return 2
    if args.write_subset:
        print(f'{write_subset(args.mcap, args.write_subset, args.until)} messages -> {args.write_subset}')
        return 0
    rec = read_recording(args.mcap)
    try:
        config, robots = _config_from_args(args, rec)
    except ValueError as exc:
        print(f'replay: {exc}', file=sys.stderr)
        return 2
    dim = 3 * len(robots)
    sensors = {s for s in args.sensors.split(',') if s} or None
    report = {'mcap': args.mcap, 'robots': robots, 'dim': dim, 'live': summarise(live_samples(rec, robots), dim),
              'filters': {}}
    print(f'{"source":>8} {"steps":>5} {"ANEES":>8} {"NEES med":>8} {"<=upper":>8} {"pos RMSE":>9} {"head RMSE":>9}')

    def line(name: str, s: dict) -> None:
        if s.get('steps'):
            print(f'{name:>8} {s["steps"]:5d} {s["anees"]:8.2f} {s["nees_median"]:8.2f} '
                  f'{100 * s["nees_below_upper_fraction"]:7.1f}% {s["position_rmse_m"]:9.4f} {s["heading_rmse_rad"]:9.4f}')
        else:
            print(f'{name:>8} no scored steps')

    line('live', report['live'])
    for name in filters:
        config.filter_name = name
        steps, pipe = replay(rec, config, args.drop_corners, sensors)
        s = summarise(steps, dim)
        s['rejected'] = dict(pipe.rejected)
        report['filters'][name] = {'summary': s, 'steps': steps}
        line(name, s)
        if args.steps:
            for row in steps:
                print(f'  t={row["t"]:8.3f} {row["mode"]:>11} matched={row["matched"]:3d} obs={row["observations"]:3d} '
                      f'nis={row["nis"]:9.2f}/{row["dof"]:<3d} nees={row["nees"]:9.2f} missing={",".join(row["missing"])}')
        if pipe.rejected:
            print(f'          rejected: {dict(pipe.rejected)}')
    if args.out:
        os.makedirs(args.out, exist_ok=True)
        with open(os.path.join(args.out, 'replay.json'), 'w') as fh:
            json.dump(report, fh, indent=1)
    return 0


if __name__ == '__main__':
    sys.exit(main())
