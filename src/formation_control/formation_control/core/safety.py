"""Minimum-clearance safety guard from a robot's own scan, applied last to every command.

Whatever the planner or the spring-damper model says, the translational
speed is scaled down linearly when the clearance in the direction of motion
falls below ``d_slow`` and set to zero below ``d_stop``. Clearance is the
distance from the footprint (a disc of ``robot_radius``) to the closest
scan point inside the swept corridor ahead (or behind, when reversing).
Turning in place is always allowed (the Pioneer 3-AT is skid-steer).
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np


class GuardState(IntEnum):
    """Outcome of the guard for one command."""

    CLEAR = 0
    SLOW = 1
    STOP = 2


@dataclass(frozen=True)
class GuardParams:
    """Guard thresholds (units in brackets)."""

    robot_radius: float = 0.4    # footprint disc [m]: half diagonal of the 0.626 x 0.505 m body
    d_slow: float = 0.5          # clearance below which speed is scaled down [m]
    d_stop: float = 0.1          # clearance below which translation stops [m]
    side_margin: float = 0.05    # extra half-width of the swept corridor [m]

    def validate(self) -> None:
        """Raise ValueError unless 0 <= d_stop < d_slow and the radius is positive."""
        if not self.robot_radius > 0.0:
            raise ValueError(f'robot_radius must be > 0, got {self.robot_radius}')
        if not 0.0 <= self.d_stop < self.d_slow:
            raise ValueError(f'need 0 <= d_stop < d_slow, got d_stop={self.d_stop} d_slow={self.d_slow}')


def directional_clearance(points: np.ndarray, direction: float, params: GuardParams) -> float:
    """Return the clearance [m] along +x (direction=+1) or -x (-1) of scan points (k,2) in the robot frame.

    Points in the swept band |y| < radius + margin ahead of the centre count
    with their distance to the disc boundary along x; inf if none.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    points = points[np.all(np.isfinite(points), axis=1)]
    if points.shape[0] == 0:
        return float('inf')
    half = params.robot_radius + params.side_margin
    x = direction * points[:, 0]
    band = (np.abs(points[:, 1]) < half) & (x > 0.0)
    if not np.any(band):
        return float('inf')
    y = np.minimum(np.abs(points[band, 1]), params.robot_radius)
    # Distance along x from the disc boundary at lateral offset y to the point.
    return float(np.min(x[band] - np.sqrt(params.robot_radius ** 2 - y ** 2)))


def guard_command(v: float, omega: float, points: np.ndarray, params: GuardParams
                  ) -> tuple[float, float, GuardState, float]:
    """Return (v, omega, state, clearance) after the guard; points (k,2) in the robot frame."""
    if v == 0.0:
        return v, omega, GuardState.CLEAR, float('inf')
    clearance = directional_clearance(points, 1.0 if v > 0.0 else -1.0, params)
    if clearance <= params.d_stop:
        return 0.0, omega, GuardState.STOP, clearance
    if clearance < params.d_slow:
        scale = (clearance - params.d_stop) / (params.d_slow - params.d_stop)
        return v * scale, omega, GuardState.SLOW, clearance
    return v, omega, GuardState.CLEAR, clearance


def scan_to_points(ranges: np.ndarray, angle_min: float, angle_increment: float,
                   range_min: float, range_max: float) -> np.ndarray:
    """Return the valid returns (k,2) of a LaserScan in the sensor frame (NaN/inf/out-of-range dropped)."""
    ranges = np.asarray(ranges, dtype=float)
    angles = angle_min + angle_increment * np.arange(ranges.size)
    ok = np.isfinite(ranges) & (ranges >= range_min) & (ranges <= range_max)
    r, a = ranges[ok], angles[ok]
    return np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
