"""Benchmark the scan simulation: time per robot per scan and the achievable real-time factor.

For every shipped world and 1, 3 and 5 robots, the formation drives forward for ``--seconds``
of sim time at the sim's default step; each 250 ms cycle casts every robot's SICK scan and
every follower's Hokuyo scan. Simulation compute only (no ROS serialisation). Prints a
table and writes DIR/scan_benchmark.json.
"""
from __future__ import annotations

import argparse
import json
import pathlib
import platform
import sys
import time

import numpy as np

from formation_sim.core.simulator import Simulator
from formation_sim.core.world import load_world, resolve_world_path
from formation_sim.paths import data_dirs

WORLDS = ['office_door', 'office_door_closed', 'office_door_closed_short', 'office_door_opens', 'loop_250m', 'loop_250m_box']
STEP = 0.05  # sim step [s], as the sim node's default


def run_case(world_name: str, count: int, seconds: float, seed: int) -> dict:
    """Return timings for one world and robot count."""
    world = load_world(resolve_world_path(world_name, data_dirs('worlds')))
    sim = Simulator(world, count, seed, systematic_laser_error=True)
    sick_t, hokuyo_t = [], []
    t_wall0 = time.perf_counter()
    steps_per_scan = int(round(1.0 / (sim.sick.rate * STEP)))
    n_steps = int(round(seconds / STEP))
    for k in range(n_steps):
        for r in sim.robots:
            r.command(0.3, 0.05, sim.time)
        sim.step(STEP)
        if k % steps_per_scan == 0:
            for i in range(count):
                t0 = time.perf_counter()
                sim.scan(i, 'sick')
                sick_t.append(time.perf_counter() - t0)
                if i > 0:
                    t0 = time.perf_counter()
                    sim.scan(i, 'hokuyo')
                    hokuyo_t.append(time.perf_counter() - t0)
    wall = time.perf_counter() - t_wall0
    sick_ms = np.array(sick_t) * 1e3
    hok_ms = np.array(hokuyo_t) * 1e3
    return {'world': world_name, 'robots': count, 'segments': world.segment_count(),
            'people': len(world.people), 'sim_seconds': n_steps * STEP, 'wall_seconds': wall,
            'sick_ms_median': float(np.median(sick_ms)), 'sick_ms_p99': float(np.percentile(sick_ms, 99)),
            'hokuyo_ms_median': float(np.median(hok_ms)) if len(hok_ms) else None,
            'hokuyo_ms_p99': float(np.percentile(hok_ms, 99)) if len(hok_ms) else None,
            'achievable_real_time_factor': float(n_steps * STEP / wall)}


def main(argv: list[str] | None = None) -> int:
    """Run all cases, print the table, write the JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--out', default='.', help='output directory for scan_benchmark.json')
    parser.add_argument('--seconds', type=float, default=20.0, help='sim seconds per case')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--worlds', nargs='*', default=WORLDS)
    args = parser.parse_args(argv)
    rows = [run_case(w, n, args.seconds, args.seed) for w in args.worlds for n in (1, 3, 5)]
    header = (f'{"world":20s} {"robots":>6s} {"segs":>5s} {"SICK med ms":>11s} {"SICK p99":>9s} '
              f'{"Hok med ms":>10s} {"Hok p99":>8s} {"max RTF":>8s}')
    print(header)
    for r in rows:
        hok = (f'{r["hokuyo_ms_median"]:10.3f} {r["hokuyo_ms_p99"]:8.3f}' if r['hokuyo_ms_median'] is not None
               else f'{"-":>10s} {"-":>8s}')
        print(f'{r["world"]:20s} {r["robots"]:6d} {r["segments"]:5d} {r["sick_ms_median"]:11.3f} '
              f'{r["sick_ms_p99"]:9.3f} {hok} {r["achievable_real_time_factor"]:8.1f}')
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / 'scan_benchmark.json'
    path.write_text(json.dumps({'machine': platform.platform(), 'python': platform.python_version(),
                                'numpy': np.__version__, 'step': STEP, 'cases': rows}, indent=2))
    print(f'wrote {path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
