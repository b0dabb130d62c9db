"""Occlusion-aware memory update and footprint inflation: the false shortcuts of the live mission.

Each scene reproduces one way the FOV model without occlusion cleared walls (README "Local path"):
with it, every assertion marked (*) fails (the cell lies in a laser's field of view, so the old
model overwrote it with the fused view's risk, 0 where the fused view has no feature).
"""
import numpy as np

from formation_localization.core.features import LINE, FeatureSet
from formation_planning.core.global_planner import inflate
from formation_planning.core.grid import GridSpec
from formation_planning.core.local_planner import LocalParams, LocalPlanner, occlusion_ranges

WALL_COV = np.diag([1e-6, 1e-8])  # nearly certain walls [m^2, rad^2]
FACING_NORTH = np.array([0.0, 0.0, np.pi / 2])


def walls(segments):
    """Return LINE features for segments [(x0, y0, x1, y1)]."""
    params = []
    for x0, y0, x1, y1 in segments:
        alpha = np.arctan2(x1 - x0, -(y1 - y0))
        rho = x0 * np.cos(alpha) + y0 * np.sin(alpha)
        if rho < 0:
            rho, alpha = -rho, alpha + np.pi
        params.append([rho, np.arctan2(np.sin(alpha), np.cos(alpha))])
    n = len(segments)
    return FeatureSet(np.full(n, LINE), np.array(params), np.tile(WALL_COV, (n, 1, 1)), np.array(segments, float))


def seen_from(segments, leader=FACING_NORTH):
    """Return LINE features of map-frame segments expressed in the leader frame."""
    c, s = np.cos(leader[2]), np.sin(leader[2])

    def f(x, y):
        dx, dy = x - leader[0], y - leader[1]
        return c * dx + s * dy, -s * dx + c * dy

    return walls([(*f(x0, y0), *f(x1, y1)) for x0, y0, x1, y1 in segments])


def prior_with(rows):
    """Return (risk, grid): a 14 m prior map at 0.1 m with certain walls [(y, xmin, xmax)]."""
    grid = GridSpec.around(0.0, 0.0, 14.0, 14.0, 0.1)
    xy = grid.centres()
    risk = np.zeros(grid.shape)
    for y, x0, x1 in rows:
        risk[(np.abs(xy[..., 1] - y) < 0.1) & (xy[..., 0] >= x0) & (xy[..., 0] <= x1)] = 1.0
    return risk, grid


def planner(prior, path=((0.0, 0.0), (0.5, 0.0), (1.0, 0.0))):
    lp = LocalPlanner(LocalParams(samples=16))
    lp.set_prior(*prior)
    lp.set_global_path(np.array(path, float))
    return lp


def risk_at(out, xy, leader=FACING_NORTH):
    """Return the planning risk at map point xy (leader frame = map rotated by the leader heading)."""
    c, s = np.cos(leader[2]), np.sin(leader[2])
    d = np.asarray(xy, float) - leader[:2]
    r, col, _ = out.grid.cell_of(np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]]))
    return float(out.risk[r, col]), float(out.seen[r, col]), bool(out.obstacle[r, col])


def test_prior_wall_behind_a_seen_wall_stays_blocked():
    # Prior: a near wall (y = 1.5, also in the fused view) and a far wall (y = 2.5) behind it; the
    # fused view also holds a wall at y = 4 (some robot saw it), so the bins have returns.
    lp = planner(prior_with([(1.5, -6, 6), (2.5, -6, 6)]))
    out = lp.update(FACING_NORTH, seen_from([(-6, 1.5, 6, 1.5), (-6, 4.0, 6, 4.0)]), np.zeros((1, 3)), np.zeros((3, 3)))
    risk, seen, _ = risk_at(out, (0.0, 2.5))
    assert seen == 0.0 and risk == 1.0  # (*) hidden by the near wall: the prior wall is kept
    risk, seen, _ = risk_at(out, (0.0, 2.0))
    assert seen == 0.0 and np.isnan(lp.memory[lp.memory_grid.cell_of(np.array([0.0, 2.0]))[:2]])
    risk, seen, _ = risk_at(out, (0.0, 1.0))
    assert seen == 1.0 and risk == 0.0  # before the first return: free-space evidence


def test_prior_wall_behind_a_teammate_stays_blocked():
    # A follower 1.2 m ahead of the leader (facing back, so its own lasers do not see the wall):
    # the part of the prior wall y = 2.5 in its shadow keeps its risk, the rest is seen through.
    lp = planner(prior_with([(2.5, -3, 3)]))
    rel = np.array([[0.0, 0.0, 0.0], [1.2, 0.0, np.pi]])  # leader frame: the follower is 1.2 m ahead
    out = lp.update(FACING_NORTH, seen_from([(-6, 4.0, 6, 4.0)]), rel, np.zeros((6, 6)))
    for x in (-0.3, 0.0, 0.3):
        risk, seen, _ = risk_at(out, (x, 2.5))
        assert seen == 0.0 and risk == 1.0, x  # (*)
    risk, seen, _ = risk_at(out, (2.0, 2.5))
    assert seen == 1.0 and risk == 0.0  # not in the shadow: the prior wall is seen not to be there


def test_oblique_gap_between_wall_pieces_does_not_open_the_wall():
    # The wall y = 1.5 extracted as two pieces with a 0.3 m gap at x 2.0..2.3, seen at ~35 deg from
    # the leader (3.8 deg wide); behind it the fused view has the next corridor's wall (y = 4).
    # Global path: a U round the wall's east end (x = 3.8) into the corridor y = 3.
    prior = prior_with([(1.5, -6, 3.8)])
    path = [(0, 0), (4.6, 0), (4.6, 3.0), (0, 3.0), (0, 4.0)]
    pts = np.concatenate([np.linspace(a, b, 40, endpoint=False) for a, b in zip(path[:-1], path[1:])] + [[path[-1]]])
    lp = planner(prior, pts)
    leader = np.zeros(3)
    feats = walls([(-6, 1.5, 2.0, 1.5), (2.3, 1.5, 3.8, 1.5), (-6, 4.0, 6, 4.0)])
    out = lp.update(leader, feats, np.zeros((1, 3)), np.zeros((3, 3)))
    risk, seen, obstacle = risk_at(out, (2.15, 1.5), leader)
    assert seen == 0.0 and risk == 1.0 and obstacle  # (*) the bearing gap is closed: prior wall kept
    assert out.ok
    p = out.path_map
    assert not np.any((np.abs(p[:, 1] - 1.5) < 0.3) & (p[:, 0] < 3.8))  # round the end, with clearance
    # Without a prior wall the footprint inflation (0.35 m) still closes a 0.3 m gap.
    lp2 = planner((np.zeros_like(prior[0]), prior[1]), pts)
    out2 = lp2.update(leader, feats, np.zeros((1, 3)), np.zeros((3, 3)))
    assert risk_at(out2, (2.15, 1.5), leader)[2]
    assert not np.any((np.abs(out2.path_map[:, 1] - 1.5) < 0.1) & (out2.path_map[:, 0] < 3.8))


def test_occlusion_ranges_polar_binning():
    # One disc of radius 0.5 at 2 m east: the bins within asin(0.25) = 14.5 deg of east hold 1.5 m,
    # bins without any return hold 0 (no evidence); a second, farther disc is hidden where they overlap.
    minr = occlusion_ranges(np.zeros(2), np.array([[2.0, 0.0], [4.0, 0.0]]), np.array([0.5, 0.5]), 360, 0)
    ang = np.array([0.0, np.radians(13.0), np.radians(-13.0)])
    bins = np.clip(((np.sin(ang) / (np.abs(np.cos(ang)) + np.abs(np.sin(ang))) + 1) * 90).astype(int), 0, 359)
    assert np.allclose(minr[bins], 1.5)
    assert minr[180] == 0.0  # north: nothing there
    filled = np.flatnonzero(minr > 0)
    assert 30 < filled.size < 50  # +-14.5 deg at 0.64 deg per bin near east


def test_footprint_inflation_is_the_global_planners():
    # The local obstacle mask equals the global planner's inflate() of the raw obstacles (bool fast path
    # == grey dilation of the risk, thresholded), except inside the leader's own footprint.
    lp = planner(prior_with([(0.8, -6, 6)]))
    out = lp.update(FACING_NORTH, FeatureSet.empty(), np.zeros((1, 3)), np.zeros((3, 3)))
    raw = out.risk > lp.p.obstacle_risk
    grey = inflate(out.risk, lp.p.footprint_radius, lp.p.resolution) > lp.p.obstacle_risk
    own = lp._own
    assert np.array_equal(out.obstacle[~own], grey[~own])
    assert np.array_equal(grey, inflate(raw, lp.p.footprint_radius, lp.p.resolution))
    assert risk_at(out, (0.0, 0.5))[2] and not risk_at(out, (0.0, 0.3))[2]  # 0.35 m: wall cells from 0.7 m
