"""The leader's rebuilt range-offset sensitivities match what the extractor does to its features."""
import math

import numpy as np
import pytest

from formation_localization.core.extraction import ExtractionParams, extract_features
from formation_localization.core.features import LINE, POINT
from formation_localization.core.range_offset import fit_to_covariances, offset_gains

from test_extraction import RANGE_MIN, SICK_RANGE_MAX, cast, sick_angles

OFFSET = 0.01  # [m]; the response is linear to well below this


def _pair(walls):
    angles, amin, inc = sick_angles()
    exact = cast(np.array(walls), angles, SICK_RANGE_MAX)
    params = ExtractionParams(range_sigma=0.005, range_bias_sigma=0.00866)
    f0 = extract_features(exact, amin, inc, RANGE_MIN, SICK_RANGE_MAX, params)
    f1 = extract_features(exact + OFFSET, amin, inc, RANGE_MIN, SICK_RANGE_MAX, params)
    assert len(f0) == len(f1) and np.array_equal(f0.types, f1.types)
    return f0, f1


@pytest.mark.parametrize('walls', [
    [[3.0, -2.0, 1.0, 4.0]],  # oblique wall
    [[3.0, 1.0, 3.0, 4.5]],  # wall far from its perpendicular foot
    [[3.0, -3.0, 3.0, 2.0], [3.0, 2.0, -2.0, 2.0]],  # L-junction: two lines and a corner
    [[-1.5, -1.2, 6.0, -1.2], [6.0, -1.2, 6.0, 1.2], [6.0, 1.2, -1.5, 1.2]],  # corridor end
])
def test_offset_gain_matches_extraction(walls):
    f0, f1 = _pair(walls)
    measured = (f1.params - f0.params) / OFFSET
    gain = offset_gains(f0)
    assert np.any(f0.types == LINE)
    # rho moves by ~1 x offset for a wall facing the laser; the rebuilt gain agrees to a few %
    np.testing.assert_allclose(gain[:, 0], measured[:, 0], atol=0.03)
    np.testing.assert_allclose(gain[:, 1], measured[:, 1], atol=0.01)
    if np.any(f0.types == POINT):
        assert np.linalg.norm(gain[f0.types == POINT] - measured[f0.types == POINT]) < 0.05


def test_fit_to_covariances_keeps_every_block_psd():
    cov = np.array([np.diag([1e-4, 1e-6]), np.diag([4e-5, 1e-6])])
    cols = np.array([[0.02, 0.0], [0.001, 0.0]])  # the first is larger than its whole covariance allows
    out = fit_to_covariances(cols, cov)
    for c, s in zip(out, cov):
        assert np.linalg.eigvalsh(s - np.outer(c, c)).min() >= -1e-15
    np.testing.assert_allclose(out[1], cols[1])  # unchanged where it fits
    assert math.isclose(np.linalg.norm(out[0]), math.sqrt(0.999e-4), rel_tol=1e-9)
