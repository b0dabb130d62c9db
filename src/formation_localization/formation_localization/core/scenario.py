"""Synthetic scenes for the consistency benchmark and the tests (no simulator, no DDS).

The a-priori map is built like a map from a drifting mapping run: every
feature's error is the mapping robot's drift pose d(s) at the feature's
station s along the corridor applied to the feature, plus a small independent
part. d(s) is a random walk in s, so neighbouring features have almost the
same error: the strongly time-correlated map noise of Lázaro & Castellanos
(2010). One Monte Carlo run draws the true features from the map's joint
Gaussian around the map estimate, then observes them.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from formation_control.core import formation_model as fm
from formation_control.core import se2
from formation_localization.core.features import LINE, POINT, FeatureSet, StochasticMap, normalize_line
from formation_localization.core.measurement import features_in_robot_frame

ANCHOR_SIGMA = (0.05, 0.05, 0.004)  # drift at the map origin [m, m, rad]
DRIFT_SIGMA = (0.03, 0.03, 0.0015)  # drift random-walk step per metre of corridor [m, m, rad] / sqrt(m)
INDEPENDENT_SIGMA = (0.004, 0.0015)  # per-feature independent error [m or m, m or rad]
POINT_SIGMA = 0.02  # observed point noise [m]
LINE_SIGMA = (0.01, 0.004)  # observed line noise [m, rad]
ODOM_SIGMA = (0.01, 0.006, 0.004)  # odometry increment noise per step [m, m, rad]
SENSOR_RANGE = 6.0  # [m]
SENSOR_FOV = np.pi  # [rad], centred on the heading


def synthetic_corridor_map(length: float = 70.0, width: float = 4.0, spacing: float = 2.0,
                           seed: int = 0) -> StochasticMap:
    """Return a corridor map: wall segments (lines) and jamb corners (points), random-walk correlated."""
    rng = np.random.default_rng(seed)
    types, params, endpoints = [], [], []
    x = 0.0
    while x + spacing <= length:
        for side in (1.0, -1.0):
            seg = spacing * rng.uniform(0.55, 0.8)
            y = side * width / 2
            rho, alpha = normalize_line(np.array(abs(y)), np.array(np.pi / 2 * side))
            types.append(LINE)
            params.append([float(rho), float(alpha)])
            endpoints.append([x, y, x + seg, y])
            types.append(POINT)
            params.append([x + seg, y])
            endpoints.append([0.0, 0.0, 0.0, 0.0])
        x += spacing
    types = np.array(types, dtype=np.int8)
    params = np.array(params)
    endpoints = np.array(endpoints)
    station = np.where(types == LINE, 0.5 * (endpoints[:, 0] + endpoints[:, 2]), params[:, 0])
    cov = drift_map_covariance(types, params, station)
    n = types.size
    blocks = cov.reshape(n, 2, n, 2)[np.arange(n), :, np.arange(n), :]
    fs = FeatureSet(types, params, blocks, endpoints, np.arange(n))
    return StochasticMap(fs, cov)


def drift_map_covariance(types: np.ndarray, params: np.ndarray, station: np.ndarray) -> np.ndarray:
    """Return P_M (2n, 2n) of features displaced by a random-walk drift pose d(station)."""
    n = types.size
    jac = np.zeros((n, 2, 3))
    pt = types == POINT
    jac[pt, 0, 0], jac[pt, 1, 1] = 1.0, 1.0
    jac[pt, 0, 2], jac[pt, 1, 2] = -params[pt, 1], params[pt, 0]
    ln = types == LINE
    jac[ln, 0, 0], jac[ln, 0, 1] = np.cos(params[ln, 1]), np.sin(params[ln, 1])
    jac[ln, 1, 2] = 1.0
    s0 = np.diag(np.square(ANCHOR_SIGMA))
    ds = np.diag(np.square(DRIFT_SIGMA))
    smin = np.minimum(station[:, None], station[None, :])
    k = s0[None, None] + smin[..., None, None] * ds[None, None]
    cov = np.einsum('aij,abjk,blk->aibl', jac, k, jac).reshape(2 * n, 2 * n)
    indep = np.zeros((n, 2))
    indep[pt] = INDEPENDENT_SIGMA[0]
    indep[ln] = INDEPENDENT_SIGMA
    cov += np.diag(np.square(indep).reshape(-1))
    return 0.5 * (cov + cov.T)


def sample_true_map(stochastic_map: StochasticMap, rng: np.random.Generator) -> FeatureSet:
    """Return true features: one draw from the map's joint Gaussian around its estimate."""
    fs = stochastic_map.features
    cov = stochastic_map.joint_covariance
    w, v = np.linalg.eigh(cov)
    draw = v @ (np.sqrt(np.clip(w, 0.0, None)) * rng.standard_normal(w.size))
    params = fs.params + draw.reshape(-1, 2)
    ln = fs.types == LINE
    params[ln, 0], params[ln, 1] = normalize_line(params[ln, 0], params[ln, 1])
    # Move the segment end points with the drawn line/point so extents stay sensible.
    return FeatureSet(fs.types, params, fs.covariances, fs.endpoints, fs.ids)


def formation_offsets(robots: int) -> np.ndarray:
    """Return follower poses relative to the leader (robots-1, 3): a wedge behind the leader."""
    out = []
    for j in range(1, robots):
        row = (j + 1) // 2
        side = 1.0 if j % 2 else -1.0
        out.append([-1.0 * row, side * 0.9 * row, 0.0])
    return np.array(out).reshape(-1, 3)


def leader_trajectory(steps: int, start_x: float = 3.0, step_length: float = 0.2) -> np.ndarray:
    """Return the leader's true poses (steps+1, 3): weaving along the corridor axis."""
    xs = start_x + step_length * np.arange(steps + 1)
    ys = 0.35 * np.sin(2 * np.pi * xs / 12.0)
    dy = 0.35 * 2 * np.pi / 12.0 * np.cos(2 * np.pi * xs / 12.0)
    return np.stack([xs, ys, np.arctan2(dy, 1.0)], axis=1)


@dataclass
class Trajectory:
    """True formation states (T+1, 3m) and per-step true increments (T, m, 3)."""

    states: np.ndarray
    increments: np.ndarray


def route_trajectory(route: np.ndarray, steps: int, step_length: float = 0.2, smooth: int = 7) -> np.ndarray:
    """Return leader poses (steps+1, 3) along a polyline route (k, 2), corners smoothed; stops at the end."""
    route = np.asarray(route, dtype=float).reshape(-1, 2)
    seg = np.diff(route, axis=0)
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))])
    s = np.minimum(step_length * np.arange(steps + 1 + 2 * smooth) - smooth * step_length, cum[-1])
    s = np.maximum(s, 0.0)
    xy = np.column_stack([np.interp(s, cum, route[:, 0]), np.interp(s, cum, route[:, 1])])
    kernel = np.ones(2 * smooth + 1) / (2 * smooth + 1)
    pad = np.pad(xy, ((smooth, smooth), (0, 0)), mode='edge')
    xy = np.column_stack([np.convolve(pad[:, 0], kernel, 'valid'), np.convolve(pad[:, 1], kernel, 'valid')])
    xy = xy[smooth:smooth + steps + 1]
    d = np.gradient(xy, axis=0)
    heading = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    still = np.hypot(d[:, 0], d[:, 1]) < 1e-9
    if np.any(still):  # keep the last heading once the route has ended
        idx = np.maximum.accumulate(np.where(~still, np.arange(still.size), 0))
        heading = heading[idx]
    return np.column_stack([xy, heading])


def formation_trajectory(robots: int, steps: int, route: np.ndarray | None = None) -> Trajectory:
    """Return the fixed formation trajectory used by every Monte Carlo run (corridor weave or a route)."""
    lead = leader_trajectory(steps) if route is None else route_trajectory(route, steps)
    rel = formation_offsets(robots)
    absolute = np.concatenate([lead[:, None, :], se2.compose(lead[:, None, :], rel[None])], axis=1)
    incr = se2.relative(absolute[:-1], absolute[1:])
    states = np.stack([fm.leader_centric_from_absolute(a)[0] for a in absolute])
    return Trajectory(states, incr)


def odometry_covariances(robots: int) -> np.ndarray:
    """Return the per-robot increment covariance (m, 3, 3)."""
    return np.broadcast_to(np.diag(np.square(ODOM_SIGMA)), (robots, 3, 3)).copy()


def observe(true_state: np.ndarray, true_features: FeatureSet, rng: np.random.Generator,
            sensor_range: float = SENSOR_RANGE, fov: float = SENSOR_FOV) -> list[FeatureSet]:
    """Return each robot's noisy observations (in its frame) of the true features within range and FOV."""
    poses, _ = fm.absolute_poses(true_state)
    out = []
    n = len(true_features)
    for pose in poses:
        pp = np.broadcast_to(pose, (n, 3))
        h, _, _ = features_in_robot_frame(pp, true_features.types, true_features.params)
        ep = true_features.endpoints
        mid = np.where((true_features.types == LINE)[:, None], 0.5 * (ep[:, :2] + ep[:, 2:]),
                       true_features.params)
        local = se2.relative(pose, np.column_stack([mid, np.zeros(n)]))[:, :2]
        dist = np.hypot(local[:, 0], local[:, 1])
        bearing = np.arctan2(local[:, 1], local[:, 0])
        vis = (dist < sensor_range) & (np.abs(bearing) < fov / 2)
        idx = np.nonzero(vis)[0]
        types = true_features.types[idx]
        cov = np.zeros((idx.size, 2, 2))
        cov[types == POINT] = np.eye(2) * POINT_SIGMA ** 2
        cov[types == LINE] = np.diag(np.square(LINE_SIGMA))
        noise = np.einsum('kij,kj->ki', np.linalg.cholesky(cov), rng.standard_normal((idx.size, 2)))
        params = h[idx] + noise
        lp = types == LINE
        params[lp, 0], params[lp, 1] = normalize_line(params[lp, 0], params[lp, 1])
        e0 = se2.relative(pose, np.column_stack([ep[idx, :2], np.zeros(idx.size)]))[:, :2]
        e1 = se2.relative(pose, np.column_stack([ep[idx, 2:], np.zeros(idx.size)]))[:, :2]
        endpoints = np.where(lp[:, None], np.hstack([e0, e1]), 0.0)
        out.append(FeatureSet(types, params, cov, endpoints, true_features.ids[idx]))
    return out


def clutter(rng: np.random.Generator, count: int, sensor_range: float = SENSOR_RANGE) -> FeatureSet:
    """Return spurious observations in a robot frame: people/box corners (points) and box faces (lines)."""
    types = rng.integers(0, 2, count).astype(np.int8)
    r = rng.uniform(0.5, sensor_range, count)
    b = rng.uniform(-np.pi / 2, np.pi / 2, count)
    params = np.column_stack([r * np.cos(b), r * np.sin(b)])
    ln = types == LINE
    params[ln, 0] = r[ln]
    params[ln, 1] = b[ln]
    cov = np.zeros((count, 2, 2))
    cov[~ln] = np.eye(2) * POINT_SIGMA ** 2
    cov[ln] = np.diag(np.square(LINE_SIGMA))
    c, s = np.cos(b), np.sin(b)
    foot = np.column_stack([r * c, r * s])
    half = rng.uniform(0.2, 0.5, count)[:, None]
    d = np.column_stack([-s, c])
    endpoints = np.where(ln[:, None], np.hstack([foot - half * d, foot + half * d]), 0.0)
    return FeatureSet(types, params, cov, endpoints, np.full(count, -1))
