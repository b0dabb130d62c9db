"""Paper Fig. 3f (scenario door_risky): the closed door seen ahead is a dead end -> replan via the corridor."""
import numpy as np
import pytest

from formation_planning.core.global_planner import merge_observed, plan_on_map
from formation_planning.core.local_planner import LocalParams
from formation_planning.scenes import FIG3_FOOTPRINT, fig3f_scene

DOOR = np.array([24.0, -14.0])


def door_distance(path):
    return float(np.min(np.hypot(path[:, 0] - DOOR[0], path[:, 1] - DOOR[1])))


@pytest.mark.parametrize('decimation', [1, 2])  # exact / coarse target search (README)
def test_closed_door_seen_4_m_ahead_is_a_dead_end_and_the_replan_takes_the_corridor(decimation):
    scene = fig3f_scene(leader_y=-10.0, door_closed=True, params=LocalParams(search_decimation=decimation))
    r, lp = scene.result, scene.planner
    assert door_distance(scene.global_plan.xy) < 1.0  # Fig. 3c: the global path goes through the door
    # The corridor waypoints before the door are still reachable: only the blocked-path rule sees it.
    assert r.dead_end and not r.ok and 'blocked' in r.reason
    assert lp.waypoints[r.target][1] < -14.0  # the first cut-off waypoint lies behind the door
    # The global planner merges the observed memory (NaN = unseen) and replans from the leader at 0.1.
    rm = scene.risk_map
    merged = merge_observed(rm.risk, rm.grid, lp.memory, lp.memory_grid)
    replanned = plan_on_map(merged, rm.grid, tuple(scene.leader[:2]), tuple(scene.world['goal']),
                            FIG3_FOOTPRINT, 'fixed', 0.1)
    assert replanned.ok and door_distance(replanned.xy) > 3.0  # Fig. 3f: the long corridor


@pytest.mark.parametrize('decimation', [1, 2])  # exact / coarse target search (README)
def test_open_door_seen_ahead_is_not_a_dead_end(decimation):
    scene = fig3f_scene(leader_y=-10.0, door_closed=False, params=LocalParams(search_decimation=decimation))
    r, lp = scene.result, scene.planner
    assert r.ok and not r.dead_end
    assert r.target > lp.next_index + 5  # towards the door, ~4 m ahead


@pytest.mark.parametrize('decimation', [1, 2])  # exact / coarse target search (README)
def test_closed_door_far_ahead_is_not_yet_judged(decimation):
    # 8 m before the door the cells behind it are outside the local grid: no dead end yet.
    scene = fig3f_scene(leader_y=-6.0, door_closed=True, params=LocalParams(search_decimation=decimation))
    assert scene.result.ok and not scene.result.dead_end
