"""Risk maps: probability that each grid cell holds a map feature (paper section 3.1)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from formation_localization.core.features import LINE, FeatureSet, StochasticMap

from formation_planning.core.grid import GridSpec
from formation_planning.core.rasterise import covariance_factor, features_factor, rasterise

DEFAULT_RESOLUTION = 0.1  # [m/cell]
DEFAULT_SAMPLES = 1000  # joint-Gaussian samples [1]
DEFAULT_MARGIN = 1.0  # grid margin around the features [m]


@dataclass
class RiskMap:
    """Risk (H, W) in [0, 1], its binomial standard error (H, W), the grid and the sample count."""

    grid: GridSpec
    risk: np.ndarray
    standard_error: np.ndarray
    samples: int
    counts: np.ndarray  # (H, W) int samples holding a feature in the cell


def feature_extent(features: FeatureSet) -> tuple[float, float, float, float]:
    """Return (xmin, ymin, xmax, ymax) [m] of point positions and line end points."""
    xy = [features.params[features.types != LINE]]
    ep = features.endpoints[features.types == LINE]
    xy.append(ep[:, :2])
    xy.append(ep[:, 2:])
    allxy = np.concatenate(xy, axis=0)
    return (float(allxy[:, 0].min()), float(allxy[:, 1].min()),
            float(allxy[:, 0].max()), float(allxy[:, 1].max()))


def grid_for_map(features: FeatureSet, resolution: float, margin: float) -> GridSpec:
    """Return a grid covering the features plus margin [m]."""
    x0, y0, x1, y1 = feature_extent(features)
    w = int(np.ceil((x1 - x0 + 2 * margin) / resolution))
    h = int(np.ceil((y1 - y0 + 2 * margin) / resolution))
    return GridSpec(x0 - margin, y0 - margin, resolution, max(w, 1), max(h, 1))


def risk_from_counts(counts: np.ndarray, samples: int) -> tuple[np.ndarray, np.ndarray]:
    """Return (risk p = counts / M, binomial standard error sqrt(p (1 - p) / M))."""
    p = counts.astype(float) / float(samples)
    return p, np.sqrt(p * (1.0 - p) / float(samples))


def risk_map_from_features(features: FeatureSet, factor: np.ndarray, grid: GridSpec, samples: int,
                           seed: int | np.random.Generator) -> RiskMap:
    """Return the sampled risk map of features with joint covariance factor (2n, 2n) on grid."""
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    counts = rasterise(features, factor, grid, samples, rng)
    risk, se = risk_from_counts(counts, samples)
    return RiskMap(grid, risk, se, samples, counts)


def compute_risk_map(stochastic_map: StochasticMap, resolution: float = DEFAULT_RESOLUTION,
                     samples: int = DEFAULT_SAMPLES, seed: int = 0, margin: float = DEFAULT_MARGIN,
                     grid: GridSpec | None = None) -> RiskMap:
    """Return the sampled global risk map of an a-priori stochastic map (paper section 3.1).

    Samples the joint Gaussian of all feature params (one factorisation; correlated features
    move together). ValueError on an empty map, NaN or a non-PSD covariance.
    """
    f = stochastic_map.features
    if len(f) == 0:
        raise ValueError('map has no features')
    if not (np.all(np.isfinite(f.params)) and np.all(np.isfinite(f.endpoints))):
        raise ValueError('map features contain NaN or inf')
    if resolution <= 0 or samples <= 0:
        raise ValueError('resolution and samples must be positive')
    factor = covariance_factor(stochastic_map.joint_covariance)
    grid = grid or grid_for_map(f, resolution, margin)
    return risk_map_from_features(f, factor, grid, samples, seed)


def local_risk_map(features: FeatureSet, grid: GridSpec, samples: int,
                   seed: int | np.random.Generator) -> RiskMap:
    """Return the sampled risk map of independent features (each with its 2x2 covariance) on grid."""
    return risk_map_from_features(features, features_factor(features), grid, samples, seed)


def occupancy_values(risk: np.ndarray) -> np.ndarray:
    """Return nav_msgs/OccupancyGrid values int8 0..100 for risk in [0, 1] (NaN -> -1 unknown)."""
    r = np.asarray(risk, dtype=float)
    out = np.rint(np.clip(np.nan_to_num(r, nan=0.0), 0.0, 1.0) * 100.0).astype(np.int8)
    out[np.isnan(r)] = -1
    return out
