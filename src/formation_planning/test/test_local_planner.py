"""Local planner: eq. 16 cost, eq. 15 waypoint choice (paper Fig. 4), dead end, probabilistic FOV."""
import numpy as np
import pytest

from formation_localization.core.features import LINE, FeatureSet
from formation_planning.core.grid import GridSpec
from formation_planning.core.local_planner import LocalParams, LocalPlanner, cost_field, fov_probability

WALL_COV = np.diag([1e-6, 1e-8])  # nearly certain walls [m^2, rad^2]


def walls(segments):
    """Return LINE features for segments [(x0, y0, x1, y1)]."""
    params = []
    for x0, y0, x1, y1 in segments:
        alpha = np.arctan2(x1 - x0, -(y1 - y0))  # normal of the segment
        rho = x0 * np.cos(alpha) + y0 * np.sin(alpha)
        if rho < 0:
            rho, alpha = -rho, alpha + np.pi
        params.append([rho, np.arctan2(np.sin(alpha), np.cos(alpha))])
    n = len(segments)
    return FeatureSet(np.full(n, LINE), np.array(params), np.tile(WALL_COV, (n, 1, 1)), np.array(segments, float))


def u_path():
    """Global path (0,0)->(3,0)->(3,3)->(0,3)->(0,4.5) at 5 cm steps."""
    pts = [(0, 0), (3, 0), (3, 3), (0, 3), (0, 4.5)]
    out = []
    for a, b in zip(pts[:-1], pts[1:]):
        n = int(round(np.hypot(b[0] - a[0], b[1] - a[1]) / 0.05))
        out.append(np.linspace(a, b, n, endpoint=False))
    out.append([pts[-1]])
    return np.concatenate(out)


LEADER_ONLY = (np.zeros((1, 3)), np.zeros((3, 3)))


def planner():
    lp = LocalPlanner(LocalParams(samples=16, seen_probability=0.9))
    lp.set_global_path(u_path())
    return lp


def test_cost_field_eq16():
    risk = np.array([[0.0, 0.5, 0.9, 1.0]])
    obstacle = np.array([[False, False, True, False]])
    assert cost_field(risk, obstacle).tolist() == [[1.0, 2.0, np.inf, np.inf]]


def test_later_waypoint_chosen_when_cheaper():
    # Open space: the goal arm of the U is closer through free space than following the path.
    lp = planner()
    out = lp.update(np.array([0.0, 0.0, np.pi / 2]), FeatureSet.empty(), *LEADER_ONLY)
    assert out.ok and not out.dead_end
    target = lp.waypoints[out.target]
    assert target[0] < 0.1 and target[1] >= 3.0  # on the goal arm, not the next waypoint (0.5, 0)
    # Following the U would cost 10.5 m; straight across costs 4.5 m (+ cell quantisation).
    assert out.cost_to_go == pytest.approx(4.5, abs=0.1)


def test_seen_wall_forces_detour_fig4():
    # A wall across the shortcut, seen whole (a follower looks backwards): the path goes round its end.
    lp = planner()
    feats = walls([(-5.0, 1.525, 2.6, 1.525)])  # leader frame = map frame (leader at origin, theta 0)
    out = lp.update(np.zeros(3), feats, np.array([[0.0, 0.0, 0.0], [0.0, 0.0, np.pi]]), np.zeros((6, 6)))
    assert out.ok
    assert out.target > 1  # still a later waypoint: cheaper than following the U (10.5 m)
    assert 4.5 + 0.5 < out.cost_to_go < 10.5
    p = out.path_map
    on_seen_wall = (p[:, 0] > -5.0) & (p[:, 0] < 2.6) & (np.abs(p[:, 1] - 1.525) < 0.025)
    assert not np.any(on_seen_wall)


def test_published_polyline_is_the_path_with_its_straight_runs_merged():
    lp = planner()
    feats = walls([(-5.0, 1.525, 2.6, 1.525)])
    out = lp.update(np.zeros(3), feats, np.array([[0.0, 0.0, 0.0], [0.0, 0.0, np.pi]]), np.zeros((6, 6)))
    poly, dense = out.polyline(), out.path_map
    assert out.ok and 2 <= len(poly) < len(dense) / 3  # a detour round the wall's end: a few corners
    assert np.array_equal(poly[0], dense[0]) and np.array_equal(poly[-1], dense[-1])
    # Every path cell lies on the polyline (distance to its nearest segment ~ 0).
    a, b = poly[:-1], poly[1:]
    ab = b - a
    t = np.clip(np.einsum('pkj,kj->pk', dense[:, None, :] - a[None], ab) / np.einsum('kj,kj->k', ab, ab), 0, 1)
    gap = np.min(np.hypot(*(a[None] + t[..., None] * ab[None] - dense[:, None, :]).transpose(2, 0, 1)), axis=1)
    assert gap.max() < 1e-9


def test_enclosed_leader_is_dead_end():
    lp = planner()
    e = 0.225  # box around the leader; the next waypoint (0.5, 0) is outside
    box = walls([(-e, -e, e, -e), (e, -e, e, e), (e, e, -e, e), (-e, e, -e, -e)])
    # A follower looking backwards so the whole box is seen.
    rel = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, np.pi]])
    out = lp.update(np.zeros(3), box, rel, np.zeros((6, 6)))
    assert out.dead_end and not out.ok and 'dead end' in out.reason


def test_observed_obstacle_raises_memory_but_only_seen_cells_clear():
    lp = planner()
    behind = walls([(-1.025, -3.0, -1.025, 3.0)])  # behind the leader (facing +x), leader-only FOV
    out = lp.update(np.zeros(3), behind, *LEADER_ONLY)
    r, c, _ = out.grid.cell_of(np.array([-1.025, 0.0]))
    assert out.seen[r, c] == 0.0
    assert out.risk[r, c] == 1.0  # a fused-view obstacle is written wherever it is
    r2, c2, _ = out.grid.cell_of(np.array([-2.0, 0.0]))
    assert np.isnan(lp.memory[lp.memory_grid.cell_of(np.array([-2.0, 0.0]))[:2]])  # behind it: never cleared
    assert out.seen[r2, c2] == 0.0
    # The leader turns round: the wall is the first return, the cells before it are seen free.
    out = lp.update(np.array([0.0, 0.0, np.pi]), walls([(1.025, 3.0, 1.025, -3.0)]), *LEADER_ONLY)
    r3, c3, _ = out.grid.cell_of(np.array([0.5, 0.0]))  # map (-0.5, 0) in the leader frame facing -x
    assert out.seen[r3, c3] == 1.0 and out.risk[r3, c3] == 0.0
    r4, c4, _ = out.grid.cell_of(np.array([1.025, 0.0]))  # the wall, now ahead
    assert out.risk[r4, c4] == 1.0  # the wall itself stays


def test_fov_probability_geometry_and_uncertainty():
    grid = GridSpec.around(0, 0, 20, 20, 0.25)
    rng = np.random.default_rng(0)
    p = fov_probability(grid, np.zeros((1, 3)), np.zeros((3, 3)), 8, rng)
    xy = grid.centres()
    d = np.hypot(xy[..., 0], xy[..., 1])
    assert np.all(p[(xy[..., 0] > 0) & (d < 7.9)] == 1.0)
    assert np.all(p[(xy[..., 0] < 0) | (d > 8.1)] == 0.0)
    # An uncertain follower 2 m left, facing +y: cells near its range edge are seen with 0 < p < 1.
    rel = np.array([[0.0, 0.0, 0.0], [0.0, 2.0, np.pi / 2]])
    cov = np.zeros((6, 6))
    cov[3:, 3:] = np.diag([0.2 ** 2, 0.2 ** 2, 0.05 ** 2])
    p2 = fov_probability(grid, rel, cov, 400, rng)
    r, c, _ = grid.cell_of(np.array([-0.125, 9.875]))  # 7.9 m ahead of the follower, behind the leader
    assert 0.1 < p2[r, c] < 0.9
    assert np.all(p2 >= p - 1e-12)  # a second robot only adds coverage


def test_stationary_leader_keeps_its_target():
    lp = planner()
    feats = walls([(-5.0, 1.525, 2.6, 1.525)])
    rel = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, np.pi]])
    first = lp.update(np.zeros(3), feats, rel, np.zeros((6, 6)))
    for _ in range(5):
        again = lp.update(np.zeros(3), feats, rel, np.zeros((6, 6)))
    assert again.ok and again.target == first.target
    assert lp.next_index == 1


def test_target_ties_go_to_the_furthest_waypoint():
    from formation_planning.core.local_planner import target_index
    togo = np.array([10.0, 9.9, 9.95, 10.1, np.inf, 12.0])
    assert target_index(togo, 0.0) == 1        # the bare least cost-to-go
    assert target_index(togo, 0.3) == 3        # 10.1 <= 9.9 + 0.3: the furthest tie
    assert target_index(togo, 5.0) == 5        # inf never qualifies


def test_clearance_cost_decays_from_the_footprint_edge():
    from formation_planning.core.local_planner import clearance_cost, obstacle_distance
    wall = np.zeros((21, 41), dtype=bool)
    wall[:, 0] = True                          # a wall along the first column, 0.05 m cells
    k = clearance_cost(obstacle_distance(wall), 0.05, 0.35, 0.9, 2.0)
    assert k[10, 0] == pytest.approx(3.0)      # at (inside) the footprint: 1 + weight
    assert k[10, 7] == pytest.approx(3.0)      # 0.35 m: the footprint edge
    assert k[10, 12] == pytest.approx(1.0 + 2.0 * (0.9 - 0.6) / 0.55)
    assert np.all(k[:, 18:] == 1.0)            # >= 0.9 m: unchanged
    assert np.all(clearance_cost(obstacle_distance(wall), 0.05, 0.35, 0.9, 0.0) == 1.0)  # off
    assert np.all(clearance_cost(obstacle_distance(wall & False), 0.05, 0.35, 0.9, 2.0) == 1.0)  # no obstacle


@pytest.mark.parametrize('radius', [0.0, 0.05, 0.35, 0.5, 0.73])
def test_footprint_obstacles_from_the_distance_transform_equal_the_disc_dilation(radius):
    """The cells within the footprint of an obstacle, read off one distance transform, are inflate's."""
    from formation_planning.core.global_planner import inflate
    from formation_planning.core.local_planner import footprint_obstacles, obstacle_distance
    rng = np.random.default_rng(int(radius * 100))
    for density in (0.001, 0.01, 0.1):
        raw = rng.uniform(size=(90, 130)) < density
        raw[40, 10:120] = True                                       # and a wall
        np.testing.assert_array_equal(footprint_obstacles(obstacle_distance(raw), radius, 0.05),
                                      inflate(raw, radius, 0.05))
    assert not footprint_obstacles(obstacle_distance(np.zeros((5, 5), bool)), radius, 0.05).any()


def test_total_cost_limit_keeps_the_costs_within_it_and_expands_nothing_beyond():
    """The bounded search (the path search to one target) agrees with the full one up to its limit."""
    from formation_planning.core.local_planner import total_cost
    rng = np.random.default_rng(5)
    cost = 1.0 / (1.0 - rng.uniform(0.0, 0.6, (40, 50)))
    cost[rng.uniform(size=cost.shape) < 0.1] = np.inf
    start = (20, 25)
    cost[start] = 1.0
    full, _ = total_cost(cost, start, 0.1)
    limit = float(np.nanmedian(full[np.isfinite(full)])) / 0.1       # [cells x cost]: about half the cells
    bounded, _ = total_cost(cost, start, 0.1, limit=limit)
    within = full <= limit * 0.1
    assert 0.3 < within.mean() < 0.7
    np.testing.assert_allclose(bounded[within], full[within])
    assert np.all(np.isinf(bounded[~within]))


def test_teammate_cost_is_a_cone_around_each_teammate():
    from formation_planning.core.local_planner import teammate_cost
    grid = GridSpec(-2.0, -2.0, 0.05, 160, 100)                           # x in [-2, 6), y in [-2, 3)
    xy = grid.centres()
    mates = np.array([[0.025, 0.025], [3.025, 0.025], [6.5, 0.0]])        # on cell centres; the third outside
    cost = teammate_cost(grid, mates, 1.4, 2.0)
    at = {p: cost[grid.cell_of(np.array(p))[0], grid.cell_of(np.array(p))[1]]
          for p in [(0.025, 0.025), (0.725, 0.025), (1.425, 0.025), (5.0, 2.5), (3.025, 0.375)]}
    np.testing.assert_allclose(list(at.values()), [3.0, 2.0, 1.0, 1.0, 2.5])
    d = np.min([np.hypot(xy[..., 0] - mx, xy[..., 1] - my) for mx, my in mates], axis=0)
    np.testing.assert_allclose(cost, 1.0 + 2.0 * np.clip(1.0 - d / 1.4, 0.0, 1.0))  # the dense formula
    np.testing.assert_allclose(teammate_cost(grid, mates, 1.4, 0.0), 1.0)
    np.testing.assert_allclose(teammate_cost(grid, np.zeros((0, 2)), 1.4, 2.0), 1.0)


def test_the_path_keeps_off_a_teammate_and_no_target_is_next_to_one():
    """A follower 0.2 m off the global path ahead of the leader (the leader turned back): the path
    passes it > 1 m off instead of 0.23 m; a follower on the last waypoints: the target is short of it."""
    from formation_planning.core.local_planner import teammate_cost
    distances = {}
    for weight in (0.0, 2.0):
        lp = LocalPlanner(LocalParams(teammate_weight=weight))
        lp.set_global_path(np.c_[np.linspace(0.0, 4.5, 50), np.zeros(50)])  # leader at the map origin
        mate = np.array([[1.5, -0.2]])
        keep_off = teammate_cost(lp.grid, mate, 1.4, weight)
        result = lp._plan(np.zeros(3), np.ones(lp.grid.shape), lp._local_xy, keep_off, mate)
        assert result.ok and result.target == len(lp.waypoints) - 1
        distances[weight] = np.min(np.hypot(*(result.path_map - mate[0]).T))
    assert distances[0.0] < 0.3 and distances[2.0] > 1.0, distances
    on_end = np.array([[4.4, 0.1]])
    lp.passed = 0
    result = lp._plan(np.zeros(3), np.ones(lp.grid.shape), lp._local_xy, None, on_end)
    assert result.ok and np.min(np.hypot(*(lp.waypoints[result.target] - on_end[0]))) >= 0.9
    result = lp._plan(np.zeros(3), np.ones(lp.grid.shape), lp._local_xy, None, None)
    assert result.target == len(lp.waypoints) - 1   # no teammate: the furthest waypoint


def test_the_observed_memory_is_sent_pooled_and_merges_as_the_full_one():
    """A replan's observed memory, pooled to the prior's 0.17 m (x3 of 0.05 m), gives the global planner
    the same merged map as the full 0.05 m crop, at a ninth of the cells."""
    from formation_planning.core.global_planner import merge_observed
    rng = np.random.default_rng(11)
    lp = LocalPlanner(LocalParams())
    prior_grid = GridSpec(-3.0, -2.0, 0.17, 80, 50)
    prior = rng.uniform(0.0, 0.3, prior_grid.shape)
    lp.set_prior(prior, prior_grid)
    assert lp.observed_memory() is None                                    # no memory yet
    lp._ensure_memory(np.zeros(3))
    assert lp.observed_memory() is None                                    # nothing seen yet
    seen = np.zeros(lp.memory.shape, dtype=bool)
    seen[37:301, 55:412] = True
    seen[rng.uniform(size=seen.shape) < 0.3] = False                       # holes: never-seen cells inside
    lp.memory[seen] = rng.uniform(0.0, 1.0, int(seen.sum())).astype(np.float32)
    pooled, pooled_grid = lp.observed_memory()
    rows, cols = np.nonzero(seen)
    g = lp.memory_grid
    crop = lp.memory[rows.min():rows.max() + 1, cols.min():cols.max() + 1]
    crop_grid = GridSpec(g.origin_x + cols.min() * g.resolution, g.origin_y + rows.min() * g.resolution,
                         g.resolution, crop.shape[1], crop.shape[0])
    assert pooled_grid.resolution == pytest.approx(0.15) and pooled.size * 8 < crop.size
    assert (pooled_grid.origin_x, pooled_grid.origin_y) == (crop_grid.origin_x, crop_grid.origin_y)
    merged_full = merge_observed(prior, prior_grid, crop, crop_grid)
    merged_pooled = merge_observed(prior, prior_grid, pooled.astype(np.float32), pooled_grid)
    assert np.array_equal(merged_full, merged_pooled)
    assert not np.array_equal(merged_full, prior)                          # the observed cells did change it


def test_pool_cost_takes_each_blocks_least_cost_and_pads_with_blocked_cells():
    from formation_planning.core.local_planner import pool_cost
    inf = np.inf
    cost = np.array([[1.0, 2.0, inf, inf, 5.0],
                     [3.0, 4.0, inf, inf, 6.0],
                     [inf, 7.0, 1.5, 9.0, inf]])
    np.testing.assert_array_equal(pool_cost(cost, 2), [[1.0, inf, 5.0], [7.0, 1.5, inf]])
    np.testing.assert_array_equal(pool_cost(cost, 1), cost)


@pytest.mark.parametrize('seed', range(8))
def test_coarse_target_search_finds_the_exact_plan_on_cluttered_ground(seed):
    """search_decimation 2 against 1 on random clutter (discs of obstacle, clearance cost): the same dead-end
    verdict, the target at most one waypoint apart (0.5 m: the coarse eq. 15 costs can reorder a tie within
    target_tie), and for the same target a path at most 1 % dearer on the path cost field (the exact one is
    optimal)."""
    from formation_planning.core.global_planner import inflate
    from formation_planning.core.grid import path_cost
    from formation_planning.core.local_planner import clearance_cost, obstacle_distance
    rng = np.random.default_rng(seed)
    planners = {dec: LocalPlanner(LocalParams(search_decimation=dec)) for dec in (1, 2)}
    grid, xy = planners[1].grid, planners[1]._local_xy
    raw = np.zeros(len(xy), dtype=bool)
    for cx, cy, radius in zip(*rng.uniform(-4.5, 4.5, size=(2, 25)), rng.uniform(0.1, 0.5, 25)):
        if np.hypot(cx, cy) > 1.0:  # the leader's own cell stays free
            raw |= np.hypot(xy[:, 0] - cx, xy[:, 1] - cy) < radius
    raw = raw.reshape(grid.shape)
    cost = cost_field(np.where(raw, 1.0, 0.1), inflate(raw, 0.35, grid.resolution))
    keep_off = clearance_cost(obstacle_distance(raw), grid.resolution, 0.35, 1.5, 2.0)
    if seed >= 4:  # a wall across the way ahead, the path behind it cut off: a dead end for both
        cut = (np.abs(xy[:, 0] - 2.0) < 0.1).reshape(grid.shape)
        raw |= cut
        cost = cost_field(np.where(raw, 1.0, 0.1), inflate(raw, 0.35, grid.resolution))
    corners = np.array([[-4.0, 0.0], [0.0, 0.0], [3.0, 2.0], [4.8, 4.8]])
    dense = np.concatenate([np.linspace(a, b, 40, endpoint=False) for a, b in zip(corners[:-1], corners[1:])])
    plans = {}
    for dec, lp in planners.items():
        lp.set_global_path(np.vstack([dense, corners[-1:]]))
        plans[dec] = lp._plan(np.zeros(3), cost, xy, keep_off)
    exact, coarse = plans[1], plans[2]
    assert exact.dead_end == (seed >= 4)
    assert exact.dead_end == coarse.dead_end and exact.ok == coarse.ok
    assert abs(coarse.target - exact.target) <= 1
    if exact.ok and coarse.target == exact.target:
        c_exact, c_coarse = (path_cost(np.stack(grid.cell_of(p.path_map)[:2], axis=1), cost * keep_off)
                             for p in (exact, coarse))
        assert c_exact <= c_coarse * (1 + 1e-9) and c_coarse <= 1.01 * c_exact, (c_exact, c_coarse)
