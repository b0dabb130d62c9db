"""The soak benchmark's pure logic (tooling/soak.py) and the monitor's lap-mode helpers."""
import importlib.util
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[3]
SOAK = REPO / 'tooling' / 'soak.py'


@pytest.fixture(scope='module')
def soak():
    assert SOAK.is_file(), f'{SOAK} missing'
    spec = importlib.util.spec_from_file_location('soak', SOAK)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _samples(times, rss_of_t):
    return [{'sim_t': t, 'rss_kb': {node: f(t) for node, f in rss_of_t.items()}} for t in times]


def test_flat_node_has_zero_growth_and_warmup_is_excluded(soak):
    times = list(range(0, 1800, 10))
    # start-up ramp during the first 180 s (excluded), flat afterwards
    samples = _samples(times, {'md_ekf': lambda t: 50_000 + (100 * t if t < 180 else 18_000)})
    row = soak.rss_report(samples, warmup_s=180.0)['md_ekf']
    assert row['rss_warm_kb'] == 68_000 and row['rss_end_kb'] == 68_000
    assert row['growth_pct'] == 0.0
    assert abs(row['slope_kb_per_min']) < 1e-9
    assert row['samples'] == len([t for t in times if t >= 180])


def test_linear_leak_growth_and_slope(soak):
    times = list(range(180, 1810, 10))
    samples = _samples(times, {'leaky': lambda t: 100_000 + 10 * (t - 180)})  # 10 kB per sim s
    row = soak.rss_report(samples, warmup_s=180.0)['leaky']
    # warm = median of the first 3 (t = 180, 190, 200), end = median of the last 3 (1780, 1790, 1800)
    assert row['rss_warm_kb'] == 100_100 and row['rss_end_kb'] == 116_100
    assert row['growth_pct'] == pytest.approx(100 * 16_000 / 100_100)
    assert row['slope_kb_per_min'] == pytest.approx(600.0)
    assert row['rss_max_kb'] == 116_200


def test_window_growth_tells_a_leak_from_a_working_set_that_comes_and_goes(soak):
    times = list(range(180, 1810, 10))  # 163 samples: windows of 16
    replans = lambda t: 136_000 + (24_000 if (t // 10) % 7 == 0 else 0)  # noqa: E731 - a peak every 70 s
    late = lambda t: 136_000 + (24_000 if t > 900 and (t // 10) % 7 == 0 else 0)  # noqa: E731 - only later
    leak = lambda t: 136_000 + 10 * (t - 180)  # noqa: E731
    report = soak.rss_report(_samples(times, {'replans': replans, 'late': late, 'leak': leak}), warmup_s=180.0)
    assert report['replans']['floor_growth_pct'] == 0.0 and report['replans']['peak_growth_pct'] == 0.0
    assert report['late']['floor_growth_pct'] == 0.0
    assert report['late']['peak_growth_pct'] == pytest.approx(100 * 24_000 / 136_000)
    # the leak: floor t=180 -> t=1650 (first sample of the last 16), peak t=330 -> t=1800
    assert report['leak']['floor_growth_pct'] == pytest.approx(100 * 14_700 / 136_000)
    assert report['leak']['peak_growth_pct'] == pytest.approx(100 * 14_700 / 137_500)
    assert soak.window_growth([1.0] * 5) == {'floor_growth_pct': None, 'peak_growth_pct': None}  # < 2 windows


def test_missing_and_short_nodes(soak):
    samples = [{'sim_t': None, 'rss_kb': {'a': 1}}, {'sim_t': 200.0, 'rss_kb': {'a': 10, 'b': 5}},
               {'sim_t': 210.0, 'rss_kb': {'a': 11}}]
    report = soak.rss_report(samples, warmup_s=180.0)
    assert report['a']['samples'] == 2 and report['a']['growth_pct'] == pytest.approx(10.0)
    assert report['b']['samples'] == 1 and report['b']['growth_pct'] is None  # one sample: no growth


def test_progress_time_and_node_label(soak):
    assert soak.progress_time('[mission_monitor-1] [mission] t=  61.0 s (wall    80 s)  distance_to_goal=') == 61.0
    assert soak.progress_time('[mission] t=1800.0 s  mission over: duration_reached') == 1800.0
    assert soak.progress_time('[global_planner-1] [INFO] global path: 625 points') is None
    assert soak.node_label(['/x/observer', '--ros-args', '-r', '__node:=observer', '-r', '__ns:=/robot1']) \
        == 'robot1/observer'
    assert soak.node_label(['/x/md_ekf', '--ros-args', '-r', '__node:=md_ekf']) == 'md_ekf'
    assert soak.node_label(['/bin/bash', 'ros2', 'launch']) is None


def test_lap_helpers():
    from formation_sim.mission_monitor_node import lap_goals_array, leg_path
    goals = lap_goals_array([80.0, 0.0, 80.0, 45.0, 0.0, 45.0, 0.0, 0.0])
    assert goals.shape == (4, 2)
    for bad in ([], [1.0, 2.0], [1.0, 2.0, 3.0], [0.0, 0.0, float('nan'), 1.0]):
        with pytest.raises(ValueError):
            lap_goals_array(bad)
    path = leg_path(np.array([5.0, 0.0, 0.3]), np.array([80.0, 0.0]))
    assert np.allclose(path[0], [5, 0]) and np.allclose(path[-1], [80, 0])
    steps = np.hypot(*np.diff(path, axis=0).T)
    assert steps.max() <= 0.25 + 1e-9 and steps.min() > 0.2  # dense: the local planner decimates to 0.5 m
    assert np.allclose(path[:, 1], 0.0)
