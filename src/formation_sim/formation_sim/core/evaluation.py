"""Mission evaluation from ground truth: NEES, errors, clearance, shape error.

Evaluation only: these functions compare the leader's published estimate with
the simulator's ground truth, which nothing in localization, planning or
control may see.
"""
from __future__ import annotations

import array

import numpy as np
from scipy.stats import chi2

from formation_control.core import formation_model, se2


SAMPLE_FIELDS = ('t', 'nees', 'pos_err2', 'head_err2', 'err1_x', 'err1_y', 'err1_theta',
                 'sigma1_x', 'sigma1_y', 'sigma1_theta', 'shape')  # one scored state [s, 1, m², rad², m, m, rad, ...]


class ScoredSamples:
    """The mission monitor's scored states, one row of SAMPLE_FIELDS each, in one float64 buffer.

    88 bytes per state instead of a dict's ~800: a 30-minute soak scores 7 200 states, and the dicts
    alone were +6 % of the monitor's memory (README "Soak run").
    """

    def __init__(self) -> None:
        self._data = array.array('d')

    def append(self, **values: float) -> None:
        """Add one state; every field of SAMPLE_FIELDS must be given."""
        self._data.extend([float(values[name]) for name in SAMPLE_FIELDS])

    def __len__(self) -> int:
        return len(self._data) // len(SAMPLE_FIELDS)

    def columns(self, *names: str) -> np.ndarray:
        """Return the named fields as a (states, len(names)) array (a copy)."""
        rows = np.array(self._data, dtype=float).reshape(-1, len(SAMPLE_FIELDS))
        return rows[:, [SAMPLE_FIELDS.index(n) for n in names]]

    def column(self, name: str) -> np.ndarray:
        """Return one field over all states (states,)."""
        return self.columns(name)[:, 0]


def leader_centric_error(estimate: np.ndarray, true_poses: np.ndarray) -> np.ndarray:
    """Return estimate − truth (3m,) in leader-centric coordinates, headings wrapped."""
    truth, _ = formation_model.leader_centric_from_absolute(true_poses)
    error = np.asarray(estimate, dtype=float) - truth
    error[2::3] = se2.wrap_angle(error[2::3])
    return error


def nees(error: np.ndarray, covariance: np.ndarray) -> float:
    """Return the normalised estimation error squared eᵀ P⁻¹ e (chi-square with len(e) dof)."""
    error = np.asarray(error, dtype=float)
    return float(error @ np.linalg.solve(np.asarray(covariance, dtype=float), error))


def chi2_bounds(dof: int, runs: int = 1, confidence: float = 0.95) -> tuple[float, float]:
    """Return two-sided bounds on the average NEES of `runs` runs of dimension `dof`."""
    tail = 0.5 * (1.0 - confidence)
    return (float(chi2.ppf(tail, dof * runs) / runs), float(chi2.ppf(1.0 - tail, dof * runs) / runs))


def shape_error(true_poses: np.ndarray, slot_offsets: np.ndarray) -> float:
    """Return the RMS distance [m] of followers from their formation slots in the leader frame."""
    poses = np.asarray(true_poses, dtype=float).reshape(-1, 3)
    if len(poses) < 2:
        return 0.0
    relative = se2.relative(poses[0], poses[1:])[:, :2]
    return float(np.sqrt(np.mean(np.sum((relative - np.asarray(slot_offsets)[: len(relative)]) ** 2, axis=1))))


def path_length(points: np.ndarray) -> float:
    """Return the length [m] of a polyline (n, 2)."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    return float(np.sum(np.linalg.norm(np.diff(points, axis=0), axis=1))) if len(points) > 1 else 0.0


def points_to_segments_distance(points: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Return, for each point (n, 2), its distance [m] to the nearest segment (k, 4)."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    segments = np.asarray(segments, dtype=float).reshape(-1, 4)
    if len(segments) == 0:
        return np.full(len(points), np.inf)
    a, b = segments[None, :, :2], segments[None, :, 2:]
    ab = b - a
    t = np.clip(np.sum((points[:, None] - a) * ab, axis=2) / np.maximum(np.sum(ab * ab, axis=2), 1e-12), 0.0, 1.0)
    nearest = a + t[..., None] * ab
    return np.min(np.linalg.norm(points[:, None] - nearest, axis=2), axis=1)


def min_clearance(points: np.ndarray, segments: np.ndarray, radius: float) -> float:
    """Return the smallest gap [m] between a disc of `radius` at any point (n, 2) and the segments (k, 4)."""
    return closest_approach(points, segments, radius)[0]


def closest_approach(points: np.ndarray, segments: np.ndarray, radius: float) -> tuple[float, int]:
    """Return (gap [m], index) of the point (n, 2) whose disc of `radius` comes nearest the segments (k, 4).

    (inf, -1) for no points. The index says where a run came closest to a wall (summary.json).
    """
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(points) == 0:
        return float('inf'), -1
    distance = points_to_segments_distance(points, segments)
    k = int(np.argmin(distance))
    return float(distance[k] - radius), k


def contact_gaps(names: list[str], positions: np.ndarray, segments: np.ndarray,
                 radius: float) -> list[tuple[str, str, float]]:
    """Return (robot, other, gap [m]) smallest gap first: each robot's disc to its nearest wall
    (other = 'wall') and to every other robot's disc (other = its name, each pair once).

    What a collision was with, from the ground truth at the time the sim counted it (people are
    not in the monitor's ground truth, so a collision with a person shows every gap > 0).
    """
    positions = np.asarray(positions, dtype=float).reshape(-1, 2)
    walls = points_to_segments_distance(positions, segments) - radius
    gaps = [(name, 'wall', float(gap)) for name, gap in zip(names, walls)]
    for i in range(len(names)):
        for j in range(i + 1, len(names)):
            gaps.append((names[i], names[j], float(np.hypot(*(positions[i] - positions[j])) - 2.0 * radius)))
    return sorted(gaps, key=lambda g: g[2])
