"""`ros2 run formation_sim map_draws`: the recorded mission replayed once per prior-map draw."""
from __future__ import annotations

import json

from conftest import ROOT, run

ROS2 = str(ROOT / 'tooling' / 'bin' / 'ros2')
FIXTURE = ROOT / 'src' / 'formation_localization' / 'test' / 'data' / 'door_opens_20s.mcap'
PARAMS = ROOT / 'src' / 'formation_localization' / 'config' / 'md_ekf.yaml'


def test_map_draws_replays_every_seed_and_the_recorded_seed_reproduces_replay(ros_env, tmp_path):
    base = ['--mcap', str(FIXTURE), '--params-file', str(PARAMS)]
    result = run([ROS2, 'run', 'formation_sim', 'map_draws', *base, '--world', 'office_door_opens',
                  '--seeds', '1-3', '--filter', 'md_ekf,schmidt', '--out', str(tmp_path)], ros_env, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    report = json.loads((tmp_path / 'map_draws.json').read_text())
    assert [row['seed'] for row in report['draws']] == [1, 2, 3]
    assert report['recorded_seed'] == 1 and set(report['summary']) == {'md_ekf', 'schmidt'}
    for name, s in report['summary'].items():
        fractions = [row[name]['nees_below_upper_fraction'] for row in report['draws']]
        assert s['passing_draws'] == sum(f >= 0.9 for f in fractions) and s['draws'] == 3
        lo, hi = s['passing_fraction_ci95']
        assert 0.0 <= lo <= s['passing_fraction'] <= hi <= 1.0
    # Seed 1 is the recorded map itself: the same numbers as a plain replay of the file.
    plain = run([ROS2, 'run', 'formation_localization', 'replay', *base, '--filter', 'md_ekf', '--out', str(tmp_path)],
                ros_env, timeout=120)
    assert plain.returncode == 0, plain.stderr
    replayed = json.loads((tmp_path / 'replay.json').read_text())['filters']['md_ekf']['summary']
    seed1 = report['draws'][0]['md_ekf']
    assert seed1['steps'] == replayed['steps']
    assert abs(seed1['nees_below_upper_fraction'] - replayed['nees_below_upper_fraction']) < 1e-12
    assert abs(seed1['anees'] - replayed['anees']) < 1e-9
    # Another draw moves the map estimate: the run's errors change.
    assert report['draws'][1]['md_ekf']['anees'] != seed1['anees']


def test_map_draws_refuses_a_recording_of_another_world(ros_env):
    result = run([ROS2, 'run', 'formation_sim', 'map_draws', '--mcap', str(FIXTURE), '--world', 'office_door',
                  '--seeds', '1'], ros_env, timeout=120)
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        "map_draws: the recording's map (seed 1) is not the prior map of world 'office_door'"]
