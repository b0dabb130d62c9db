"""risk_from_msg: the one check of every received risk map (global, observed), the fuzzer's grids included."""
import numpy as np
import pytest
from std_msgs.msg import Header

from formation_planning.core.global_planner import merge_observed
from formation_planning.core.grid import GridSpec
from formation_planning.ros_common import risk_from_msg, risk_map_msg

GRID = GridSpec(-2.0, 1.0, 0.1, 4, 3)


def _msg(grid=GRID, risk=None):
    risk = np.full((grid.height, grid.width), 0.25) if risk is None else risk
    return risk_map_msg(risk, np.zeros_like(risk), grid, 100, Header())


def test_a_good_map_round_trips():
    risk = np.linspace(0.0, 1.0, 12).reshape(3, 4)
    out, grid = risk_from_msg(_msg(risk=risk))
    np.testing.assert_allclose(out, risk, atol=1e-7)  # float32 on the wire
    assert grid == GRID


@pytest.mark.parametrize('field, value, match', [
    ('resolution', 1e-300, 'resolution'), ('resolution', 5e-324, 'resolution'), ('resolution', 0.0, 'resolution'),
    ('resolution', float('nan'), 'resolution'), ('resolution', 1e3, 'resolution'),
    ('x', 1e308, 'origin'), ('y', -2e6, 'origin'), ('x', float('nan'), 'origin'), ('width', 0, 'empty')])
def test_a_grid_out_of_range_is_rejected_by_name(field, value, match):
    msg = _msg()
    if field == 'resolution':
        msg.info.resolution = value
    elif field == 'width':
        msg.info.width = value
    else:
        setattr(msg.info.origin.position, field, value)
    with pytest.raises(ValueError, match=match):
        risk_from_msg(msg)


def test_why_the_resolution_is_bounded():
    # The global planner pools an observed map by prior / observed resolution before merging it: a fuzzed
    # 1e-300 m grid asks for blocks of 1e299 cells (numpy refuses; the replan would have raised).
    with pytest.raises((ValueError, OverflowError, MemoryError)):
        merge_observed(np.zeros((3, 4)), GRID, np.full((3, 4), 0.5), GridSpec(-2.0, 1.0, 1e-300, 4, 3))
