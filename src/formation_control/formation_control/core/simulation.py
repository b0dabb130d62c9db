"""Closed-loop kinematic simulation of the formation (unicycles + spring-damper + guard) for tests and tuning.

Every robot senses the obstacle points within ``sensor_range`` of it (no
occlusion, full circle: an idealised scan) in its own frame; the leader runs
pure pursuit on the path with the stretch slow-down, the followers the
spring-damper strategy; every command passes the safety guard and is
integrated exactly as a unicycle arc (formation_model.unicycle_increment).
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from formation_control.core import se2
from formation_control.core.formation_frame import TRACK_MARGIN, TrailFrame, shifted_frame
from formation_control.core.formation_model import unicycle_increment
from formation_control.core.leader_strategy import LeaderParams, leader_step, passing_monitor
from formation_control.core.recovery import RecoveryParams, StuckMonitor
from formation_control.core.safety import (GuardParams, carry_points, carry_state, disc_outline, guard_command,
                                           integrate_commands, passing_distance)
from formation_control.core.spring_damper import (Formation, SpringDamperParams, admissible_shape_error,
                                                  follower_step, moving_points,
                                                  robot_velocity, saturate_command,
                                                  shape_error)


@dataclass
class SimulationResult:
    """Trajectories: t (T,), poses (T,n,3), commands (T,n,2), shape_error (T,), clearance (T,n) [m]."""

    t: np.ndarray
    poses: np.ndarray
    commands: np.ndarray
    shape_error: np.ndarray
    clearance: np.ndarray
    robot_distance: np.ndarray
    reached: bool
    clamped: int = 0
    guard_stops: int = 0
    extra: dict = field(default_factory=dict)


def obstacle_clearance(positions: np.ndarray, points: np.ndarray, robot_radius: float) -> np.ndarray:
    """Return each robot's distance (n,) from its footprint disc to the closest point (m,2); inf if none."""
    if points.shape[0] == 0:
        return np.full(positions.shape[0], np.inf)
    d = positions[:, None, :] - points[None, :, :]
    return np.sqrt(np.min(np.sum(d ** 2, axis=2), axis=1)) - robot_radius


def local_points(pose: np.ndarray, points: np.ndarray, sensor_range: float) -> np.ndarray:
    """Return the world points (m,2) within sensor_range of pose, in the robot frame (k,2)."""
    rel = points - pose[:2]
    keep = np.sum(rel ** 2, axis=1) <= sensor_range ** 2
    rel = rel[keep]
    c, s = np.cos(pose[2]), np.sin(pose[2])
    return np.stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]], axis=1)


def simulate_formation(formation: Formation, initial_poses: np.ndarray, path: np.ndarray | None,
                       duration: float, dt: float = 0.1,
                       obstacles: Callable[[float], np.ndarray] | None = None,
                       params: SpringDamperParams = SpringDamperParams(),
                       leader_params: LeaderParams = LeaderParams(),
                       guard: GuardParams = GuardParams(rear_visible=True),  # ideal full-circle scans
                       sensor_range: float = 4.0, moving_lag: int = 4, frame_chord: float = 1.0,
                       teammates_in_guard: bool = True, teammate_margin: float = 0.0,
                       recovery: RecoveryParams = RecoveryParams(),
                       state_delay: float = 0.0, carry: bool = True) -> SimulationResult:
    """Simulate the closed loop for ``duration`` [s]; path None keeps the leader still.

    Moving obstacle points are found by differencing each robot's scan with
    its scan ``moving_lag`` steps earlier (moving_points). The followers'
    slots are in the formation frame (TrailFrame, chord ``frame_chord``);
    with teammates_in_guard every robot's guard also sees its teammates'
    footprint discs, as the nodes' guards do (from the formation state), each widened by
    ``teammate_margin`` [m] (the nodes widen it by 2 sigma of the teammate's relative position,
    safety.teammate_sigma). Each follower has the follower node's stuck monitor (core.recovery), the leader
    the leader node's passing monitor (leader_strategy.pass_force).

    state_delay [s]: the controllers steer on the poses and velocities of that long ago, as the nodes
    steer on a formation state that is 0.25-0.75 s old on arrival (the formation frame follows that
    state's leader). With carry (the nodes' way) each controller carries it to now: its own pose by
    the commands it issued since (safety.integrate_commands), the others by their velocities
    (safety.carry_state), the frame with the leader (formation_frame.shifted_frame); without, it
    steers on the old poses and sees its scan from its old pose. The guards always see the true
    present, as the nodes' guards do.
    """
    poses = np.array(initial_poses, dtype=float)
    n = poses.shape[0]
    steps = int(round(duration / dt))
    cmds = np.zeros((n, 2))
    out_t, out_p, out_c, out_e, out_cl, out_rd = [], [], [], [], [], []
    clamped = stops = 0
    reached = False
    spacing = float(np.min(formation.d0)) if formation.d0.size else 1.0
    blends = np.ones(n)
    virtual = np.zeros((n, 2))
    out_b = []
    history: list = []
    trail = TrailFrame(frame_chord, keep=(n - 1) * spacing + TRACK_MARGIN)
    frame = trail.update(poses[0])
    stuck = [StuckMonitor(recovery) for _ in range(n)]
    passer = passing_monitor(leader_params)  # when the leader sidesteps teammates (pass_force)
    need = passing_distance(guard, np.full(n - 1, guard.robot_radius + teammate_margin))
    states: deque = deque(maxlen=int(round(state_delay / dt)) + 1)  # what the controllers see: states[0]
    issued: list[list] = [[] for _ in range(n)]  # (t, v, omega) each robot's commands, as the nodes keep them
    for k in range(steps):
        t = k * dt
        pts = obstacles(t) if obstacles is not None else np.zeros((0, 2))
        states.append((poses.copy(), np.stack([robot_velocity(poses[i], cmds[i]) for i in range(n)])))
        seen, velocities = states[0]
        age = (len(states) - 1) * dt
        previous_frame, frame = frame, trail.update(seen[0])
        frame_omega = float(se2.wrap_angle(frame[2] - previous_frame[2])) / dt
        rel = se2.relative(frame, seen)[:, :2]
        column = trail.track_column(spacing, n)  # the column lies along the leader's track
        err = admissible_shape_error(rel, formation, column)
        new = np.zeros((n, 2))
        scans = [local_points(poses[i], pts, sensor_range) for i in range(n)]
        lag = min(len(history), moving_lag)
        if lag > 0:
            old_poses, old_scans = history[-lag]
            moving = [moving_points(scans[i], old_scans[i], se2.relative(old_poses[i], poses[i]), lag * dt, params)
                      for i in range(n)]
        else:
            moving = [None] * n
        history.append((poses.copy(), scans))
        track = trail.track()  # the leader's track in the frame (every controller's, this step)

        def view(i: int) -> tuple[np.ndarray, np.ndarray, tuple, np.ndarray]:
            """Robot i's controller input: (poses, frame, track, scan in the frame of its own pose there)."""
            if age == 0.0:
                return poses, frame, track, scans[i]
            if not carry:
                return seen, frame, track, carry_points(scans[i], poses[i], seen[i])
            now = carry_state(seen, velocities, i, integrate_commands(seen[i], issued[i], t - age, t), age)
            moved, moved_track = shifted_frame(frame, track, now[0, :2] - seen[0, :2])
            return now, moved, moved_track, carry_points(scans[i], poses[i], now[i])

        def guard_points(i: int) -> np.ndarray:
            if not teammates_in_guard or n < 2:
                return scans[i]
            mates = se2.relative(poses[i], np.delete(poses, i, axis=0))[:, :2]
            return np.concatenate([scans[i], disc_outline(mates, np.full(n - 1, guard.robot_radius + teammate_margin))])
        del history[:-moving_lag]
        if path is not None and not reached:
            passing = teammates_in_guard and passer.update(t, cmds[0, 0])
            mine, _, _, scan = view(0)
            v, w, reached, c, virtual[0] = leader_step(path, mine[0], err, scan, cmds[0], virtual[0], dt,
                                                       leader_params, params, moving[0],
                                                       mine[1:, :2] if passing else None, need)
        else:
            v, w, c = saturate_command(0.0, 0.0, cmds[0], dt, params)
        clamped += c
        v, w, state, _ = guard_command(v, w, guard_points(0), guard)
        stops += int(state == 2)
        new[0] = v, w
        for i in range(1, n):
            mine, mine_frame, mine_track, scan = view(i)
            v, w, c, virtual[i], blends[i] = follower_step(i, mine, velocities, frame_omega, formation,
                                                           column, scan, cmds[i], virtual[i], blends[i],
                                                           dt, params, moving[i], mine_frame, mine_track,
                                                           recovering=stuck[i].update(t, cmds[i, 0]))
            clamped += c
            v, w, state, _ = guard_command(v, w, guard_points(i), guard)
            stops += int(state == 2)
            new[i] = v, w
        cmds = new
        for i in range(n):
            issued[i].append((t, float(cmds[i, 0]), float(cmds[i, 1])))
            del issued[i][:-len(states) - 1]
        poses = se2.compose(poses, unicycle_increment(cmds[:, 0], cmds[:, 1], dt))
        out_t.append(t + dt)
        out_p.append(poses.copy())
        out_c.append(cmds.copy())
        rel = se2.relative(trail.frame, poses)[:, :2]
        out_e.append(shape_error(rel, formation.offsets))
        out_b.append(blends.copy())
        out_cl.append(obstacle_clearance(poses[:, :2], pts, guard.robot_radius))
        dd = np.hypot(*(poses[:, None, :2] - poses[None, :, :2]).transpose(2, 0, 1))
        out_rd.append(np.min(dd[np.triu_indices(n, 1)]) if n > 1 else np.inf)
    return SimulationResult(np.array(out_t), np.array(out_p), np.array(out_c), np.array(out_e),
                            np.array(out_cl), np.array(out_rd), reached, clamped, stops,
                            {'blend': np.array(out_b), 'recoveries': [m.recoveries for m in stuck]})


def settling_time(t: np.ndarray, error: np.ndarray, initial_error: float, fraction: float = 0.05) -> float:
    """Return the first time after which error stays below fraction·initial_error (inf if never)."""
    above = np.nonzero(error > fraction * initial_error)[0]
    if above.size == 0:
        return float(t[0])
    if above[-1] == error.size - 1:
        return float('inf')
    return float(t[above[-1] + 1])


def wall_points(x0: float, y0: float, x1: float, y1: float, spacing: float = 0.02) -> np.ndarray:
    """Return points (k,2) every ``spacing`` [m] along the segment (x0,y0)-(x1,y1)."""
    length = float(np.hypot(x1 - x0, y1 - y0))
    s = np.linspace(0.0, 1.0, max(2, int(np.ceil(length / spacing)) + 1))
    return np.stack([x0 + s * (x1 - x0), y0 + s * (y1 - y0)], axis=1)


def disc_points(center: np.ndarray, radius: float, spacing: float = 0.02) -> np.ndarray:
    """Return points (k,2) on a circle of the given radius around center."""
    k = max(8, int(np.ceil(2 * np.pi * radius / spacing)))
    a = np.linspace(0.0, 2 * np.pi, k, endpoint=False)
    return np.stack([center[0] + radius * np.cos(a), center[1] + radius * np.sin(a)], axis=1)
