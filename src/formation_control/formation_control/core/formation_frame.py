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

The track is also where a column goes (track_column): robot j of a column
stands j·spacing back along the leader's track, not on the straight line
behind the frame. A column laid straight behind a leader that had turned
through a door put the last robot's slot behind the wall beside the door,
and it drove at the wall (formation_sim, door_opens at real-time factor 2).
"""
from __future__ import annotations

from collections import deque

import numpy as np

TRACK_STEP = 0.02     # a new track point every this much leader travel [m]
MIN_CHORD = 0.2       # below this chord the heading is kept [m]
RESET_JUMP = 1.0      # a leader position jump beyond this (relocalisation, restart) restarts the track [m]
COLUMN_FOLLOWERS = 4  # the nodes keep enough track for a column of this many followers (5 robots) [1]
TRACK_MARGIN = 3.0    # ... and this much more behind the last one: where a follower cut off from its slot goes [m]


def shifted_frame(frame: np.ndarray, track: tuple[np.ndarray, np.ndarray],
                  displacement: np.ndarray) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """Return the formation frame moved by the leader's displacement (2,, map) and its track in it.

    The state's leader has driven on since the state's stamp (safety.carry_state): the slots move with
    it, the heading is kept. The track (points (m,2) in the frame, arc lengths (m,), TrailFrame.track)
    stays where it was driven in the map, so its points are re-expressed in the moved frame and lie
    that much further back along it.
    """
    frame = np.asarray(frame, dtype=float)
    d = np.asarray(displacement, dtype=float)
    c, s = np.cos(frame[2]), np.sin(frame[2])
    along = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])  # the displacement in the frame
    points, arc = track
    return (np.array([frame[0] + d[0], frame[1] + d[1], frame[2]]),
            (np.asarray(points, dtype=float) - along, np.asarray(arc, dtype=float) + float(np.hypot(*d))))


class TrailFrame:
    """Keeps the leader's recent track and returns the formation frame (x, y, heading) for each leader pose."""

    def __init__(self, chord: float = 1.0, keep: float = 0.0) -> None:
        if not (np.isfinite(chord) and chord > MIN_CHORD):
            raise ValueError(f'chord must be > {MIN_CHORD} m, got {chord}')
        if not (np.isfinite(keep) and keep >= 0.0):
            raise ValueError(f'keep must be >= 0 m, got {keep}')
        self.chord = float(chord)
        self.keep = max(float(keep), self.chord)  # track length kept [m] (the longest column)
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
            # Keep just over `keep` of track: the oldest point is dropped once the rest is long enough.
            while len(self._track) > 2:
                first = float(np.hypot(*(self._track[1] - self._track[0])))
                if self._length - first < self.keep:
                    break
                self._track.popleft()
                self._length -= first
        back = self._point_back(pose[:2], self.chord)
        d = pose[:2] - back
        if np.hypot(d[0], d[1]) > MIN_CHORD:
            self._heading = float(np.arctan2(d[1], d[0]))
        self._frame = np.array([pose[0], pose[1], self._heading])
        return self.frame

    def _point_back(self, position: np.ndarray, distance: float) -> np.ndarray:
        """Return the track point ``distance`` of arc length back from position (the oldest one if shorter)."""
        return self._points_back(position, np.array([distance]))[0][0]

    def _points_back(self, position: np.ndarray, distances: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return the track points (k, 2) at arc lengths distances (k,) back from position, and the
        arc length (k,) still missing where the track is shorter (0 where it is long enough)."""
        points = np.concatenate([np.asarray(self._track), position[None, :]])
        seg = np.hypot(*np.diff(points, axis=0).T)
        from_end = np.concatenate([np.cumsum(seg[::-1])[::-1], [0.0]])  # arc length from each point to the end
        d = np.asarray(distances, dtype=float)
        # Index of the last point at least d back (from_end is decreasing), clipped to the first segment.
        k = np.clip(np.searchsorted(-from_end, -d, side='right') - 1, 0, max(len(points) - 2, 0))
        if len(points) < 2:
            return np.repeat(points[:1], d.size, axis=0), d.copy()
        over = np.clip(from_end[k] - d, 0.0, None)
        frac = over / np.maximum(seg[k], 1e-12)
        out = points[k] + (points[k + 1] - points[k]) * np.clip(frac, 0.0, 1.0)[:, None]
        missing = np.clip(d - from_end[0], 0.0, None)
        return out, missing

    def track(self, step: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
        """Return the kept track resampled every ``step`` of arc length back from the leader: points (m, 2)
        in the formation frame and their arc lengths (m,) [m], leader first."""
        if self._frame is None:
            raise ValueError('no leader pose yet')
        length = self._length + float(np.hypot(*(self._frame[:2] - self._track[-1])))
        arc = np.arange(0.0, length + 1e-9, step)
        world, _ = self._points_back(self._frame[:2], arc)
        return self._in_frame(world), arc

    def track_column(self, spacing: float, n_robots: int) -> np.ndarray:
        """Return column slots (n, 2) in the formation frame: robot j at j·spacing back along the track.

        Where the track is shorter (at the start, after a reset) the rest of
        the column continues straight behind its oldest point, along the
        frame heading (the plain column_offsets when nothing was driven yet).
        """
        if self._frame is None:
            raise ValueError('no leader pose yet')
        frame = self._frame
        d = spacing * np.arange(n_robots, dtype=float)
        world, missing = self._points_back(frame[:2], d)
        heading = np.array([np.cos(frame[2]), np.sin(frame[2])])
        return self._in_frame(world - missing[:, None] * heading[None, :])

    def _in_frame(self, world: np.ndarray) -> np.ndarray:
        """Return map points (k, 2) in the formation frame."""
        c, s = np.cos(self._frame[2]), np.sin(self._frame[2])
        rel = world - self._frame[:2]
        return np.stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]], axis=1)
