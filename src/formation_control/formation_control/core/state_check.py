"""Checks of a received formation state (paper eq. 1 layout) before any controller may use it."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from formation_control.core.formation_model import absolute_poses

# Reasons a state is refused (diagnostic counter keys).
REASON_MALFORMED = 'malformed'
REASON_NONFINITE = 'nonfinite'
REASON_COVARIANCE = 'covariance_not_spd'
REASON_MISSING_ID = 'missing_robot_id'


class StateRejected(ValueError):
    """A formation state that must not be driven on; ``reason`` is a counter key."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f'{reason}: {detail}')
        self.reason = reason


@dataclass(frozen=True)
class CheckedState:
    """A validated state: ids (m,), x_R (3m,), P_R (3m,3m), absolute poses (m,3), relative poses (m,3)."""

    robot_ids: tuple[str, ...]
    state: np.ndarray
    covariance: np.ndarray
    poses: np.ndarray
    relative: np.ndarray


def check_formation_state(robot_ids: list[str], state: np.ndarray, covariance: np.ndarray,
                          robot_id: str | None = None) -> CheckedState:
    """Return the checked state, or raise StateRejected (malformed, NaN/inf, non-SPD P_R, missing id)."""
    ids = tuple(str(r) for r in robot_ids)
    x = np.asarray(state, dtype=float).reshape(-1)
    m = len(ids)
    if m == 0 or x.size != 3 * m:
        raise StateRejected(REASON_MALFORMED, f'{len(ids)} robot ids but {x.size} state entries')
    if len(set(ids)) != m:
        raise StateRejected(REASON_MALFORMED, 'duplicate robot ids')
    p = np.asarray(covariance, dtype=float).reshape(-1)
    if p.size != (3 * m) ** 2:
        raise StateRejected(REASON_MALFORMED, f'covariance has {p.size} entries, expected {(3 * m) ** 2}')
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(p))):
        raise StateRejected(REASON_NONFINITE, 'state or covariance contains NaN or inf')
    p = p.reshape(3 * m, 3 * m)
    if not np.allclose(p, p.T, rtol=1e-6, atol=1e-9):
        raise StateRejected(REASON_COVARIANCE, 'covariance is not symmetric')
    try:
        np.linalg.cholesky(0.5 * (p + p.T))
    except np.linalg.LinAlgError:
        raise StateRejected(REASON_COVARIANCE, 'covariance is not positive definite') from None
    if robot_id is not None and robot_id not in ids:
        raise StateRejected(REASON_MISSING_ID, f'{robot_id} not in {list(ids)}')
    poses, _ = absolute_poses(x)
    return CheckedState(ids, x, p, poses, x.reshape(-1, 3))
