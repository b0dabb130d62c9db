"""Planning benchmark: minimum-risk search vs the paper's stepwise search and real peers, one run.

`benchmark --out DIR` writes DIR/planning_benchmark.json and prints a table. Peers (pyastar2d,
scikit-image) are benchmark-only and optional: an absent peer is reported as skipped, with why.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np
from scipy import ndimage
from scipy.sparse import csgraph

from formation_localization.core.features import LINE, POINT, FeatureSet, StochasticMap, load_map_npz
from formation_planning.core.global_planner import (STEPWISE_STEP, bottleneck_level, inflate, plan_min_risk,
                                                    plan_stepwise, world_to_cell)
from formation_planning.core.grid import GridGraph, GridSpec, path_cost
from formation_planning.core.local_planner import LocalParams, LocalPlanner, cost_field
from formation_planning.core.rasterise import count_cells, covariance_factor, line_template, sample_params, \
    sampled_points
from formation_planning.core.risk_map import compute_risk_map

SAMPLES = 1000  # risk levels are k / SAMPLES, as in a sampled risk map [1]
STEPWISE_CAP_S = 6.0  # wall-time cap of each slow stepwise baseline [s]
REPEATS = 3  # timing repeats; the minimum is reported (least disturbed by the shared machine)
SIM_SHARE = Path(__file__).resolve().parents[2] / 'formation_sim'


def best_ms(fn: Callable[[], Any], repeats: int = REPEATS) -> tuple[float, Any]:
    """Return (min wall time [ms], last result) over repeats."""
    best, out = float('inf'), None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, 1e3 * (time.perf_counter() - t0))
    return best, out


def load_peers() -> tuple[Any, Any, dict[str, str]]:
    """Import the optional peers; return (pyastar2d, skimage.graph, reasons for the missing)."""
    skipped: dict[str, str] = {}
    try:
        import pyastar2d  # noqa: PLC0415 - optional benchmark peer
    except ImportError as exc:
        pyastar2d, skipped['pyastar2d'] = None, f'not installed ({exc}); pip install -r tooling/requirements-bench.txt'
    try:
        import skimage.graph as skgraph  # noqa: PLC0415 - optional benchmark peer
    except ImportError as exc:
        skgraph, skipped['scikit-image'] = None, f'not installed ({exc}); pip install -r tooling/requirements-bench.txt'
    return pyastar2d, skgraph, skipped


# ----------------------------------------------------------------------------- maps
def smooth_field(n: int, rng: np.random.Generator, scale: float, corr_cells: float) -> np.ndarray:
    """Return sample counts (n, n) of a smooth random risk field in [0, scale]."""
    f = ndimage.gaussian_filter(rng.standard_normal((n, n)), corr_cells)
    f = (f - f.min()) / np.ptp(f)
    return np.rint(f * scale * SAMPLES).astype(np.int64)


def maze(n: int, rng: np.random.Generator, corridor: int, risk_scale: float) -> np.ndarray:
    """Return sample counts (n, n) of a perfect maze: walls certain, corridors with a random risk field."""
    cells = max(2, n // (corridor + 1))
    wall = np.ones((n, n), dtype=bool)
    seen = np.zeros((cells, cells), dtype=bool)
    stack = [(0, 0)]
    seen[0, 0] = True

    def carve(r: int, c: int) -> None:
        r0, c0 = r * (corridor + 1) + 1, c * (corridor + 1) + 1
        wall[r0:r0 + corridor, c0:c0 + corridor] = False

    carve(0, 0)
    while stack:  # randomised depth-first maze (cells, not grid cells: a few thousand at most)
        r, c = stack[-1]
        nbrs = [(r + dr, c + dc) for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1))
                if 0 <= r + dr < cells and 0 <= c + dc < cells and not seen[r + dr, c + dc]]
        if not nbrs:
            stack.pop()
            continue
        nr, nc = nbrs[rng.integers(len(nbrs))]
        seen[nr, nc] = True
        carve(nr, nc)
        r0, c0 = min(r, nr) * (corridor + 1) + 1, min(c, nc) * (corridor + 1) + 1
        if nr != r:
            wall[r0 + corridor, c0:c0 + corridor] = False
        else:
            wall[r0:r0 + corridor, c0 + corridor] = False
        stack.append((nr, nc))
    counts = smooth_field(n, rng, risk_scale, corridor / 2)
    counts[wall] = SAMPLES
    return counts


def cases(sizes: list[int], rng: np.random.Generator) -> list[dict[str, Any]]:
    """Return benchmark maps: random fields and mazes, low and high minimum thresholds, + office_door."""
    out = []
    for n in sizes:
        high = smooth_field(n, rng, 1.0, n / 60)
        low = smooth_field(n, rng, 0.045, n / 60)
        for name, field in (('random_high', high), ('random_low', low)):
            # Start / goal at the least risky cell of opposite corner quadrants: the bottleneck is
            # then on the way, so the stepwise search re-runs its path search at every level.
            q = n // 4
            s = np.unravel_index(np.argmin(field[:q, :q]), (q, q))
            g = tuple(int(v) + n - q for v in np.unravel_index(np.argmin(field[-q:, -q:]), (q, q)))
            out.append({'map': f'{name}_{n}', 'counts': field, 'start': s, 'goal': g})
        mz = maze(n, rng, 6, 0.4)
        out.append({'map': f'maze_{n}', 'counts': mz, 'start': (1, 1), 'goal': np.unravel_index(
            np.flatnonzero(mz.ravel() < SAMPLES)[-1], mz.shape)})
    import yaml  # noqa: PLC0415 - only for the shipped worlds' start/goal
    for npz in sorted((SIM_SHARE / 'maps').glob('*.npz')):  # the shipped worlds, Fig. 3 planner settings
        wfile = SIM_SHARE / 'worlds' / f'{npz.stem}.yaml'
        if not wfile.exists():
            continue
        world = yaml.safe_load(wfile.read_text())
        if 'start' not in world or 'goal' not in world:
            continue
        m, _, _ = load_map_npz(str(npz))
        rm = compute_risk_map(m, resolution=0.17, samples=SAMPLES, seed=0)
        s = world_to_cell(rm.grid, (world['start']['x'], world['start']['y']))
        g = world_to_cell(rm.grid, tuple(world['goal']))
        if s is None or g is None:
            continue
        out.append({'map': npz.stem, 'counts': inflate(rm.counts, 0.5, 0.17), 'start': s, 'goal': g})
    for c in out:
        c['start'] = tuple(int(v) for v in c['start'])
        c['goal'] = tuple(int(v) for v in c['goal'])
    return out


# ----------------------------------------------------------------------------- peers
def stepwise_pyastar(pyastar2d: Any, risk: np.ndarray, s: tuple[int, int], g: tuple[int, int],
                     cap_s: float) -> tuple[float, int, bool]:
    """Return (threshold, runs, capped) of the paper's stepwise search with pyastar2d per step."""
    t0 = time.perf_counter()
    k = 1
    while k * STEPWISE_STEP <= 1.0 + STEPWISE_STEP:
        t = k * STEPWISE_STEP
        free = risk < t
        if free[s] and free[g]:
            w = np.where(free, 1.0, np.inf).astype(np.float32)
            if pyastar2d.astar_path(w, s, g, allow_diagonal=True) is not None:
                return t, k, False
        if time.perf_counter() - t0 > cap_s:
            return t, k, True
        k += 1
    return float('nan'), k, False


def chebyshev_cost(free: np.ndarray, s: tuple[int, int], g: tuple[int, int]) -> float:
    """Return our Dijkstra's optimum with diagonal steps of cost 1 (pyastar2d's metric)."""
    gg = GridGraph(*free.shape, diagonal=1.0)
    d = csgraph.dijkstra(gg.weighted(np.where(free, 1.0, np.inf)), indices=int(gg.node(*s)))
    return float(gg.unpad(d)[g])


def run_case(case: dict[str, Any], pyastar2d: Any, skgraph: Any, skipped: dict[str, str]) -> dict[str, Any]:
    """Time every method on one map and compare path costs."""
    counts, s, g = case['counts'], case['start'], case['goal']
    risk = counts / SAMPLES
    h, w = counts.shape
    row: dict[str, Any] = {'map': case['map'], 'cells': int(h * w)}
    t_min, res = best_ms(lambda: plan_min_risk(risk, s, g, levels=counts))
    if not res.ok:
        row['error'] = res.reason
        return row
    search_ms, _ = best_ms(lambda: bottleneck_level(counts, s, g))
    row.update({'minrisk_ms': round(t_min, 2), 'threshold_search_ms': round(search_ms, 2),
                'labellings': res.searches, 'threshold': res.threshold, 'path_cost': res.cost})
    t0 = time.perf_counter()
    step = plan_stepwise(risk, s, g, deadline_s=STEPWISE_CAP_S)
    row['stepwise_same_astar_ms'] = round(1e3 * (time.perf_counter() - t0), 2)
    row['stepwise_runs'] = step.searches
    row['stepwise_threshold'] = step.threshold
    row['stepwise_capped'] = step.reason == 'capped'
    free = counts <= round(res.threshold * SAMPLES)
    if pyastar2d is not None:
        t0 = time.perf_counter()
        thr, runs, capped = stepwise_pyastar(pyastar2d, risk, s, g, STEPWISE_CAP_S)
        row['stepwise_pyastar2d_ms'] = round(1e3 * (time.perf_counter() - t0), 2)
        row['stepwise_pyastar2d_capped'] = capped
        wts = np.where(free, 1.0, np.inf).astype(np.float32)
        t_one, path = best_ms(lambda: pyastar2d.astar_path(wts, s, g, allow_diagonal=True))
        row['single_pyastar2d_ms'] = round(t_one, 2)
        peer_steps = float(len(path) - 1)  # pyastar2d: every move costs the entered cell's weight (1)
        ours_cheb = chebyshev_cost(free, s, g)
        row['peer_path_cost'] = peer_steps
        row['peer_metric'] = 'pyastar2d: 8-connected, diagonal step costs 1 (Chebyshev), float32'
        row['ours_in_peer_metric'] = ours_cheb
        row['peer_cost_rel_diff'] = abs(ours_cheb - peer_steps) / max(peer_steps, 1e-12)
        row['peer_path_octile_cost'] = path_cost(path, np.ones(free.shape))
    else:
        row.update({'stepwise_pyastar2d_ms': None, 'single_pyastar2d_ms': None, 'peer_path_cost': None,
                    'peer_skipped': skipped['pyastar2d']})
    # Local cost problem (eq. 15-16 on this map): cost 1/(1 - risk), inf where risk > threshold.
    cost = cost_field(risk, risk > res.threshold)
    gg = GridGraph(h, w)
    t_ours, d = best_ms(lambda: csgraph.dijkstra(gg.weighted(cost, geometric=True), indices=int(gg.node(*s))), 1)
    row['ours_geometric_dijkstra_ms'] = round(t_ours, 2)
    row['ours_geometric_cost'] = float(gg.unpad(d)[g])
    if skgraph is not None:
        def mcp() -> float:
            m = skgraph.MCP_Geometric(cost, fully_connected=True)
            cum, _ = m.find_costs([s], [g])
            return float(cum[g])
        t_mcp, mcp_cost = best_ms(mcp, 1)
        row['skimage_mcp_ms'] = round(t_mcp, 2)
        row['skimage_mcp_cost'] = mcp_cost
        row['mcp_cost_rel_diff'] = abs(mcp_cost - row['ours_geometric_cost']) / max(mcp_cost, 1e-12)
    else:
        row.update({'skimage_mcp_ms': None, 'mcp_skipped': skipped['scikit-image']})
    return row


# ----------------------------------------------------------------------------- rasteriser, local loop
def synthetic_map(n_features: int, rng: np.random.Generator, extent: float) -> StochasticMap:
    """Return a map of n random 4 m walls and corners with a correlated joint covariance."""
    types = np.where(np.arange(n_features) % 3 == 2, POINT, LINE)
    params = np.zeros((n_features, 2))
    ep = np.zeros((n_features, 4))
    for i in range(n_features):
        c = rng.uniform(1, extent - 1, 2)
        a = rng.uniform(-np.pi, np.pi)
        if types[i] == POINT:
            params[i] = c
        else:
            d = 2.0 * np.array([-np.sin(a), np.cos(a)])
            ep[i] = [*(c - d), *(c + d)]
            rho = c @ [np.cos(a), np.sin(a)]
            params[i] = [abs(rho), a if rho >= 0 else np.arctan2(-np.sin(a), -np.cos(a))]
    a = rng.standard_normal((2 * n_features, 2 * n_features)) * 0.01
    cov = a @ a.T / n_features + np.diag(np.tile([0.05 ** 2, 0.01 ** 2], n_features))
    covs = np.stack([cov[2 * i:2 * i + 2, 2 * i:2 * i + 2] for i in range(n_features)])
    return StochasticMap(FeatureSet(types, params, covs, ep), cov)


def rasteriser_benchmark(rng: np.random.Generator) -> dict[str, Any]:
    """Return sampling throughput vs np.bincount of as many indices, and growth with feature count."""
    out: dict[str, Any] = {'feature_scaling': []}
    grid = GridSpec(0, 0, 0.1, 400, 400)
    for nf in (10, 20, 40, 80):
        m = synthetic_map(nf, rng, 40.0)
        t, _ = best_ms(lambda: compute_risk_map(m, samples=SAMPLES, seed=1, grid=grid), 1)
        out['feature_scaling'].append({'features': nf, 'ms': round(t, 1)})
    f = np.log([r['features'] for r in out['feature_scaling']])
    out['feature_exponent'] = round(float(np.polyfit(f, np.log([r['ms'] for r in out['feature_scaling']]), 1)[0]), 2)
    npz = SIM_SHARE / 'maps' / 'office_door.npz'
    m = load_map_npz(str(npz))[0] if npz.exists() else synthetic_map(69, rng, 35.0)
    t_all, rm = best_ms(lambda: compute_risk_map(m, resolution=0.1, samples=SAMPLES, seed=0), 1)
    lines, slot, tt = line_template(m.features, 0.1)
    pts = int(np.sum(m.features.types == POINT)) + slot.size
    sampled = sample_params(m.features.params, covariance_factor(m.joint_covariance), 200, rng)
    p = sampled_points(m.features, sampled, lines, slot, tt)
    t_count, _ = best_ms(lambda: count_cells(p, rm.grid))
    idx = rng.integers(0, rm.grid.cells, p.shape[0] * p.shape[1])
    t_bin, _ = best_ms(lambda: np.bincount(idx, minlength=rm.grid.cells))
    out.update({'map': 'office_door' if npz.exists() else 'synthetic69', 'cells': rm.grid.cells,
                'points_per_sample': pts, 'risk_map_ms': round(t_all, 1),
                'samples_per_s': round(SAMPLES / (t_all / 1e3), 1),
                'points_per_s': round(SAMPLES * pts / (t_all / 1e3)),
                'count_cells_points_per_s': round(p.shape[0] * p.shape[1] / (t_count / 1e3)),
                'bincount_points_per_s': round(idx.size / (t_bin / 1e3)),
                'note': 'points_per_s: whole risk map (sampling + line points + cells + dedup + scatter); '
                        'bincount: numpy scatter of as many random indices (the practical limit)'})
    return out


def local_benchmark(rng: np.random.Generator, cycles: int = 200) -> dict[str, Any]:
    """Return local map + FOV + plan time for 10 m x 10 m at 5 cm with a 3-robot formation."""
    segs = [(-5, 1.5, 5, 1.5), (-5, -1.5, 1.0, -1.5), (2.4, -1.5, 5, -1.5), (1.0, -1.5, 1.0, -5.0),
            (2.4, -1.5, 2.4, -5.0), (5, 1.5, 5, -1.5), (-3, 1.5, -3, 4.5), (-1.6, 1.5, -1.6, 4.5)]
    feats = []
    for x0, y0, x1, y1 in segs:
        a = np.arctan2(x1 - x0, -(y1 - y0))
        rho = x0 * np.cos(a) + y0 * np.sin(a)
        if rho < 0:
            rho, a = -rho, a + np.pi
        feats.append((LINE, [rho, np.arctan2(np.sin(a), np.cos(a))], np.diag([0.02 ** 2, 0.005 ** 2]),
                      [x0, y0, x1, y1]))
    for x, y in [(1.0, -1.5), (2.4, -1.5), (-3, 1.5), (-1.6, 1.5), (5, 1.5), (5, -1.5)]:
        feats.append((POINT, [x, y], np.diag([0.03 ** 2, 0.03 ** 2]), [0, 0, 0, 0]))
    fs = FeatureSet([f[0] for f in feats], [f[1] for f in feats], [f[2] for f in feats], [f[3] for f in feats])
    lp = LocalPlanner(LocalParams())
    lp.set_global_path(np.c_[np.linspace(0, 30, 600), np.zeros(600)])
    rel = np.array([[0, 0, 0], [-1.3, 0.75, 0], [-1.3, -0.75, 0]], dtype=float)
    cov = np.zeros((9, 9))
    cov[3:, 3:] = np.diag([0.05, 0.05, 0.02] * 2) ** 2
    times: dict[str, list[float]] = {}
    for _ in range(cycles):
        r = lp.update(np.zeros(3), fs, rel, cov)
        for k, v in r.timing_ms.items():
            times.setdefault(k, []).append(v)
    out = {'grid': f'{lp.grid.width}x{lp.grid.height} at {lp.p.resolution} m', 'features': len(fs),
           'robots': 3, 'cycles': cycles, 'goal_ms': 25.0}
    for k, v in times.items():
        out[f'{k}_median_ms'] = round(float(np.median(v)), 2)
        out[f'{k}_p99_ms'] = round(float(np.percentile(v, 99)), 2)
    return out


def fit_exponent(rows: list[dict[str, Any]], key: str, prefix: str) -> float | None:
    """Return the log-log slope of key vs cells over rows whose map starts with prefix."""
    pts = [(r['cells'], r[key]) for r in rows if r['map'].startswith(prefix) and r.get(key)]
    if len(pts) < 2:
        return None
    x, y = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    return round(float(np.polyfit(x, y, 1)[0]), 2)


def print_table(rows: list[dict[str, Any]]) -> None:
    """Print the case table."""
    cols = ['map', 'cells', 'threshold', 'labellings', 'threshold_search_ms', 'minrisk_ms', 'stepwise_runs',
            'stepwise_same_astar_ms', 'stepwise_pyastar2d_ms', 'single_pyastar2d_ms', 'skimage_mcp_ms',
            'ours_geometric_dijkstra_ms', 'path_cost', 'peer_path_cost', 'ours_in_peer_metric', 'mcp_cost_rel_diff']
    short = ['map', 'cells', 'B', 'lab', 'search', 'minrisk', 'runs', 'step_ours', 'step_pyA*', '1_pyA*',
             'mcp', 'our_geo', 'cost', 'peer', 'ours_peer', 'mcp_rel']
    print(' | '.join(f'{s:>10}' for s in short))
    for r in rows:
        vals = []
        for c in cols:
            v = r.get(c)
            if c == 'stepwise_same_astar_ms' and r.get('stepwise_capped'):
                vals.append(f'>{v:.0f}cap')
            elif isinstance(v, float):
                vals.append(f'{v:.3g}' if c in ('threshold', 'mcp_cost_rel_diff') else f'{v:.1f}')
            else:
                vals.append(str(v))
        print(' | '.join(f'{v:>10}' for v in vals))


def main(argv: list[str] | None = None) -> None:
    """Run the benchmark and write DIR/planning_benchmark.json."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--out', required=True, help='output directory')
    ap.add_argument('--sizes', default='250,500,1000,2000', help='square grid sizes [cells per side]')
    ap.add_argument('--seed', type=int, default=0)
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(args.seed)
    pyastar2d, skgraph, skipped = load_peers()
    for name, why in skipped.items():
        print(f'peer {name} skipped: {why}', file=sys.stderr)
    t0 = time.perf_counter()
    rows = []
    for case in cases([int(s) for s in args.sizes.split(',')], rng):
        rows.append(run_case(case, pyastar2d, skgraph, skipped))
        print(f'  {rows[-1]["map"]}: done ({time.perf_counter() - t0:.0f} s)', file=sys.stderr)
    raster = rasteriser_benchmark(rng)
    local = local_benchmark(rng)
    scaling = {k: {p: fit_exponent(rows, k, p) for p in ('random_high', 'random_low', 'maze')}
               for k in ('minrisk_ms', 'threshold_search_ms', 'single_pyastar2d_ms', 'skimage_mcp_ms')}
    doc = {'cases': rows, 'rasteriser': raster, 'local': local, 'cells_exponent': scaling,
           'skipped_peers': skipped, 'stepwise_cap_s': STEPWISE_CAP_S, 'repeats': REPEATS,
           'machine': {'python': platform.python_version(), 'cpus': os.cpu_count(), 'numpy': np.__version__},
           'notes': ['minrisk_ms = exact bottleneck search + one Dijkstra path (min of repeats)',
                     'pyastar2d optimises a Chebyshev metric (diagonal = 1); ours_in_peer_metric is our Dijkstra '
                     'with that metric, so it must equal peer_path_cost; path_cost is octile [cells]',
                     'MCP_Geometric uses step*(c_u + c_v)/2; ours_geometric_cost is our Dijkstra with that edge '
                     'cost (eq. 15 uses step*c_v, which differs by half the end-cell costs)'],
           'total_s': round(time.perf_counter() - t0, 1)}
    (out / 'planning_benchmark.json').write_text(json.dumps(doc, indent=1, default=float))
    print_table(rows)
    print('\nrasteriser:', json.dumps(raster))
    print('local cycle:', json.dumps(local))
    print('cells exponent:', json.dumps(scaling))
    print(f'wrote {out / "planning_benchmark.json"} in {doc["total_s"]} s')


if __name__ == '__main__':
    main()
