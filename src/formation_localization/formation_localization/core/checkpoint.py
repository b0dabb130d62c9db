"""The leader's filter checkpoint: what a restarted md_ekf needs to resume where it stopped.

The node writes, at most every ``checkpoint_period``, the formation state x_R, its covariance P_R,
the cross-covariance P_RM with the map (schmidt; md_ekf with track_map_cross), the stamp and, per
robot, the odometry pose used at that cycle.
A restarted node loads it before the first cycle; its first prediction then integrates each
robot's odometry from that pose to the current one (the odometry kept running), with the process
noise of the whole distance travelled meanwhile — the same prediction as if the node had never
stopped, only over a longer step. The MD-EKF's memory of the previous pairings is not kept (its
first update after a restart is a plain one, as at the start). Files are written atomically
(temporary file + rename), so a crash while writing leaves the previous checkpoint intact.
"""
from __future__ import annotations

import os
import pathlib
from dataclasses import dataclass

import numpy as np


@dataclass
class Checkpoint:
    """A snapshot of the leader pipeline."""

    robot_ids: list[str]
    stamp: float                 # of the last cycle [s]
    x: np.ndarray                # leader-centric formation state (3m,)
    p: np.ndarray                # its covariance (3m, 3m)
    p_rm: np.ndarray             # cross-covariance with the map (3m, 2n): schmidt, md_ekf track_map_cross
    odom: np.ndarray             # per robot, the odometry pose [x, y, yaw] used at that cycle (m, 3)


def save_checkpoint(path: str | os.PathLike, ck: Checkpoint) -> None:
    """Write ck to path atomically."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + '.tmp')
    with open(tmp, 'wb') as f:
        np.savez(f, robot_ids=np.array(ck.robot_ids), stamp=ck.stamp, x=ck.x, p=ck.p, p_rm=ck.p_rm, odom=ck.odom)
    os.replace(tmp, path)


def load_checkpoint(path: str | os.PathLike) -> Checkpoint:
    """Read a checkpoint; ValueError naming the problem when the file is not a valid one."""
    try:
        with np.load(path, allow_pickle=False) as data:
            ck = Checkpoint([str(r) for r in data['robot_ids']], float(data['stamp']), np.array(data['x'], float),
                            np.array(data['p'], float), np.array(data['p_rm'], float), np.array(data['odom'], float))
    except (OSError, KeyError, ValueError) as exc:
        raise ValueError(f'checkpoint {path}: {exc}') from None
    m = len(ck.robot_ids)
    if ck.x.shape != (3 * m,) or ck.p.shape != (3 * m, 3 * m) or ck.odom.shape != (m, 3) \
            or ck.p_rm.ndim != 2 or ck.p_rm.shape[0] != 3 * m:
        raise ValueError(f'checkpoint {path}: inconsistent shapes for {m} robots')
    arrays = (ck.x, ck.p, ck.p_rm, ck.odom)
    if not all(np.all(np.isfinite(a)) for a in arrays) or not np.isfinite(ck.stamp):
        raise ValueError(f'checkpoint {path}: non-finite values')
    return ck
