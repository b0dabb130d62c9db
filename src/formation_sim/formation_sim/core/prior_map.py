"""A-priori feature-based stochastic map of a world, as a previous EKF-SLAM mapping run would make it.

Model (documented, linear-Gaussian):

1. A virtual mapping robot starts at ``base_frame`` with zero error and drives each leg of
   the world's ``mapping_route`` (every leg starts again at the base frame: the mapper is
   re-localised there, so legs are independent). Its pose is sampled every ``step`` [m].
2. Its pose error is a random walk in the travelled distance s: each step of length ds
   adds, in the robot frame, independent noise N(0, sigma_xy^2 ds) forward and lateral and
   N(0, sigma_theta^2 ds) in heading, propagated to the map frame with the SE(2) compound
   Jacobians: dx_k = J1 dx_{k-1} + J2 du_k. Heading errors grow a lever arm, so position
   uncertainty grows like s^(3/2) far from the base.
3. Each feature is mapped from the first pose (smallest s over all legs) that sees it
   (within ``sense_range`` [m], line of sight through mapped walls) and inherits that
   pose's error through the feature-transformation Jacobian (``feature_pose_jacobian``),
   plus a small independent measurement noise (sigma_point, sigma_rho, sigma_alpha).
4. Every pose error is a linear function of the stacked step noises w, so the map error is
   e = L w + v and the joint covariance is P = L L^T + R (exactly symmetric positive
   definite). Features mapped from nearby poses share most of w: strong positive
   cross-correlations, which is what makes the map noise time-correlated for a filter.
5. The map's estimate is true + one draw of e (seeded, deterministic).

Features: every wall segment (and closed-in-map door, in-map box edge) is a LINE; wall
corners (incident segments at more than ``corner_angle_deg``) and free wall ends (door
jambs) are POINTs. Walls longer than ``max_line_length`` are mapped as collinear pieces.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from formation_control.core.se2 import compose, jacobians_compose, relative, wrap_angle
from formation_localization.core.features import LINE, POINT, FeatureSet, StochasticMap, normalize_line

from formation_sim.core.raycast import segments_block
from formation_sim.core.world import World

DEFAULTS: dict[str, float] = {
    'sigma_xy': 0.02,         # mapper translation random walk [m / sqrt(m)]
    'sigma_theta': 0.0025,    # mapper heading random walk [rad / sqrt(m)]
    'step': 0.5,              # mapper pose sampling step along the route [m]
    'sense_range': 6.0,       # range within which the mapper maps a feature [m]
    'sigma_point': 0.01,      # independent measurement noise of a corner point [m]
    'sigma_rho': 0.01,        # independent measurement noise of a line's rho [m]
    'sigma_alpha': 0.005,     # independent measurement noise of a line's alpha [rad]
    'corner_angle_deg': 30.0,  # minimum angle between incident walls for a corner point [deg]
    'max_line_length': 8.0,   # longer walls are mapped as collinear pieces, each from its own pose [m]
}


@dataclass
class MapGeometry:
    """True features of a world: line segments (L, 4) and corner points (P, 2) [m]."""

    segments: np.ndarray
    points: np.ndarray


@dataclass
class MappingRun:
    """Poses (K, 3) of the virtual mapper, their leg, distance s (K,) [m] and error map A (K, 3, W)."""

    poses: np.ndarray
    leg: np.ndarray
    distance: np.ndarray
    error_map: np.ndarray
    noise_std: np.ndarray  # (W,) standard deviation of each stacked step noise


def mapped_segments(world: World) -> np.ndarray:
    """Return the (S, 4) segments the mapping run saw: walls, doors closed in the map, in-map boxes."""
    parts = [world.walls]
    parts += [d.segment[None, :] for d in world.doors if not d.mapped_open]
    parts += [b.segments() for b in world.boxes if b.in_map]
    return np.vstack(parts)


def corner_points(segments: np.ndarray, min_angle_deg: float, tol: float = 1e-6) -> np.ndarray:
    """Return (P, 2) corner points: segment ends where walls meet at > min_angle, and free ends.

    A vertex's incident directions come from segments ending there and (for T-junctions)
    segments passing through it. Nearly collinear joints (polyline arcs) are not corners.
    """
    ends = segments.reshape(-1, 2)
    verts: list[np.ndarray] = []
    for p in ends:
        if not any(np.hypot(*(p - v)) < tol for v in verts):
            verts.append(p)
    a, b = segments[:, :2], segments[:, 2:]
    e = b - a
    length = np.hypot(e[:, 0], e[:, 1])
    u_dir = e / length[:, None]
    corners = []
    min_sin = math.sin(math.radians(min_angle_deg))
    for v in verts:
        at_a = np.hypot(*(a - v).T) < tol
        at_b = np.hypot(*(b - v).T) < tol
        dirs = [u_dir[i] for i in np.flatnonzero(at_a)] + [-u_dir[i] for i in np.flatnonzero(at_b)]
        # T-junction: v inside another segment
        rel = v - a
        s = np.einsum('ij,ij->i', rel, u_dir)
        perp = np.abs(rel[:, 0] * u_dir[:, 1] - rel[:, 1] * u_dir[:, 0])
        inside = (perp < tol) & (s > tol) & (s < length - tol)
        for i in np.flatnonzero(inside):
            dirs += [u_dir[i], -u_dir[i]]
        if len(dirs) == 1:
            corners.append(v)
            continue
        dirs_arr = np.array(dirs)
        cross = np.abs(dirs_arr[:, None, 0] * dirs_arr[None, :, 1] - dirs_arr[:, None, 1] * dirs_arr[None, :, 0])
        if cross.max() > min_sin:
            corners.append(v)
    return np.array(corners).reshape(-1, 2)


def split_segments(segments: np.ndarray, max_length: float) -> np.ndarray:
    """Return (S', 4) segments with every segment longer than max_length [m] cut into equal pieces."""
    out = []
    for seg in segments:
        n = max(1, int(math.ceil(np.hypot(*(seg[2:] - seg[:2])) / max_length - 1e-9)))
        k = np.arange(n + 1)[:, None] / n
        pts = seg[:2] + k * (seg[2:] - seg[:2])
        out.append(np.hstack([pts[:-1], pts[1:]]))
    return np.vstack(out)


def map_geometry(world: World, params: dict[str, float]) -> MapGeometry:
    """Return the true features (lines and corner points) of ``world`` as the mapper saw it.

    Corners come from the unsplit walls; long walls are then split into pieces, because a
    mapping run observes a long wall piecewise, each piece from poses with their own error.
    """
    segs = mapped_segments(world)
    corners = corner_points(segs, params['corner_angle_deg'])
    return MapGeometry(split_segments(segs, params['max_line_length']), corners)


def mapping_run(world: World, params: dict[str, float]) -> MappingRun:
    """Sample the mapper's poses along every leg and the linear map from step noise to pose error."""
    step = params['step']
    poses, legs, dist, steps = [], [], [], []
    for li, leg in enumerate(world.mapping_route):
        pts = leg if np.hypot(*(leg[0] - world.base_frame[:2])) < 1e-9 else np.vstack([world.base_frame[:2], leg])
        seg_pts = [pts[0]]
        for p, q in zip(pts[:-1], pts[1:]):
            n = max(1, int(math.ceil(np.hypot(*(q - p)) / step)))
            seg_pts += [p + (q - p) * k / n for k in range(1, n + 1)]
        xy = np.array(seg_pts)
        d = np.diff(xy, axis=0)
        heading = np.arctan2(d[:, 1], d[:, 0])
        heading = np.concatenate([[heading[0] if len(heading) else world.base_frame[2]], heading])
        s = np.concatenate([[0.0], np.cumsum(np.hypot(d[:, 0], d[:, 1]))])
        leg_poses = np.column_stack([xy, heading])
        leg_poses[0] = world.base_frame if len(leg_poses) == 1 else [xy[0, 0], xy[0, 1], heading[0]]
        poses.append(leg_poses)
        legs.append(np.full(len(xy), li))
        dist.append(s)
        steps.append(len(xy) - 1)
    if not poses:
        raise ValueError(f'world {world.name}: mapping_route is empty')
    n_noise = 3 * sum(steps)
    a_maps = []
    std = np.zeros(n_noise)
    col = 0
    for leg_poses, s in zip(poses, dist):
        a = np.zeros((3, n_noise))
        out = [a.copy()]
        for k in range(1, len(leg_poses)):
            u = relative(leg_poses[k - 1], leg_poses[k])
            j1, j2 = jacobians_compose(leg_poses[k - 1], u)
            ds = s[k] - s[k - 1]
            a = j1 @ a
            a[:, col:col + 3] += j2
            std[col:col + 3] = [params['sigma_xy'] * math.sqrt(ds), params['sigma_xy'] * math.sqrt(ds),
                                params['sigma_theta'] * math.sqrt(ds)]
            col += 3
            out.append(a.copy())
        a_maps.append(np.array(out))
    return MappingRun(np.vstack(poses), np.concatenate(legs), np.concatenate(dist),
                      np.vstack(a_maps), std)


def _closest_points(segments: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Return (K, S, 2) closest points on each of the (S, 4) segments to each of the (K, 2) points."""
    a, e = segments[:, :2], segments[:, 2:] - segments[:, :2]
    rel = p[:, None, :] - a[None]
    t = np.clip(np.einsum('ksi,si->ks', rel, e) / np.einsum('si,si->s', e, e), 0.02, 0.98)
    return a[None] + t[..., None] * e[None]


def assign_features(run: MappingRun, geometry: MapGeometry, params: dict[str, float]) -> np.ndarray:
    """Return, per feature (lines then points), the index of the mapper pose it was mapped from."""
    pos = run.poses[:, :2]
    targets = [_closest_points(geometry.segments, pos)[:, i] for i in range(len(geometry.segments))]
    targets += [np.broadcast_to(pt, pos.shape) for pt in geometry.points]
    order = np.argsort(run.distance, kind='stable')
    out = np.empty(len(targets), dtype=int)
    for f, tgt in enumerate(targets):
        rng = np.hypot(*(tgt - pos).T)
        near = rng <= params['sense_range']
        seen = near.copy()
        idx = np.flatnonzero(near)
        if len(idx):
            seen[idx] = ~segments_block(pos[idx], tgt[idx], geometry.segments, shrink=0.05)
        if seen.any():
            cand = order[seen[order]]
            out[f] = cand[0]
        else:  # never in sight (a route gap): the nearest pose maps it
            out[f] = int(np.argmin(rng))
    return out


def feature_pose_jacobian(ftype: int, feature: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Return d(feature in map)/d(mapper pose error) (2, 3) for a feature seen from ``pose``.

    POINT [x, y]: [[1, 0, -(y - py)], [0, 1, x - px]].
    LINE [rho, alpha] (rho = rho_r + px cos(alpha) + py sin(alpha), alpha = alpha_r + theta):
    [[cos a, sin a, -px sin a + py cos a], [0, 0, 1]].
    """
    px, py = pose[0], pose[1]
    if ftype == POINT:
        return np.array([[1.0, 0.0, -(feature[1] - py)], [0.0, 1.0, feature[0] - px]])
    c, s = math.cos(feature[1]), math.sin(feature[1])
    return np.array([[c, s, -px * s + py * c], [0.0, 0.0, 1.0]])


def segment_line_params(segments: np.ndarray) -> np.ndarray:
    """Return (S, 2) [rho, alpha] of the infinite lines through (S, 4) segments (rho >= 0)."""
    e = segments[:, 2:] - segments[:, :2]
    alpha = np.arctan2(e[:, 0], -e[:, 1])  # normal = direction rotated by -90 deg
    rho = segments[:, 0] * np.cos(alpha) + segments[:, 1] * np.sin(alpha)
    rho, alpha = normalize_line(rho, alpha)
    return np.column_stack([rho, alpha])


@dataclass
class PriorMapResult:
    """The map, the true feature parameters and provenance useful for tests and plots."""

    stochastic_map: StochasticMap
    true_params: np.ndarray       # (n, 2)
    mapped_from: np.ndarray       # (n,) pose index
    mapped_distance: np.ndarray   # (n,) mapper distance travelled from the base [m]
    run: MappingRun


def build_prior_map(world: World, seed: int, overrides: dict[str, float] | None = None) -> PriorMapResult:
    """Return the a-priori stochastic map of ``world`` drawn with ``seed`` (see module docstring)."""
    params = dict(DEFAULTS)
    params.update(world.prior_map)
    params.update(overrides or {})
    geometry = map_geometry(world, params)
    run = mapping_run(world, params)
    lines = segment_line_params(geometry.segments)
    n_l, n_p = len(lines), len(geometry.points)
    n = n_l + n_p
    types = np.concatenate([np.full(n_l, LINE), np.full(n_p, POINT)]).astype(np.int8)
    true = np.vstack([lines, geometry.points]) if n_p else lines
    src = assign_features(run, geometry, params)
    L = np.zeros((2 * n, run.error_map.shape[2]))
    for f in range(n):
        jac = feature_pose_jacobian(int(types[f]), true[f], run.poses[src[f]])
        L[2 * f:2 * f + 2] = jac @ run.error_map[src[f]]
    L *= run.noise_std[None, :]
    meas = np.where(np.repeat(types == LINE, 2),
                    np.tile([params['sigma_rho'], params['sigma_alpha']], n),
                    params['sigma_point']) ** 2
    joint = L @ L.T + np.diag(meas)
    joint = 0.5 * (joint + joint.T)
    rng = np.random.default_rng(seed)
    w = rng.standard_normal(L.shape[1])
    v = np.sqrt(meas) * rng.standard_normal(2 * n)
    err = (L @ w + v).reshape(n, 2)
    est = true + err
    est[:n_l, 0], est[:n_l, 1] = normalize_line(est[:n_l, 0], est[:n_l, 1])
    # Endpoints: move the true ends with the rigid pose error of the mapping pose, then
    # project onto the estimated line (they carry extent only, not part of the estimate).
    endpoints = np.zeros((n, 4))
    for f in range(n_l):
        k = src[f]
        dpose = run.error_map[k] @ (run.noise_std * w)
        pose = run.poses[k]
        moved = compose(compose(pose, dpose), relative(pose, np.array([[*geometry.segments[f, :2], 0.0],
                                                                       [*geometry.segments[f, 2:], 0.0]])))
        rho, alpha = est[f]
        nrm = np.array([math.cos(alpha), math.sin(alpha)])
        ends = moved[:, :2] - ((moved[:, :2] @ nrm) - rho)[:, None] * nrm
        endpoints[f] = ends.reshape(4)
    cov_blocks = np.array([joint[2 * f:2 * f + 2, 2 * f:2 * f + 2] for f in range(n)])
    features = FeatureSet(types, est, cov_blocks, endpoints, np.arange(n, dtype=np.int32))
    return PriorMapResult(StochasticMap(features, joint), true, src, run.distance[src], run)


def wrap_line_error(est: np.ndarray, true: np.ndarray, types: np.ndarray) -> np.ndarray:
    """Return est - true (n, 2) with line angle differences wrapped (for consistency checks)."""
    d = est - true
    lines = types == LINE
    d[lines, 1] = wrap_angle(d[lines, 1])
    return d
