"""Markdown table of mission summaries: `python -m formation_sim.scenario_table RESULTS_DIR [--out FILE]`.

Reads every RESULTS_DIR/**/summary.json written by the mission monitor (one per run) and
prints one row per run, in the order scenario, robots.
"""
from __future__ import annotations

import argparse
import json
import pathlib
import sys

COLUMNS = [  # (header, summary key or callable)
    ('scenario', 'scenario'), ('robots', 'robots'), ('goal', 'goal_reached'), ('outcome', 'outcome'),
    ('collisions', 'collisions'), ('min clearance [m]', 'min_clearance_m'), ('mission [s]', 'mission_time_s'),
    ('wall [s]', 'wall_time_s'), ('path [m]', 'path_length_m'), ('replans', 'replans'),
    ('threshold', 'risk_threshold'), ('max waypoint jump', 'max_waypoint_jump'), ('filter', 'filter'),
    ('ANEES', 'anees'), ('NEES ≤ upper', 'nees_below_upper_fraction'), ('pos. RMSE [m]', 'position_rmse_m'),
    ('heading RMSE [rad]', 'heading_rmse_rad'),
    ('leader cycle median / p99 [ms]', lambda s: _pair(s.get('leader_cycle_ms'))),
    ('dropped', 'messages_dropped'),
    ('leader to door [m]', lambda s: _fmt(min((v for v in (s.get('door_distance_m') or {}).values()
                                                if v is not None), default=None))),
]


def _fmt(value) -> str:
    if value is None:
        return '–'
    if isinstance(value, bool):
        return 'yes' if value else 'no'
    if isinstance(value, float):
        return f'{value:.3g}' if abs(value) < 100 else f'{value:.0f}'
    return str(value)


def _pair(cycle: dict | None) -> str:
    if not cycle or cycle.get('median') is None:
        return '–'
    return f'{cycle["median"]:.0f} / {cycle["p99"]:.0f}'


def table(summaries: list[dict]) -> str:
    """Return the markdown table of the summaries."""
    lines = ['| ' + ' | '.join(h for h, _ in COLUMNS) + ' |', '|' + '---|' * len(COLUMNS)]
    for s in sorted(summaries, key=lambda s: (str(s.get('scenario')), int(s.get('robots') or 0))):
        cells = [key(s) if callable(key) else _fmt(s.get(key)) for _, key in COLUMNS]
        lines.append('| ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines) + '\n'


def main(argv: list[str] | None = None) -> int:
    """Print (and optionally write) the table of every summary.json below a directory."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('results', type=pathlib.Path)
    parser.add_argument('--out', type=pathlib.Path)
    args = parser.parse_args(argv)
    files = sorted(args.results.glob('**/summary.json'))
    if not files:
        print(f'scenario_table: no summary.json below {args.results}', file=sys.stderr)
        return 1
    text = table([json.loads(f.read_text()) for f in files])
    print(text, end='')
    if args.out:
        args.out.write_text(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
