"""Small Monte Carlo consistency run (10 runs x 60 steps) through the benchmark's code path."""
import json

import numpy as np

from formation_localization import consistency


def test_anees_bounds_match_tabulated_values():
    # FACTS.md: n=3, N=50 -> [2.360, 3.716]; n=2, N=50 -> [1.484, 2.591]
    np.testing.assert_allclose(consistency.anees_bounds(3, 50), [2.360, 3.716], atol=2e-3)
    np.testing.assert_allclose(consistency.anees_bounds(2, 50), [1.484, 2.591], atol=2e-3)


def test_small_monte_carlo_shows_the_papers_pattern(tmp_path):
    runs, steps = 10, 60
    rc = consistency.main(['--runs', str(runs), '--steps', str(steps), '--seed', '7', '--world', 'synthetic',
                           '--robots', '3', '--out', str(tmp_path), '--no-plot'])
    assert rc == 0
    data = json.loads((tmp_path / 'consistency.json').read_text())
    lo, hi = consistency.anees_bounds(9, runs)
    for f in ('ekf', 'md_ekf', 'schmidt'):
        assert data[f]['bounds'] == [lo, hi]
        assert len(data[f]['anees']) == steps
        assert data[f]['update_failures'] == 0
        assert data[f]['wrong_pairings'] <= 0.01 * data[f]['pairings']
    # white-noise EKF over-confident on most steps; the differenced and consider filters are not
    # (two-sided 95 % bounds for 9 dof and 10 runs; thresholds leave room for the short run)
    assert data['ekf']['nees_above_upper_fraction'] >= 0.5
    assert data['md_ekf']['nees_below_upper_fraction'] >= 0.9
    assert data['md_ekf']['anees_time_mean'] >= 0.4 * 9
    assert data['schmidt']['nees_in_bounds_fraction'] >= 0.8
    assert data['md_ekf']['position_rmse_m'] <= 1.5 * data['schmidt']['position_rmse_m']
