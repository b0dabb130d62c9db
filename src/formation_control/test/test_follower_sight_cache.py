"""The follower's sight memory (FollowerNode._recent_points): scans posed once and cached in the map
frame give the points of re-posing every remembered scan at every tick."""
import types
from collections import deque

import numpy as np

from formation_control.core.safety import carry_points, pose_at_stamp
from formation_control.follower_node import SIGHT_MEMORY, FollowerNode


def reference(node, pose_now, now_stamp):
    """The computation before the cache: every scan but the newest re-posed at every call."""
    out = [np.zeros((0, 2))]
    for stamp, pose_then, pts in list(node._scans)[:-1]:
        if now_stamp - stamp <= SIGHT_MEMORY:
            pose_then = pose_at_stamp(node._pose_hist, stamp, pose_then, node._cmd_hist)
            if pose_then is not None:
                out.append(carry_points(pts[::2], pose_then, pose_now))
    return np.concatenate(out)


def test_cached_sight_points_equal_reposing_every_scan_at_every_tick():
    rng = np.random.default_rng(3)
    node = types.SimpleNamespace(_pose_hist=deque(maxlen=100), _scans=deque(maxlen=20), _sight_cache={},
                                 _cmd_hist=deque(maxlen=40))
    node._pose_at = lambda stamp, fallback: pose_at_stamp(node._pose_hist, stamp, fallback, node._cmd_hist)
    pose = np.array([1.0, -2.0, 0.3])
    cached_once = 0
    for k in range(60):                       # 0.1 s ticks; a state and a scan every 0.25 s (offset)
        t = 0.1 * k
        node._cmd_hist.append((t, 0.3, -0.2))  # not the motion: a pose carried by them differs from the states'
        pose = pose + np.array([0.05 * np.cos(pose[2]), 0.05 * np.sin(pose[2]), 0.04])
        if k % 5 == 2:                        # a state, 0.6 s old: the scan before the newest is newer
            node._pose_hist.append((t - 0.6, pose.copy()))
        if k % 5 == 0:                        # a scan, posed (or not yet) at its arrival
            own = node._pose_hist[-1][1].copy() if node._pose_hist else None
            node._scans.append((t, own, rng.uniform(-4, 4, (181, 2))))
        if len(node._scans) < 2:
            continue
        got = FollowerNode._recent_points(node, pose, now_stamp=node._scans[-1][0])
        want = reference(node, pose, node._scans[-1][0])
        np.testing.assert_allclose(got, want, atol=1e-9)
        cached_once = max(cached_once, len(node._sight_cache))
    assert cached_once >= 4                   # most remembered scans were served from the cache
    assert set(node._sight_cache) <= {s for s, _, _ in node._scans}   # no stale entries kept
