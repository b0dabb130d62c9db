"""PNG figures of one mission run (matplotlib, Agg backend)."""
from __future__ import annotations

import pathlib

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

ROBOT_COLOURS = ['tab:green', 'tab:blue', 'tab:orange', 'tab:purple', 'tab:brown']


def write_figures(out_dir: pathlib.Path, world, trajectories: dict, global_paths: list,
                  local_paths: list, replan_points: list, samples, nees_upper: float, dof: int,
                  risk: tuple[np.ndarray, tuple[float, float, float]] | None = None,
                  shortcut_points: list | None = None, goal=None) -> list[pathlib.Path]:
    """Write trajectories.png, nees.png, errors.png and shape_error.png; return their paths.

    global_paths: every global plan (n_i, 2) in order (the last one solid, earlier ones dotted).
    goal (2,): the mission's goal (None: the world file's; loop_250m's mission goal differs from it).
    """
    out_dir = pathlib.Path(out_dir)
    written = []
    fig, ax = plt.subplots(figsize=(9, 7))
    if risk is not None:
        grid, (x0, y0, res) = risk
        h, w = grid.shape
        ax.imshow(grid, origin='lower', extent=(x0, x0 + w * res, y0, y0 + h * res), cmap='Greys', vmin=0, vmax=0.3)
    for seg in world.static_segments(np.inf, {d.name: True for d in world.doors}):
        ax.plot([seg[0], seg[2]], [seg[1], seg[3]], color='k', lw=1.0)
    for door in world.doors:
        seg = door.segment
        ax.plot([seg[0], seg[2]], [seg[1], seg[3]], color='tab:red' if not door.open else 'tab:olive', lw=2.5,
                label=f'door {door.name} ({"closed" if not door.open else "open"} at start)')
    for i, (robot, traj) in enumerate(trajectories.items()):
        traj = np.asarray(traj).reshape(-1, 2)
        if len(traj):
            ax.plot(traj[:, 0], traj[:, 1], color=ROBOT_COLOURS[i % len(ROBOT_COLOURS)], lw=2.0 if i == 0 else 1.2,
                    label=robot + (' (leader)' if i == 0 else ''), zorder=4 if i == 0 else 3)
    for path in local_paths[:: max(1, len(local_paths) // 20)]:
        if len(path):
            ax.plot(path[:, 0], path[:, 1], color='tab:red', lw=0.6, alpha=0.5)
    paths = [np.asarray(g).reshape(-1, 2) for g in global_paths if len(g)]
    for k, path in enumerate(paths):
        last = k == len(paths) - 1
        ax.plot(path[:, 0], path[:, 1], '--' if last else ':', color='tab:cyan', lw=1.5,
                label='global path' if last else ('earlier global path' if k == 0 else None))
    if replan_points:
        pts = np.asarray(replan_points)
        ax.plot(pts[:, 0], pts[:, 1], 'rx', ms=10, mew=2, label='replanning')
    if shortcut_points:
        pts = np.asarray(shortcut_points)
        ax.plot(pts[:, 0], pts[:, 1], 'm^', ms=9, label='later waypoint chosen')
    ax.plot(*(world.goal if goal is None else goal), 'r*', ms=14, label='goal')
    ax.set_aspect('equal')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.legend(loc='best', fontsize=8)
    ax.set_title('Trajectories, global path (dashed) and local paths (red)')
    written.append(_save(fig, out_dir / 'trajectories.png'))
    if len(samples):  # evaluation.ScoredSamples
        t = samples.column('t')
        fig, ax = plt.subplots(figsize=(8, 3.5))
        ax.plot(t, samples.column('nees') / dof, lw=1, label='NEES / dim')
        ax.axhline(nees_upper / dof, color='r', ls='--', label='95 % upper bound / dim (one run)')
        ax.set_title(f'MD-EKF consistency (dim {dof})')
        ax.set_xlabel('sim time [s]')
        ax.set_ylabel('consistency ratio')
        ax.set_yscale('log')
        ax.legend()
        written.append(_save(fig, out_dir / 'nees.png'))
        err = samples.columns('err1_x', 'err1_y', 'err1_theta')
        sig = samples.columns('sigma1_x', 'sigma1_y', 'sigma1_theta')
        fig, axes = plt.subplots(3, 1, figsize=(8, 6), sharex=True)
        for k, (ax, name) in enumerate(zip(axes, ['x [m]', 'y [m]', 'θ [rad]'])):
            ax.plot(t, err[:, k], lw=1)
            ax.plot(t, 2 * sig[:, k], 'r', lw=0.8)
            ax.plot(t, -2 * sig[:, k], 'r', lw=0.8)
            ax.set_ylabel(name)
        axes[0].set_title('robot1 absolute pose error with 2σ bounds')
        axes[-1].set_xlabel('sim time [s]')
        written.append(_save(fig, out_dir / 'errors.png'))
        fig, ax = plt.subplots(figsize=(8, 3))
        ax.plot(t, samples.column('shape'), lw=1)
        ax.set_xlabel('sim time [s]')
        ax.set_ylabel('shape error [m]')
        ax.set_title('Formation shape error (RMS follower distance to its polygon slot, ground truth)')
        written.append(_save(fig, out_dir / 'shape_error.png'))
    return written


def _save(fig, path: pathlib.Path) -> pathlib.Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
