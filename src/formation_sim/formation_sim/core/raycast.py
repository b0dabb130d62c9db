"""Vectorised 2-D ray casting against segments and discs, and laser range-finder models.

All beams of a scan meet all segments in one (beams x segments) broadcast; discs
(people, other robots) in one (beams x discs) broadcast. No per-beam Python loop.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

_EPS = 1e-12  # parallel-ray threshold on the 2-D cross product [m]


def cast_rays(origin: np.ndarray, angles: np.ndarray, segments: np.ndarray,
              centers: np.ndarray | None = None, radii: np.ndarray | None = None,
              max_range: float = np.inf) -> np.ndarray:
    """Return the distance [m] along each ray to the first hit (inf if none within max_range).

    origin (2,) [m]; angles (B,) world-frame beam directions [rad]; segments (S, 4)
    [x0, y0, x1, y1]; centers (C, 2), radii (C,) discs. Discs that contain the origin
    are ignored (the sensor's own body). Output shape (B,).
    """
    origin = np.asarray(origin, dtype=float)
    d = np.column_stack([np.cos(angles), np.sin(angles)])           # (B, 2)
    best = np.full(len(d), np.inf)
    segments = np.asarray(segments, dtype=float).reshape(-1, 4)
    if len(segments):
        a = segments[:, :2] - origin                                  # (S, 2)
        e = segments[:, 2:] - segments[:, :2]                         # (S, 2)
        denom = d[:, :1] * e[:, 1] - d[:, 1:] * e[:, 0]               # (B, S) d x e
        a_x_e = a[:, 0] * e[:, 1] - a[:, 1] * e[:, 0]                 # (S,)
        a_x_d = a[:, 0] * d[:, 1:] - a[:, 1] * d[:, :1]               # (B, S)
        with np.errstate(divide='ignore', invalid='ignore'):
            t = a_x_e / denom
            u = a_x_d / denom
        hit = (np.abs(denom) > _EPS) & (t >= 0.0) & (u >= 0.0) & (u <= 1.0)
        best = np.min(np.where(hit, t, np.inf), axis=1)
    if centers is not None and len(centers):
        oc = origin - np.asarray(centers, dtype=float)                # (C, 2)
        cc = np.einsum('ij,ij->i', oc, oc) - np.asarray(radii, dtype=float) ** 2  # (C,)
        b = d @ oc.T                                                  # (B, C)
        disc = b * b - cc
        with np.errstate(invalid='ignore'):
            t = -b - np.sqrt(disc)
        hit = (disc >= 0.0) & (t >= 0.0) & (cc > 0.0)
        best = np.minimum(best, np.min(np.where(hit, t, np.inf), axis=1))
    return np.where(best <= max_range, best, np.inf)


def segments_block(p0: np.ndarray, p1: np.ndarray, segments: np.ndarray, shrink: float = 1e-3) -> np.ndarray:
    """Return (N,) True where the open sight line p0->p1 crosses any of the (S, 4) segments.

    p0, p1 (N, 2) [m]; the last ``shrink`` [m] before p1 is excluded so a sight line that
    ends on a wall (a corner or a point on the wall itself) is not blocked by that wall.
    """
    p0 = np.asarray(p0, dtype=float).reshape(-1, 2)
    p1 = np.asarray(p1, dtype=float).reshape(-1, 2)
    segments = np.asarray(segments, dtype=float).reshape(-1, 4)
    if not len(segments) or not len(p0):
        return np.zeros(len(p0), dtype=bool)
    d = p1 - p0                                                       # (N, 2)
    length = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-12)
    t_max = np.maximum(0.0, 1.0 - shrink / length)                    # (N,)
    e = segments[:, 2:] - segments[:, :2]                             # (S, 2)
    a = segments[None, :, :2] - p0[:, None, :]                        # (N, S, 2)
    denom = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]
    with np.errstate(divide='ignore', invalid='ignore'):
        t = (a[..., 0] * e[None, :, 1] - a[..., 1] * e[None, :, 0]) / denom
        u = (a[..., 0] * d[:, None, 1] - a[..., 1] * d[:, None, 0]) / denom
    hit = (np.abs(denom) > _EPS) & (t > 1e-9) & (t < t_max[:, None]) & (u >= 0.0) & (u <= 1.0)
    return hit.any(axis=1)


@dataclass(frozen=True)
class LaserModel:
    """A 2-D laser range finder: geometry, range limits and noise (values in config/sim.yaml)."""

    name: str
    beams: int              # number of beams [-]
    angle_min: float        # first beam, relative to the sensor heading [rad]
    angle_increment: float  # [rad]
    range_min: float        # [m]
    range_max: float        # [m]
    sigma: float            # range noise 1-sigma at short range [m]
    sigma_rel: float        # range noise 1-sigma as a fraction of range beyond ``rel_from`` [-]
    rel_from: float         # range where the relative noise takes over [m]
    bias_max: float         # systematic error: per-sensor constant drawn in +-bias_max [m] (0 = off)
    rate: float             # scan rate [Hz]
    scan_time: float        # time to sweep one scan [s]

    @property
    def angles(self) -> np.ndarray:
        """Return the beam angles (beams,) relative to the sensor heading [rad]."""
        return self.angle_min + self.angle_increment * np.arange(self.beams)

    @property
    def angle_max(self) -> float:
        """Return the last beam angle [rad]."""
        return self.angle_min + self.angle_increment * (self.beams - 1)

    def noise_sigma(self, ranges: np.ndarray) -> np.ndarray:
        """Return the per-beam range noise 1-sigma [m] for true ranges (B,) [m]."""
        return np.where(ranges > self.rel_from, np.maximum(self.sigma, self.sigma_rel * ranges), self.sigma)


def laser_from_config(name: str, cfg: dict) -> LaserModel:
    """Build a LaserModel from a config mapping (fov_deg, beams, range_min, range_max, ...); ValueError."""
    try:
        fov = math.radians(float(cfg['fov_deg']))
        beams = int(cfg['beams'])
        model = LaserModel(name=name, beams=beams, angle_min=-0.5 * fov,
                           angle_increment=fov / (beams - 1),
                           range_min=float(cfg['range_min']), range_max=float(cfg['range_max']),
                           sigma=float(cfg['sigma']), sigma_rel=float(cfg.get('sigma_rel', 0.0)),
                           rel_from=float(cfg.get('rel_from', np.inf)),
                           bias_max=float(cfg.get('bias_max', 0.0)), rate=float(cfg['rate']),
                           scan_time=float(cfg.get('scan_time', 0.0)))
    except KeyError as exc:
        raise ValueError(f'laser {name}: missing {exc.args[0]}') from None
    except (TypeError, ValueError) as exc:
        raise ValueError(f'laser {name}: {exc}') from None
    values = [model.angle_increment, model.range_min, model.range_max, model.sigma, model.sigma_rel,
              model.bias_max, model.rate, model.scan_time]
    if beams < 2 or not all(math.isfinite(v) and v >= 0.0 for v in values) or model.rate <= 0.0 \
            or model.range_max <= model.range_min:
        raise ValueError(f'laser {name}: needs beams >= 2, finite non-negative values, rate > 0, '
                         f'range_max > range_min')
    return model


# Defaults (also in config/sim.yaml, with sources there).
SICK_LMS200 = LaserModel('sick_lms200', 361, -math.pi / 2, math.radians(0.5), 0.0, 8.0,
                         0.005, 0.0, np.inf, 0.015, 4.0, 0.0133)
HOKUYO_URG04LX = LaserModel('hokuyo_urg04lx', 683, -math.radians(0.3515625 * 341), math.radians(0.3515625),
                            0.02, 5.6, 0.01, 0.01, 1.0, 0.0, 4.0, 0.1)


def simulate_scan(model: LaserModel, pose: np.ndarray, segments: np.ndarray, centers: np.ndarray,
                  radii: np.ndarray, rng: np.random.Generator, bias: float = 0.0) -> np.ndarray:
    """Return one noisy scan (beams,) [m] from sensor pose [x, y, theta] (REP 117: +inf no return).

    Noise: N(0, noise_sigma(r)^2) per beam plus a constant ``bias`` [m]. True ranges below
    range_min read -inf; beyond range_max +inf.
    """
    true = cast_rays(pose[:2], pose[2] + model.angles, segments, centers, radii, max_range=np.inf)
    finite = np.isfinite(true)
    noisy = true.copy()
    noise = rng.standard_normal(model.beams)
    noisy[finite] = true[finite] + bias + model.noise_sigma(true[finite]) * noise[finite]
    out = np.where(noisy > model.range_max, np.inf, noisy)
    out = np.where(true < model.range_min, -np.inf, out)
    return out
