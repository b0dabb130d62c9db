"""The differenced-innovation gate of md_ekf (core.filters.differenced_outliers; beyond the paper)."""
import numpy as np

from formation_localization.core import filters as flt
from formation_localization.core.association import chi2_gate
from formation_localization.core.features import FeatureSet, StochasticMap


def test_pairwise_nis_is_each_pairings_own_mahalanobis_distance():
    r = np.array([1.0, 0.0, 0.0, 2.0, 3.0, 4.0])
    s = np.diag([1.0, 1.0, 4.0, 4.0, 25.0, 25.0])
    s[0, 2] = s[2, 0] = 0.5  # cross-pairing terms do not enter the per-pairing statistic
    np.testing.assert_allclose(flt.pairwise_nis(r, s), [1.0, 1.0, 1.0])
    full = np.array([[2.0, 0.5], [0.5, 1.0]])
    s2 = np.kron(np.eye(2), full)
    r2 = np.array([1.0, -1.0, 0.5, 0.25])
    expected = [r2[:2] @ np.linalg.solve(full, r2[:2]), r2[2:] @ np.linalg.solve(full, r2[2:])]
    np.testing.assert_allclose(flt.pairwise_nis(r2, s2), expected)


def test_differenced_outliers_passes_consistent_innovations_and_names_the_gross_ones():
    s = np.eye(8)
    assert flt.differenced_outliers(np.full(8, 0.5), s, 0.999).size == 0  # NIS 2 on 8 dof
    gross = np.full(8, 0.5)
    gross[4] = 20.0  # pairing 2: 400 >> chi2_2(0.999) = 13.8
    np.testing.assert_array_equal(flt.differenced_outliers(gross, s, 0.999), [2])
    # The joint test fails (NIS 48 > chi2_8(0.999) = 26.1) but no pairing alone exceeds 13.8: the worst goes.
    spread = np.array([2.4, 2.4, 2.4, 2.4, 2.5, 2.5, 2.4, 2.4])
    assert float(spread @ spread) > chi2_gate(0.999, 8)
    assert np.all(flt.pairwise_nis(spread, s) < chi2_gate(0.999, 2))
    np.testing.assert_array_equal(flt.differenced_outliers(spread, s, 0.999), [2])
    assert flt.differenced_outliers(np.zeros(0), np.zeros((0, 0)), 0.999).size == 0


def _three_walls() -> StochasticMap:
    """Walls x = 2, y = 2, x = -2 as (rho, alpha) lines, 0.1 m / 0.01 rad map sigma each."""
    feats = FeatureSet(types=np.zeros(3, dtype=np.int8),
                       params=np.array([[2.0, 0.0], [2.0, np.pi / 2], [2.0, np.pi]]),
                       covariances=np.tile(np.diag([0.01, 1e-4]), (3, 1, 1)), endpoints=np.zeros((3, 4)),
                       ids=np.arange(3, dtype=np.int32))
    return StochasticMap(feats, np.kron(np.eye(3), np.diag([0.01, 1e-4])))


def _two_updates(gate: float, second_rho0: float) -> tuple[flt.FormationFilter, flt.UpdateResult]:
    """A robot at the origin sees the three walls twice; the second sighting of wall 0 at second_rho0."""
    filt = flt.FormationFilter('md_ekf', np.zeros(3), np.eye(3) * 0.01, _three_walls(), track_map_cross=True,
                               differenced_gate=gate)
    obs = np.array([[2.0, 0.0], [2.0, np.pi / 2], [2.0, np.pi]])
    cov = np.tile(np.diag([1e-4, 1e-5]), (3, 1, 1))
    first = flt.Pairings(np.zeros(3, int), np.zeros(3, np.int8), obs.copy(), cov, np.arange(3))
    assert filt.update(first).ok
    filt.predict(np.zeros((1, 3)), np.tile(np.eye(3) * 1e-6, (1, 1, 1)))
    second = obs.copy()
    second[0, 0] = second_rho0
    return filt, filt.update(flt.Pairings(np.zeros(3, int), np.zeros(3, np.int8), second, cov, np.arange(3)))


def test_md_ekf_leaves_out_a_pairing_whose_sighting_jumped_between_scans():
    # The robot stood still, yet its view of wall 0 moved 0.6 m between two scans (another object
    # paired with the wall): the differenced innovation of that pairing is 0.6 m against a ~1.5 cm sigma.
    x_before = np.zeros(3)
    gated, res = _two_updates(0.999, 1.4)
    assert res.ok and res.mode == 'differenced' and res.dropped == 1 and res.matched == 2
    assert np.abs(gated.x - x_before).max() < 0.01
    assert len(gated._previous.pairings) == 2 and 0 not in gated._previous.pairings.feature
    ungated, res0 = _two_updates(0.0, 1.4)
    assert res0.ok and res0.dropped == 0 and res0.nis > 50 * chi2_gate(0.999, 6)  # 1 791
    assert abs(ungated.x[0] - x_before[0]) > 0.08  # 0.11 m: the jump drags the robot toward the phantom wall
    # A consistent second sighting passes the gate untouched: the same update as without it.
    same, ok = _two_updates(0.999, 2.0)
    plain, ok0 = _two_updates(0.0, 2.0)
    assert ok.dropped == 0 and ok.nis == ok0.nis
    np.testing.assert_array_equal(same.x, plain.x)
