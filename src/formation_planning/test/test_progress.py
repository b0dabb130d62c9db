"""ProgressWatch: the local planner's no-progress replan trigger (core/progress.py)."""
import math

import pytest

from formation_planning.core.progress import ProgressWatch


def test_a_leader_standing_for_the_window_stalls_once_per_window():
    watch = ProgressWatch(window=30.0, radius=0.5)
    fired = [t for t in range(0, 100) if watch.update(float(t), 1.0 + 0.003 * t, 2.0)]  # creeps 0.3 m in 100 s
    assert fired == [30, 60, 90] and watch.stalls == 3


def test_moving_on_or_resetting_restarts_the_window():
    watch = ProgressWatch(window=10.0, radius=0.5)
    assert not any(watch.update(float(t), 0.1 * t, 0.0) for t in range(0, 60))   # 0.1 m/s: always moving on
    assert not any(watch.update(60.0 + t, 6.0, 0.0) for t in range(0, 9))
    watch.reset()
    assert not any(watch.update(69.0 + t, 6.0, 0.0) for t in range(0, 10))        # a fresh window from t = 69
    assert watch.update(79.0, 6.0, 0.0)


def test_off_bad_input_and_bad_parameters():
    off = ProgressWatch(window=0.0, radius=0.5)
    assert not any(off.update(float(t), 0.0, 0.0) for t in range(100))
    watch = ProgressWatch(window=1.0, radius=0.5)
    assert not watch.update(math.nan, 0.0, 0.0) and not watch.update(0.0, math.inf, 0.0)
    for window, radius in ((-1.0, 0.5), (1.0, 0.0), (math.nan, 0.5)):
        with pytest.raises(ValueError):
            ProgressWatch(window, radius)
