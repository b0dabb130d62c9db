"""Global minimum-risk path on a thresholded, footprint-inflated risk map (paper section 3.2)."""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from scipy import ndimage
from scipy.sparse import csgraph

from formation_planning.core.grid import GridGraph, GridSpec, block_reduce, path_from_predecessors

STEPWISE_STEP = 0.01  # the paper's threshold increment [1]
COARSE_FACTOR = 4  # block size of the bracketing pyramid level [cells]
EIGHT = np.ones((3, 3), dtype=bool)  # 8-connectivity, consistent with the diagonal moves


@dataclass
class PlanResult:
    """Outcome of a global plan: ok, reason, cells (k, 2) (row, col), xy (k, 2) [m], threshold, cost [m]."""

    ok: bool
    reason: str
    cells: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), dtype=np.int64))
    xy: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    threshold: float = float('nan')
    cost: float = float('nan')
    searches: int = 0  # connectivity labellings (exact) or path searches (stepwise)
    timing_ms: dict = field(default_factory=dict)


def disc(radius_cells: int) -> np.ndarray:
    """Return a boolean disc footprint of radius [cells]."""
    r = int(radius_cells)
    y, x = np.mgrid[-r:r + 1, -r:r + 1]
    return (x * x + y * y) <= r * r + 1e-9


def inflate(risk: np.ndarray, radius: float, resolution: float) -> np.ndarray:
    """Return max of risk over a disc of the footprint radius [m] around each cell (grey dilation).

    A formation centred on a cell overlaps every cell within its footprint radius, so the risk of
    standing there is at least the largest risk under the footprint.
    """
    r = int(np.ceil(radius / resolution - 1e-9))
    if r <= 0:
        return np.asarray(risk)
    a = np.asarray(risk)
    return _disc_dilate_mask(a, r) if a.dtype == bool else _disc_max(a, r)


def _disc_dilate_mask(m: np.ndarray, r: int) -> np.ndarray:
    """Return the binary dilation of mask m (H, W) by disc(r) (same result as _disc_max on bools).

    Per row, the horizontal distance hd to the nearest set cell (two running max/min of indices);
    a cell is set iff some row dy in [-r, r] has hd <= floor(sqrt(r^2 - dy^2)) at its column.
    About 2r + 10 whole-array operations: ~1 ms at 200 x 200, r = 8 (the local planner's obstacles;
    threshold and dilation commute: inflate(risk) > t == inflate(risk > t)).
    """
    h, w = m.shape
    j = np.arange(w)
    big = np.int32(4 * (w + r + 1))
    left = np.maximum.accumulate(np.where(m, j, -big).astype(np.int32), axis=1)
    right = np.minimum.accumulate(np.where(m, j, big).astype(np.int32)[:, ::-1], axis=1)[:, ::-1]
    hd = np.minimum(j - left, right - j)
    out = hd <= r
    for d in range(1, min(r, h - 1) + 1):
        near = hd <= int(np.floor(np.sqrt(r * r - d * d) + 1e-9))
        out[d:] |= near[:-d]
        out[:-d] |= near[d:]
    return out


def _disc_max(a: np.ndarray, r: int) -> np.ndarray:
    """Return the grey dilation of a (H, W) by disc(r), outside = 0, as row-wise 1-D max filters.

    Identical to ndimage.maximum_filter(a, footprint=disc(r), mode='constant', cval=0): the disc's
    row dy is a run of half-width w(dy) = floor(sqrt(r^2 - dy^2)), so the result is the max over dy
    of the row-shifted 1-D running max of width 2 w + 1 (van Herk, O(1) per cell). One 1-D filter per
    distinct w: 10-20x faster than the 2-D footprint filter at r = 6-8 cells (70 ms -> ~3 ms, 200 x 200).
    """
    h, _ = a.shape
    dy = np.arange(-r, r + 1)
    half = np.floor(np.sqrt(np.maximum(r * r - dy * dy, 0) + 1e-9)).astype(int)
    zero = np.zeros((), dtype=a.dtype)
    out = np.full(a.shape, min(zero, a.min()) if a.size else zero, dtype=a.dtype)
    rows = {}
    for w in np.unique(half):  # a handful of distinct run widths (<= r + 1)
        rows[int(w)] = ndimage.maximum_filter1d(a, 2 * int(w) + 1, axis=1, mode='constant', cval=0)
    for d, w in zip(dy, half):
        if abs(d) >= h:
            continue  # that disc row lies outside the grid for every cell (counted as 0 below)
        m = rows[int(w)]
        # out[i] = max(out[i], m[i + d]) where the row i + d exists (outside rows count as 0).
        if d >= 0:
            np.maximum(out[:h - d], m[d:], out=out[:h - d])
        else:
            np.maximum(out[-d:], m[:h + d], out=out[-d:])
    if a.size:  # rows whose disc leaves the grid also see the constant 0 outside
        np.maximum(out[:r], zero, out=out[:r])
        np.maximum(out[h - r:], zero, out=out[h - r:])
    return out


@lru_cache(maxsize=4)
def grid_graph(height: int, width: int) -> GridGraph:
    """Return the (cached) 8-connected octile graph of a grid shape."""
    return GridGraph(height, width)


def shortest_path(free: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> tuple[np.ndarray, float]:
    """Return (cells (k, 2), cost [cells]) of the 8-connected octile shortest path over free cells.

    Dijkstra (scipy.sparse.csgraph, compiled): the same optimum as A* with the octile heuristic.
    Empty path and inf cost if the goal cannot be reached.
    """
    h, w = free.shape
    g = grid_graph(h, w)
    graph = g.weighted(np.where(free, 1.0, np.inf))
    s, t = int(g.node(*start)), int(g.node(*goal))
    dist, pred = csgraph.dijkstra(graph, indices=s, return_predecessors=True)
    if not np.isfinite(dist[t]):
        return np.zeros((0, 2), dtype=np.int64), float('inf')
    return g.cell(path_from_predecessors(pred, s, t)), float(dist[t])


def _connected(free: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> bool:
    """Return True if start and goal lie in one 8-connected component of free cells."""
    if not (free[start] and free[goal]):
        return False
    lab, _ = ndimage.label(free, structure=EIGHT)
    return bool(lab[start] == lab[goal])


def _bisect(levels: np.ndarray, candidates: np.ndarray, start: tuple[int, int],
            goal: tuple[int, int]) -> tuple[int, int]:
    """Return (index into sorted candidates of the smallest connecting level, labellings used).

    Assumes the largest candidate connects (caller's bracket).
    """
    lo, hi = 0, candidates.size - 1
    n = 0
    while lo < hi:
        mid = (lo + hi) // 2
        n += 1
        if _connected(levels <= candidates[mid], start, goal):
            hi = mid
        else:
            lo = mid + 1
    return lo, n


def bottleneck_level(levels: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> tuple[float, int]:
    """Return (B, labellings): the minimum over start-goal 8-paths of the maximum level on the path.

    Bisection over the distinct levels with connected-component labelling, bracketed by a
    coarse pyramid level (blocks of COARSE_FACTOR^2 cells): the block-max grid's bottleneck is an
    upper bound (a path of all-free blocks is a free path) and the block-min grid's a lower
    bound (a free path visits blocks whose minimum is free), so the fine bisection only
    searches the distinct levels in between. Levels may be integers (sample counts) or floats.
    """
    levels = np.asarray(levels)
    lower = max(levels[start], levels[goal])
    n = 0
    h, w = levels.shape
    f = COARSE_FACTOR
    lo_b, hi_b = lower, levels.max()
    if h >= 4 * f and w >= 4 * f:
        top = levels.max()
        cmax, cmin = block_reduce(levels, f, np.maximum, top), block_reduce(levels, f, np.minimum, top)
        cs, cg = (start[0] // f, start[1] // f), (goal[0] // f, goal[1] // f)
        for coarse, is_upper in ((cmax, True), (cmin, False)):
            cand = np.unique(coarse[coarse >= (lower if is_upper else coarse.min())])
            cand = cand[cand >= max(coarse[cs], coarse[cg])]
            k, _ = _bisect(coarse, cand, cs, cg)
            if is_upper:
                hi_b = min(hi_b, cand[k])
            else:
                lo_b = max(lo_b, cand[k])
    inside = levels[(levels >= lo_b) & (levels <= hi_b)]
    cand = np.unique(inside) if inside.size else np.array([hi_b])
    if cand[-1] < hi_b:
        cand = np.append(cand, hi_b)
    k, m = _bisect(levels, cand, start, goal)
    return float(cand[k]), n + m


def _check_request(risk: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> str:
    """Return a reason string if the request is unusable, else ''."""
    if risk.ndim != 2 or risk.size == 0:
        return 'risk map is empty'
    if not np.all(np.isfinite(risk)):
        return 'risk map contains NaN or inf'
    h, w = risk.shape
    for name, (r, c) in (('start', start), ('goal', goal)):
        if not (0 <= r < h and 0 <= c < w):
            return f'{name} is outside the map'
    return ''


def _result(grid: GridSpec | None, cells: np.ndarray, cost_cells: float, threshold: float,
            searches: int, res: float) -> PlanResult:
    """Return a successful PlanResult with metric cost and xy."""
    xy = grid.centre_of(cells[:, 0], cells[:, 1]) if grid is not None else cells[:, ::-1].astype(float)
    return PlanResult(True, '', cells, xy, threshold, cost_cells * res, searches)


def plan_min_risk(risk: np.ndarray, start: tuple[int, int], goal: tuple[int, int],
                  grid: GridSpec | None = None, levels: np.ndarray | None = None,
                  max_threshold: float = 1.0) -> PlanResult:
    """Return the shortest path at the exact minimum risk threshold (paper section 3.2, exact variant).

    risk (H, W): inflated risk; levels: optional integer image ordering the same as risk (sample
    counts) to avoid float sorting. threshold = B, the bottleneck risk: cells with risk <= B are
    traversable, i.e. the limit of "risk < t" for t just above B (any t > B reaches the goal).
    Fails when B >= max_threshold (only paths through certain obstacles).
    """
    risk = np.asarray(risk, dtype=float)
    reason = _check_request(risk, start, goal)
    if reason:
        return PlanResult(False, reason)
    for name, cell in (('start', start), ('goal', goal)):
        if risk[cell] >= max_threshold:
            return PlanResult(False, f'{name} is inside an obstacle (risk {risk[cell]:g})')
    t0 = time.perf_counter()
    lv = risk if levels is None else levels
    b, n = bottleneck_level(lv, start, goal)
    free = lv <= b
    t1 = time.perf_counter()
    cells, cost = shortest_path(free, start, goal)
    t2 = time.perf_counter()
    if not np.isfinite(cost):
        return PlanResult(False, 'goal unreachable at every threshold')
    # The path must cross a cell at exactly B (nothing connects below it), so its max risk is B.
    out = _result(grid, cells, cost, float(np.max(risk[cells[:, 0], cells[:, 1]])), n,
                  grid.resolution if grid else 1.0)
    if out.threshold >= max_threshold:
        return PlanResult(False, f'goal unreachable below risk {max_threshold:g} (bottleneck {out.threshold:g})',
                          threshold=out.threshold, searches=n)
    out.timing_ms = {'threshold_search': 1e3 * (t1 - t0), 'path': 1e3 * (t2 - t1)}
    return out


def plan_fixed(risk: np.ndarray, start: tuple[int, int], goal: tuple[int, int], threshold: float,
               grid: GridSpec | None = None) -> PlanResult:
    """Return the shortest path over cells with risk < threshold (paper section 3.2, one level)."""
    risk = np.asarray(risk, dtype=float)
    reason = _check_request(risk, start, goal)
    if reason:
        return PlanResult(False, reason)
    free = risk < threshold
    for name, cell in (('start', start), ('goal', goal)):
        if not free[cell]:
            return PlanResult(False, f'{name} is inside an obstacle at threshold {threshold:g}', threshold=threshold)
    cells, cost = shortest_path(free, start, goal)
    if not np.isfinite(cost):
        return PlanResult(False, f'goal unreachable at threshold {threshold:g}', threshold=threshold, searches=1)
    return _result(grid, cells, cost, threshold, 1, grid.resolution if grid else 1.0)


def plan_stepwise(risk: np.ndarray, start: tuple[int, int], goal: tuple[int, int],
                  step: float = STEPWISE_STEP, grid: GridSpec | None = None,
                  deadline_s: float = float('inf')) -> PlanResult:
    """Return the paper's procedure: raise the threshold by step, re-running the path search each time.

    Stops with reason 'capped' once deadline_s [s] of wall time is spent.
    """
    risk = np.asarray(risk, dtype=float)
    reason = _check_request(risk, start, goal)
    if reason:
        return PlanResult(False, reason)
    t0 = time.perf_counter()
    k = 1
    while True:
        t = k * step
        if t > 1.0 + step:
            return PlanResult(False, 'goal unreachable at every threshold', searches=k - 1)
        free = risk < t
        if free[start] and free[goal]:
            cells, cost = shortest_path(free, start, goal)
            if np.isfinite(cost):
                return _result(grid, cells, cost, t, k, grid.resolution if grid else 1.0)
        if time.perf_counter() - t0 > deadline_s:
            return PlanResult(False, 'capped', threshold=t, searches=k)
        k += 1


def world_to_cell(grid: GridSpec, xy: tuple[float, float]) -> tuple[int, int] | None:
    """Return (row, col) of a point [m], or None if outside the grid."""
    r, c, inside = grid.cell_of(np.asarray(xy, dtype=float))
    return (int(r), int(c)) if bool(inside) else None


START_ESCAPE_MARGIN = 0.45   # escape reach beyond the footprint radius [m]
START_OWN_DISC = 0.3         # raw obstacles this near the start are the robot itself (sim scan radius 0.28 m) [m]
START_WALL_RISK = 0.9        # a raw cell this risky between the start and its escape cell is a wall [1]


def escape_start(risk: np.ndarray, inflated: np.ndarray, limit: float, start: tuple[int, int], radius: float,
                 resolution: float) -> tuple[int, int]:
    """Return the start cell, or the nearest admissible cell (inflated risk < limit) within radius [m] if the
    start is not admissible.

    A leader standing next to an obstacle (the box of loop_250m, a door jamb) lies inside the
    footprint inflation, and its own disc can be an obstacle in the merged observed memory: the
    replan then failed with "start is inside an obstacle" again and again (session 4: 35 replans,
    the formation stuck at the box). The escape cell must be reachable in a straight line without
    crossing a raw-risk wall cell beyond the robot's own disc (START_OWN_DISC), so a free cell
    behind a thin wall is never taken. Unchanged if the start is admissible or none qualifies.
    """
    if inflated[start] < limit:
        return start
    reach = int(np.ceil(radius / resolution))
    r0, c0 = start
    rows = np.arange(max(r0 - reach, 0), min(r0 + reach + 1, risk.shape[0]))
    cols = np.arange(max(c0 - reach, 0), min(c0 + reach + 1, risk.shape[1]))
    rr, cc = np.meshgrid(rows, cols, indexing='ij')
    dist = np.hypot(rr - r0, cc - c0) * resolution
    cand = (inflated[rr, cc] < limit) & (dist <= radius)
    if not np.any(cand):
        return start
    order = np.argsort(np.where(cand, dist, np.inf), axis=None)
    own = START_OWN_DISC / resolution
    for flat in order[:int(np.count_nonzero(cand))]:
        r, c = int(rr.flat[flat]), int(cc.flat[flat])
        steps = max(abs(r - r0), abs(c - c0))
        t = np.linspace(0.0, 1.0, 2 * steps + 1)
        line_r = np.rint(r0 + t * (r - r0)).astype(int)
        line_c = np.rint(c0 + t * (c - c0)).astype(int)
        beyond_own = np.hypot(line_r - r0, line_c - c0) > own
        if not np.any(beyond_own & (risk[line_r, line_c] >= START_WALL_RISK)):
            return r, c
    return start


def plan_on_map(risk: np.ndarray, grid: GridSpec, start_xy: tuple[float, float], goal_xy: tuple[float, float],
                footprint_radius: float, mode: str = 'exact', threshold: float = 0.1,
                counts: np.ndarray | None = None) -> PlanResult:
    """Return a plan between metric points on a risk map: inflate by footprint, then exact|fixed|stepwise."""
    risk = np.asarray(risk, dtype=float)
    if risk.size == 0 or risk.shape != grid.shape:
        return PlanResult(False, 'risk map is empty or does not match its grid')
    if not np.all(np.isfinite(risk)):
        return PlanResult(False, 'risk map contains NaN or inf')
    s, g = world_to_cell(grid, start_xy), world_to_cell(grid, goal_xy)
    if s is None:
        return PlanResult(False, 'start is outside the map')
    if g is None:
        return PlanResult(False, 'goal is outside the map')
    inflated = inflate(risk, footprint_radius, grid.resolution)
    # admissible: below the fixed threshold, or (exact, stepwise) anything short of a certain obstacle
    s = escape_start(risk, inflated, threshold if mode == 'fixed' else 1.0, s,
                     footprint_radius + START_ESCAPE_MARGIN, grid.resolution)
    if mode == 'exact':
        lv = None if counts is None else inflate(counts, footprint_radius, grid.resolution)
        return plan_min_risk(inflated, s, g, grid, lv)
    if mode == 'fixed':
        return plan_fixed(inflated, s, g, threshold, grid)
    if mode == 'stepwise':
        return plan_stepwise(inflated, s, g, grid=grid)
    return PlanResult(False, f'unknown threshold mode {mode!r}')


def max_pool(observed: np.ndarray, grid: GridSpec, factor: int) -> tuple[np.ndarray, GridSpec]:
    """Return observed (h, w) (NaN = never seen) max-pooled over factor x factor cells from its [0, 0]
    corner, and its grid: a block is the max of its known cells, NaN if none is known."""
    obs = np.asarray(observed, dtype=float)
    if factor <= 1:
        return obs, grid
    finite = np.isfinite(obs)
    known = block_reduce(finite, factor, np.logical_or, False)
    pooled = np.where(known, block_reduce(np.where(finite, obs, -np.inf), factor, np.maximum, -np.inf), np.nan)
    return pooled, GridSpec(grid.origin_x, grid.origin_y, grid.resolution * factor, pooled.shape[1],
                            pooled.shape[0])


def pooling_factor(fine: float, coarse: float) -> int:
    """Return how many cells of resolution fine [m] merge_observed pools into one of a coarse [m] map."""
    return max(1, int(round(coarse / fine)))


def merge_observed(prior: np.ndarray, prior_grid: GridSpec, observed: np.ndarray,
                   observed_grid: GridSpec) -> np.ndarray:
    """Return the prior risk (H, W) with cells overridden by observed risk where observed is known.

    observed (h, w) uses NaN for never-seen cells; it is sampled at the prior's cell centres
    (nearest observed cell), so a finer local memory can update a coarser global map. Where
    several observed cells fall in one prior cell the centre one is used; to keep thin observed
    obstacles (walls, a closed door) the observed grid is max-pooled to the prior resolution first
    (max_pool; a map pooled so already is not pooled again).
    """
    obs, observed_grid = max_pool(observed, observed_grid,
                                  pooling_factor(observed_grid.resolution, prior_grid.resolution))
    r, c, inside = observed_grid.cell_of(prior_grid.centres())
    out = np.array(prior, dtype=float, copy=True)
    vals = np.full(out.shape, np.nan)
    vals[inside] = obs[r[inside], c[inside]]
    known = np.isfinite(vals)
    out[known] = vals[known]
    return out
