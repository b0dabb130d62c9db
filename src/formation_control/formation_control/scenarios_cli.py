"""Run the reference scenarios of the spring-damper formation and print/write their metrics.

Usage: ros2 run formation_control scenarios [--out DIR]  (writes DIR/control_scenarios.json)
"""
from __future__ import annotations

import argparse
import json
import math
import os
import time

from formation_control.core import scenarios as sc

KEYS = ('min_clearance', 'min_robot_distance', 'max_shape_error', 'final_shape_error',
        'recovery_distance', 'recovery_time', 'reached')


def _row(name: str, metrics: dict) -> dict:
    return {'scenario': name, **{k: v for k, v in metrics.items() if k != 'result'}}


def main(argv: list[str] | None = None) -> None:
    """Run every scenario, print a table and write JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--out', default='.', help='directory for control_scenarios.json')
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    rows = [_row('free_space_perturbation', sc.run_free_space()),
            _row('corridor_1.6m', sc.run_corridor()),
            _row('door_1.0m', sc.run_door())]
    for t_cross, direction in ((12.0, 1.0), (15.0, -1.0), (18.0, 1.0)):
        rows.append(_row(f'person_t{t_cross:g}_{"up" if direction > 0 else "down"}',
                         sc.run_person(t_cross, direction=direction)))
    wall = time.perf_counter() - t0
    print(f'{"scenario":26s}' + ''.join(f'{k:>20s}' for k in ('settling_time', 'overshoot') + KEYS))
    for row in rows:
        cells = []
        for k in ('settling_time', 'overshoot') + KEYS:
            v = row.get(k, '')
            cells.append(f'{v:20.3f}' if isinstance(v, float) and math.isfinite(v) else f'{str(v):>20s}')
        print(f'{row["scenario"]:26s}' + ''.join(cells))
    print(f'total wall time {wall:.1f} s')
    os.makedirs(args.out, exist_ok=True)
    path = os.path.join(args.out, 'control_scenarios.json')
    with open(path, 'w', encoding='utf-8') as handle:
        json.dump({'scenarios': rows, 'wall_time_s': wall}, handle, indent=2, default=str)
    print(f'wrote {path}')


if __name__ == '__main__':
    main()
