"""Sampled risk map vs analytic cell probabilities, joint sampling, line rasterisation."""
import numpy as np
import pytest
from scipy.special import ndtr

from formation_localization.core.features import LINE, POINT, FeatureSet, StochasticMap
from formation_planning.core.grid import GridSpec
from formation_planning.core.rasterise import covariance_factor, sample_params
from formation_planning.core.risk_map import compute_risk_map, occupancy_values


def _point_map(means, sigmas):
    n = len(means)
    cov = np.zeros((2 * n, 2 * n))
    for i, (sx, sy) in enumerate(sigmas):
        cov[2 * i, 2 * i], cov[2 * i + 1, 2 * i + 1] = sx ** 2, sy ** 2
    feats = FeatureSet(np.full(n, POINT), np.array(means, float),
                       np.array([np.diag([sx ** 2, sy ** 2]) for sx, sy in sigmas]))
    return StochasticMap(feats, cov)


def test_isolated_points_match_analytic_cell_probability():
    means = [(1.03, 1.51), (3.47, 2.02), (2.2, 4.0)]
    sigmas = [(0.12, 0.07), (0.05, 0.15), (0.2, 0.2)]
    grid = GridSpec(0.0, 0.0, 0.1, 60, 60)
    m = 4000
    rm = compute_risk_map(_point_map(means, sigmas), samples=m, seed=3, grid=grid)
    xe = grid.origin_x + np.arange(grid.width + 1) * grid.resolution
    ye = grid.origin_y + np.arange(grid.height + 1) * grid.resolution
    analytic = np.zeros(grid.shape)
    for (mx, my), (sx, sy) in zip(means, sigmas):
        px = np.diff(ndtr((xe - mx) / sx))
        py = np.diff(ndtr((ye - my) / sy))
        analytic += np.outer(py, px)  # features far apart: their cell sets do not overlap
    sel = analytic > 0.01
    assert sel.sum() > 30
    se = np.sqrt(analytic[sel] * (1 - analytic[sel]) / m)
    # 4 standard errors per cell: false-alarm rate ~6e-5 per cell, fixed seed.
    assert np.all(np.abs(rm.risk[sel] - analytic[sel]) <= 4 * se)
    assert np.allclose(rm.standard_error, np.sqrt(rm.risk * (1 - rm.risk) / m))
    assert abs(rm.risk.sum() - 3.0) < 1e-9  # all samples inside the grid, one cell per point


def test_perfectly_correlated_points_move_together():
    a = np.array([[0.04, 0.01], [0.01, 0.02]])
    cov = np.block([[a, a], [a, a]])  # feature 2 = feature 1 + constant offset
    mean = np.array([[0.0, 0.0], [3.0, 1.5]])
    s = sample_params(mean, covariance_factor(cov), 500, np.random.default_rng(0))
    assert np.allclose(s[:, 1] - s[:, 0], [3.0, 1.5], atol=1e-9)
    assert np.std(s[:, 0, 0]) > 0.15  # they do move (sigma 0.2)
    # On the grid the second cell is the first shifted by (3, 6) cells: identical count patterns.
    feats = FeatureSet(np.full(2, POINT), mean, np.stack([a, a]))
    rm = compute_risk_map(StochasticMap(feats, cov), samples=2000, seed=1, grid=GridSpec(-2, -2, 0.5, 16, 10))
    first = rm.counts[:6, :8]
    assert first.sum() == 2000
    assert np.array_equal(rm.counts[3:9, 6:14], first)


def test_certain_line_fills_its_cells_once():
    # Horizontal wall y = 1.25 from x = 0.05 to 2.95; zero covariance (PSD, not PD).
    feats = FeatureSet([LINE], [[1.25, np.pi / 2]], [np.zeros((2, 2))], [[0.05, 1.25, 2.95, 1.25]])
    rm = compute_risk_map(StochasticMap(feats, np.zeros((2, 2))), samples=50, seed=0,
                          grid=GridSpec(0, 0, 0.1, 30, 30))
    assert np.all(rm.risk[12, :30] == 1.0)
    assert rm.risk.sum() == 30.0
    assert np.all(rm.standard_error == 0.0)


def test_sampled_line_rotates_about_its_projection():
    # Uncertain alpha: the endpoints move, the centre (on the line's foot) stays in its cell.
    feats = FeatureSet([LINE], [[2.05, 0.0]], [np.diag([1e-8, 0.05 ** 2])], [[2.05, -1.0, 2.05, 1.0]])
    rm = compute_risk_map(StochasticMap(feats, np.diag([1e-8, 0.05 ** 2])), samples=400, seed=0,
                          grid=GridSpec(0, -2, 0.1, 40, 40))
    assert rm.risk[20, 20] == 1.0  # cell holding (2.05, 0.05): crossed by every sample
    assert rm.risk[:, 19:21].sum() > rm.risk.sum() * 0.7  # most mass near the nominal line
    assert rm.risk[29, 19:22].max() < 1.0  # near the end points, spread over columns


@pytest.mark.parametrize('cov, reason', [
    (np.diag([1.0, -0.5]), 'positive semi-definite'),
    (np.array([[1.0, 0.0], [np.nan, 1.0]]), 'NaN'),
])
def test_bad_covariance_is_rejected(cov, reason):
    feats = FeatureSet([POINT], [[0.0, 0.0]], [np.eye(2)])
    with pytest.raises(ValueError, match=reason):
        compute_risk_map(StochasticMap(feats, cov), samples=10)


def test_empty_map_is_rejected():
    with pytest.raises(ValueError, match='no features'):
        compute_risk_map(StochasticMap(FeatureSet.empty(), np.zeros((0, 0))))


def test_occupancy_values():
    assert occupancy_values(np.array([0.0, 0.004, 0.5, 1.0, np.nan])).tolist() == [0, 0, 50, 100, -1]


@pytest.mark.parametrize('samples, chunk_cells', [(7, None), (37, 5 * 24), (70_000, None)])
def test_count_cells_counts_each_sample_once_per_cell(samples, chunk_cells, monkeypatch):
    """Against a set-per-sample reference; chunked dedup; a sample count beyond uint16 (70 000)."""
    from formation_planning.core import rasterise
    if chunk_cells is not None:
        monkeypatch.setattr(rasterise, 'DENSE_DEDUP_CELLS', chunk_cells)  # 5 samples per chunk
    grid = GridSpec(0.0, 0.0, 1.0, 6, 4)
    rng = np.random.default_rng(samples)
    points = rng.uniform(-1.0, 7.0, (samples, 9, 2))  # some outside the grid, repeats within a sample
    points[:, 0] = (2.5, 1.5)  # every sample hits cell (1, 2)
    counts = rasterise.count_cells(points, grid)
    row, col, inside = grid.cell_of(points)
    ref = np.zeros(grid.cells, dtype=np.int64)
    for s in range(samples if samples < 100 else 0):
        ref[np.unique((row[s] * grid.width + col[s])[inside[s]])] += 1
    assert counts[1 * grid.width + 2] == samples
    if samples < 100:
        assert np.array_equal(counts, ref)
