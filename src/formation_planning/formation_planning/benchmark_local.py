"""Offline benchmark of the local planner's cycle on a recorded mission (no DDS traffic needed).

    ros2 run formation_planning benchmark_local --mcap results/door_opens/mission.mcap --out DIR \\
        [--params-file local_planner.yaml ...] [--repeats 3]

Feeds the recorded /planning/risk_map, /planning/global_path, /formation/state and
/formation/fused_features, in log-time order, to the real local_planner node's callbacks (the
same pairing, checks and planner as live) and times every LocalPlanner.update per stage
(LocalResult.timing_ms: local_map, fov, gate_cost, plan, total). One process, one core, the
machine's other load included: run old and new code back to back in one command to compare.
Prints a table and writes DIR/local_planner_benchmark.json.
"""
from __future__ import annotations

import os

for _var in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_var, '1')

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

STAGES = ('local_map', 'fov', 'gate_cost', 'plan', 'total')
TOPICS = ('/planning/risk_map', '/planning/global_path', '/formation/state', '/formation/fused_features')


def read_inputs(path: str) -> list[tuple[str, object]]:
    """Return the local planner's input messages (topic, message) of a recording, in log-time order."""
    from mcap.reader import make_reader
    from rclpy.serialization import deserialize_message

    from formation_localization.replay import message_class

    types: dict[str, type] = {}
    out = []
    with open(path, 'rb') as fh:
        for schema, channel, message in make_reader(fh).iter_messages(topics=list(TOPICS), log_time_order=True):
            if schema.name not in types:
                types[schema.name] = message_class(schema.name)
            out.append((channel.topic, deserialize_message(message.data, types[schema.name])))
    return out


def summarise(samples: list[dict]) -> dict:
    """Return per stage the median, p90, p99 and mean [ms] over the cycles."""
    table = {}
    for stage in STAGES:
        v = np.array([s[stage] for s in samples if stage in s])
        if v.size:
            table[stage] = {'median': float(np.median(v)), 'p90': float(np.percentile(v, 90)),
                            'p99': float(np.percentile(v, 99)), 'mean': float(v.mean()), 'cycles': int(v.size)}
    return table


def run_once(inputs: list[tuple[str, object]], params_files: list[str], domain_id: int | None = None) -> list[dict]:
    """Return the stage timings [ms] of every planner cycle of one pass over the inputs (a fresh node;
    it publishes its outputs as live, on ``domain_id``, default ROS_DOMAIN_ID)."""
    import rclpy

    from formation_planning.local_planner_node import LocalPlannerNode

    args = ['--ros-args'] + [a for f in params_files for a in ('--params-file', f)]
    context = rclpy.Context()
    rclpy.init(args=args, context=context, domain_id=domain_id)
    try:
        node = LocalPlannerNode(context=context, cli_args=args)
        samples: list[dict] = []
        update = node.planner.update

        def timed_update(*a, **kw):
            result = update(*a, **kw)
            samples.append(dict(result.timing_ms))
            return result

        node.planner.update = timed_update
        handlers = {'/planning/risk_map': node.on_risk_map, '/planning/global_path': node.on_global_path,
                    '/formation/state': node.on_state, '/formation/fused_features': node.on_fused_features}
        for topic, msg in inputs:
            handlers[topic](msg)
        node.destroy_node()
        return samples
    finally:
        rclpy.shutdown(context=context)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--mcap', required=True, help='mission.mcap written by formation_sim recorder')
    ap.add_argument('--params-file', action='append', default=[], help='local_planner params YAML (repeatable)')
    ap.add_argument('--repeats', type=int, default=3, help='passes over the recording; the fastest per stage wins')
    ap.add_argument('--out', default='', help='directory for local_planner_benchmark.json')
    ap.add_argument('--domain-id', type=int, default=None, help='ROS domain of the node (default ROS_DOMAIN_ID)')
    a = ap.parse_args(argv)
    for f in a.params_file:
        if not Path(f).is_file():
            print(f'benchmark_local: --params-file {f}: no such file', file=sys.stderr)
            return 2
    try:
        inputs = read_inputs(a.mcap)
    except (OSError, ValueError) as exc:
        print(f'benchmark_local: --mcap {a.mcap}: {exc}', file=sys.stderr)
        return 2
    if not any(topic == '/formation/fused_features' for topic, _ in inputs):
        print(f'benchmark_local: --mcap {a.mcap}: no /formation/fused_features recorded', file=sys.stderr)
        return 2
    passes = [summarise(run_once(inputs, a.params_file, a.domain_id)) for _ in range(max(1, a.repeats))]
    # Per stage and statistic, the least disturbed pass (the machine is shared).
    best = {s: {k: min(p[s][k] for p in passes if s in p) for k in ('median', 'p90', 'p99', 'mean')}
            for s in STAGES if any(s in p for p in passes)}
    cycles = passes[0]['total']['cycles'] if 'total' in passes[0] else 0
    print(f'local planner on {a.mcap}: {cycles} cycles, {len(passes)} passes (best per statistic) [ms]')
    print(f'{"stage":>10} {"median":>8} {"p90":>8} {"p99":>8} {"mean":>8}')
    for stage, row in best.items():
        print(f'{stage:>10} ' + ' '.join(f'{row[k]:8.2f}' for k in ('median', 'p90', 'p99', 'mean')))
    if a.out:
        out = Path(a.out)
        out.mkdir(parents=True, exist_ok=True)
        report = {'mcap': a.mcap, 'params_files': a.params_file, 'cycles': cycles, 'best_ms': best,
                  'passes_ms': passes, 'python': platform.python_version(), 'numpy': np.__version__,
                  'machine': platform.machine()}
        (out / 'local_planner_benchmark.json').write_text(json.dumps(report, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
