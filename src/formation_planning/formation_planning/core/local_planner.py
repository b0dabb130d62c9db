"""Leader-centric local risk map, probabilistic field of view and risk-cost local path (paper 3.3)."""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from statistics import NormalDist

import numpy as np
from scipy import ndimage
from scipy.sparse import csgraph

from formation_localization.core.features import FeatureSet

from formation_planning.core.global_planner import grid_graph, inflate, max_pool, pooling_factor
from formation_planning.core.grid import GridSpec, block_reduce, path_corners, path_cost, path_from_predecessors
from formation_planning.core.rasterise import covariance_factor
from formation_planning.core.risk_map import local_risk_map

SICK_RANGE = 8.0  # SICK LMS-200 range [m]
SICK_HALF_FOV = 0.5 * np.pi  # half of the 180 deg field of view [rad]
HOKUYO_RANGE = 5.6  # Hokuyo URG-04LX range [m] (followers only, formation_sim sim.yaml)
HOKUYO_HALF_FOV = np.radians(120.0)  # half of its 240 deg field of view [rad]
SPAN_SPLIT = 12  # occlusion_ranges: discs spanning more bins than this are binned in a second pass [1]


@dataclass
class LocalParams:
    """Parameters of the local planner (units in brackets)."""

    size: float = 10.0  # local grid side [m]
    resolution: float = 0.05  # [m/cell]
    samples: int = 32  # feature samples per local map [1]
    fov_samples: int = 32  # pose samples for the field-of-view probability [1]
    fov_decimation: int = 4  # P(seen) computed on cells this many times coarser [1]
    laser_range: float = SICK_RANGE  # [m] every robot's SICK
    laser_half_fov: float = SICK_HALF_FOV  # [rad]
    follower_laser_range: float = HOKUYO_RANGE  # [m] the followers' second laser (0: none)
    follower_laser_half_fov: float = HOKUYO_HALF_FOV  # [rad]
    bearing_bins: int = 360  # pseudo-angle bins over the full circle for occlusion [1] (README)
    gap_bins: int = 3  # occluder ranges are min-filtered over +-gap_bins bins (closes feature gaps) [1]
    occlusion_margin: float = 0.05  # a cell is seen free only this much before the first occluder [m]
    occlusion_risk: float = 0.0  # observed cells with risk above this occlude the lasers [1]
    robot_radius: float = 0.3  # teammates occlude as discs of this radius [m] (Pioneer 3-AT half-width)
    footprint_radius: float = 0.35  # local obstacles inflated by the leader's 0.25 m half-width + 0.1 m [m]
    clearance_radius: float = 1.5  # cells nearer an obstacle than this cost more (clearance_cost) [m]
    clearance_weight: float = 2.0  # extra cost factor at the footprint edge, falling to 0 at clearance_radius [1]
    teammate_radius: float = 1.4  # cells nearer a teammate's centre than this cost more (teammate_cost) [m]
    teammate_weight: float = 2.0  # extra cost factor at a teammate's centre, falling to 0 at teammate_radius [1]
    teammate_waypoint_radius: float = 0.9  # a waypoint this near a teammate's centre is no target [m]
    seen_probability: float = 0.9  # a cell updates the persistent map if seen with p >= this [1]
    obstacle_risk: float = 0.25  # a cell is an obstacle (eq. 16 cost inf) if risk > this [1] (README)
    waypoint_spacing: float = 0.5  # global path decimation [m]
    memory_size: float = 60.0  # side of the world-anchored persistent map [m]
    target_tie: float = 0.3  # waypoints within this of the least cost-to-go tie: the furthest is the target [m]
    # > 1: the target search (eq. 15 to every waypoint) runs on cells this many times coarser, and the
    # path is searched at full resolution only in a band of path_band around the coarse path (README
    # "Coarse target search"); 1: both at full resolution [1]
    search_decimation: int = 2
    path_band: float = 0.3  # half-width of the full-resolution band around the coarse path [m]
    seed: int = 0


def cost_field(risk: np.ndarray, obstacle: np.ndarray) -> np.ndarray:
    """Return cost (H, W): inf on observed obstacles, 1 / (1 - risk) elsewhere (paper eq. 16)."""
    r = np.clip(np.asarray(risk, dtype=float), 0.0, 1.0)
    with np.errstate(divide='ignore'):
        cost = 1.0 / (1.0 - r)
    return np.where(obstacle | (r >= 1.0), np.inf, cost)


def pool_cost(cost: np.ndarray, factor: int) -> np.ndarray:
    """Return the cost (ceil(H/f), ceil(W/f)) of f x f blocks: the least cost of a block's cells (inf if all blocked).

    A block is as passable as its best cell, so a passage the full-resolution grid has stays open;
    the footprint-inflated obstacles are 2 r / res >= 14 cells thick, so no path leaks through them.
    """
    return block_reduce(np.asarray(cost, dtype=float), factor, np.minimum, np.inf)


def total_cost(cost: np.ndarray, start: tuple[int, int], resolution: float,
               limit: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
    """Return (cost-to-reach (H, W) [m], predecessors) of sum dist * cost(c_k) from start (paper eq. 15).

    Dijkstra from the leader's cell gives the eq. 15 total cost to every cell (every waypoint) at once.
    ``limit`` [cells x cost]: cells dearer than it are not expanded (inf cost-to-reach, no predecessor);
    the cells within it get the same costs and predecessors as without it.
    """
    h, w = cost.shape
    g = grid_graph(h, w)
    dist, pred = csgraph.dijkstra(g.weighted(cost), indices=int(g.node(*start)), return_predecessors=True,
                                  limit=limit)
    return g.unpad(dist) * resolution, pred


def sample_poses(rel_poses: np.ndarray, rel_cov: np.ndarray, samples: int, rng: np.random.Generator) -> np.ndarray:
    """Return joint samples (samples, R, 3) of the robots' leader-centric poses (R, 3), covariance (3R, 3R)."""
    rel_poses = np.asarray(rel_poses, dtype=float).reshape(-1, 3)
    r = rel_poses.shape[0]
    factor = covariance_factor(np.asarray(rel_cov, dtype=float).reshape(3 * r, 3 * r))
    z = rng.standard_normal((samples, 3 * r))
    return rel_poses.reshape(1, r, 3) + (z @ factor.T).reshape(samples, r, 3)


def pseudo_angle(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Return the "diamond angle" of (x, y) in [-1, 3): monotone in the bearing, no trigonometry.

    -1, 0, 1, 2, 3 at bearings -90, 0, 90, 180, 270 deg; d(bearing)/d(value) lies in [1, 2] rad,
    so a bin of width 4 / n covers 4 / n .. 8 / n rad (0.64 .. 1.27 deg for n = 360).
    """
    a = np.abs(x) + np.abs(y)
    t = np.divide(y, a, out=np.zeros_like(a), where=a > 0)
    return np.where(x >= 0, t, 2.0 - t)


def _bin(x: np.ndarray, y: np.ndarray, bins: int) -> np.ndarray:
    """Return the pseudo-angle bin in [0, bins) of directions (x, y)."""
    return np.clip(((pseudo_angle(x, y) + 1.0) * (bins / 4.0)).astype(np.int64), 0, bins - 1)


@dataclass(frozen=True)
class Occlusion:
    """Occlusion model of visibility_probability (see LocalParams for units and meaning)."""

    bins: int = 360
    gap_bins: int = 3
    margin: float = 0.05
    robot_radius: float = 0.3


def occlusion_ranges(origin: np.ndarray, centres: np.ndarray, radii: np.ndarray, bins: int,
                     gap_bins: int, spread: np.ndarray | float = 0.0) -> np.ndarray:
    """Return per bearing bin (bins,) the range [m] to the first occluding disc seen from origin (2,).

    Polar binning: each disc (centres (M, 2), radii (M,)) fills the bins from tangent to tangent
    of the disc enlarged by spread [m] (angular uncertainty of the viewpoint; its whole angular
    extent, so a near wall's cells leave no angular holes) with its near range d - radius
    (np.minimum.at keeps the nearest). A disc containing the origin blocks the half
    plane towards it at range 0. Bins without any return get range 0 (no free-space evidence: the
    features are the only sensor data here, and a missing feature is an extraction miss as often as
    open space). Finally a min filter over +-gap_bins bins (wrapping) closes narrow angular gaps.
    Bearings are in the frame of the centres (pseudo_angle bins), independent of the robot heading.
    """
    minr = np.full(bins, np.inf)
    if len(centres):
        dx, dy = centres[:, 0] - origin[0], centres[:, 1] - origin[1]
        d = np.hypot(dx, dy)
        wide = radii + spread
        inside = d <= wide
        sh = np.where(inside, 1.0, wide / np.maximum(d, 1e-12))
        ch = np.sqrt(np.clip(1.0 - sh * sh, 0.0, 1.0))
        ux, uy = dx / np.maximum(d, 1e-12), dy / np.maximum(d, 1e-12)
        lo = _bin(ux * ch + uy * sh, uy * ch - ux * sh, bins)  # tangent at -h: u rotated by -h
        hi = _bin(ux * ch - uy * sh, uy * ch + ux * sh, bins)  # tangent at +h
        span = (hi - lo) % bins
        near = np.maximum(d - radii, 0.0)
        # Most discs span a few bins, near ones many: two groups keep the (discs x offsets) arrays small.
        wide_disc = span > SPAN_SPLIT
        for sel in (~wide_disc, wide_disc):
            if not np.any(sel):
                continue
            sp, lo_s = span[sel], lo[sel]
            o = np.arange(int(sp.max()) + 1)
            keep = o[None, :] <= sp[:, None]
            idx = ((lo_s[:, None] + o[None, :]) % bins)[keep]
            np.minimum.at(minr, idx, np.broadcast_to(near[sel][:, None], keep.shape)[keep])
    minr[~np.isfinite(minr)] = 0.0
    if gap_bins > 0:
        minr = ndimage.minimum_filter1d(minr, 2 * int(gap_bins) + 1, mode='wrap')
    return minr


def visibility_probability(grid: GridSpec, rel_poses: np.ndarray, rel_cov: np.ndarray, samples: int,
                           rng: np.random.Generator, sensors: list[list[tuple[float, float]]],
                           occluders: np.ndarray, occ: Occlusion = Occlusion(), occluder_size: float = 0.0,
                           seen_probability: float = 0.9,
                           want_fov: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Return (P(free-space evidence), P(in some laser's field of view) if want_fov else 0) per cell (H, W).

    rel_poses (R, 3) / rel_cov (3R, 3R): robots in the leader frame (row 0 the leader);
    sensors[k]: (range [m], half fov [rad]) of robot k's lasers; occluders (N, 2): centres [m] of
    observed obstacle cells of side occluder_size [m]. A cell has free-space evidence in a pose
    sample iff some robot's laser has it in its field of view (sampled pose, heading included) and it
    lies before that robot's first occluder on its bearing (occlusion_ranges from the robot's mean
    position: an occluder cell is a disc of its half-diagonal, teammates discs of occ.robot_radius;
    their angular extent is widened by z sigma of the robot's position (teammates: both sigmas),
    z = Phi^-1(seen_probability) (1.28 for 0.9: a shadow edge moves less than the viewpoint does, so
    this bounds the shadow at that quantile); the cell's far corner must be occ.margin nearer than
    the occluder's near side). Occlusion does not depend on the heading, and the position sigma
    (cm) widens the occluders instead of being sampled. Vectorised over samples x cells and over
    occluders; loops over the R robots only. The FOV test runs only on unoccluded cells unless
    want_fov (then the second array is P(in a field of view), else zeros).
    """
    rel_poses = np.asarray(rel_poses, dtype=float).reshape(-1, 3)
    r = rel_poses.shape[0]
    rel_cov = np.asarray(rel_cov, dtype=float).reshape(3 * r, 3 * r)
    poses = sample_poses(rel_poses, rel_cov, samples, rng).astype(np.float32)
    z = NormalDist().inv_cdf(min(max(seen_probability, 0.5), 0.999))
    sigma = z * np.array([np.sqrt(max(np.linalg.eigvalsh(rel_cov[3 * k:3 * k + 2, 3 * k:3 * k + 2]).max(), 0.0))
                          for k in range(r)])
    nb = int(occ.bins)
    c = grid.centres().reshape(-1, 2)
    c32 = c.astype(np.float32)
    half_cell = 0.5 * np.sqrt(2.0) * grid.resolution
    ob = np.asarray(occluders, dtype=float).reshape(-1, 2)
    seen = np.zeros((samples, c.shape[0]), dtype=bool)
    fov = np.zeros((samples, c.shape[0]) if want_fov else (1, c.shape[0]), dtype=bool)
    for k in range(r):  # robots: a handful; samples x cells and occluders are vectorised
        others = [j for j in range(r) if j != k]
        centres = np.concatenate([ob, rel_poses[others, :2]])
        radii = np.concatenate([np.full(len(ob), 0.5 * np.sqrt(2.0) * occluder_size),
                                np.full(len(others), occ.robot_radius)])
        spread = np.concatenate([np.full(len(ob), sigma[k]), sigma[others] + sigma[k]])
        if occ.robot_radius <= 0:
            centres, radii, spread = centres[:len(ob)], radii[:len(ob)], spread[:len(ob)]
        minr = occlusion_ranges(rel_poses[k, :2], centres, radii, nb, occ.gap_bins, spread)
        dxm, dym = c[:, 0] - rel_poses[k, 0], c[:, 1] - rel_poses[k, 1]
        free = np.hypot(dxm, dym) + half_cell < minr[_bin(dxm, dym, nb)] - occ.margin  # (C,)
        x, y, th = poses[:, k, 0:1], poses[:, k, 1:2], poses[:, k, 2:3]
        cols = slice(None) if want_fov else np.flatnonzero(free)  # occluded cells cannot be seen
        cx, cy = c32[cols, 0], c32[cols, 1]
        dx, dy = cx[None, :] - x, cy[None, :] - y
        f = dx * np.cos(th) + dy * np.sin(th)
        rc = np.sqrt(dx * dx + dy * dy)
        inside = np.zeros(rc.shape, dtype=bool)
        for rng_max, half_fov in sensors[k]:
            # |bearing| <= h  <=>  forward component >= cos(h) * range (valid for h in [0, pi]).
            inside |= (rc <= rng_max) & (f >= np.float32(np.cos(half_fov)) * rc)
        if want_fov:
            fov |= inside
            seen |= inside & free[None, :]
        else:
            seen[:, cols] |= inside
    return seen.mean(axis=0).reshape(grid.shape), fov.mean(axis=0).reshape(grid.shape)


def fov_probability(grid: GridSpec, rel_poses: np.ndarray, rel_cov: np.ndarray, samples: int,
                    rng: np.random.Generator, laser_range: float = SICK_RANGE,
                    half_fov: float = SICK_HALF_FOV) -> np.ndarray:
    """Return P(cell in the field of view of at least one robot) (H, W), geometry only (no occlusion).

    rel_poses (R, 3): poses in the leader frame (row 0 the leader, exactly [0, 0, 0]); rel_cov
    (3R, 3R) their joint covariance (leader rows zero); one laser of laser_range [m], half_fov [rad].
    """
    r = np.asarray(rel_poses).reshape(-1, 3).shape[0]
    return visibility_probability(grid, rel_poses, rel_cov, samples, rng, [[(laser_range, half_fov)]] * r,
                                  np.zeros((0, 2)), Occlusion(robot_radius=0.0), want_fov=True)[1]


def obstacle_distance(obstacle: np.ndarray) -> np.ndarray:
    """Return each cell's Euclidean distance (H, W) [cells] to the nearest obstacle cell (inf if there is none).

    One distance transform serves both the footprint (footprint_obstacles) and the clearance cost
    (clearance_cost): the footprint's disc dilation took 0.5 ms of the cycle on its own.
    """
    if not np.any(obstacle):
        return np.full(np.shape(obstacle), np.inf)
    return ndimage.distance_transform_edt(~np.asarray(obstacle, dtype=bool))


def footprint_obstacles(distance_cells: np.ndarray, radius: float, resolution: float) -> np.ndarray:
    """Return the cells (H, W) within the footprint radius [m] of an obstacle cell: inflate(obstacle, radius).

    inflate dilates by disc(r), the offsets with x^2 + y^2 <= r^2, r = ceil(radius / resolution); a
    cell is in it iff its nearest obstacle cell lies within r cells (sqrt of a perfect square is exact).
    """
    r = int(np.ceil(radius / resolution - 1e-9))
    return distance_cells <= max(r, 0) + 1e-9


def clearance_cost(distance_cells: np.ndarray, resolution: float, footprint: float, radius: float,
                   weight: float) -> np.ndarray:
    """Return the cost factor (H, W) >= 1 that keeps paths off obstacles (beyond the paper's eq. 16).

    1 + weight * clip((radius - d) / (radius - footprint), 0, 1), d = distance_cells * resolution the
    distance of a cell from the nearest obstacle cell (obstacle_distance) [m], as a Nav2 inflation
    layer decays. The hard footprint inflation alone gave shortest paths that grazed its edge:
    round a door jamb with a 0.4 m robot disc 0.02 m from the jamb (door_opens: the leader's
    guard and repulsion stopped it in the door), and pure pursuit cuts a corner further still.
    """
    if weight <= 0.0 or radius <= footprint:
        return np.ones(np.shape(distance_cells))
    d = np.asarray(distance_cells) * resolution
    return 1.0 + weight * np.clip((radius - d) / (radius - footprint), 0.0, 1.0)


def teammate_cost(grid: GridSpec, mates_xy: np.ndarray, radius: float, weight: float) -> np.ndarray:
    """Return the cost factor (H, W) >= 1 that keeps the leader's path off its teammates (beyond the paper).

    1 + weight * clip(1 - d / radius, 0, 1), d the distance [m] of a cell centre of grid from the
    nearest teammate centre (m, 2). Soft (never a blocked cell: a follower is an estimate and moves).
    When the leader turns back, its followers stand where it must drive; a path through a follower
    pressed against a wall left neither room to pass: the leader's guard stopped it in front of the
    follower and the follower's guard stopped its give-way into the wall until the time-out (the
    restart mission of tests/test_faults.py, 1 of 8 runs). This term bends the path round them.
    Each teammate's cone is written in its radius' window only (the factor falls with d, so the max
    over teammates is the nearest one's): ~3 000 cells each instead of the grid's 40 000.
    """
    mates_xy = np.asarray(mates_xy, dtype=float).reshape(-1, 2)
    out = np.ones(grid.shape)
    if weight <= 0.0 or radius <= 0.0:
        return out
    res = grid.resolution
    xs, ys = grid.axes()
    for mx, my in mates_xy:
        c0 = max(0, int(np.floor((mx - radius - grid.origin_x) / res)))
        c1 = min(grid.width, int(np.ceil((mx + radius - grid.origin_x) / res)) + 1)
        r0 = max(0, int(np.floor((my - radius - grid.origin_y) / res)))
        r1 = min(grid.height, int(np.ceil((my + radius - grid.origin_y) / res)) + 1)
        if c0 >= c1 or r0 >= r1:
            continue  # the teammate's cone lies outside the grid
        dx = xs[c0:c1] - mx
        dy = ys[r0:r1] - my
        d = np.sqrt(dy[:, None] ** 2 + dx[None, :] ** 2)
        np.maximum(out[r0:r1, c0:c1], 1.0 + weight * np.clip(1.0 - d / radius, 0.0, 1.0), out=out[r0:r1, c0:c1])
    return out


def nearest_distance(points: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """Return the distance (N,) [m] of each point (N, 2) to its nearest centre (m >= 1, 2).

    Vectorised over the points, a loop over the few centres: squared distances and one square root
    (~12x faster than an (N, m) hypot and min, measured when it served the 40 000 cells of the local
    grid; teammate_cost now works in windows, and this serves the waypoints).
    """
    x, y = points[:, 0], points[:, 1]
    d2 = np.full(x.shape, np.inf)
    for cx, cy in np.asarray(centres, dtype=float).reshape(-1, 2):
        np.minimum(d2, (x - cx) ** 2 + (y - cy) ** 2, out=d2)
    return np.sqrt(d2)


def target_index(togo: np.ndarray, tie: float) -> int:
    """Return the index of the target among candidate waypoints (in path order) of cost-to-go togo (inf: unreachable).

    The least cost-to-go (paper Fig. 4), ties within ``tie`` [m] going to the
    furthest waypoint: along a straight stretch every waypoint's local cost
    plus remaining global length is about the same, and the bare argmin then
    picked one just ahead of the leader as often as the far ones (door_opens:
    the target flickered between waypoints 78 and 90 and a path 0.25 m long
    made the leader stop short of the goal).
    """
    togo = np.asarray(togo, dtype=float)
    best = float(np.min(togo))
    return int(np.nonzero(togo <= best + max(tie, 0.0))[0][-1])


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


def blocked_waypoint(cand: np.ndarray, reachable: np.ndarray, free: np.ndarray, next_index: int) -> int:
    """Return the first waypoint where the global path is cut inside the local map, else -1.

    cand (k,): increasing indices of the waypoints inside the local grid; reachable (k,) bool;
    free (k,) bool: the waypoint's cell is not an (inflated) obstacle. The run of waypoints from
    next_index on that stays inside the grid is followed; if a waypoint of it on a free cell is
    unreachable and no later waypoint at all is reachable, the formation cannot follow the global
    path past it (a closed door seen ahead, the free cells behind it cut off: paper Fig. 3f) ->
    dead end as soon as the cells behind the door are in the local grid, not when the leader
    reaches the door. Waypoints on obstacle cells decide nothing (the global path, planned on the
    prior at 0.17 m, may graze a real door jamb: what lies behind decides). A later reachable
    waypoint (a bypassable obstacle, the other leg of a U) is not a dead end.
    """
    if cand.size == 0 or cand[0] != next_index:
        return -1
    run = np.flatnonzero(cand - next_index != np.arange(cand.size))
    run_len = int(run[0]) if run.size else cand.size
    bad = np.flatnonzero(~reachable[:run_len] & free[:run_len])
    if bad.size == 0:
        return -1
    j = int(bad[0])
    return -1 if np.any(reachable[j + 1:]) else int(cand[j])


@dataclass
class LocalResult:
    """Local plan: ok, dead_end, reason, path in map (k, 2) [m], target waypoint, cost [m], maps, timing."""

    ok: bool
    dead_end: bool
    reason: str
    path_map: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # every cell of the path
    target: int = -1
    cost: float = float('inf')
    cost_to_go: float = float('inf')
    risk: np.ndarray | None = None  # planning risk (H, W), leader frame
    seen: np.ndarray | None = None  # P(free-space evidence) (H, W)
    obstacle: np.ndarray | None = None  # footprint-inflated obstacles (H, W)
    grid: GridSpec | None = None
    timing_ms: dict = field(default_factory=dict)
    corners: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))  # path_map rows at turns

    def polyline(self) -> np.ndarray:
        """Return the path as its corner points (k', 2) [m]: the same polyline as path_map, fewer points."""
        return self.path_map[self.corners] if len(self.corners) else self.path_map


class LocalPlanner:
    """Persistent, FOV-gated local risk map and eq. 15-16 planner around the leader."""

    def __init__(self, params: LocalParams | None = None) -> None:
        self.p = params or LocalParams()
        self.rng = np.random.default_rng(self.p.seed)
        self.grid = GridSpec.around(0.0, 0.0, self.p.size, self.p.size, self.p.resolution)
        self._local_xy = self.grid.centres().reshape(-1, 2)
        self._xs, self._ys = self.grid.axes()  # column and row centres [m]
        d = np.hypot(self._local_xy[:, 0], self._local_xy[:, 1]).reshape(self.grid.shape)
        self._own = d <= self.p.footprint_radius  # the leader's footprint in the local grid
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

    def observed_memory(self) -> tuple[np.ndarray, GridSpec] | None:
        """Return the memory cropped to its seen cells (NaN = never seen, map frame) for a replan, and its grid.

        Max-pooled to the prior's resolution as the global planner's merge_observed would pool it
        (same result): the loop's memory at 0.05 m was a RiskMap of up to ~16 MB per replan, and its
        copies in serialisation and in the DDS history grew the node's memory by 13 % in a soak.
        None before the memory exists or while nothing is seen.
        """
        if self.memory is None or self.memory_grid is None:
            return None
        grid = self.memory_grid
        rows, cols = np.nonzero(np.isfinite(self.memory))
        if rows.size == 0:
            return None
        r0, r1, c0, c1 = rows.min(), rows.max() + 1, cols.min(), cols.max() + 1
        sub = GridSpec(grid.origin_x + c0 * grid.resolution, grid.origin_y + r0 * grid.resolution,
                       grid.resolution, int(c1 - c0), int(r1 - r0))
        factor = 1 if self.prior is None else pooling_factor(grid.resolution, self.prior[1].resolution)
        return max_pool(self.memory[r0:r1, c0:c1], sub, factor)

    def _map_xy(self, leader: np.ndarray) -> np.ndarray:
        """Return the local grid's cell centres in the map frame (N, 2) [m]: leader ⊕ cell.

        Separable (a cell's x depends on its column, y on its row): 0.15 ms against 1.3 ms for the
        (N, 2) @ (2, 2) product on the 40 000 cells.
        """
        c, s = np.cos(leader[2]), np.sin(leader[2])
        xs, ys = self._xs, self._ys
        mx = (c * xs)[None, :] - (s * ys)[:, None] + float(leader[0])
        my = (s * xs)[None, :] + (c * ys)[:, None] + float(leader[1])
        return np.stack([mx, my], axis=-1).reshape(-1, 2)

    def _prior_at(self, map_xy: np.ndarray, mr: np.ndarray, mc: np.ndarray, inside: np.ndarray) -> np.ndarray:
        """Return the prior risk (N,) at map points (0 without a prior or outside it).

        The memory is laid on the prior's grid (_ensure_memory): when its cells split the prior's
        evenly, a point's prior cell is its memory cell // the ratio (no second cell_of).
        """
        if self.prior is None:
            return np.zeros(len(map_xy))
        values, pg = self.prior
        k = pg.resolution / self.memory_grid.resolution
        if abs(k - round(k)) < 1e-9 and (pg.origin_x, pg.origin_y) == (self.memory_grid.origin_x,
                                                                        self.memory_grid.origin_y):
            k = int(round(k))
            r, c = mr // k, mc // k
            inside = inside & (r < pg.height) & (c < pg.width)
        else:
            r, c, inside = pg.cell_of(map_xy)
        return np.where(inside, values.reshape(-1).take(np.where(inside, r * pg.width + c, 0)), 0.0)

    def sensors(self, robots: int) -> list[list[tuple[float, float]]]:
        """Return each robot's lasers (range [m], half fov [rad]): SICK on all, the Hokuyo on followers."""
        p = self.p
        follower = [(p.laser_range, p.laser_half_fov)]
        if p.follower_laser_range > 0 and p.follower_laser_half_fov > 0:
            follower.append((p.follower_laser_range, p.follower_laser_half_fov))
        return [[(p.laser_range, p.laser_half_fov)]] + [follower] * (robots - 1)

    def update(self, leader: np.ndarray, features: FeatureSet, rel_poses: np.ndarray,
               rel_cov: np.ndarray) -> LocalResult:
        """Build the local map from fused features, update the memory by visibility, plan (paper eqs. 15-16).

        leader (3,): leader pose in map; features in the leader frame; rel_poses (R, 3) / rel_cov
        (3R, 3R): robots in the leader frame (row 0 the leader). Memory update (README): cells with
        free-space evidence (visible in >= seen_probability of the pose samples) take the observed
        risk, which may clear them; observed obstacle cells (risk > obstacle_risk) raise the memory
        wherever they are; nothing else changes (a wall behind a wall keeps its prior/memory risk).
        """
        t0 = time.perf_counter()
        p, grid = self.p, self.grid
        self._ensure_memory(leader)
        observed = local_risk_map(features, grid, p.samples, self.rng)
        t1 = time.perf_counter()
        f = max(1, int(p.fov_decimation))
        coarse = GridSpec(grid.origin_x, grid.origin_y, grid.resolution * f, -(-grid.width // f), -(-grid.height // f))
        # Occluders: the local grid's cells holding observed feature samples (risk > occlusion_risk).
        rr, cc = np.nonzero(observed.risk > p.occlusion_risk)
        occ = Occlusion(p.bearing_bins, p.gap_bins, p.occlusion_margin, p.robot_radius)
        robots = np.asarray(rel_poses).reshape(-1, 3).shape[0]
        seen_c, _ = visibility_probability(coarse, rel_poses, rel_cov, p.fov_samples, self.rng, self.sensors(robots),
                                           grid.centre_of(rr, cc), occ, grid.resolution, p.seen_probability)
        # The test above uses each coarse cell's far corner, so every fine cell inside it is nearer than
        # the first occluder: nearest upsampling is safe.
        seen = np.repeat(np.repeat(seen_c, f, axis=0), f, axis=1)[:grid.height, :grid.width]
        t2 = time.perf_counter()
        map_xy = self._map_xy(leader)
        mg = self.memory_grid
        mr, mc, inside = mg.cell_of(map_xy)
        # Flat indices and take() rather than boolean-mask gathers: ~10x faster on the 40 000 cells.
        cell = np.where(inside, mr * mg.width + mc, 0)  # flat memory index (0 where outside: masked below)
        flat = self.memory.reshape(-1)  # a view: writes go to the memory
        obs = observed.risk.reshape(-1).astype(np.float32)
        clear = (seen >= p.seen_probability).reshape(-1) & inside
        flat[cell[clear]] = obs[clear]
        hit = (obs > p.obstacle_risk) & inside & ~clear
        flat[cell[hit]] = np.fmax(flat[cell[hit]], obs[hit])
        mem = np.where(inside, flat.take(cell), np.nan)
        fallback = self._prior_at(map_xy, mr, mc, inside)
        known = np.isfinite(mem)
        # Never-seen cells take the prior risk; a mapped wall stays an obstacle until the lasers have
        # free-space evidence through it (an opened door with the corridor's far wall behind it).
        risk = np.where(known, mem, fallback).reshape(grid.shape)
        # Footprint: the same disc dilation as the global planner (inflate(risk) > t == inflate(risk > t)),
        # except inside the leader's own footprint, where only the cells themselves block (it must be
        # able to leave a wall it stands near).
        raw = risk > p.obstacle_risk
        distance = obstacle_distance(raw)
        obstacle = footprint_obstacles(distance, p.footprint_radius, grid.resolution)  # = inflate(raw, ...)
        obstacle[self._own] = raw[self._own]
        cost = cost_field(risk, obstacle)
        keep_off = clearance_cost(distance, grid.resolution, p.footprint_radius, p.clearance_radius,
                                  p.clearance_weight)
        mates = np.asarray(rel_poses, dtype=float).reshape(-1, 3)[1:, :2]  # leader frame, as the grid
        keep_off = keep_off * teammate_cost(grid, mates, p.teammate_radius, p.teammate_weight)
        t3 = time.perf_counter()
        result = self._plan(leader, cost, map_xy, keep_off, mates)
        t4 = time.perf_counter()
        result.risk, result.seen, result.grid, result.obstacle = risk, seen, grid, obstacle
        result.timing_ms = {'local_map': 1e3 * (t1 - t0), 'fov': 1e3 * (t2 - t1), 'gate_cost': 1e3 * (t3 - t2),
                            'plan': 1e3 * (t4 - t3), 'total': 1e3 * (t4 - t0)}
        return result

    def _plan(self, leader: np.ndarray, cost: np.ndarray, map_xy: np.ndarray,
              keep_off: np.ndarray | None = None, mates: np.ndarray | None = None,
              decimation: int | None = None) -> LocalResult:
        """Return the min-cost path to the reachable waypoint of least cost-to-go (paper Fig. 4).

        The target is chosen on the eq. 15-16 cost; the path to it is planned on cost x keep_off
        (clearance_cost, teammate_cost), which keeps it off obstacles without making every door look
        dearer than the waypoint in front of it. A waypoint within teammate_waypoint_radius of a
        teammate (mates (m, 2), leader frame) is no target while another reachable one is: a path to
        it cannot keep off the teammate standing on it. decimation: search_decimation unless given.
        """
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
        f = max(1, int(self.p.search_decimation if decimation is None else decimation))
        search_cost = pool_cost(cost, f) if f > 1 else cost
        search_start = (start[0] // f, start[1] // f)
        dist, pred = total_cost(search_cost, search_start, grid.resolution * f)
        # A waypoint on an obstacle cell is unreachable at full resolution whatever its block's cost.
        reach = np.where(np.isfinite(cost[r, col]), dist[r // f, col // f], np.inf)
        togo = reach + self.remaining[cand]
        ok = np.isfinite(togo)
        if not np.any(ok):
            return LocalResult(False, True, 'dead end: no global waypoint reachable in the local map')
        blocked = blocked_waypoint(cand, ok, np.isfinite(cost[r, col]), self.next_index)
        if blocked >= 0:
            return LocalResult(False, True, f'dead end: the global path is blocked at waypoint {blocked} '
                                            'inside the local map', target=blocked)
        choice = togo
        if mates is not None and len(mates) and self.p.teammate_waypoint_radius > 0.0:
            occupied = nearest_distance(local[inside], mates) < self.p.teammate_waypoint_radius
            if np.any(ok & ~occupied):
                choice = np.where(occupied, np.inf, togo)
        k = target_index(choice, self.p.target_tie)
        g = grid_graph(*grid.shape)
        source, target = int(g.node(*start)), int(g.node(r[k], col[k]))
        kept_off = cost * keep_off if keep_off is not None and np.any(keep_off > 1.0) else None
        if f > 1:
            cells = self._band_path(cost if kept_off is None else kept_off, pred, start, (r[k], col[k]), f)
            if len(cells) == 0:  # the target's block is reachable, the target cell is not: plan exactly
                return self._plan(leader, cost, map_xy, keep_off, mates, decimation=1)
        else:
            if kept_off is not None:
                # Only the path to the target is wanted: the target's cost on the first search's path
                # bounds its optimal cost, so the second search stops there (same path, ~fewer cells).
                bound = path_cost(g.cell(path_from_predecessors(pred, source, target)), kept_off)
                _, pred = total_cost(kept_off, start, grid.resolution, limit=bound * (1.0 + 1e-9) + 1e-9)
            cells = g.cell(path_from_predecessors(pred, source, target))
        path = map_xy.reshape(grid.height, grid.width, 2)[cells[:, 0], cells[:, 1]]
        return LocalResult(True, False, '', path, int(cand[k]), float(reach[k]), float(togo[k]),
                           corners=path_corners(cells))

    def _band_path(self, path_cost_field: np.ndarray, coarse_pred: np.ndarray, start: tuple[int, int],
                   target: tuple[int, int], f: int) -> np.ndarray:
        """Return the full-resolution path cells (k, 2) to target searched in a band around the coarse path.

        The coarse path to the target's block is planned on the pooled path_cost_field (limited at its
        cost along the coarse eq. 15 path, as the full-resolution search is); the cells within
        path_band of it are searched at full resolution. Empty if the band does not connect (a
        passage narrower at full resolution than its blocks).
        """
        res = self.grid.resolution
        pooled = pool_cost(path_cost_field, f)
        gs = grid_graph(*pooled.shape)
        coarse_start = (start[0] // f, start[1] // f)
        s_src, s_dst = int(gs.node(*coarse_start)), int(gs.node(target[0] // f, target[1] // f))
        bound = path_cost(gs.cell(path_from_predecessors(coarse_pred, s_src, s_dst)), pooled)
        _, pred = total_cost(pooled, coarse_start, res * f, limit=bound * (1.0 + 1e-9) + 1e-9)
        coarse = gs.cell(path_from_predecessors(pred, s_src, s_dst))
        band = np.zeros(pooled.shape, dtype=bool)
        band[coarse[:, 0], coarse[:, 1]] = True
        band = inflate(band, self.p.path_band, res * f)
        band = np.repeat(np.repeat(band, f, axis=0), f, axis=1)[:self.grid.height, :self.grid.width]
        # Search only the band's bounding box: the graph and the search are the band's size, not the grid's.
        rows, cols = np.flatnonzero(band.any(axis=1)), np.flatnonzero(band.any(axis=0))
        r0, r1, c0, c1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
        box = np.where(band[r0:r1, c0:c1], path_cost_field[r0:r1, c0:c1], np.inf)
        g = grid_graph(*box.shape)
        source, goal = int(g.node(start[0] - r0, start[1] - c0)), int(g.node(target[0] - r0, target[1] - c0))
        _, pred = total_cost(box, (start[0] - r0, start[1] - c0), res)
        return g.cell(path_from_predecessors(pred, source, goal)) + np.array([r0, c0])
