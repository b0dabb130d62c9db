"""Sampled rasterisation of uncertain point/line features: the one rasteriser of both risk maps.

Used by the global risk map (a-priori StochasticMap, joint covariance) and by the local,
leader-centric map (fused FeatureSet, block-diagonal covariance).
"""
from __future__ import annotations

import numpy as np

from formation_localization.core.features import LINE, POINT, FeatureSet, StochasticMap

from formation_planning.core.grid import GridSpec

SAMPLE_BATCH_POINTS = 2_000_000  # rasterised points per batch (bounds memory, ~50 MB)
DENSE_DEDUP_CELLS = 16_000_000  # samples x cells of one dedup mask chunk (16 MB) [1]
PSD_TOL = 1e-9  # relative eigenvalue tolerance for a covariance to count as PSD [1]


def covariance_factor(cov: np.ndarray) -> np.ndarray:
    """Return L (d, d) with L L^T = cov: Cholesky, or eigen square root if only semi-definite.

    ValueError if cov is not finite, symmetric and positive semi-definite.
    """
    cov = np.asarray(cov, dtype=float)
    if cov.size == 0:
        return np.zeros((0, 0))
    if not np.all(np.isfinite(cov)):
        raise ValueError('covariance contains NaN or inf')
    if not np.allclose(cov, cov.T, rtol=1e-9, atol=1e-12):
        raise ValueError('covariance is not symmetric')
    try:
        return np.linalg.cholesky(cov)
    except np.linalg.LinAlgError:
        w, v = np.linalg.eigh(0.5 * (cov + cov.T))
        if w.min() < -PSD_TOL * max(1.0, float(np.abs(w).max())):
            raise ValueError('covariance is not positive semi-definite') from None
        return v * np.sqrt(np.clip(w, 0.0, None))


def sample_params(mean: np.ndarray, factor: np.ndarray, samples: int, rng: np.random.Generator) -> np.ndarray:
    """Return joint Gaussian samples (samples, n, 2) of feature params mean (n, 2) with L = factor (2n, 2n)."""
    n = mean.shape[0]
    z = rng.standard_normal((samples, 2 * n))
    return (mean.reshape(1, 2 * n) + z @ factor.T).reshape(samples, n, 2)


def line_template(features: FeatureSet, resolution: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return (line feature ids (L,), line slot per point (K,), t in [0, 1] (K,)) at <= res/2 spacing."""
    lines = np.flatnonzero(features.types == LINE)
    if lines.size == 0:
        return lines, np.zeros(0, dtype=np.int64), np.zeros(0)
    ep = features.endpoints[lines]
    length = np.hypot(ep[:, 2] - ep[:, 0], ep[:, 3] - ep[:, 1])
    # Projection onto the sampled line never lengthens the segment, so nominal spacing bounds it.
    count = np.ceil(length / (0.5 * resolution)).astype(np.int64) + 1
    slot = np.repeat(np.arange(lines.size), count)
    start = np.repeat(np.cumsum(count) - count, count)
    t = (np.arange(slot.size) - start) / np.maximum(np.repeat(count, count) - 1, 1)
    return lines, slot, t


def sampled_points(features: FeatureSet, sampled: np.ndarray, lines: np.ndarray, slot: np.ndarray,
                   t: np.ndarray) -> np.ndarray:
    """Return rasterisation points (S, P, 2) [m] of sampled params (S, n, 2): points, then line points.

    A sampled line (rho', alpha') is cut by projecting the nominal end points onto it.
    """
    pts = np.flatnonzero(features.types == POINT)
    out = np.empty((sampled.shape[0], pts.size + slot.size, 2))  # filled in place: no stack / concatenate copies
    out[:, :pts.size] = sampled[:, pts, :]
    if lines.size:
        rho = sampled[:, lines, 0]
        alpha = sampled[:, lines, 1]
        nx, ny = np.cos(alpha), np.sin(alpha)
        ep = features.endpoints[lines]
        d0 = ep[:, 0] * nx + ep[:, 1] * ny - rho
        d1 = ep[:, 2] * nx + ep[:, 3] * ny - rho
        x0, y0 = ep[:, 0] - d0 * nx, ep[:, 1] - d0 * ny  # (S, L) sampled segment ends
        dx, dy = ep[:, 2] - d1 * nx - x0, ep[:, 3] - d1 * ny - y0
        np.add(x0[:, slot], t * dx[:, slot], out=out[:, pts.size:, 0])
        np.add(y0[:, slot], t * dy[:, slot], out=out[:, pts.size:, 1])
    return out


def count_cells(points: np.ndarray, grid: GridSpec) -> np.ndarray:
    """Return per-cell counts (cells,) of the samples (S, P, 2) holding a point there, once per sample.

    Deduplication per sample uses a dense (chunk of samples x cells) hit mask and one scatter per
    chunk: cheaper here than sort/hash-unique of the (sample, cell) keys (measured 10x on office_door).
    """
    s, p = points.shape[:2]
    row, col, inside = grid.cell_of(points)
    cell = row * grid.width + col
    local = np.arange(s, dtype=np.int64).reshape(s, 1) * grid.cells + cell
    counts = np.zeros(grid.cells, dtype=np.int64)
    chunk = max(1, DENSE_DEDUP_CELLS // grid.cells)
    hit = np.zeros(min(chunk, s) * grid.cells, dtype=bool)
    for c0 in range(0, s, chunk):
        c1 = min(s, c0 + chunk)
        key = local[c0:c1][inside[c0:c1]] - c0 * grid.cells
        hit[:] = False
        hit[key] = True
        # Sum as bytes into a narrow accumulator: 5x faster than bool -> int64 (an int64 per element).
        acc = np.uint16 if c1 - c0 <= np.iinfo(np.uint16).max else np.int64
        counts += hit[:(c1 - c0) * grid.cells].reshape(c1 - c0, grid.cells).view(np.uint8).sum(axis=0, dtype=acc)
    return counts


def rasterise(features: FeatureSet, factor: np.ndarray, grid: GridSpec, samples: int,
              rng: np.random.Generator) -> np.ndarray:
    """Return per-cell counts (H, W) of samples in which a cell holds a sampled feature."""
    counts = np.zeros(grid.cells, dtype=np.int64)
    n = len(features)
    if n == 0 or samples <= 0:
        return counts.reshape(grid.shape)
    lines, slot, t = line_template(features, grid.resolution)
    per_sample = int(np.sum(features.types == POINT)) + slot.size
    batch = max(1, SAMPLE_BATCH_POINTS // max(per_sample, 1))
    done = 0
    while done < samples:
        b = min(batch, samples - done)
        sampled = sample_params(features.params, factor, b, rng)
        counts += count_cells(sampled_points(features, sampled, lines, slot, t), grid)
        done += b
    return counts.reshape(grid.shape)


def block_diagonal(covariances: np.ndarray) -> np.ndarray:
    """Return the (2n, 2n) block-diagonal joint covariance of independent features (n, 2, 2)."""
    n = covariances.shape[0]
    out = np.zeros((2 * n, 2 * n))
    idx = np.arange(n)
    for a in range(2):
        for b in range(2):
            out[2 * idx + a, 2 * idx + b] = covariances[:, a, b]
    return out


def map_factor(stochastic_map: StochasticMap) -> np.ndarray:
    """Return the joint covariance factor of a stochastic map (ValueError if not PSD)."""
    return covariance_factor(stochastic_map.joint_covariance)


def features_factor(features: FeatureSet) -> np.ndarray:
    """Return the factor of independent features' block-diagonal covariance (batched Cholesky)."""
    n = len(features)
    out = np.zeros((2 * n, 2 * n))
    if n == 0:
        return out
    try:
        blocks = np.linalg.cholesky(features.covariances)
    except np.linalg.LinAlgError:
        return covariance_factor(block_diagonal(features.covariances))
    idx = np.arange(n)
    for a in range(2):
        for b in range(2):
            out[2 * idx + a, 2 * idx + b] = blocks[:, a, b]
    return out
