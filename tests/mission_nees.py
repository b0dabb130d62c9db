"""Live MD-EKF consistency in door_opens (issue 7): NOT collected by `make test` (file name). KNOWN FAILURE.

The goal: nees_below_upper_fraction >= 0.9 (steps at or below the one-run 95 % chi-square upper
bound). Measured 0.2-0.85 on door_opens (formation_localization README: the prior map's angle
error times the linearisation at the map estimate, plus the md_ekf's own over-confidence).
Run by hand: python -m pytest -q tests/mission_nees.py
"""
from __future__ import annotations

from mission_common import check_common, mission

NEES_FRACTION = 0.9       # steps at or below the one-run 95 % chi-square upper bound (not over-confident)


def test_md_ekf_is_not_over_confident_in_the_mission(spawn, tmp_path):
    summary = mission(spawn, tmp_path, 'door_opens')
    check_common(summary)
    assert summary['nees_below_upper_fraction'] >= NEES_FRACTION, summary['nees_below_upper_fraction']
