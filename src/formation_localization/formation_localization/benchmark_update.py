"""Leader update-time benchmark: 2-10 robots, 20-200 matched features, per filter.

    benchmark_update [--robots 2,3,5,10] [--features 20,50,100,200] [--repeats 7] [--out DIR]

Times FormationFilter.update (the MD-EKF in its differenced mode, i.e. with a
previous step) on a synthetic corridor map of 300 features; with
--association also the JCBB association of the same observations (the
features are spread over the whole map, a worst case with many ambiguous
collinear walls; realistic association times are in consistency.json). Prints a table and writes
DIR/update_benchmark.json.
"""
from __future__ import annotations

import os

# One BLAS thread: the timings are per-update latencies on a shared machine, not throughput.
for _var in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_var, '1')

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from formation_control.core import formation_model as fm
from formation_localization.core import scenario as sc
from formation_localization.core.association import associate, stack_observations
from formation_localization.core.features import FeatureSet
from formation_localization.core.filters import FILTERS, FormationFilter, Pairings
from formation_localization.core.measurement import features_in_robot_frame

MAP_LENGTH = 150.0  # synthetic corridor length: 300 features [m]


def _case(robots: int, features: int, rng: np.random.Generator, stochastic_map):
    """Return (x_R, P_R, per-robot observations) with ``features`` pairings spread over the robots."""
    x = np.zeros(3 * robots)
    x[:3] = [MAP_LENGTH / 2, 0.0, 0.0]
    x[3:] = sc.formation_offsets(robots).reshape(-1)
    poses, _ = fm.absolute_poses(x)
    n = len(stochastic_map.features)
    idx = rng.choice(n, size=features, replace=features > n)
    owner = np.arange(features) % robots
    mp = stochastic_map.features
    per_robot = []
    for i in range(robots):
        sel = idx[owner == i]
        h, _, _ = features_in_robot_frame(np.broadcast_to(poses[i], (sel.size, 3)), mp.types[sel], mp.params[sel])
        cov = np.where((mp.types[sel] == 0)[:, None, None], np.eye(2) * sc.POINT_SIGMA ** 2,
                       np.diag(np.square(sc.LINE_SIGMA)))
        per_robot.append(FeatureSet(mp.types[sel], h + rng.normal(0, 0.005, h.shape), cov,
                                    np.zeros((sel.size, 4)), mp.ids[sel]))
    p = np.diag(np.tile([0.05 ** 2, 0.05 ** 2, 0.01 ** 2], robots))
    return x, p, per_robot


def time_update(name: str, robots: int, features: int, repeats: int, seed: int = 0,
                with_association: bool = False) -> dict:
    """Return median update and association times [ms] for one configuration."""
    rng = np.random.default_rng(seed)
    stochastic_map = sc.synthetic_corridor_map(length=MAP_LENGTH)
    x, p, per_robot = _case(robots, features, rng, stochastic_map)
    obs = stack_observations(per_robot)
    pairings = Pairings.from_association(obs, obs.features.ids.astype(int))
    q_u = sc.odometry_covariances(robots)
    upd, assoc = [], []
    for _ in range(repeats):
        filt = FormationFilter(name, x, p, stochastic_map)
        filt.update(pairings)  # gives the MD-EKF its previous step
        filt.predict(np.zeros((robots, 3)), q_u)
        t0 = time.perf_counter()
        res = filt.update(pairings)
        upd.append(1e3 * (time.perf_counter() - t0))
        if not res.ok:
            raise RuntimeError(f'{name}: update failed: {res.reason}')
        if with_association:
            t1 = time.perf_counter()
            associate(filt.x, filt.p, stochastic_map, obs)
            assoc.append(1e3 * (time.perf_counter() - t1))
    return {'filter': name, 'robots': robots, 'features': features, 'update_ms': float(np.median(upd)),
            'associate_ms': float(np.median(assoc)) if assoc else None, 'map_features': len(stochastic_map.features)}


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark, print the table, write update_benchmark.json."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--robots', default='2,3,5,10')
    ap.add_argument('--features', default='20,50,100,200')
    ap.add_argument('--filter', default=','.join(FILTERS))
    ap.add_argument('--repeats', type=int, default=7)
    ap.add_argument('--association', action='store_true', help='also time JCBB (slow worst case)')
    ap.add_argument('--out', default='.')
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    try:
        robots = [int(v) for v in args.robots.split(',')]
        feats = [int(v) for v in args.features.split(',')]
    except ValueError:
        print('benchmark_update: --robots/--features must be comma-separated integers', file=sys.stderr)
        return 2
    filters = [f for f in args.filter.split(',') if f]
    if any(f not in FILTERS for f in filters) or min(robots) < 1 or min(feats) < 1:
        print(f'benchmark_update: bad filter list or sizes: {args.filter}', file=sys.stderr)
        return 2
    rows = []
    print(f'{"filter":8s} {"robots":>6s} {"features":>8s} {"update ms":>10s} {"JCBB ms":>9s}')
    for f in filters:
        for r in robots:
            for k in feats:
                row = time_update(f, r, k, args.repeats, with_association=args.association)
                rows.append(row)
                print(f'{f:8s} {r:6d} {k:8d} {row["update_ms"]:10.2f} {row["associate_ms"] or float("nan"):9.2f}', flush=True)
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, 'update_benchmark.json'), 'w') as fh:
        json.dump(rows, fh, indent=1)
    return 0


if __name__ == '__main__':
    sys.exit(main())
