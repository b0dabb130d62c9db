"""Leader-centric local risk map, probabilistic field of view and risk-cost local path (paper 3.3)."""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import csgraph

from formation_localization.core.features import FeatureSet

from formation_planning.core.global_planner import grid_graph
from formation_planning.core.grid import GridSpec, path_from_predecessors
from formation_planning.core.rasterise import covariance_factor
from formation_planning.core.risk_map import local_risk_map

SICK_RANGE = 8.0  # SICK LMS-200 range [m]
SICK_HALF_FOV = 0.5 * np.pi  # half of the 180 deg field of view [rad]


@dataclass
class LocalParams:
    """Parameters of the local planner (units in brackets)."""

    size: float = 10.0  # local grid side [m]
    resolution: float = 0.05  # [m/cell]
    samples: int = 32  # feature samples per local map [1]
    fov_samples: int = 32  # pose samples for the field-of-view probability [1]
    fov_decimation: int = 4  # P(seen) computed on cells this many times coarser [1]
    laser_range: float = SICK_RANGE  # [m]
    laser_half_fov: float = SICK_HALF_FOV  # [rad]
    seen_probability: float = 0.9  # a cell updates the persistent map if seen with p >= this [1]
    obstacle_risk: float = 0.25  # a cell is an obstacle (eq. 16 cost inf) if risk > this [1] (README)
    waypoint_spacing: float = 0.5  # global path decimation [m]
    memory_size: float = 60.0  # side of the world-anchored persistent map [m]
    seed: int = 0


def cost_field(risk: np.ndarray, obstacle: np.ndarray) -> np.ndarray:
    """Return cost (H, W): inf on observed obstacles, 1 / (1 - risk) elsewhere (paper eq. 16)."""
    r = np.clip(np.asarray(risk, dtype=float), 0.0, 1.0)
    with np.errstate(divide='ignore'):
        cost = 1.0 / (1.0 - r)
    return np.where(obstacle | (r >= 1.0), np.inf, cost)


def total_cost(cost: np.ndarray, start: tuple[int, int], resolution: float) -> tuple[np.ndarray, np.ndarray]:
    """Return (cost-to-reach (H, W) [m], predecessors) of sum dist * cost(c_k) from start (paper eq. 15).

    Dijkstra from the leader's cell gives the eq. 15 total cost to every cell (every waypoint) at once.
    """
    h, w = cost.shape
    g = grid_graph(h, w)
    dist, pred = csgraph.dijkstra(g.weighted(cost), indices=int(g.node(*start)), return_predecessors=True)
    return g.unpad(dist) * resolution, pred


def fov_probability(grid: GridSpec, rel_poses: np.ndarray, rel_cov: np.ndarray, samples: int,
                    rng: np.random.Generator, laser_range: float = SICK_RANGE,
                    half_fov: float = SICK_HALF_FOV) -> np.ndarray:
    """Return P(cell seen by at least one robot) (H, W), sampling the robots' relative poses.

    rel_poses (R, 3): poses in the leader frame (row 0 the leader, exactly [0, 0, 0]); rel_cov
    (3R, 3R) their joint covariance (leader rows zero). A cell is seen by a robot when its centre
    is within laser_range [m] and |bearing| <= half_fov [rad] (no occlusion: see README).
    """
    rel_poses = np.asarray(rel_poses, dtype=float).reshape(-1, 3)
    r = rel_poses.shape[0]
    factor = covariance_factor(np.asarray(rel_cov, dtype=float).reshape(3 * r, 3 * r))
    z = rng.standard_normal((samples, 3 * r))
    poses = rel_poses.reshape(1, r, 3) + (z @ factor.T).reshape(samples, r, 3)
    c = grid.centres().reshape(-1, 2).astype(np.float32)
    seen = np.zeros((samples, c.shape[0]), dtype=bool)
    cos_h = np.float32(np.cos(half_fov))
    for k in range(r):  # robots: a handful; cells and samples are vectorised
        p = poses[:, k, :].astype(np.float32)
        dx = c[None, :, 0] - p[:, None, 0]
        dy = c[None, :, 1] - p[:, None, 1]
        d2 = dx * dx + dy * dy
        fwd = dx * np.cos(p[:, None, 2]) + dy * np.sin(p[:, None, 2])
        # |bearing| <= h  <=>  forward component >= cos(h) * range (valid for h in [0, pi]).
        seen |= (d2 <= laser_range * laser_range) & (fwd >= cos_h * np.sqrt(d2))
    return seen.mean(axis=0).reshape(grid.shape)


def decimate_path(xy: np.ndarray, spacing: float) -> np.ndarray:
    """Return waypoints (k, 2) [m] along a path at about spacing [m], always keeping the last point."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    if len(xy) < 2:
        return xy
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    idx = np.unique(np.searchsorted(s, np.arange(0.0, s[-1], spacing)))
    idx = np.unique(np.append(idx, len(xy) - 1))
    return xy[idx]


def remaining_length(waypoints: np.ndarray) -> np.ndarray:
    """Return, per waypoint, the global path length from it to the goal [m]."""
    seg = np.hypot(*np.diff(waypoints, axis=0).T) if len(waypoints) > 1 else np.zeros(0)
    return np.concatenate([np.cumsum(seg[::-1])[::-1], [0.0]])


@dataclass
class LocalResult:
    """Local plan: ok, dead_end, reason, path in map (k, 2) [m], target waypoint, cost [m], maps, timing."""

    ok: bool
    dead_end: bool
    reason: str
    path_map: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    target: int = -1
    cost: float = float('inf')
    cost_to_go: float = float('inf')
    risk: np.ndarray | None = None  # planning risk (H, W), leader frame
    seen: np.ndarray | None = None  # P(seen) (H, W)
    grid: GridSpec | None = None
    timing_ms: dict = field(default_factory=dict)


class LocalPlanner:
    """Persistent, FOV-gated local risk map and eq. 15-16 planner around the leader."""

    def __init__(self, params: LocalParams | None = None) -> None:
        self.p = params or LocalParams()
        self.rng = np.random.default_rng(self.p.seed)
        self.grid = GridSpec.around(0.0, 0.0, self.p.size, self.p.size, self.p.resolution)
        self._local_xy = self.grid.centres().reshape(-1, 2)
        self.memory: np.ndarray | None = None  # world-anchored observed risk, NaN = never seen
        self.memory_grid: GridSpec | None = None
        self.prior: tuple[np.ndarray, GridSpec] | None = None
        self.waypoints = np.zeros((0, 2))
        self.remaining = np.zeros(0)
        self.passed = 0
        self.next_index = 0

    def set_prior(self, risk: np.ndarray, grid: GridSpec) -> None:
        """Use a global risk map (map frame) for cells never observed."""
        self.prior = (np.asarray(risk, dtype=float), grid)

    def set_global_path(self, xy: np.ndarray) -> None:
        """Take a new global path (map frame [m]); resets waypoint progress."""
        self.waypoints = decimate_path(xy, self.p.waypoint_spacing)
        self.remaining = remaining_length(self.waypoints)
        self.passed = 0
        self.next_index = 0

    def _ensure_memory(self, leader: np.ndarray) -> None:
        """Create the world-anchored memory around the first leader pose (or on the prior's grid)."""
        if self.memory is not None:
            return
        if self.prior is not None:
            g = self.prior[1]
            w = int(np.ceil(g.width * g.resolution / self.p.resolution))
            h = int(np.ceil(g.height * g.resolution / self.p.resolution))
            self.memory_grid = GridSpec(g.origin_x, g.origin_y, self.p.resolution, w, h)
        else:
            self.memory_grid = GridSpec.around(float(leader[0]), float(leader[1]), self.p.memory_size,
                                               self.p.memory_size, self.p.resolution)
        self.memory = np.full(self.memory_grid.shape, np.nan, dtype=np.float32)

    def _lookup(self, values: np.ndarray, grid: GridSpec, xy: np.ndarray, fill: float) -> np.ndarray:
        """Return values at points xy (N, 2) by nearest cell, fill outside."""
        r, c, inside = grid.cell_of(xy)
        out = np.full(xy.shape[0], fill, dtype=float)
        out[inside] = values[r[inside], c[inside]]
        return out

    def update(self, leader: np.ndarray, features: FeatureSet, rel_poses: np.ndarray,
               rel_cov: np.ndarray) -> LocalResult:
        """Build the local map from fused features, gate it by P(seen), plan (paper eqs. 15-16).

        leader (3,): leader pose in map; features in the leader frame; rel_poses (R, 3) / rel_cov
        (3R, 3R): robots in the leader frame (row 0 the leader).
        """
        t0 = time.perf_counter()
        p, grid = self.p, self.grid
        self._ensure_memory(leader)
        observed = local_risk_map(features, grid, p.samples, self.rng)
        t1 = time.perf_counter()
        f = max(1, int(p.fov_decimation))
        coarse = GridSpec(grid.origin_x, grid.origin_y, grid.resolution * f, -(-grid.width // f), -(-grid.height // f))
        seen_c = fov_probability(coarse, rel_poses, rel_cov, p.fov_samples, self.rng, p.laser_range,
                                 p.laser_half_fov)
        # P(seen) varies on the scale of the pose uncertainty (cm..dm), so nearest upsampling is enough.
        seen = np.repeat(np.repeat(seen_c, f, axis=0), f, axis=1)[:grid.height, :grid.width]
        t2 = time.perf_counter()
        c, s = np.cos(leader[2]), np.sin(leader[2])
        map_xy = self._local_xy @ np.array([[c, s], [-s, c]]) + np.asarray(leader[:2], dtype=float)  # leader ⊕ cell
        gate = (seen >= p.seen_probability).reshape(-1)
        mr, mc, inside = self.memory_grid.cell_of(map_xy)
        upd = gate & inside
        self.memory[mr[upd], mc[upd]] = observed.risk.reshape(-1)[upd]
        mem = self._lookup(self.memory, self.memory_grid, map_xy, np.nan)
        if self.prior is not None:
            fallback = self._lookup(self.prior[0], self.prior[1], map_xy, 0.0)
        else:
            fallback = np.zeros(len(map_xy))
        known = np.isfinite(mem)
        risk = np.where(known, mem, fallback).reshape(grid.shape)
        # Never-seen cells take the prior risk; a mapped wall (prior risk > obstacle_risk) stays an
        # obstacle until the formation sees the cell (e.g. an opened door).
        obstacle = ((known & (mem > p.obstacle_risk)) | (~known & (fallback > p.obstacle_risk))).reshape(grid.shape)
        cost = cost_field(risk, obstacle)
        t3 = time.perf_counter()
        result = self._plan(leader, cost, map_xy)
        t4 = time.perf_counter()
        result.risk, result.seen, result.grid = risk, seen, grid
        result.timing_ms = {'local_map': 1e3 * (t1 - t0), 'fov': 1e3 * (t2 - t1), 'gate_cost': 1e3 * (t3 - t2),
                            'plan': 1e3 * (t4 - t3), 'total': 1e3 * (t4 - t0)}
        return result

    def _plan(self, leader: np.ndarray, cost: np.ndarray, map_xy: np.ndarray) -> LocalResult:
        """Return the min-cost path to the reachable waypoint of least cost-to-go (paper Fig. 4)."""
        if len(self.waypoints) == 0:
            return LocalResult(False, False, 'no global path')
        grid = self.grid
        wp = self.waypoints
        # Progress: the closest waypoint at or after the last closest one is "passed"; target the
        # ones after it (monotone, so a stationary leader keeps its target).
        d = np.hypot(wp[:, 0] - leader[0], wp[:, 1] - leader[1])
        self.passed = self.passed + int(np.argmin(d[self.passed:]))
        self.next_index = min(self.passed + 1, len(wp) - 1)
        cand = np.arange(self.next_index, len(wp))
        c, s = np.cos(leader[2]), np.sin(leader[2])
        rel = wp[cand] - leader[:2]
        local = np.c_[c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]]
        r, col, inside = grid.cell_of(local)
        cand, r, col = cand[inside], r[inside], col[inside]
        if cand.size == 0:
            return LocalResult(False, True, 'no global waypoint inside the local map')
        start = tuple(int(v) for v in grid.cell_of(np.zeros(2))[:2])
        dist, pred = total_cost(cost, start, grid.resolution)
        reach = dist[r, col]
        togo = reach + self.remaining[cand]
        if not np.any(np.isfinite(togo)):
            return LocalResult(False, True, 'dead end: no global waypoint reachable in the local map')
        k = int(np.argmin(togo))
        g = grid_graph(*grid.shape)
        nodes = path_from_predecessors(pred, int(g.node(*start)), int(g.node(r[k], col[k])))
        cells = g.cell(nodes)
        path = map_xy.reshape(grid.height, grid.width, 2)[cells[:, 0], cells[:, 1]]
        return LocalResult(True, False, '', path, int(cand[k]), float(reach[k]), float(togo[k]))
