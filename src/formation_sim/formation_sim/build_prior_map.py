"""Build the a-priori stochastic map of a world and save it as .npz (console script build_prior_map)."""
from __future__ import annotations

import argparse
import sys

import numpy as np

from formation_localization.core.features import LINE, save_map_npz

from formation_sim.core.prior_map import build_prior_map
from formation_sim.core.world import WorldError, load_world, resolve_world_path
from formation_sim.paths import data_dirs


def main(argv: list[str] | None = None) -> int:
    """Parse arguments, build the map, save it and print a one-line summary per feature band."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--world', required=True, help='world name (e.g. office_door) or path to a YAML file')
    parser.add_argument('--seed', type=int, default=1, help='seed of the map error draw')
    parser.add_argument('--out', required=True, help='output .npz file')
    parser.add_argument('--plot', default='', help='also write a PNG of map samples (paper Fig. 3a style)')
    args = parser.parse_args(argv)
    try:
        world = load_world(resolve_world_path(args.world, data_dirs('worlds')))
        result = build_prior_map(world, args.seed)
    except (WorldError, ValueError) as exc:
        print(f'build_prior_map: {exc}', file=sys.stderr)
        return 2
    source = f'formation_sim.build_prior_map world={world.name} seed={args.seed}'
    save_map_npz(args.out, result.stochastic_map, args.seed, source)
    f = result.stochastic_map.features
    std = np.sqrt(np.diagonal(result.stochastic_map.joint_covariance)).reshape(-1, 2)
    pos_std = np.where(f.types == LINE, std[:, 0], np.hypot(std[:, 0], std[:, 1]))
    near = result.mapped_distance <= 10.0
    far = result.mapped_distance >= 30.0
    print(f'{args.out}: {len(f)} features ({int((f.types == LINE).sum())} lines), seed {args.seed}; '
          f'position std near base (<=10 m) median {np.median(pos_std[near]) if near.any() else float("nan"):.3f} m, '
          f'far (>=30 m) median {np.median(pos_std[far]) if far.any() else float("nan"):.3f} m')
    if args.plot:
        plot_map_samples(args.plot, world, result.stochastic_map, samples=30, seed=args.seed)
        print(f'wrote {args.plot}')
    return 0


def plot_map_samples(path: str, world, stochastic_map, samples: int, seed: int) -> None:
    """Draw ``samples`` maps from N(estimate, joint covariance): sharp where certain, blurred where not."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    f = stochastic_map.features
    rng = np.random.default_rng(seed)
    draws = rng.multivariate_normal(f.params.reshape(-1), stochastic_map.joint_covariance, size=samples)
    fig, ax = plt.subplots(figsize=(8, 8))
    lines = np.flatnonzero(f.types == LINE)
    points = np.flatnonzero(f.types != LINE)
    for draw in draws.reshape(samples, -1, 2):
        rho, alpha = draw[lines, 0], draw[lines, 1]
        nrm = np.column_stack([np.cos(alpha), np.sin(alpha)])
        ends = f.endpoints[lines].reshape(-1, 2, 2)
        ends = ends - ((ends @ nrm[:, :, None])[..., 0] - rho[:, None])[..., None] * nrm[:, None, :]
        for e in ends:
            ax.plot(e[:, 0], e[:, 1], color='k', alpha=0.12, lw=0.8)
        ax.plot(draw[points, 0], draw[points, 1], '.', color='tab:red', alpha=0.2, ms=2)
    ax.plot(*world.base_frame[:2], 'b^', ms=9, label='base frame')
    ax.plot(*world.start[:2], 'go', ms=8, label='start')
    ax.plot(*world.goal, 'm*', ms=12, label='goal')
    for door in world.doors:
        seg = door.segment.reshape(2, 2)
        ax.plot(seg[:, 0], seg[:, 1], 'c--', lw=2, label=f'door {door.name}')
    ax.set_aspect('equal')
    ax.set_title(f'{world.name}: {samples} samples of the a-priori stochastic map')
    ax.legend(loc='best', fontsize=8)
    fig.savefig(path, dpi=110, bbox_inches='tight')
    plt.close(fig)


if __name__ == '__main__':
    sys.exit(main())
