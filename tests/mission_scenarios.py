"""The whole mission as real processes: `ros2 launch formation_sim mission.launch.yaml` (paper Figs. 3f, 4).

NOT part of `make test` yet (the file name does not match test_*.py): both scenarios fail today
for reasons outside formation_sim (formation_sim/README.md, "Mission results"): the MD-EKF is
over-confident in the running system, the local planner takes false shortcuts through gaps in its
memory, and followers collide. Run it by hand, ~4 min per test:
    python -m pytest -q tests/mission_scenarios.py
Rename it to tests/test_mission.py once it passes reliably.

Each test runs one scenario with 3 robots over DDS (own process group, fresh ROS_DOMAIN_ID,
killed on teardown) into a temporary results directory and checks its summary.json:
goal reached, zero collisions, MD-EKF not over-confident, the paper's replanning / shortcut
and the route per risk threshold. Wall time per test is bounded by WALL_LIMIT.
"""
from __future__ import annotations

import json
import math
import pathlib

import numpy as np
import pytest

from conftest import ROOT

ROS2 = str(ROOT / 'tooling' / 'bin' / 'ros2')
WALL_LIMIT = 230.0        # [s] the monitor ends the mission after this wall time (then the test fails)
DOOR_NEAR = 1.0           # the leader passes "through the door" when within this of its centre [m]
NEES_FRACTION = 0.9       # steps at or below the one-run 95 % chi-square upper bound (not over-confident)


def run_mission(spawn, tmp_path: pathlib.Path, scenario: str, robots: int = 3) -> dict:
    """Run one scenario to its end through ros2 launch and return its summary.json."""
    results = tmp_path / 'results'
    proc = spawn([ROS2, 'launch', 'formation_sim', 'mission.launch.yaml', f'scenario:={scenario}',
                  f'robots:={robots}', f'results_dir:={results}', f'wall_timeout:={WALL_LIMIT:.1f}',
                  'record:=false', 'figures:=false'], name=f'mission_{scenario}')
    try:
        code = proc.wait(timeout=WALL_LIMIT + 60)
    except Exception:  # noqa: BLE001 - report the log, the fixture kills the group
        raise AssertionError(f'{scenario}: launch did not end\n' + proc.log_path.read_text()[-4000:])
    summary_file = results / scenario / 'summary.json'
    assert summary_file.is_file(), f'{scenario}: no summary (exit {code})\n' + proc.log_path.read_text()[-4000:]
    summary = json.loads(summary_file.read_text())
    # the launcher's exit code follows the monitor's (on_exit: shutdown): 0 only for goal + no collision
    assert (code == 0) == (summary['goal_reached'] and summary['collisions'] == 0), (code, summary)
    return summary


def check_common(summary: dict) -> None:
    """Goal reached, no collision, a consistent estimator."""
    brief = {k: summary[k] for k in ('outcome', 'collisions', 'mission_time_s', 'wall_time_s', 'replans',
                                     'nees_below_upper_fraction', 'position_rmse_m', 'max_waypoint_jump')}
    assert summary['goal_reached'], brief
    assert summary['collisions'] == 0, brief
    assert summary['filter'] == 'md_ekf'
    assert summary['state_samples'] > 100
    assert summary['nees_below_upper_fraction'] >= NEES_FRACTION, brief


def test_door_risky_replans_via_the_corridor(spawn, tmp_path):
    """Fig. 3 c/f: threshold 0.1 plans through the (mapped open) door; it is closed -> replanning."""
    summary = run_mission(spawn, tmp_path, 'door_risky')
    check_common(summary)
    assert summary['risk_threshold'] == pytest.approx(0.1)
    assert summary['replans'] >= 1                        # the dead end at the closed door
    assert summary['global_plans'] >= 2
    # replanned near the door (23.3..24.7, -14), not somewhere on the way
    assert any(math.hypot(x - 24.0, y + 14.0) < 6.0 for x, y in summary['replan_points']), summary['replan_points']
    # the robots never got through the closed door: the leader reached the goal by the corridor,
    # which is ~62 m long, so its whole path is far longer than the 42 m door route
    assert summary['path_length_m'] > 62.0


def test_door_opens_takes_a_later_waypoint_through_the_door(spawn, tmp_path):
    """Fig. 4: the door opens behind the leader; the local planner jumps to a later waypoint through it."""
    summary = run_mission(spawn, tmp_path, 'door_opens')
    check_common(summary)
    assert summary['replans'] == 0                        # a local decision, no global replanning
    assert summary['max_waypoint_jump'] >= 20             # a later waypoint of the U-shaped global path
    assert summary['door_distance_m']['door'] < DOOR_NEAR  # the leader went through the door
    assert summary['path_length_m'] < 30.0                # the U is ~45 m; the shortcut ~10 m + ~10 m
