"""The formation's reference frame: the leader's position, heading along the leader's recent track.

The slots, the torsional springs' rest bearings and the shape error are
expressed in this frame. Taking the leader's own heading instead made the
whole formation swing round whenever the leader turned in place: a leader
turning 130 deg towards a door behind it (scenario door_opens) moved the
followers' slots across the corridor to the far side of the leader, and the
followers drove round it (formation_sim, session-3 run: shape error 0.1 ->
2.6 m in 4 s while the leader had not moved). Here the heading changes only
with the leader's translation: it is the direction of the chord from the
point ``chord`` metres back along the leader's track to the leader, so the
followers stay on the track the leader has just driven (a column through a
door follows the leader's path, not its nose). Driving straight, the frame
is the leader's pose, as in the paper's Fig. 1.
"""
from __future__ import annotations

from collections import deque

import numpy as np

TRACK_STEP = 0.02     # a new track point every this much leader travel [m]
MIN_CHORD = 0.2       # below this chord the heading is kept [m]
RESET_JUMP = 1.0      # a leader position jump beyond this (relocalisation, restart) restarts the track [m]


class TrailFrame:
    """Keeps the leader's recent track and returns the formation frame (x, y, heading) for each leader pose."""

    def __init__(self, chord: float = 1.0) -> None:
        if not (np.isfinite(chord) and chord > MIN_CHORD):
            raise ValueError(f'chord must be > {MIN_CHORD} m, got {chord}')
        self.chord = float(chord)
        self._track: deque = deque()   # leader positions (2,), oldest first, TRACK_STEP apart
        self._length = 0.0             # arc length of the track [m]
        self._heading = 0.0
        self._frame: np.ndarray | None = None

    @property
    def frame(self) -> np.ndarray | None:
        """The last frame (3,) or None before the first update."""
        return None if self._frame is None else self._frame.copy()

    def reset(self, leader_pose: np.ndarray) -> None:
        """Start a new track at the leader pose (3,), the frame heading = the leader's heading."""
        pose = np.asarray(leader_pose, dtype=float)
        self._track = deque([pose[:2].copy()])
        self._length = 0.0
        self._heading = float(pose[2])
        self._frame = pose.copy()

    def update(self, leader_pose: np.ndarray) -> np.ndarray:
        """Add the leader pose (3,) to the track; return the formation frame (3,)."""
        pose = np.asarray(leader_pose, dtype=float)
        if not np.all(np.isfinite(pose)):
            raise ValueError('leader pose must be finite')
        if self._frame is None or np.hypot(*(pose[:2] - self._track[-1])) > RESET_JUMP:
            self.reset(pose)
            return self.frame
        step = float(np.hypot(*(pose[:2] - self._track[-1])))
        if step >= TRACK_STEP:
            self._track.append(pose[:2].copy())
            self._length += step
            # Keep just over one chord of track: the oldest point is dropped once the rest is long enough.
            while len(self._track) > 2:
                first = float(np.hypot(*(self._track[1] - self._track[0])))
                if self._length - first < self.chord:
                    break
                self._track.popleft()
                self._length -= first
        back = self._point_back(pose[:2])
        d = pose[:2] - back
        if np.hypot(d[0], d[1]) > MIN_CHORD:
            self._heading = float(np.arctan2(d[1], d[0]))
        self._frame = np.array([pose[0], pose[1], self._heading])
        return self.frame

    def _point_back(self, position: np.ndarray) -> np.ndarray:
        """Return the track point ``chord`` of arc length back from position (the oldest one if shorter)."""
        points = np.concatenate([np.asarray(self._track), position[None, :]])
        seg = np.hypot(*np.diff(points, axis=0).T)
        from_end = np.concatenate([np.cumsum(seg[::-1])[::-1], [0.0]])  # arc length from each point to the end
        if from_end[0] <= self.chord:
            return points[0]
        k = int(np.nonzero(from_end >= self.chord)[0][-1])  # last point at least one chord back
        over = from_end[k] - self.chord
        return points[k] + (points[k + 1] - points[k]) * (over / max(seg[k], 1e-12))
