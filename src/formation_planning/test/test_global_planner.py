"""Global minimum-risk planner: known path costs, exact bottleneck, stepwise baseline, bad input."""
import numpy as np
import pytest
from scipy import ndimage

from formation_planning.core.global_planner import (EIGHT, bottleneck_level, escape_start, inflate, plan_fixed,
                                                    plan_min_risk, plan_on_map, plan_stepwise, shortest_path)
from formation_planning.core.grid import SQRT2, GridGraph, GridSpec, block_reduce, path_corners, path_cost


def bellman_ford(free, start):
    """Reference octile distances by vectorised Bellman-Ford relaxation (independent of csgraph)."""
    h, w = free.shape
    d = np.full((h + 2, w + 2), np.inf)
    d[start[0] + 1, start[1] + 1] = 0.0
    fp = np.zeros((h + 2, w + 2), bool)
    fp[1:-1, 1:-1] = free
    while True:
        best = d.copy()
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                if dr or dc:
                    step = SQRT2 if dr and dc else 1.0
                    shifted = np.full_like(d, np.inf)
                    shifted[1:-1, 1:-1] = d[1 + dr:h + 1 + dr, 1 + dc:w + 1 + dc] + step
                    best = np.minimum(best, np.where(fp, shifted, np.inf))
        best[start[0] + 1, start[1] + 1] = 0.0
        if np.array_equal(best, d):
            return d[1:-1, 1:-1]
        d = best


def test_known_costs_open_grid_and_wall():
    free = np.ones((5, 5), bool)
    cells, cost = shortest_path(free, (0, 0), (4, 4))
    assert cost == pytest.approx(4 * SQRT2, rel=1e-12) and len(cells) == 5
    cells, cost = shortest_path(free, (0, 0), (0, 4))
    assert cost == pytest.approx(4.0)
    # Wall on column 2 with a gap at row 4: the path must pass (4, 2);
    # octile (0,0)->(4,2) = 2*sqrt2 + 2, then (4,2)->(0,4) = 2*sqrt2 + 2.
    free[:4, 2] = False
    cells, cost = shortest_path(free, (0, 0), (0, 4))
    assert cost == pytest.approx(4 * SQRT2 + 4, rel=1e-12)
    assert tuple(cells[0]) == (0, 0) and tuple(cells[-1]) == (0, 4)
    assert (4, 2) in set(map(tuple, cells))
    assert path_cost(cells, np.ones((5, 5))) == pytest.approx(cost, rel=1e-12)


@pytest.mark.parametrize('seed', range(5))
def test_shortest_path_matches_bellman_ford(seed):
    rng = np.random.default_rng(seed)
    free = rng.random((30, 40)) > 0.3
    free[0, 0] = free[29, 39] = True
    ref = bellman_ford(free, (0, 0))
    cells, cost = shortest_path(free, (0, 0), (29, 39))
    if np.isfinite(ref[29, 39]):
        assert cost == pytest.approx(ref[29, 39], rel=1e-12)
        assert np.all(free[cells[:, 0], cells[:, 1]])
        assert np.all(np.abs(np.diff(cells, axis=0)).max(axis=1) == 1)  # 8-neighbour steps
        assert path_cost(cells, np.ones(free.shape)) == pytest.approx(cost, rel=1e-12)
    else:
        assert not np.isfinite(cost) and len(cells) == 0


def brute_bottleneck(levels, s, g):
    """Reference: sweep every distinct level upwards, label each."""
    for v in np.unique(levels):
        lab, _ = ndimage.label(levels <= v, structure=EIGHT)
        if levels[s] <= v and levels[g] <= v and lab[s] == lab[g]:
            return v
    raise AssertionError


@pytest.mark.parametrize('seed', range(6))
def test_bottleneck_matches_exhaustive_sweep(seed):
    rng = np.random.default_rng(seed)
    shape = (23, 31) if seed % 2 else (70, 90)  # small: no pyramid; large: pyramid bracket
    field = ndimage.gaussian_filter(rng.random(shape), 2.0)
    levels = np.round((field - field.min()) / np.ptp(field) * 200).astype(np.int64)
    s, g = (1, 2), (shape[0] - 2, shape[1] - 3)
    b, _ = bottleneck_level(levels, s, g)
    assert b == brute_bottleneck(levels, s, g)
    bf, _ = bottleneck_level(levels / 200.0, s, g)  # float levels: same answer
    assert bf == pytest.approx(b / 200.0)


def test_exact_threshold_and_stepwise_baseline_agree():
    rng = np.random.default_rng(7)
    field = ndimage.gaussian_filter(rng.random((80, 80)), 3.0)
    risk = np.round((field - field.min()) / np.ptp(field) * 0.5 * 1000) / 1000  # risk in [0, 0.5]
    s, g = (2, 2), (77, 77)
    exact = plan_min_risk(risk, s, g)
    step = plan_stepwise(risk, s, g)
    assert exact.ok and step.ok
    b = brute_bottleneck(risk, s, g)
    assert exact.threshold == pytest.approx(b)
    # Stepwise finds the first multiple of 0.01 strictly above B.
    assert step.threshold - 0.01 - 1e-12 <= b < step.threshold
    assert step.searches >= int(b / 0.01)
    # Fixed threshold just above B reproduces the exact path cost; just below is unreachable.
    assert plan_fixed(risk, s, g, b + 1e-9).cost == pytest.approx(exact.cost, rel=1e-12)
    assert not plan_fixed(risk, s, g, b - 1e-9).ok
    assert np.max(risk[exact.cells[:, 0], exact.cells[:, 1]]) == pytest.approx(b)


def test_inflation_is_disc_max():
    risk = np.zeros((21, 21))
    risk[10, 10] = 0.7
    inf = inflate(risk, 0.3, 0.1)  # 3 cells
    yy, xx = np.mgrid[:21, :21]
    within = (yy - 10) ** 2 + (xx - 10) ** 2 <= 9
    assert np.all(inf[within] == 0.7) and np.all(inf[~within] == 0.0)


def test_footprint_closes_narrow_gap():
    grid = GridSpec(0, 0, 0.1, 40, 40)
    risk = np.zeros((40, 40))
    risk[20, :] = 1.0
    risk[20, 18:21] = 0.0  # 30 cm gap
    narrow = plan_on_map(risk, grid, (0.5, 0.5), (0.5, 3.5), footprint_radius=0.0, mode='fixed', threshold=0.5)
    wide = plan_on_map(risk, grid, (0.5, 0.5), (0.5, 3.5), footprint_radius=0.25, mode='fixed', threshold=0.5)
    assert narrow.ok and not wide.ok and 'unreachable' in wide.reason


@pytest.mark.parametrize('risk, start, goal, mode, reason', [
    (np.zeros((10, 10)), (-0.5, 0.5), (0.5, 0.5), 'exact', 'start is outside'),
    (np.zeros((10, 10)), (0.5, 0.5), (5.0, 0.5), 'exact', 'goal is outside'),
    (np.full((10, 10), np.nan), (0.5, 0.5), (0.8, 0.8), 'exact', 'NaN'),
    (np.zeros((0, 0)), (0.5, 0.5), (0.8, 0.8), 'exact', 'empty'),
    (np.pad(np.ones((10, 1)), ((0, 0), (4, 5))), (0.05, 0.05), (0.95, 0.05), 'exact', 'unreachable below'),
    (np.pad(np.ones((8, 8)), ((0, 2), (0, 2))), (0.05, 0.05), (0.95, 0.95), 'fixed', 'start is inside an obstacle'),
    (np.pad(np.ones((1, 1)), ((9, 0), (9, 0))), (0.05, 0.05), (0.95, 0.95), 'exact', 'goal is inside an obstacle'),
])
def test_bad_requests_give_reasons(risk, start, goal, mode, reason):
    grid = GridSpec(0, 0, 0.1, max(risk.shape[1], 1), max(risk.shape[0], 1)) if risk.size else GridSpec(0, 0, 0.1, 1, 1)
    out = plan_on_map(risk, grid, start, goal, 0.0, mode=mode, threshold=0.5)
    assert not out.ok and reason in out.reason


def test_inflate_fast_paths_equal_the_2d_maximum_filter():
    # Float/int risk (row-wise 1-D max filters) and bool masks (row distance + shifted compares) give
    # exactly ndimage.maximum_filter with the disc footprint, constant 0 outside, on odd shapes too.
    from formation_planning.core.global_planner import disc
    rng = np.random.default_rng(3)
    for shape in [(200, 200), (37, 53), (5, 90), (3, 3), (1, 7), (20, 2)]:
        for r in (1, 2, 3, 7, 12):
            for a in (rng.random(shape).astype(np.float32), rng.integers(0, 1000, shape), rng.random(shape) - 0.7,
                      rng.random(shape) < 0.03):
                ref = ndimage.maximum_filter(a, footprint=disc(r), mode='constant', cval=0)
                got = inflate(a, r * 0.05, 0.05)
                assert got.dtype == ref.dtype and np.array_equal(got, ref), (shape, r, a.dtype)


def _corridor(width_cells: int = 60, height_cells: int = 40, res: float = 0.1) -> tuple[np.ndarray, GridSpec]:
    risk = np.zeros((height_cells, width_cells))
    risk[[0, -1], :] = 1.0
    risk[:, [0, -1]] = 1.0
    return risk, GridSpec(0.0, 0.0, res, width_cells, height_cells)


def test_a_start_inside_the_inflation_escapes_to_the_nearest_free_cell():
    """A leader 0.3 m from an obstacle (inside the 0.5 m inflation) and its own disc marked as an obstacle:
    the plan starts at the nearest admissible cell instead of failing (loop_250m's box: 35 failed replans)."""
    risk, grid = _corridor()
    risk[20, 30:33] = 1.0                                   # a box 0.3 m ahead of the start
    start = (2.75, 2.05)                                    # cell (20, 27)
    risk[19:22, 26:29] = 1.0                                # the leader's own disc in the observed memory
    for mode in ('fixed', 'exact'):
        plan = plan_on_map(risk, grid, start, (5.0, 2.0), 0.5, mode, 0.1)
        assert plan.ok, plan.reason
        first = plan.xy[0]
        assert 0.0 < np.hypot(first[0] - start[0], first[1] - start[1]) <= 0.5 + 0.45 + 1e-9
    # without the escape the same request fails: the start cell itself is not admissible
    assert not plan_fixed(inflate(risk, 0.5, 0.1), (20, 27), (20, 50), 0.1).ok


def test_the_start_never_escapes_through_a_thin_wall():
    """An admissible cell within reach but behind a wall is not an escape; one on the start's side is."""
    risk = np.zeros((21, 21))
    risk[:, 14] = 1.0                                        # a wall 0.4 m right of the start (beyond its own disc)
    inflated = np.ones((21, 21))                             # admissible: inflated risk < 0.5
    inflated[10, 17] = 0.0                                   # behind the wall, 0.7 m away
    assert escape_start(risk, inflated, 0.5, (10, 10), 0.95, 0.1) == (10, 10)
    inflated[10, 3] = 0.0                                    # on the start's side, 0.7 m away
    assert escape_start(risk, inflated, 0.5, (10, 10), 0.95, 0.1) == (10, 3)
    inflated[10, 10] = 0.0                                   # an admissible start stays
    assert escape_start(risk, inflated, 0.5, (10, 10), 0.95, 0.1) == (10, 10)


@pytest.mark.parametrize('geometric', [False, True])
def test_graph_edges_weigh_step_times_cost_of_the_cell_entered(geometric):
    """Every edge of every cell, checked one by one against eq. 15 (inf into blocked cells)."""
    rng = np.random.default_rng(4)
    h, w = 7, 9
    cost = 1.0 / (1.0 - rng.uniform(0.0, 0.9, (h, w)))
    cost[rng.random((h, w)) < 0.2] = np.inf
    g = GridGraph(h, w)
    m = g.weighted(cost, geometric=geometric)
    checked = 0
    for r in range(h):
        for c in range(w):
            u = int(g.node(r, c))
            row = m.getrow(u)
            edges = dict(zip(row.indices.tolist(), row.data.tolist()))
            assert len(edges) == 8
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    if not (dr or dc):
                        continue
                    rr, cc = r + dr, c + dc
                    entered = cost[rr, cc] if 0 <= rr < h and 0 <= cc < w else np.inf
                    step = SQRT2 if dr and dc else 1.0
                    want = step * 0.5 * (cost[r, c] + entered) if geometric else step * entered
                    assert edges[int(g.node(rr, cc))] == pytest.approx(want, rel=1e-15) or \
                        (np.isinf(want) and np.isinf(edges[int(g.node(rr, cc))]))
                    checked += 1
    assert checked == 8 * h * w
    # A second cost field through the same graph: a new matrix, the first one unchanged.
    first = m.data.copy()
    g.weighted(np.ones((h, w)), geometric=geometric)
    assert np.array_equal(m.data, first)


@pytest.mark.parametrize('factor', [2, 3, 4])
def test_block_reduce_equals_the_reference_block_reductions(factor):
    """Strided block minima / maxima / any equal a per-block loop on odd-sized grids (padding with fill)."""
    rng = np.random.default_rng(factor)
    a = rng.uniform(0.0, 1.0, (23, 17))
    a[rng.uniform(size=a.shape) < 0.2] = np.inf
    h, w = a.shape
    for ufunc, fill, ref in ((np.minimum, np.inf, np.min), (np.maximum, -np.inf, np.max)):
        out = block_reduce(a, factor, ufunc, fill)
        assert out.shape == (-(-h // factor), -(-w // factor))
        for i in range(out.shape[0]):
            for j in range(out.shape[1]):
                assert out[i, j] == ref(a[i * factor:(i + 1) * factor, j * factor:(j + 1) * factor])
    mask = rng.uniform(size=(23, 17)) < 0.05
    anyb = block_reduce(mask, factor, np.logical_or, False)
    assert anyb.dtype == bool
    assert anyb[-1, -1] == mask[(anyb.shape[0] - 1) * factor:, (anyb.shape[1] - 1) * factor:].any()
    assert anyb.sum() == sum(mask[i * factor:(i + 1) * factor, j * factor:(j + 1) * factor].any()
                             for i in range(anyb.shape[0]) for j in range(anyb.shape[1]))
    np.testing.assert_array_equal(block_reduce(a, 1, np.minimum, np.inf), a)


def test_path_corners_keep_the_polyline():
    cells = np.array([(0, 0), (0, 1), (0, 2), (1, 3), (2, 4), (3, 4), (4, 4), (4, 3)])
    assert path_corners(cells).tolist() == [0, 2, 4, 6, 7]
    assert path_corners(cells[:2]).tolist() == [0, 1] and path_corners(cells[:1]).tolist() == [0]
    rng = np.random.default_rng(0)
    walk = np.cumsum(np.vstack([[0, 0], rng.integers(-1, 2, (200, 2))]), axis=0)
    walk = walk[np.r_[True, np.any(np.diff(walk, axis=0) != 0, axis=1)]]  # 8-connected steps, no repeats
    keep = path_corners(walk)
    assert keep[0] == 0 and keep[-1] == len(walk) - 1
    for a, b in zip(keep[:-1], keep[1:]):  # every dropped cell lies on the straight run between two kept
        run = walk[a:b + 1]
        assert np.all(np.diff(run, axis=0) == run[1] - run[0])


def test_loop_250m_box_closes_the_corridor_and_the_least_risk_plan_goes_round():
    """Paper Fig. 7 on the shipped loop_250m prior (risk map 0.17 m, 1000 samples, seed 0): from in front
    of the box (39.0, 45.4) to the goal (60, 45) the least-risk plan takes the north corridor at 0.044.
    With the box (1 x 1 m at (40, 45)) certain in the map, as the observed memory has it, the 0.5 m
    footprint closes both 1 m gaps: a fixed 0.1 finds no path (session 13's loop_250m: the stall replan
    FAILED), the exact threshold goes round the loop, 0.123, ~227 m."""
    from pathlib import Path

    from formation_localization.core.features import load_map_npz
    from formation_planning.core.global_planner import plan_on_map
    from formation_planning.core.risk_map import compute_risk_map
    maps = Path(__file__).resolve().parents[2] / 'formation_sim' / 'maps'
    stochastic_map, _, _ = load_map_npz(str(maps / 'loop_250m.npz'))
    prior = compute_risk_map(stochastic_map, resolution=0.17, samples=1000, seed=0)
    start, goal = (39.0, 45.4), (60.0, 45.0)
    free = plan_on_map(prior.risk, prior.grid, start, goal, 0.5, 'exact')
    assert free.ok and free.threshold < 0.1 and free.cost < 30.0
    g = prior.grid
    x = g.origin_x + (np.arange(g.shape[1]) + 0.5) * g.resolution
    y = g.origin_y + (np.arange(g.shape[0]) + 0.5) * g.resolution
    boxed = prior.risk.copy()
    boxed[(np.abs(y[:, None] - 45.0) <= 0.5) & (np.abs(x[None, :] - 40.0) <= 0.5)] = 1.0
    assert not plan_on_map(boxed, g, start, goal, 0.5, 'fixed', 0.1).ok
    round_the_loop = plan_on_map(boxed, g, start, goal, 0.5, 'exact')
    assert round_the_loop.ok and 0.1 < round_the_loop.threshold < 0.2 and round_the_loop.cost > 200.0
    assert np.min(round_the_loop.xy[:, 1]) < 5.0  # by the south side of the loop
