"""map_draws' helpers (the CLI itself runs on a recording in tests/test_map_draws.py)."""
import numpy as np
import pytest
from scipy.stats import binom

from formation_sim import map_draws
from formation_sim.core.prior_map import build_prior_map
from formation_sim.core.world import load_world
from formation_sim.paths import resolve_world_path


def test_parse_seeds_ranges_and_lists():
    assert map_draws.parse_seeds('1-4,9') == [1, 2, 3, 4, 9]
    assert map_draws.parse_seeds('7') == [7]
    for bad in ('', '4-2', 'a', '1-x', '-3'):
        with pytest.raises(ValueError, match='--seeds'):
            map_draws.parse_seeds(bad)


@pytest.mark.parametrize('k,n', [(0, 10), (3, 10), (10, 10), (18, 20)])
def test_clopper_pearson_has_its_defining_tail_probabilities(k, n):
    lo, hi = map_draws.clopper_pearson(k, n)
    assert 0.0 <= lo <= k / n <= hi <= 1.0
    if k > 0:  # P(X >= k | p = lo) = 2.5 %
        assert binom.sf(k - 1, n, lo) == pytest.approx(0.025, abs=1e-9)
    else:
        assert lo == 0.0
    if k < n:  # P(X <= k | p = hi) = 2.5 %
        assert binom.cdf(k, n, hi) == pytest.approx(0.025, abs=1e-9)
    else:
        assert hi == 1.0


def test_summarise_draws_counts_runs_at_the_goal():
    rows = [{'seed': s, 'f': {'nees_below_upper_fraction': v, 'anees': a}}
            for s, v, a in [(1, 0.95, 1.0), (2, 0.9, 1.2), (3, 0.5, 3.0), (4, 0.899, 1.1)]]
    s = map_draws.summarise_draws(rows, ['f'], 0.9)['f']
    assert (s['draws'], s['passing_draws'], s['passing_fraction']) == (4, 2, 0.5)
    assert s['min_fraction'] == 0.5 and s['median_fraction'] == pytest.approx(0.8995)
    assert s['anees_median'] == pytest.approx(1.15)


def test_map_draw_is_the_seeded_prior_map_and_draws_differ():
    world = load_world(resolve_world_path('office_door_opens'))
    one = map_draws.map_draw(world, 1)
    np.testing.assert_array_equal(one, build_prior_map(world, 1).stochastic_map.features.params)
    two = map_draws.map_draw(world, 2)
    assert one.shape == two.shape and np.max(np.abs(one - two)) > 1e-3
