"""Followers give way to the leader's planned path (beyond the paper).

When the leader has to turn back (a door it passed, a corridor it must leave the way it came), the
slots of a spring-damper formation put followers right where the leader has to drive; the leader's
guard stops it in front of them and the formation turns on the spot for ever (seen in door_opens
with 30 % of the observations lost: the leader past the door, a follower at the door's mouth).
A follower within ``clearance`` of the leader's local path ahead of the leader is pushed off it,
perpendicular to the path, with a spring force that is zero at ``clearance``; the force is added
to the follower's spring-damper force (it does not replace the slot, so the follower comes back
once the leader has passed). The leader publishes that part of its path (``path_ahead`` resampled,
/formation/path_ahead, ~13 poses): the whole local path to every follower cost ~35 kB/s each on the
two-host link and delayed the followers' scans there.
"""
from __future__ import annotations

import numpy as np

MIN_SEGMENT = 1e-9  # [m] shorter path segments are ignored


def _segment_feet(point: np.ndarray, starts: np.ndarray, deltas: np.ndarray):
    """Return per segment (start + t delta) the point's foot (k,2), its t in [0, 1] (k,) and |delta|² (k,)."""
    len2 = np.einsum('ij,ij->i', deltas, deltas)
    t = np.clip(np.einsum('ij,ij->i', point - starts, deltas) / np.maximum(len2, MIN_SEGMENT), 0.0, 1.0)
    return starts + t[:, None] * deltas, t, len2


@np.errstate(over='ignore', invalid='ignore')
def path_ahead(path_xy: np.ndarray, leader_xy: np.ndarray, length: float) -> np.ndarray:
    """Return the polyline (k,2) of ``path_xy`` (m,2) from the point nearest the leader, ``length`` m long."""
    path = np.asarray(path_xy, dtype=float).reshape(-1, 2)
    if path.shape[0] == 0 or length <= 0.0:
        return np.zeros((0, 2))
    if path.shape[0] == 1:
        return path.copy()
    foot, t, _ = _segment_feet(np.asarray(leader_xy, dtype=float), path[:-1], np.diff(path, axis=0))
    k = int(np.argmin(np.hypot(*(foot - leader_xy).T)))
    points = np.vstack([foot[k], path[k + 1 + int(t[k] >= 1.0):]])  # the foot may be the next vertex
    seg = np.hypot(*np.diff(points, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    if cum[-1] <= length:
        return points
    end = int(np.searchsorted(cum, length))
    w = (length - cum[end - 1]) / max(seg[end - 1], MIN_SEGMENT)
    return np.vstack([points[:end], points[end - 1] + w * (points[end] - points[end - 1])])


@np.errstate(over='ignore', invalid='ignore')
def give_way_force(position: np.ndarray, ahead: np.ndarray, clearance: float, gain: float,
                   force_max: float) -> np.ndarray:
    """Return the force (2,) [N] pushing a follower at ``position`` off the polyline ``ahead`` (k,2).

    k (clearance - d) along the direction from the nearest path point to the follower (the path's
    left normal when the follower is on the path), capped at ``force_max``; zero beyond clearance.
    """
    position = np.asarray(position, dtype=float)
    ahead = np.asarray(ahead, dtype=float).reshape(-1, 2)
    if ahead.shape[0] == 0 or gain <= 0.0 or clearance <= 0.0:
        return np.zeros(2)
    if ahead.shape[0] == 1:
        a, d = ahead, np.zeros((1, 2))
    else:
        a, d = ahead[:-1], np.diff(ahead, axis=0)
    foot, _, len2 = _segment_feet(position, a, d)
    away = position - foot
    dist = np.hypot(away[:, 0], away[:, 1])
    k = int(np.argmin(dist))
    if not dist[k] < clearance:  # also NaN from overflowing coordinates
        return np.zeros(2)
    if dist[k] > 1e-6:
        direction = away[k] / dist[k]
    elif len2[k] > MIN_SEGMENT:
        direction = np.array([-d[k, 1], d[k, 0]]) / np.sqrt(len2[k])
    else:
        return np.zeros(2)
    force = min(gain * (clearance - dist[k]), force_max) * direction
    return force if np.all(np.isfinite(force)) else np.zeros(2)  # e.g. a path at 1e308 m (fuzzed)


def resample(polyline: np.ndarray, step: float) -> np.ndarray:
    """Return the polyline (k,2) resampled every ``step`` [m] along it, both end points kept.

    ValueError if its length is not finite (points near 1e308 overflow): callers bound their paths.
    """
    points = np.asarray(polyline, dtype=float).reshape(-1, 2)
    if points.shape[0] < 2 or not step > 0.0:
        return points.copy()
    with np.errstate(over='ignore', invalid='ignore'):
        cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(points, axis=0).T))])
    if not np.isfinite(cum[-1]):
        raise ValueError(f'polyline length is {cum[-1]}')
    s = np.append(np.arange(0.0, cum[-1], step), cum[-1])
    return np.column_stack([np.interp(s, cum, points[:, 0]), np.interp(s, cum, points[:, 1])])
