"""Stuck detection and recovery of a follower (beyond the paper; cf. Nav2's recovery behaviours).

A potential field has local minima. In door_opens a follower in the doorway, its target the leader's
track round the jamb into the north corridor, was held by the jamb corner's repulsion (0.6-1.4 N,
pointing back into the door) against a pull capped at 0.8 N: it turned on the spot (v 0, omega
+-0.3 rad/s) for 15 s in a recorded run of session 10, and the leader, slowed by the stretched
formation, crawled towards the goal. Runs that timed out with the leader standing about 2 m before
the goal (sessions 8-10, CI; not recorded) fit the same stand. The idealised closed-loop simulation
never showed it.

The monitor calls a follower stuck when its commanded speed has stayed below ``speed`` for
``wait`` seconds; it then recovers for ``hold`` seconds: static obstacles only centre it on the
straight way to its target instead of pushing it back (spring_damper.path_repulsion, the
leader's rule), while teammates and people still repel it fully and the guard still stops it in
front of anything it would hit. Only while stuck, because the back push is what keeps a follower
aligned when it approaches a narrow door (a 1.0 m door for a 0.8 m robot, test_scenarios).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RecoveryParams:
    """When a follower counts as stuck and how long it recovers (units in brackets)."""

    speed: float = 0.05  # commanded |v| below this counts as standing [m/s]
    wait: float = 3.0    # standing this long is stuck [s]; 0 = recovery off
    hold: float = 5.0    # a recovery lasts this long [s]

    def validate(self) -> None:
        """Raise ValueError naming the first bad parameter."""
        for name in ('speed', 'wait', 'hold'):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0.0):
                raise ValueError(f'recovery {name} must be finite and >= 0, got {value}')


class StuckMonitor:
    """Decides, from the commands a follower sent, whether it recovers now."""

    def __init__(self, params: RecoveryParams = RecoveryParams()) -> None:
        params.validate()
        self.params = params
        self.standing_since: float | None = None  # when |v| fell below speed [s]
        self.recovering_until = -np.inf
        self.recoveries = 0

    def reset(self) -> None:
        """Forget the standing time (the robot was stopped on purpose: stale state, no scan)."""
        self.standing_since = None
        self.recovering_until = -np.inf

    def update(self, t: float, v: float) -> bool:
        """Note the command v [m/s] sent at t [s]; return True while the follower recovers."""
        p = self.params
        if p.wait <= 0.0 or not np.isfinite(t):
            return False
        if t < self.recovering_until:
            return True
        if abs(v) >= p.speed or not np.isfinite(v):
            self.standing_since = None
            return False
        if self.standing_since is None or t < self.standing_since:
            self.standing_since = t
        if t - self.standing_since >= p.wait:
            self.recovering_until = t + p.hold
            self.standing_since = None
            self.recoveries += 1
            return True
        return False
