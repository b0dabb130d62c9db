"""Helpers of the mission tests (not a test file): run a scenario through `ros2 launch` and read its summary.

Each scenario runs once per test session (3 robots, lockstep: the sim holds its clock until the
leader's pipeline has answered each scan and every controller has sent its command for each
0.1 s control period, so the outcome does not depend on the machine's load) in its own process
group and ROS_DOMAIN_ID (killed on teardown) into a temporary results directory. Wall time per
run is bounded by WALL_LIMIT.
"""
from __future__ import annotations

import json
import pathlib

from conftest import ROOT

ROS2 = str(ROOT / 'tooling' / 'bin' / 'ros2')
WALL_LIMIT = 400.0        # [s] the monitor ends the mission after this wall time (then the test fails);
                          # door_opens took 103-196 s here (the longer next to a 5-robot soak run)
# Real-time factor of the lockstep runs. Lockstep holds the sim for the pipeline and the controllers,
# so a factor above 1 only removes idle sim ticks between holds (door_opens 117 -> 83 s wall at 3.0,
# door_risky_short 217 -> 80 s), but it is not equivalent: between holds the sim steps faster than
# the followers take in their scans, and in a fresh-clone `make test` (session 6) both missions
# collided at 3.0 (door_opens t = 52.5 s, door_risky_short t = 45.5 s). So 1.0.
LOCKSTEP_RTF = 1.0


def run_mission(spawn, tmp_path: pathlib.Path, scenario: str, robots: int = 3) -> dict:
    """Run one scenario to its end through ros2 launch and return its summary.json."""
    results = tmp_path / 'results'
    proc = spawn([ROS2, 'launch', 'formation_sim', 'mission.launch.yaml', f'scenario:={scenario}',
                  f'robots:={robots}', f'results_dir:={results}', f'wall_timeout:={WALL_LIMIT:.1f}',
                  'lockstep:=true', f'real_time_factor:={LOCKSTEP_RTF}', 'record:=false', 'figures:=false'],
                 name=f'mission_{scenario}')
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


SUMMARIES: dict[str, dict] = {}  # one run per scenario, shared by its tests


def mission(spawn, tmp_path: pathlib.Path, scenario: str) -> dict:
    """Return the scenario's summary, running the mission the first time it is asked for."""
    if scenario not in SUMMARIES:
        try:
            SUMMARIES[scenario] = run_mission(spawn, tmp_path, scenario)
        except AssertionError as exc:  # reported by this test; later tests of the scenario fail outright
            SUMMARIES[scenario] = RuntimeError(f'{scenario}: the mission run failed: {exc}'[:2000])
            raise
    if isinstance(SUMMARIES[scenario], Exception):
        raise SUMMARIES[scenario]
    return SUMMARIES[scenario]


def check_common(summary: dict) -> None:
    """Goal reached, no collision, states scored."""
    brief = {k: summary[k] for k in ('outcome', 'collisions', 'mission_time_s', 'wall_time_s', 'replans',
                                     'nees_below_upper_fraction', 'position_rmse_m', 'max_waypoint_jump',
                                     'collision_events')}
    assert summary['goal_reached'], {**brief, 'end_state': summary.get('end_state')}
    assert summary['collisions'] == 0, brief
    assert summary['filter'] == 'md_ekf'
    assert summary['state_samples'] > 100
