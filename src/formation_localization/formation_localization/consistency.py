"""Monte Carlo consistency benchmark of the ekf, md_ekf and schmidt filters (paper Fig. 5).

Runs the same core code as the md_ekf node (prediction, JCBB association,
update) on synthetic runs, no DDS: every run draws the true map from the
a-priori map's joint Gaussian, moves a formation along a fixed trajectory,
adds odometry and observation noise and feeds every filter the same data.

    consistency --runs 50 --seed 7 --world office_door --robots 3 \
        --filter ekf,md_ekf,schmidt --steps 300 --out DIR

Writes DIR/consistency.json and DIR/consistency.png.
"""
from __future__ import annotations

import os

# One BLAS thread: small matrices, and a shared machine where threaded BLAS thrashes.
for _var in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_var, '1')

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
from scipy.stats import chi2  # noqa: E402

from formation_control.core.se2 import wrap_angle  # noqa: E402
from formation_localization.core import scenario as sc  # noqa: E402
from formation_localization.core.association import associate, stack_observations  # noqa: E402
from formation_localization.core.features import StochasticMap, load_map_npz  # noqa: E402
from formation_localization.core.filters import (DEFAULT_MD_VARIANT, FILTERS, MD_VARIANTS, FormationFilter, Pairings,  # noqa: E402
                                                  nees)

INITIAL_SIGMA = (0.05, 0.05, 0.02)  # initial pose uncertainty, leader and relative poses [m, m, rad]


def anees_bounds(dim: int, runs: int, confidence: float = 0.95) -> tuple[float, float]:
    """Return the two-sided ANEES bounds [chi2⁻¹(a/2, N n)/N, chi2⁻¹(1-a/2, N n)/N]."""
    a = 1.0 - confidence
    return (float(chi2.ppf(a / 2, runs * dim) / runs), float(chi2.ppf(1 - a / 2, runs * dim) / runs))


def _sim_data_dirs() -> list[str]:
    """Return formation_sim's share directory (if installed) and its source directory."""
    dirs = []
    try:
        from ament_index_python.packages import get_package_share_directory
        dirs.append(get_package_share_directory('formation_sim'))
    except Exception:  # noqa: BLE001 - formation_sim not installed: use the repo path only
        pass
    here = os.path.dirname(os.path.realpath(__file__))
    dirs.append(os.path.normpath(os.path.join(here, '..', '..', 'formation_sim')))
    dirs.append('/work/main/src/formation_sim')
    return dirs


def load_world_map(world: str) -> tuple[StochasticMap, np.ndarray | None, str]:
    """Return (map, route or None, description): a formation_sim map npz + route, or the synthetic corridor."""
    if world == 'synthetic':
        return sc.synthetic_corridor_map(), None, 'synthetic corridor (random-walk drift)'
    for base in _sim_data_dirs():
        path = os.path.join(base, 'maps', f'{world}.npz')
        if os.path.isfile(path):
            stochastic_map, _, source = load_map_npz(path)
            route = None
            yaml_path = os.path.join(base, 'worlds', f'{world}.yaml')
            if os.path.isfile(yaml_path):
                import yaml
                with open(yaml_path) as fh:
                    spec = yaml.safe_load(fh) or {}
                legs = spec.get('mapping_route') or []
                if legs:
                    route = np.asarray(legs[0], dtype=float)
            return stochastic_map, route, f'{path} ({source})'
    return sc.synthetic_corridor_map(), None, f'synthetic corridor (no {world}.npz found)'


def run_monte_carlo(runs: int, steps: int, robots: int, filters: list[str], seed: int,
                    stochastic_map: StochasticMap, association: str = 'jcbb',
                    progress: bool = True, route: np.ndarray | None = None, md_variant: str = DEFAULT_MD_VARIANT,
                    parallel_line_sigma: float = 0.0, track_map_cross: bool = False,
                    difference_within_robot: bool = False) -> dict:
    """Return per-filter arrays: nees (runs, steps), errors (runs, steps+1, 3m), sigmas, update ms."""
    traj = sc.formation_trajectory(robots, steps, route)
    q_u = sc.odometry_covariances(robots)
    dim = 3 * robots
    p0 = np.diag(np.tile(np.square(INITIAL_SIGMA), robots))
    out = {f: {'nees': np.zeros((runs, steps)), 'err': np.zeros((runs, steps, dim)),
               'sig': np.zeros((runs, steps, dim)), 'ms': [], 'wrong': 0, 'pairs': 0, 'failures': 0}
           for f in filters}
    rng = np.random.default_rng(seed)
    chol_q = np.linalg.cholesky(q_u)
    t_start = time.perf_counter()
    for run in range(runs):
        truth = sc.sample_true_map(stochastic_map, rng)
        x0 = traj.states[0] + np.linalg.cholesky(p0) @ rng.standard_normal(dim)
        x0[2::3] = wrap_angle(x0[2::3])
        fl = {f: FormationFilter(f, x0, p0, stochastic_map, md_variant, parallel_line_sigma, track_map_cross,
                                 difference_within_robot=difference_within_robot)
              for f in filters}
        for k in range(steps):
            odo = traj.increments[k] + np.einsum('kij,kj->ki', chol_q, rng.standard_normal((robots, 3)))
            obs = stack_observations(sc.observe(traj.states[k + 1], truth, rng))
            for f, filt in fl.items():
                filt.predict(odo, q_u)
                if association == 'known':
                    pairing = obs.features.ids.astype(int)
                else:
                    pairing = associate(filt.x, filt.p, stochastic_map, obs).pairing
                sel = pairing >= 0
                out[f]['pairs'] += int(sel.sum())
                out[f]['wrong'] += int(np.count_nonzero(pairing[sel] != obs.features.ids[sel]))
                res = filt.update(Pairings.from_association(obs, pairing))
                if not res.ok:
                    out[f]['failures'] += 1
                out[f]['ms'].append(res.update_ms)
                e = traj.states[k + 1] - filt.x
                e[2::3] = wrap_angle(e[2::3])
                out[f]['err'][run, k] = e
                out[f]['sig'][run, k] = np.sqrt(np.diag(filt.p))
                out[f]['nees'][run, k] = nees(traj.states[k + 1], filt.x, filt.p)
        if progress:
            el = time.perf_counter() - t_start
            print(f'run {run + 1}/{runs} done, {el:.1f} s elapsed, '
                  + ', '.join(f'{f} NEES {out[f]["nees"][run].mean():.2f}' for f in filters), flush=True)
    return out


def summarise(out: dict, runs: int, robots: int, stochastic_map_source: str) -> dict:
    """Return the consistency.json content."""
    dim = 3 * robots
    lo, hi = anees_bounds(dim, runs)
    summary = {}
    for f, d in out.items():
        anees = d['nees'].mean(axis=0)
        err = d['err']
        pos = np.sqrt(np.mean(err[..., 0::3] ** 2 + err[..., 1::3] ** 2))
        head = np.sqrt(np.mean(err[..., 2::3] ** 2))
        summary[f] = {
            'anees': anees.tolist(),
            'bounds': [lo, hi],
            'state_dim': dim,
            'runs': runs,
            'nees_in_bounds_fraction': float(np.mean((anees >= lo) & (anees <= hi))),
            'nees_below_upper_fraction': float(np.mean(anees <= hi)),
            'nees_above_upper_fraction': float(np.mean(anees > hi)),
            'anees_time_mean': float(anees.mean()),
            'position_rmse_m': float(pos),
            'heading_rmse_rad': float(head),
            'update_ms_median': float(np.median(d['ms'])) if d['ms'] else 0.0,
            'pairings': d['pairs'],
            'wrong_pairings': d['wrong'],
            'update_failures': d['failures'],
        }
    summary['_meta'] = {'map': stochastic_map_source}
    return summary


def plot(out: dict, summary: dict, path: str, robot: int = 1) -> None:
    """Write Fig. 5a (ANEES over time with bounds) and 5b (one robot's errors with 2σ)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    filters = list(out)
    fig, axes = plt.subplots(1 + 3, 1, figsize=(9, 11), sharex=True)
    lo, hi = summary[filters[0]]['bounds']
    for f in filters:
        axes[0].semilogy(summary[f]['anees'], label=f)
    axes[0].axhline(lo, color='k', ls='--', lw=0.8)
    axes[0].axhline(hi, color='k', ls='--', lw=0.8, label='95 % bounds')
    axes[0].set_ylabel('ANEES')
    axes[0].legend()
    axes[0].set_title('(a) ANEES of the formation state, two-sided 95 % bounds')
    names = ('x [m]', 'y [m]', 'θ [rad]')
    for j in range(3):
        ax = axes[1 + j]
        col = 3 * robot + j
        for f in filters:
            line, = ax.plot(out[f]['err'][0, :, col], label=f'{f} error')
            ax.plot(2 * out[f]['sig'][0, :, col], color=line.get_color(), ls=':')
            ax.plot(-2 * out[f]['sig'][0, :, col], color=line.get_color(), ls=':')
        ax.set_ylabel(names[j])
    who = 'leader, in map' if robot == 0 else 'relative to the leader'
    axes[1].set_title(f'(b) robot{robot} ({who}) errors and 2σ bounds, run 0')
    axes[1].legend(fontsize=8)
    axes[-1].set_xlabel('step')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """Return the command-line options."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--runs', type=int, default=50)
    p.add_argument('--seed', type=int, default=7)
    p.add_argument('--world', default='synthetic', help='formation_sim map name, or "synthetic"')
    p.add_argument('--robots', type=int, default=3)
    p.add_argument('--filter', default='ekf,md_ekf,schmidt', help=f'comma list of {",".join(FILTERS)}')
    p.add_argument('--steps', type=int, default=300)
    p.add_argument('--association', choices=('jcbb', 'known'), default='jcbb')
    p.add_argument('--md-variant', choices=MD_VARIANTS, default=DEFAULT_MD_VARIANT)
    p.add_argument('--parallel-line-sigma', type=float, default=0.0,
                   help="lines parallel within this many sigma share their Jacobian's direction "
                        "(md_ekf node default 3; 0 = the paper's linearisation, the default here)")
    p.add_argument('--track-map-cross', action='store_true',
                   help='md_ekf keeps the state-map cross-covariance (md_ekf node default; off = the paper, '
                        'the default here)')
    p.add_argument('--difference-within-robot', action='store_true',
                   help='md_ekf differences a feature against the same robot only (md_ekf node default; off = '
                        'the paper, the default here)')
    p.add_argument('--out', default='consistency_out')
    p.add_argument('--no-plot', action='store_true')
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and write consistency.json / consistency.png."""
    args = parse_args(sys.argv[1:] if argv is None else argv)
    filters = [f.strip() for f in args.filter.split(',') if f.strip()]
    bad = [f for f in filters if f not in FILTERS]
    if bad or args.runs < 1 or args.steps < 1 or args.robots < 1 or not args.parallel_line_sigma >= 0:
        print(f'consistency: bad arguments (filters {bad}, runs {args.runs}, steps {args.steps}, '
              f'parallel_line_sigma {args.parallel_line_sigma})', file=sys.stderr)
        return 2
    stochastic_map, route, source = load_world_map(args.world)
    os.makedirs(args.out, exist_ok=True)
    t0 = time.perf_counter()
    out = run_monte_carlo(args.runs, args.steps, args.robots, filters, args.seed, stochastic_map,
                          args.association, route=route, md_variant=args.md_variant,
                          parallel_line_sigma=args.parallel_line_sigma, track_map_cross=args.track_map_cross,
                          difference_within_robot=args.difference_within_robot)
    summary = summarise(out, args.runs, args.robots, source)
    summary['_meta'].update(seconds=time.perf_counter() - t0, seed=args.seed, steps=args.steps,
                            association=args.association, md_variant=args.md_variant,
                            parallel_line_sigma=args.parallel_line_sigma, track_map_cross=args.track_map_cross,
                            difference_within_robot=args.difference_within_robot)
    with open(os.path.join(args.out, 'consistency.json'), 'w') as fh:
        json.dump(summary, fh, indent=1)
    if not args.no_plot:
        plot(out, summary, os.path.join(args.out, 'consistency.png'), robot=0)
    lo, hi = summary[filters[0]]['bounds']
    print(f'bounds [{lo:.3f}, {hi:.3f}] for dim {3 * args.robots}, N={args.runs}; {summary["_meta"]["seconds"]:.1f} s')
    print(f'{"filter":8s} {"ANEES":>8s} {"in":>6s} {"<=hi":>6s} {"pos rmse":>9s} {"hd rmse":>8s} {"ms":>6s} wrong/pairs')
    for f in filters:
        s = summary[f]
        print(f'{f:8s} {s["anees_time_mean"]:8.2f} {s["nees_in_bounds_fraction"]:6.2f} '
              f'{s["nees_below_upper_fraction"]:6.2f} {s["position_rmse_m"]:9.4f} {s["heading_rmse_rad"]:8.4f} '
              f'{s["update_ms_median"]:6.2f} {s["wrong_pairings"]}/{s["pairings"]}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
