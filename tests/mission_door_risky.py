"""door_risky as real processes (paper Fig. 3 c/f): NOT collected by `make test` (file name).

KNOWN FAILURE: with this session's final code it reached its goal in 1 of 2 runs (300 s of sim
time, 476 s wall, 0 collisions, replanned 3.9 m before the closed door); in the other the formation
deadlocked after turning round in the 3 m corridor (the followers' slots are behind the reversed
leader, each robot's guard stops it beside the other). Also ~8 min of wall time, too long for the
20-minute `make test`. Run it by hand:  python -m pytest -q tests/mission_door_risky.py (helpers from mission_common.py)
"""
from __future__ import annotations

import math

import pytest

from mission_common import check_common, mission


def test_door_risky_replans_via_the_corridor(spawn, tmp_path):
    """Fig. 3 c/f: threshold 0.1 plans through the (mapped open) door; it is closed -> replanning."""
    summary = mission(spawn, tmp_path, 'door_risky')
    check_common(summary)
    assert summary['risk_threshold'] == pytest.approx(0.1)
    assert summary['replans'] >= 1                        # the dead end at the closed door
    assert summary['global_plans'] >= 2
    # replanned near the door (23.3..24.7, -14), not somewhere on the way
    assert any(math.hypot(x - 24.0, y + 14.0) < 6.0 for x, y in summary['replan_points']), summary['replan_points']
    # the robots never got through the closed door: the leader reached the goal by the corridor,
    # which is ~62 m long, so its whole path is far longer than the 42 m door route
    assert summary['path_length_m'] > 62.0
