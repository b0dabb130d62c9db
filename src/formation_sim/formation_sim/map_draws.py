"""Monte Carlo over the prior map's error on one recorded mission (live data, no DDS).

    ros2 run formation_sim map_draws --mcap results/door_opens/mission.mcap --world office_door_opens \\
        --seeds 1-20 --filter md_ekf,schmidt [--params-file md_ekf.yaml] [--out DIR] [replay options]

A mission runs on one draw of the a-priori map (core.prior_map: estimate = truth + one draw of the
mapping error), so one run's NEES says little about a filter's handling of the map noise: the
error is drawn once and persists over the whole run. The recorded observations, odometry and
ground truth come from the true world and do not depend on the draw, so the same recording is
replayed (formation_localization's ``replay``, the leader's own pipeline) once per map seed with
that seed's estimate in place of the recorded one, the covariance unchanged. Every seed is then
an independent Monte Carlo run of the map error on real scans. Reports per filter the fraction of
draws whose run is at or below the one-run 95 % NEES upper bound on >= ``--goal`` of its steps,
with a Clopper-Pearson 95 % interval.
"""
from __future__ import annotations

import os

for _var in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_var, '1')

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
from scipy.stats import beta  # noqa: E402

MATCH_TOLERANCE = 1e-6  # the recorded map estimate must equal the rebuilt one [m or rad]


def parse_seeds(text: str) -> list[int]:
    """Return the seeds of '1-20', '3,5,8' or '1-4,9'; ValueError naming the bad item."""
    seeds: list[int] = []
    for item in (t.strip() for t in text.split(',') if t.strip()):
        lo, _, hi = item.partition('-')
        try:
            a, b = int(lo), int(hi or lo)
        except ValueError:
            raise ValueError(f'--seeds: {item!r} is not a seed or a range a-b') from None
        if a < 0 or b < a:
            raise ValueError(f'--seeds: {item!r} is not a non-negative range a-b with a <= b')
        seeds.extend(range(a, b + 1))
    if not seeds:
        raise ValueError('--seeds: no seed given')
    return seeds


def clopper_pearson(successes: int, trials: int, confidence: float = 0.95) -> tuple[float, float]:
    """Return the two-sided Clopper-Pearson interval of a binomial proportion."""
    alpha = 1.0 - confidence
    lo = 0.0 if successes == 0 else float(beta.ppf(alpha / 2, successes, trials - successes + 1))
    hi = 1.0 if successes == trials else float(beta.ppf(1 - alpha / 2, successes + 1, trials - successes))
    return lo, hi


def map_draw(world, seed: int) -> np.ndarray:
    """Return the feature estimate (n, 2) of ``world``'s prior map drawn with ``seed``."""
    from formation_sim.core.prior_map import build_prior_map
    return build_prior_map(world, seed).stochastic_map.features.params


def recorded_map(rec):
    """Return the first /map/features message of a recording; ValueError if there is none."""
    for _, kind, _, payload in rec.events:
        if kind == 'map':
            return payload
    raise ValueError('the recording has no /map/features message')


def summarise_draws(rows: list[dict], filters: list[str], goal: float) -> dict:
    """Return per filter: draws, passing draws (fraction >= goal), their interval, median and min fraction."""
    out = {}
    for name in filters:
        fr = np.array([r[name]['nees_below_upper_fraction'] for r in rows])
        passed = int(np.sum(fr >= goal))
        lo, hi = clopper_pearson(passed, fr.size)
        out[name] = {'draws': int(fr.size), 'passing_draws': passed, 'passing_fraction': passed / fr.size,
                     'passing_fraction_ci95': [lo, hi], 'median_fraction': float(np.median(fr)),
                     'min_fraction': float(fr.min()),
                     'anees_median': float(np.median([r[name]['anees'] for r in rows]))}
    return out


def _parse(argv: list[str] | None) -> tuple[argparse.Namespace, list[str]]:
    ap = argparse.ArgumentParser(prog='map_draws', description=__doc__.split('\n\n')[0])
    ap.add_argument('--mcap', required=True, help='mission.mcap written by the recorder')
    ap.add_argument('--world', required=True, help='world name or YAML whose prior map the mission used')
    ap.add_argument('--seeds', default='1-20', help='map seeds, e.g. 1-20 or 1,4,9 (default 1-20)')
    ap.add_argument('--filter', default='md_ekf', help='comma list of the leader\'s filters')
    ap.add_argument('--goal', type=float, default=0.9, help='per-run fraction of steps <= upper bound (default 0.9)')
    ap.add_argument('--out', default='', help='directory for map_draws.json')
    return ap.parse_known_args(argv)


def main(argv: list[str] | None = None) -> int:
    """Replay the recording once per map draw and print the table and the summary."""
    from formation_localization import replay
    from formation_localization.conversions import stochastic_map_from_msg
    from formation_localization.core.filters import FILTERS
    from formation_sim.core.world import load_world
    from formation_sim.paths import resolve_world_path

    args, rest = _parse(argv)
    try:
        seeds = parse_seeds(args.seeds)
        filters = [f for f in args.filter.split(',') if f]
        bad = [f for f in filters if f not in FILTERS]
        if bad or not filters:
            raise ValueError(f'--filter: unknown filter {bad[0] if bad else "(none)"!r}; expected {", ".join(FILTERS)}')
        if not 0.0 < args.goal <= 1.0:
            raise ValueError(f'--goal: {args.goal} is not in (0, 1]')
        world = load_world(resolve_world_path(args.world))
        rec = replay.read_recording(args.mcap)
        msg = recorded_map(rec)
        recorded = stochastic_map_from_msg(msg).features.params
        rebuilt = map_draw(world, int(msg.seed))
        if rebuilt.shape != recorded.shape or np.max(np.abs(rebuilt - recorded)) > MATCH_TOLERANCE:
            raise ValueError(f'the recording\'s map (seed {msg.seed}) is not the prior map of world {args.world!r}')
        config, robots = replay._config_from_args(replay._parse(['--mcap', args.mcap] + rest), rec)
    except (OSError, ValueError) as exc:
        print(f'map_draws: {exc}', file=sys.stderr)
        return 2
    dim = 3 * len(robots)
    print(f'map_draws: {len(seeds)} draws of {args.world} (recorded seed {msg.seed}), filters {",".join(filters)}, '
          f'goal {args.goal:.2f} of steps <= upper bound')
    print(f'{"seed":>5} ' + ' '.join(f'{f + " <=upper":>16} {"ANEES":>6}' for f in filters))
    rows = []
    t0 = time.monotonic()
    for seed in seeds:
        params = map_draw(world, seed)
        row = {'seed': seed}
        for name in filters:
            config.filter_name = name
            steps, _ = replay.replay(rec, config, map_params=params)
            s = replay.summarise(steps, dim)
            row[name] = {k: s.get(k) for k in ('steps', 'anees', 'nees_below_upper_fraction', 'position_rmse_m')}
        rows.append(row)
        print(f'{seed:5d} ' + ' '.join(f'{100 * row[f]["nees_below_upper_fraction"]:15.1f}% {row[f]["anees"]:6.2f}'
                                      for f in filters), flush=True)
    summary = summarise_draws(rows, filters, args.goal)
    for name, s in summary.items():
        lo, hi = s['passing_fraction_ci95']
        print(f'{name}: {s["passing_draws"]}/{s["draws"]} draws with >= {100 * args.goal:.0f} % of steps <= upper '
              f'(95 % CI {100 * lo:.0f}-{100 * hi:.0f} %), median {100 * s["median_fraction"]:.1f} %, '
              f'min {100 * s["min_fraction"]:.1f} %, median ANEES {s["anees_median"]:.2f}')
    print(f'({time.monotonic() - t0:.0f} s)')
    if args.out:
        os.makedirs(args.out, exist_ok=True)
        with open(os.path.join(args.out, 'map_draws.json'), 'w') as fh:
            json.dump({'mcap': args.mcap, 'world': args.world, 'recorded_seed': int(msg.seed), 'goal': args.goal,
                       'dim': dim, 'summary': summary, 'draws': rows}, fh, indent=1)
    return 0


if __name__ == '__main__':
    sys.exit(main())
