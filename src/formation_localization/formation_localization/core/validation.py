"""Validation of the leader's inputs (observations, odometry, map) before they touch the filter.

Every check raises InputError with a short reason key (counted per key in
/diagnostics by the node): the filter state is never touched by bad input.
"""
from __future__ import annotations

import numpy as np

from formation_control.core.se2 import MAX_COORD
from formation_localization.core.features import LINE, POINT, FeatureSet, StochasticMap, validate_stochastic_map

MAX_FUTURE = 0.5  # stamps later than now + this are rejected [s]
MAX_ABS = MAX_COORD  # coordinates beyond this are treated as garbage [m] (formation_control.core.se2)

REASONS = ('unknown_robot', 'bad_frame', 'stamp_future', 'stamp_old', 'bad_size', 'non_finite',
           'bad_type', 'non_spd', 'bad_line', 'empty_map', 'bad_map', 'out_of_range')


class InputError(ValueError):
    """A rejected input; ``reason`` is one of REASONS."""

    def __init__(self, reason: str, detail: str = '') -> None:
        super().__init__(f'{reason}: {detail}' if detail else reason)
        self.reason = reason


def check_stamp(stamp: float, last_update: float | None, now: float | None, max_future: float = MAX_FUTURE) -> None:
    """Reject non-finite stamps, stamps from the future and stamps not newer than the last update."""
    if not np.isfinite(stamp):
        raise InputError('non_finite', 'stamp')
    if now is not None and stamp > now + max_future:
        raise InputError('stamp_future', f'{stamp:.3f} > now {now:.3f}')
    if last_update is not None and stamp <= last_update:
        raise InputError('stamp_old', f'{stamp:.3f} <= last update {last_update:.3f}')


def check_robot(robot_id: str, robot_ids: list[str]) -> int:
    """Return the robot's index, InputError if unknown."""
    if robot_id not in robot_ids:
        raise InputError('unknown_robot', repr(robot_id))
    return robot_ids.index(robot_id)


def observation_features(types: object, params: object, covariances: object, endpoints: object,
                         ids: object | None = None) -> FeatureSet:
    """Return a FeatureSet from raw arrays (n,), (n,2), (n,2,2) or (n,4) flat, (n,4); InputError if invalid."""
    try:
        t = np.asarray(types, dtype=float).reshape(-1)
        n = t.size
        p = np.asarray(params, dtype=float)
        c = np.asarray(covariances, dtype=float)
        e = np.asarray(endpoints, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError('bad_size', str(exc)) from None
    if p.size != 2 * n or c.size != 4 * n or e.size != 4 * n:
        raise InputError('bad_size', f'{n} features with {p.size} params, {c.size} cov, {e.size} end-point values')
    p, c, e = p.reshape(n, 2), c.reshape(n, 2, 2), e.reshape(n, 4)
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(p)) and np.all(np.isfinite(c)) and np.all(np.isfinite(e))):
        raise InputError('non_finite')
    if not np.all(np.isin(t, (POINT, LINE))):
        raise InputError('bad_type')
    if np.any(np.abs(p) > MAX_ABS) or np.any(np.abs(e) > MAX_ABS) or np.any(np.abs(c) > MAX_ABS):
        raise InputError('out_of_range')
    if n:
        if not np.allclose(c, np.swapaxes(c, 1, 2), rtol=1e-9, atol=1e-15):
            raise InputError('non_spd', 'covariance not symmetric')
        a, b, d = c[:, 0, 0], c[:, 0, 1], c[:, 1, 1]
        if not (np.all(a > 0) and np.all(a * d - b * b > 1e-30 * np.maximum(a * d, 1e-300))):
            raise InputError('non_spd')
        ln = t == LINE
        if np.any(p[ln, 0] < 0) or np.any(np.abs(p[ln, 1]) > np.pi + 1e-9):
            raise InputError('bad_line', 'rho < 0 or alpha outside (-pi, pi]')
    ids_arr = None if ids is None else np.asarray(ids).reshape(-1)
    if ids_arr is not None and ids_arr.size != n:
        raise InputError('bad_size', 'ids')
    return FeatureSet(t.astype(np.int8), p, c, e, ids_arr)


def odometry_pose(x: float, y: float, qz: float, qw: float) -> np.ndarray:
    """Return [x, y, yaw] from a planar odometry pose; InputError if not finite or not a rotation."""
    v = np.array([x, y, qz, qw], dtype=float)
    if not np.all(np.isfinite(v)):
        raise InputError('non_finite', 'odometry pose')
    if np.any(np.abs(v[:2]) > MAX_ABS):
        raise InputError('out_of_range', 'odometry position')
    norm = np.hypot(qz, qw)
    if not 0.9 < norm < 1.1:
        raise InputError('bad_size', f'quaternion norm {norm:.3f}')
    return np.array([x, y, 2.0 * np.arctan2(qz, qw)])


def checked_map(stochastic_map: StochasticMap) -> StochasticMap:
    """Return the map if usable by the filter, InputError otherwise."""
    if len(stochastic_map.features) == 0:
        raise InputError('empty_map')
    try:
        validate_stochastic_map(stochastic_map)
    except ValueError as exc:
        raise InputError('bad_map', str(exc)) from None
    return stochastic_map
