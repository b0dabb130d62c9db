"""Paper figure reproductions as PNGs: `figures --out DIR` (Fig. 3 c/d/f, Fig. 4)."""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from formation_planning.core.global_planner import merge_observed, plan_on_map
from formation_planning.core.grid import GridSpec
from formation_planning.scenes import FIG3_FOOTPRINT, FIG3_RESOLUTION, fig4_scene, load_world, world_start_goal


def _extent(grid: GridSpec) -> list[float]:
    """Return imshow extent [x0, x1, y0, y1] of a grid."""
    return [grid.origin_x, grid.origin_x + grid.width * grid.resolution,
            grid.origin_y, grid.origin_y + grid.height * grid.resolution]


def figure3(out: Path) -> Path:
    """Write Fig. 3 (c, d, f): risk map, paths at thresholds 0.1 and 0.05, replan after the closed door."""
    import matplotlib  # noqa: PLC0415 - plotting only here
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt  # noqa: PLC0415

    world, rm = load_world('office_door')
    start, goal = world_start_goal(world)
    door = np.mean(np.array(world['doors'][0]['segment'], float), axis=0)
    risky = plan_on_map(rm.risk, rm.grid, start, goal, FIG3_FOOTPRINT, 'fixed', 0.1)
    safe = plan_on_map(rm.risk, rm.grid, start, goal, FIG3_FOOTPRINT, 'fixed', 0.05)
    exact = plan_on_map(rm.risk, rm.grid, start, goal, FIG3_FOOTPRINT, 'exact', counts=rm.counts)
    # Fig. 3f: the door is found closed; the observed wall (5 cm memory) overrides the prior.
    obs_grid = GridSpec.around(door[0], door[1], 6.0, 6.0, 0.05)
    xy = obs_grid.centres()
    observed = np.full(obs_grid.shape, np.nan)
    seen = np.hypot(xy[..., 0] - door[0], xy[..., 1] - door[1]) < 2.5
    observed[seen] = 0.0
    observed[seen & (np.abs(xy[..., 1] - door[1]) < 0.05)] = 1.0
    merged = merge_observed(rm.risk, rm.grid, observed, obs_grid)
    replan = plan_on_map(merged, rm.grid, start, goal, FIG3_FOOTPRINT, 'fixed', 0.1)

    fig, axes = plt.subplots(1, 2, figsize=(13, 6.5))
    for ax, risk, title in ((axes[0], rm.risk, 'Fig. 3c/d: risk map, paths at two risk levels'),
                            (axes[1], merged, 'Fig. 3f: door observed closed -> replanned')):
        im = ax.imshow(risk, origin='lower', extent=_extent(rm.grid), cmap='gray_r', vmin=0, vmax=0.3)
        ax.plot(*start, 'go', ms=8, label='start')
        ax.plot(*goal, 'm*', ms=12, label='goal')
        ax.annotate('door', door, xytext=(door[0] - 7, door[1] + 3), arrowprops={'arrowstyle': '->'})
        ax.set_title(title)
        ax.set_xlabel('x [m]')
        ax.set_ylabel('y [m]')
        ax.set_aspect('equal')
    axes[0].plot(*risky.xy.T, 'r-', lw=2, label=f'threshold 0.1: {risky.cost:.1f} m (door)')
    axes[0].plot(*safe.xy.T, 'b-', lw=2, label=f'threshold 0.05: {safe.cost:.1f} m (corridor)')
    axes[0].plot(*exact.xy.T, 'c--', lw=1, label=f'exact minimum {exact.threshold:.3f}: {exact.cost:.1f} m')
    axes[1].plot(*risky.xy.T, 'r:', lw=1.5, label='planned (0.1)')
    axes[1].plot(*replan.xy.T, 'b-', lw=2, label=f'replanned: {replan.cost:.1f} m')
    for ax in axes:
        ax.legend(loc='lower left', fontsize=8)
    fig.colorbar(im, ax=axes, shrink=0.7, label='risk (clipped at 0.3)')
    fig.suptitle(f'office_door, {FIG3_RESOLUTION} m cells, footprint {FIG3_FOOTPRINT} m, 1000 samples')
    path = out / 'fig3_office_door.png'
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def figure4(out: Path) -> Path:
    """Write Fig. 4: local map with fused features, P(seen), and the local path to a later waypoint."""
    import matplotlib  # noqa: PLC0415
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt  # noqa: PLC0415

    fig, axes = plt.subplots(1, 2, figsize=(13, 6))
    for ax, door_open in zip(axes, (False, True)):
        sc = fig4_scene(door_open=door_open)
        r, lp, grid = sc.result, sc.planner, sc.result.grid
        lx, ly, th = sc.leader
        ext = _extent(grid)
        ax.imshow(r.risk, origin='lower', cmap='gray_r', vmin=0, vmax=1,
                  extent=[ext[0] + lx, ext[1] + lx, ext[2] + ly, ext[3] + ly])  # leader heading 0 here
        ax.contour(grid.centres()[..., 0] + lx, grid.centres()[..., 1] + ly, r.seen, levels=[0.9],
                   colors='orange', linewidths=1)
        for x0, y0, x1, y1 in sc.features.endpoints:
            ax.plot([x0 + lx, x1 + lx], [y0 + ly, y1 + ly], 'y-', lw=3, alpha=0.6)
        ax.plot(*lp.waypoints.T, 'g.', ms=4, label='global waypoints')
        ax.plot(*lp.waypoints[lp.next_index], 'gs', ms=8, mfc='none', label='next waypoint')
        if r.ok:
            ax.plot(*r.path_map.T, 'r-', lw=2,
                    label=f'local path -> waypoint {r.target} (cost-to-go {r.cost_to_go:.1f} m)')
        robots = sc.leader[:2] + np.array([[0, 0], [-1.3, 0.75], [-1.3, -0.75]])
        ax.plot(*robots[0], 'o', color='lime', ms=9, label='leader')
        ax.plot(*robots[1:].T, 'bo', ms=7, label='followers')
        ax.set_xlim(lx - 5, lx + 5)
        ax.set_ylim(ly - 5, ly + 5)
        ax.set_aspect('equal')
        ax.set_title(f'door {"opened (seen by followers)" if door_open else "closed"}')
        ax.set_xlabel('x [m]')
        ax.legend(loc='lower left', fontsize=7)
    fig.suptitle('Fig. 4: leader-centric local risk map (10 m, 5 cm), fused features (yellow), '
                 'P(free-space evidence) = 0.9 (orange)')
    path = out / 'fig4_local_replan.png'
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> None:
    """Write the figure PNGs into --out."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--out', required=True, help='output directory')
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for fn in (figure3, figure4):
        print(f'wrote {fn(out)}')


if __name__ == '__main__':
    main()
