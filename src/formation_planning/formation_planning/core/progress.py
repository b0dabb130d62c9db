"""No-progress detection of the leader: a local path it cannot drive is a dead end too (beyond the paper).

The local planner declares a dead end when no waypoint is reachable in its own view. A path it
finds, with its leader-sized footprint (0.35 m), through a gap the formation cannot drive through
(1 m either side of loop_250m's box: a 0.4 m collision disc whose guard stops 0.1 m before a
wall) is no dead end, and the leader stood in front of the box for good with a path in front of
it (formation_sim, session 13: at (39.0, 45.4) for 40 s, commands 0.00-0.01 m/s, 0 replans). The
paper's answer to the box is another global plan ("depending on the risk level, the corridor is
considered traversable or not"); the global planner, with its 0.5 m footprint and the observed
memory, closes such a gap. So a leader that has stayed within ``radius`` of one point for
``window`` seconds while it had a local path asks for that replan, as a dead end does.
"""
from __future__ import annotations

import math


class ProgressWatch:
    """Says when a position has stayed within ``radius`` [m] of an anchor for ``window`` [s] (0: never)."""

    def __init__(self, window: float, radius: float) -> None:
        if not (math.isfinite(window) and window >= 0.0 and math.isfinite(radius) and radius > 0.0):
            raise ValueError(f'need window >= 0 and radius > 0, got window={window} radius={radius}')
        self.window, self.radius = float(window), float(radius)
        self._anchor: tuple[float, float, float] | None = None  # (t, x, y)
        self.stalls = 0

    def reset(self) -> None:
        """Forget the anchor (the leader stands on purpose: at the goal, no path)."""
        self._anchor = None

    def update(self, t: float, x: float, y: float) -> bool:
        """Note the position (x, y) [m] at t [s]; True once per ``window`` spent within ``radius``."""
        if self.window <= 0.0 or not all(math.isfinite(v) for v in (t, x, y)):
            return False
        a = self._anchor
        if a is None or t < a[0] or math.hypot(x - a[1], y - a[2]) > self.radius:
            self._anchor = (t, x, y)
            return False
        if t - a[0] >= self.window:
            self._anchor = (t, x, y)  # the next stall needs a full window again
            self.stalls += 1
            return True
        return False
