"""The whole mission as real processes: `ros2 launch formation_sim mission.launch.yaml` (paper Figs. 3f, 4).

door_opens and door_risky_short run once each (mission_common: 3 robots, lockstep incl. the
controllers' control barrier) and the tests check their summary.json: goal reached, zero
collisions; door_opens: the later waypoint through the door (Fig. 4); door_risky_short (Fig. 3 c/f
on a smaller floor, office_door_closed_short: the full door_risky takes ~7 min of wall time): the
threshold-0.1 plan through the mapped-open door, the replan in front of the closed door, the goal by
the side corridor; the MD-EKF not over-confident: nees_below_upper_fraction (steps at or below the
one-run 95 % chi-square upper bound) >= NEES_GOAL, issue 7's 0.9, for both (door_opens since session
16, when md_ekf's odometry noise and its differencing within robots were fixed; before, it missed the
goal in about one run in eight to fourteen and was held to NEES_FLOOR only). The full door_risky is
in tests/mission_door_risky.py, not collected (~7 min wall).
"""
from __future__ import annotations

import math
import re

import pytest

from conftest import stop_process_group, wait_for
from mission_common import ROS2, check_common, mission

DOOR_NEAR = 1.0           # the leader passes "through the door" when within this of its centre [m]
SHORT_DOOR = (14.0, 0.0)  # office_door_closed_short: the closed door's centre [m]
SHORT_DOOR_ROUTE = 15.5   # its global plan through the door, start to goal [m]
REPLAN_NEAR = 6.0         # "in front of the door": the dead end is seen 4 m before it (Fig. 3f) [m]
# Steps at or below the one-run 95 % chi-square upper bound, per run. Issue 7's goal is NEES_GOAL.
# Session 8 measured 12 of 12 runs >= 0.9, but its CI run gave 0.844 and session 9's runs of the same
# code 0.918, 0.925, 0.802. Session 9's md_ekf (map and previous-noise cross-covariances), live
# door_opens: 0.985, 0.934, 0.885, 0.990, 0.973, 0.977, 0.783, 0.955, 0.672 (the last three in
# `make test` runs): 6 of 9 >= 0.9; door_risky_short 0.995, 0.992, 0.993 (README "The whole
# mission"). The fraction is chaotic in its inputs (a recording that misses the first scan replays
# at 95.0 % where its run had 88.6 %; schmidt, the consider filter, gives 78 % on one recording).
# NEES_FLOOR only guards against the gross over-confidence of the paper's update (0.18 in session 2,
# 0.40-0.60 in session 7); it is below every run of the shipped filter so far (min 0.672).
# door_opens in sessions 13-14: 0.942, 0.721, 0.956, 0.917, 0.972, 0.975, then 0.969, 0.926, 0.947,
# 0.966, 0.950, 0.994, 0.969, 0.961 (13 of 14 >= 0.9); door_risky_short 0.962-0.996 in every run.
# Session 15 (previous_noise): door_opens 0.963, 0.964, 0.976 on a quiet machine; next to a 5-robot soak (load
# average ~12; lockstep: the load changes the trajectory) 0.968, 0.697 (with 3 dead-end replans),
# 0.978, 0.949, 0.989, 0.629, 0.486 (below this floor), 0.967; a recorded one, 0.554, replays to the
# same md_ekf failure while schmidt passes (formation_localization README, "Session 15").
# Session 16 (odometry noise variance-linear in the path, md_ekf differencing within robots;
# formation_localization README): door_opens seed 0 (the test's) 1.000, 0.998, 0.996; over sim seeds
# 0-12, one recorded run each: 1.000, 0.997, 0.914, 0.8995, 1.000 (x 6), 0.991, 0.997, 0.991 (12 of
# 13 >= 0.9), where session 15's code gave 0.989, 0.809, 0.935, 0.978, 0.997, 0.925, 0.860, 0.954,
# 0.967 on seeds 1-9 (7 of 9); door_risky_short 1.000. door_opens is now held to NEES_GOAL too.
NEES_GOAL = 0.9
NEES_FLOOR = 0.5


def check_nees(summary: dict, floor: float = NEES_FLOOR) -> None:
    fraction = summary['nees_below_upper_fraction']
    batches = summary.get('md_ekf_batches') or {}
    print(f"{summary['scenario']}: NEES <= upper on {fraction:.3f} of the steps (issue 7's goal {NEES_GOAL}: "
          f"{'met' if fraction >= NEES_GOAL else 'NOT met'}; asserted >= {floor}); md_ekf cycles on complete "
          f"batches {batches.get('complete')}, at the gather deadline {batches.get('incomplete')}")
    assert fraction >= floor, fraction


def test_door_opens_takes_a_later_waypoint_through_the_door(spawn, tmp_path):
    """Fig. 4: the door opens behind the leader; the local planner jumps to a later waypoint through it."""
    summary = mission(spawn, tmp_path, 'door_opens')
    check_common(summary)
    assert summary['replans'] == 0                        # a local decision, no global replanning
    assert summary['max_waypoint_jump'] >= 20             # a later waypoint of the U-shaped global path
    assert summary['door_distance_m']['door'] < DOOR_NEAR  # the leader went through the door
    assert summary['path_length_m'] < 30.0                # the U is ~45 m; the shortcut ~10 m + ~10 m


def test_door_opens_reports_timing_and_consistency(spawn, tmp_path):
    """The summary carries the leader's cycle statistics; the MD-EKF is not over-confident (issue 7)."""
    summary = mission(spawn, tmp_path, 'door_opens')
    check_common(summary)
    cycle = summary['leader_cycle_ms']
    assert cycle['samples'] > 100 and 0.0 < cycle['median'] <= cycle['p99']
    assert all(math.isfinite(summary[k]) for k in ('anees', 'nees_below_upper_fraction', 'position_rmse_m',
                                                   'heading_rmse_rad'))
    check_nees(summary, NEES_GOAL)
    assert summary['position_rmse_m'] < 0.5               # localized, not lost (measured 0.07-0.15 m)
    assert summary['messages_dropped'] == 0
    assert summary['md_ekf_batches']['complete'] > 100    # md_ekf's batch counts reach the summary


def test_door_risky_short_replans_in_front_of_the_closed_door(spawn, tmp_path):
    """Fig. 3 c/f: threshold 0.1 plans through the mapped-open door; it is closed -> replan -> side corridor."""
    summary = mission(spawn, tmp_path, 'door_risky_short')
    check_common(summary)
    assert summary['risk_threshold'] == pytest.approx(0.1)
    assert summary['replans'] >= 1 and summary['global_plans'] >= 2
    # every replan happened in front of the door, on the corridor side (x < 14), not on the way
    for x, y in summary['replan_points']:
        assert x < SHORT_DOOR[0] and math.hypot(x - SHORT_DOOR[0], y - SHORT_DOOR[1]) < REPLAN_NEAR, \
            summary['replan_points']
    assert summary['door_distance_m']['door'] > 0.5            # the leader never reached the closed door's plane
    assert summary['path_length_m'] > SHORT_DOOR_ROUTE + 4.0    # the goal by the longer side corridor
    check_nees(summary, NEES_GOAL)


GLOBAL_PATH = re.compile(r'global path: \d+ points, ([0-9.]+) m, threshold ([0-9.]+)')


def first_global_plan(spawn, tmp_path, scenario: str) -> tuple[float, float]:
    """Launch the scenario, return (length [m], threshold) of the global planner's first plan, stop it."""
    proc = spawn([ROS2, 'launch', 'formation_sim', 'mission.launch.yaml', f'scenario:={scenario}', 'robots:=3',
                  f'results_dir:={tmp_path / "results"}', 'lockstep:=true', 'record:=false', 'figures:=false'],
                 name=f'plan_{scenario}')
    try:
        found = wait_for(lambda: GLOBAL_PATH.search(proc.log_path.read_text()) is not None, 90.0)
        assert found, f'{scenario}: no global plan\n' + proc.log_path.read_text()[-3000:]
        length, threshold = GLOBAL_PATH.search(proc.log_path.read_text()).groups()
        return float(length), float(threshold)
    finally:
        stop_process_group(proc)


def test_the_risk_threshold_chooses_the_door_or_the_corridor(spawn, tmp_path):
    """Fig. 3 c/d on office_door_closed: 0.1 admits the poorly mapped door (~41 m), 0.05 the corridor (~61 m)."""
    risky = first_global_plan(spawn, tmp_path, 'door_risky')
    safe = first_global_plan(spawn, tmp_path, 'door_safe')
    assert risky[1] == pytest.approx(0.1) and safe[1] == pytest.approx(0.05)
    assert risky[0] < 48.0 < 55.0 < safe[0], (risky, safe)   # door route 41.2 m, corridor 61-62 m
