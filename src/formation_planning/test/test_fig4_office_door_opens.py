"""Paper Fig. 4: the door the followers see opening gives a shortcut to a later global waypoint."""
import numpy as np
import pytest

from formation_planning.core.local_planner import LocalParams
from formation_planning.scenes import fig4_scene


def crosses_door(path):
    return bool(np.any((np.abs(path[:, 1] - 1.5) < 0.1) & (path[:, 0] > 8.0) & (path[:, 0] < 9.4)))


@pytest.mark.parametrize('decimation', [1, 2])  # exact / coarse target search (README)
def test_open_door_seen_by_followers_shortcuts_to_later_waypoint(decimation):
    scene = fig4_scene(door_open=True, params=LocalParams(search_decimation=decimation))
    r, lp = scene.result, scene.planner
    assert r.ok and not r.dead_end
    assert r.target > lp.next_index + 20  # a much later waypoint (>10 m further along the global path)
    assert lp.waypoints[r.target][1] > 1.5  # in the north corridor
    assert crosses_door(r.path_map)
    # Its cost-to-go (eq. 15 local cost + remaining global length) beats the next waypoint's.
    next_togo = lp.remaining[lp.next_index] + np.hypot(*(lp.waypoints[lp.next_index] - scene.leader[:2]))
    assert r.cost_to_go < 0.5 * next_togo


def on_the_south_corridor(lp, target):
    """The target is ahead on the south corridor, before the U-turn (no shortcut through the door)."""
    x, y = lp.waypoints[target]
    return lp.next_index <= target < lp.next_index + 20 and y < 1.0


@pytest.mark.parametrize('decimation', [1, 2])  # exact / coarse target search (README)
def test_closed_door_keeps_the_next_waypoint(decimation):
    scene = fig4_scene(door_open=False, params=LocalParams(search_decimation=decimation))
    r, lp = scene.result, scene.planner
    # Ahead along the corridor: every waypoint there costs about the same (local cost + remaining
    # length), the furthest of those within target_tie is taken (measured: 25, next 17).
    assert r.ok and on_the_south_corridor(lp, r.target)
    assert not crosses_door(r.path_map)


@pytest.mark.parametrize('decimation', [1, 2])  # exact / coarse target search (README)
def test_open_door_without_free_space_evidence_keeps_the_prior_door(decimation):
    # The same open door, but the fused view has nothing behind it (no north-corridor wall): no laser
    # return through the opening, so no free-space evidence: the prior (closed) door stays.
    scene = fig4_scene(door_open=True, far_wall=False, params=LocalParams(search_decimation=decimation))
    r, lp = scene.result, scene.planner
    assert r.ok and on_the_south_corridor(lp, r.target)
    assert not crosses_door(r.path_map)
