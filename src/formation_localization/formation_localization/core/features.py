"""Feature sets: points and lines with covariance, as numpy arrays.

Parameterisation (same as formation_msgs/Feature):
  POINT: [x, y] [m];  LINE: [rho, alpha] [m, rad], x cos(alpha) + y sin(alpha) = rho,
  rho >= 0, alpha in (-pi, pi]. ``endpoints`` [x0, y0, x1, y1] [m] give a line's
  segment extent (not part of the estimate).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from formation_control.core.se2 import wrap_angle

POINT = 0
LINE = 1


@dataclass
class FeatureSet:
    """n features: types (n,), params (n, 2), covariances (n, 2, 2), endpoints (n, 4), ids (n,)."""

    types: np.ndarray
    params: np.ndarray
    covariances: np.ndarray
    endpoints: np.ndarray = field(default=None)  # type: ignore[assignment]
    ids: np.ndarray = field(default=None)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        self.types = np.asarray(self.types, dtype=np.int8).reshape(-1)
        n = self.types.size
        self.params = np.asarray(self.params, dtype=float).reshape(n, 2)
        self.covariances = np.asarray(self.covariances, dtype=float).reshape(n, 2, 2)
        self.endpoints = (np.zeros((n, 4)) if self.endpoints is None
                          else np.asarray(self.endpoints, dtype=float).reshape(n, 4))
        self.ids = (np.full(n, -1, dtype=np.int32) if self.ids is None
                    else np.asarray(self.ids, dtype=np.int32).reshape(n))

    def __len__(self) -> int:
        return int(self.types.size)

    def subset(self, index: np.ndarray) -> 'FeatureSet':
        """Return the features at ``index`` (indices or boolean mask)."""
        return FeatureSet(self.types[index], self.params[index], self.covariances[index],
                          self.endpoints[index], self.ids[index])

    @staticmethod
    def empty() -> 'FeatureSet':
        """Return a set with no features."""
        return FeatureSet(np.zeros(0), np.zeros((0, 2)), np.zeros((0, 2, 2)))


@dataclass
class StochasticMap:
    """A-priori map M_F^B: features in frame B and the joint covariance (2n, 2n) of their params."""

    features: FeatureSet
    joint_covariance: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.features)
        self.joint_covariance = np.asarray(self.joint_covariance, dtype=float).reshape(2 * n, 2 * n)


def normalize_line(rho: np.ndarray, alpha: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return (rho, alpha) with rho >= 0 and alpha wrapped to (-pi, pi]."""
    rho = np.asarray(rho, dtype=float)
    alpha = np.asarray(alpha, dtype=float)
    flip = rho < 0
    rho = np.where(flip, -rho, rho)
    alpha = wrap_angle(np.where(flip, alpha + np.pi, alpha))
    return rho, alpha


def validate_feature_set(features: FeatureSet) -> None:
    """Raise ValueError naming the first problem: non-finite values, bad type, non-SPD covariance."""
    if not np.all(np.isin(features.types, (POINT, LINE))):
        raise ValueError('feature type must be POINT (0) or LINE (1)')
    for name in ('params', 'covariances', 'endpoints'):
        if not np.all(np.isfinite(getattr(features, name))):
            raise ValueError(f'feature {name} contain NaN or inf')
    cov = features.covariances
    if len(features) and not np.allclose(cov, np.swapaxes(cov, 1, 2), rtol=1e-9, atol=1e-12):
        raise ValueError('feature covariance is not symmetric')
    if len(features):
        eig = np.linalg.eigvalsh(0.5 * (cov + np.swapaxes(cov, 1, 2)))
        if np.any(eig <= 0.0):
            raise ValueError('feature covariance is not positive definite')
    lines = features.types == LINE
    if np.any(features.params[lines, 0] < 0):
        raise ValueError('line rho must be >= 0')


def validate_stochastic_map(stochastic_map: StochasticMap) -> None:
    """Raise ValueError unless the map's joint covariance is finite, symmetric and PSD."""
    validate_feature_set(stochastic_map.features)
    cov = stochastic_map.joint_covariance
    if len(stochastic_map.features) == 0:
        raise ValueError('map has no features')
    if not np.all(np.isfinite(cov)):
        raise ValueError('map joint covariance contains NaN or inf')
    if not np.allclose(cov, cov.T, rtol=1e-9, atol=1e-12):
        raise ValueError('map joint covariance is not symmetric')
    if np.linalg.eigvalsh(0.5 * (cov + cov.T)).min() < -1e-12 * max(1.0, np.abs(cov).max()):
        raise ValueError('map joint covariance is not positive semi-definite')


def save_map_npz(path: str, stochastic_map: StochasticMap, seed: int, source: str) -> None:
    """Save a stochastic map (and its provenance) to a compressed .npz file."""
    f = stochastic_map.features
    np.savez_compressed(path, types=f.types, params=f.params, covariances=f.covariances,
                        endpoints=f.endpoints, ids=f.ids, joint_covariance=stochastic_map.joint_covariance,
                        seed=np.int64(seed), source=np.str_(source))


def load_map_npz(path: str) -> tuple[StochasticMap, int, str]:
    """Load and validate a map saved by save_map_npz; return (map, seed, source)."""
    with np.load(path, allow_pickle=False) as data:
        features = FeatureSet(data['types'], data['params'], data['covariances'], data['endpoints'], data['ids'])
        result = StochasticMap(features, data['joint_covariance'])
        seed, source = int(data['seed']), str(data['source'])
    validate_stochastic_map(result)
    return result, seed, source
