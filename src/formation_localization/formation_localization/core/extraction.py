"""Line segments and corner points from one laser scan, with first-order covariances.

Pipeline (all in the robot frame, laser at ``mount`` = [x, y, yaw] in base_link):
  1. beams -> points; beams that are NaN/inf, below range_min or at/above range_max
     (no return) are dropped;
  2. breakpoints on range jumps (adaptive breakpoint detector, Borges & Aldon 2004:
     d_max = r sin(dphi) / sin(lambda - dphi) + k sigma) and on dropped beams;
  3. split (all segments of a level at once) while a point is beyond
     max(split_threshold, split_sigma_factor * sigma_i) from the chord or the line fit
     fails a residual chi2 test, at the index where two lines fit best; boundaries
     then moved to where the two fitted lines explain the points best;
  4. total-least-squares fit per segment; segments with too few points, too short or
     with a residual far above the range noise are discarded (clutter, people);
  5. merge of consecutive collinear survivors (across occlusion gaps up to
     merge_max_gap), refit;
  6. corners: intersections of consecutive lines meeting at a large angle whose
     facing end points are close.

Covariances: range noise sigma_i = max(range_sigma, range_sigma_relative * r_i) along
each beam, i.e. sigma_i |u_i . n| across the line; propagated to (rho, alpha) to first
order (FACTS: var alpha = sigma^2 / S_ss, var rho = sigma^2 (1/N + s_mean^2 / S_ss),
cov = sigma^2 s_mean / S_ss for equal sigmas, s = p . [-sin alpha, cos alpha]), and from
two lines to their intersection by the Jacobian of the 2x2 solve.
numpy only: no rclpy / formation_msgs here.
"""
from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import dataclass, field, fields
from statistics import NormalDist

import numpy as np

from formation_localization.core.features import LINE, POINT, FeatureSet

MAX_SPLIT_LEVELS = 64  # safety bound on split iterations [-]


@dataclass(frozen=True)
class ExtractionParams:
    """Tuning of the extractor; lengths [m], angles [rad]."""

    range_sigma: float = 0.005  # range noise 1 sigma floor [m] (SICK LMS-200, FACTS)
    range_sigma_relative: float = 0.0  # range noise proportional part [-] (Hokuyo ~0.01)
    range_bias_sigma: float = 0.0  # 1 sigma of a range offset common to all beams of a scan [m]
    split_threshold: float = 0.03  # max point-to-chord distance inside a segment [m]
    split_sigma_factor: float = 4.0  # the split threshold is at least this many sigma [-]
    min_points: int = 8  # fewest points of a line [-]
    min_length: float = 0.4  # shortest line [m]
    break_angle: float = math.radians(10.0)  # lambda of the adaptive breakpoint detector [rad]
    break_sigma_factor: float = 3.0  # noise margin of the breakpoint distance [-]
    max_beam_gap: int = 3  # more consecutive invalid beams than this always break a segment [-]
    max_residual_ratio: float = 3.0  # RMS residual / RMS range sigma above which a fit is clutter [-]
    fit_confidence: float = 0.999  # a segment whose residual chi2 exceeds this quantile is split [-]
    residual_floor: float = 0.002  # added (in quadrature) to the residual sigma in that test [m]
    merge_max_gap: float = 0.5  # largest gap bridged when merging collinear segments (< a door) [m]
    extract_corners: bool = True  # also return corner points
    corner_min_angle: float = math.radians(60.0)  # smallest angle between the lines of a corner [rad]
    corner_max_gap: float = 0.3  # largest distance from a corner to either line's end point [m]
    mount: tuple[float, float, float] = field(default=(0.0, 0.0, 0.0))  # laser pose in base_link [m, m, rad]

    def validate(self) -> None:
        """Raise ValueError naming the first invalid field."""
        for f in fields(self):
            value = getattr(self, f.name)
            values = value if isinstance(value, tuple) else (value,)
            if not all(isinstance(v, (bool, int, float)) and math.isfinite(float(v)) for v in values):
                raise ValueError(f'{f.name} must be finite, got {value!r}')
        if len(self.mount) != 3:
            raise ValueError(f'mount must be [x, y, yaw], got {self.mount!r}')
        if self.range_sigma <= 0.0:
            raise ValueError(f'range_sigma must be > 0 m, got {self.range_sigma}')
        positive = ('split_threshold', 'split_sigma_factor', 'min_length', 'break_sigma_factor',
                    'max_residual_ratio', 'corner_max_gap')
        for name in positive:
            if getattr(self, name) <= 0.0:
                raise ValueError(f'{name} must be > 0, got {getattr(self, name)}')
        if not 0.5 < self.fit_confidence < 1.0:
            raise ValueError(f'fit_confidence must be in (0.5, 1), got {self.fit_confidence}')
        for name in ('range_sigma_relative', 'range_bias_sigma', 'merge_max_gap', 'residual_floor'):
            if getattr(self, name) < 0.0:
                raise ValueError(f'{name} must be >= 0, got {getattr(self, name)}')
        if int(self.min_points) != self.min_points or self.min_points < 3:
            raise ValueError(f'min_points must be an integer >= 3, got {self.min_points}')
        if int(self.max_beam_gap) != self.max_beam_gap or self.max_beam_gap < 0:
            raise ValueError(f'max_beam_gap must be an integer >= 0, got {self.max_beam_gap}')
        if not 0.0 < self.break_angle < math.pi / 2:
            raise ValueError(f'break_angle must be in (0, pi/2) rad, got {self.break_angle}')
        if not 0.0 < self.corner_min_angle <= math.pi / 2:
            raise ValueError(f'corner_min_angle must be in (0, pi/2] rad, got {self.corner_min_angle}')


def validate_scan(n_ranges: int, angle_min: float, angle_max: float, angle_increment: float,
                  range_min: float, range_max: float) -> None:
    """Raise ValueError naming what makes a LaserScan's geometry unusable."""
    for name, value in (('angle_min', angle_min), ('angle_max', angle_max),
                        ('angle_increment', angle_increment), ('range_min', range_min),
                        ('range_max', range_max)):
        if not math.isfinite(value):
            raise ValueError(f'{name} is not finite ({value})')
    if angle_increment == 0.0:
        raise ValueError('angle_increment is zero')
    if range_max <= 0.0 or range_min < 0.0 or range_min >= range_max:
        raise ValueError(f'range limits invalid (range_min {range_min}, range_max {range_max})')
    if n_ranges < 2:
        raise ValueError(f'scan has {n_ranges} ranges')
    # LaserScan convention: angle_max = angle_min + (n - 1) * angle_increment (half a beam slack).
    implied_max = angle_min + (n_ranges - 1) * angle_increment
    if abs(implied_max - angle_max) > 0.5 * abs(angle_increment) + 1e-9:
        expected = int(round((angle_max - angle_min) / angle_increment)) + 1
        raise ValueError(f'{n_ranges} ranges inconsistent with angles (expected {expected})')


def scan_points(ranges: np.ndarray, angle_min: float, angle_increment: float, range_min: float,
                range_max: float, params: ExtractionParams) -> tuple[np.ndarray, ...]:
    """Return (beam index (m,), points (m, 2), beam unit vectors (m, 2), range sigma (m,)) of valid beams."""
    r = np.asarray(ranges, dtype=float).reshape(-1)
    with np.errstate(invalid='ignore'):
        valid = np.isfinite(r) & (r >= range_min) & (r < range_max)
    index = np.flatnonzero(valid)
    r = r[index]
    phi = angle_min + index * angle_increment + params.mount[2]
    u = np.stack((np.cos(phi), np.sin(phi)), axis=1)
    points = r[:, None] * u + np.asarray(params.mount[:2], dtype=float)
    sigma = np.maximum(params.range_sigma, params.range_sigma_relative * r)
    return index, points, u, sigma


def breakpoint_segments(index: np.ndarray, points: np.ndarray, sigma: np.ndarray,
                        angle_increment: float, params: ExtractionParams) -> tuple[np.ndarray, np.ndarray]:
    """Return (start, stop) (k,) of runs of consecutive valid beams without a range jump."""
    m = index.size
    if m == 0:
        return np.zeros(0, dtype=int), np.zeros(0, dtype=int)
    gap = np.diff(index)
    dphi = gap * abs(angle_increment)
    ranges = np.linalg.norm(points - np.asarray(params.mount[:2]), axis=1)
    step = np.linalg.norm(np.diff(points, axis=0), axis=1)
    with np.errstate(divide='ignore', invalid='ignore'):
        d_max = np.where(dphi < params.break_angle,
                         ranges[:-1] * np.sin(dphi) / np.sin(params.break_angle - dphi), np.inf)
    d_max = d_max + params.break_sigma_factor * (sigma[:-1] + sigma[1:])
    breaks = np.flatnonzero((gap > params.max_beam_gap + 1) | (step > d_max)) + 1
    start = np.concatenate(([0], breaks))
    stop = np.concatenate((breaks, [m]))
    return start, stop


def _ranges_to_indices(start: np.ndarray, stop: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return (point indices, segment id per point, offsets) of the concatenated ranges."""
    lengths = stop - start
    offsets = np.cumsum(lengths) - lengths
    pts = np.arange(int(lengths.sum())) - np.repeat(offsets - start, lengths)
    return pts, np.repeat(np.arange(start.size), lengths), offsets


def _scatter_sse(n: np.ndarray, sx: np.ndarray, sy: np.ndarray, sxx: np.ndarray, sxy: np.ndarray,
                 syy: np.ndarray) -> np.ndarray:
    """Return the total-least-squares residual sum of squares of point sets given by their sums."""
    with np.errstate(divide='ignore', invalid='ignore'):
        cxx = sxx - sx * sx / n
        cyy = syy - sy * sy / n
        cxy = sxy - sx * sy / n
    return np.maximum(0.5 * (cxx + cyy) - np.sqrt((0.5 * (cxx - cyy)) ** 2 + cxy ** 2), 0.0)


def _best_two_line_split(points: np.ndarray, pts: np.ndarray, seg: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Return, per segment, the local index m minimising SSE(first m points) + SSE(the rest).

    Prefix sums make every candidate split O(1): one pass over all points of all segments.
    """
    p = points[pts]
    moments = np.column_stack((np.ones(pts.size), p[:, 0], p[:, 1], p[:, 0] ** 2, p[:, 0] * p[:, 1], p[:, 1] ** 2))
    csum = np.vstack((np.zeros((1, 6)), np.cumsum(moments, axis=0)))
    local = np.arange(pts.size) - offsets[seg]       # m: the left piece is the first m points
    lengths = np.diff(np.append(offsets, pts.size))
    left = csum[:-1] - csum[offsets[seg]]
    total = csum[offsets + lengths] - csum[offsets]
    right = total[seg] - left
    sse = _scatter_sse(*left.T) + _scatter_sse(*right.T)
    valid = (local >= 2) & (local <= lengths[seg] - 2)
    sse = np.where(valid, sse, np.inf)
    best = np.minimum.reduceat(sse, offsets)
    at = np.flatnonzero((sse == best[seg]) & valid)  # candidate splits at their segment's least SSE
    first = np.ones(at.size, dtype=bool)  # seg is sorted: the first candidate of each segment
    first[1:] = seg[at[1:]] != seg[at[:-1]]
    first_seg = seg[at[first]]
    m = np.zeros(offsets.size, dtype=int)
    m[first_seg] = local[at[first]]
    # A segment too short for two pieces of two points: split in the middle (pieces get dropped).
    no_split = np.ones(offsets.size, dtype=bool)
    no_split[first_seg] = False
    m[no_split] = lengths[no_split] // 2
    return m


def split_segments(points: np.ndarray, u: np.ndarray, sigma: np.ndarray, threshold: np.ndarray,
                   start: np.ndarray, stop: np.ndarray, params: ExtractionParams) -> tuple[np.ndarray, np.ndarray]:
    """Split ranges in two where two lines fit best, until each piece is one line.

    A segment is split while a point lies beyond its ``threshold`` (m,) from the chord
    (iterative end-point fit test) or its line fit fails the residual chi2 test (a gentle
    bend hidden in the noise). The split index minimises the two pieces' total
    least-squares residuals (a noisy farthest-from-chord point would misplace a shallow
    bend). All segments of one level are processed together; returns sorted (start, stop)
    of the pieces with at least ``min_points`` points.
    """
    min_points = int(params.min_points)
    z = NormalDist().inv_cdf(params.fit_confidence)
    done_start, done_stop = [], []
    keep = stop - start >= min_points
    start, stop = start[keep], stop[keep]
    for _ in range(MAX_SPLIT_LEVELS):
        if start.size == 0:
            break
        pts, seg, offsets = _ranges_to_indices(start, stop)
        p0, p1 = points[start], points[stop - 1]
        chord = p1 - p0
        norm = np.linalg.norm(chord, axis=1)
        normal = np.stack((-chord[:, 1], chord[:, 0]), axis=1) / np.maximum(norm, 1e-12)[:, None]
        rel = points[pts] - p0[seg]
        dist = np.where(norm[seg] > 1e-9, np.abs(np.einsum('ij,ij->i', rel, normal[seg])),
                        np.linalg.norm(rel, axis=1))
        ratio = dist / threshold[pts]
        seg_max = np.maximum.reduceat(ratio, offsets)
        chi2, n_points = straight_line_chi2(points, u, sigma, pts, seg, offsets, params.residual_floor)
        split = (seg_max > 1.0) | ~chi2_fits(chi2, n_points, z)
        done_start.append(start[~split])
        done_stop.append(stop[~split])
        if not split.any():
            start, stop = start[:0], stop[:0]
            break
        s_pts, s_seg, s_offsets = _ranges_to_indices(start[split], stop[split])  # only the pieces to split
        k = start[split] + _best_two_line_split(points, s_pts, s_seg, s_offsets)
        s, e = start[split], stop[split]
        start = np.concatenate((s, k))
        stop = np.concatenate((k, e))
        keep = stop - start >= min_points
        start, stop = start[keep], stop[keep]
    if start.size:  # level bound hit: keep the pieces as they are
        done_start.append(start)
        done_stop.append(stop)
    start = np.concatenate(done_start) if done_start else np.zeros(0, dtype=int)
    stop = np.concatenate(done_stop) if done_stop else np.zeros(0, dtype=int)
    order = np.argsort(start)
    return start[order], stop[order]


@dataclass
class LineFits:
    """k total-least-squares fits: rho, alpha (k,), covariances (k, 2, 2), endpoints (k, 4), stats.

    ``bias_gain`` (k, 2): d[rho, alpha] / d(common range offset), for correlations between lines.
    """

    rho: np.ndarray
    alpha: np.ndarray
    covariances: np.ndarray
    endpoints: np.ndarray
    length: np.ndarray
    n_points: np.ndarray
    rms_residual: np.ndarray
    rms_sigma: np.ndarray
    max_ratio: np.ndarray
    bias_gain: np.ndarray
    chi2: np.ndarray

    def fits_well(self, z: float) -> np.ndarray:
        """Return (k,) True where chi2 is below its quantile for normal quantile z (Wilson-Hilferty)."""
        return chi2_fits(self.chi2, self.n_points, z)


def chi2_fits(chi2: np.ndarray, n_points: np.ndarray, z: float) -> np.ndarray:
    """Return (k,) True where chi2 of n_points residuals (dof n - 2) is below its normal-quantile-z bound."""
    dof = np.maximum(n_points - 2, 1).astype(float)
    limit = dof * (1.0 - 2.0 / (9.0 * dof) + z * np.sqrt(2.0 / (9.0 * dof))) ** 3
    return chi2 <= limit


def _normal_form(p: np.ndarray, seg: np.ndarray, offsets: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Return (n points, rho >= 0, alpha in (-pi, pi], unit normal (k, 2)) of each group's TLS line."""
    n = np.diff(np.append(offsets, p.shape[0]))
    mean = np.add.reduceat(p, offsets, axis=0) / n[:, None]
    d = p - mean[seg]
    sxx = np.add.reduceat(d[:, 0] ** 2, offsets)
    syy = np.add.reduceat(d[:, 1] ** 2, offsets)
    sxy = np.add.reduceat(d[:, 0] * d[:, 1], offsets)
    alpha = 0.5 * np.arctan2(-2.0 * sxy, syy - sxx)
    rho = mean[:, 0] * np.cos(alpha) + mean[:, 1] * np.sin(alpha)
    flip = rho < 0.0
    rho = np.abs(rho)
    alpha = np.where(flip, alpha + np.pi, alpha)
    alpha = np.pi - np.mod(np.pi - alpha, 2.0 * np.pi)  # wrap to (-pi, pi]
    return n, rho, alpha, np.stack((np.cos(alpha), np.sin(alpha)), axis=1)


def _residual_chi2(p: np.ndarray, u: np.ndarray, sigma: np.ndarray, pts: np.ndarray, seg: np.ndarray,
                   offsets: np.ndarray, rho: np.ndarray, normal: np.ndarray, residual_floor: float
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Return (incidence u.n, variance across the line, residual (P,), chi2 (k,)) of points p (P, 2)."""
    incidence = np.einsum('ij,ij->i', u[pts], normal[seg])
    var_perp = (sigma[pts] * incidence) ** 2
    residual = np.einsum('ij,ij->i', p, normal[seg]) - rho[seg]
    chi2 = np.add.reduceat(residual ** 2 / (var_perp + residual_floor ** 2 + 1e-18), offsets)
    return incidence, var_perp, residual, chi2


def straight_line_chi2(points: np.ndarray, u: np.ndarray, sigma: np.ndarray, pts: np.ndarray, seg: np.ndarray,
                       offsets: np.ndarray, residual_floor: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Return (chi2, n points) per group of fit_lines' straight-line test, without its covariances.

    split_segments needs only this at every level (half of fit_lines' work, measured).
    """
    p = points[pts]
    n, rho, _, normal = _normal_form(p, seg, offsets)
    return _residual_chi2(p, u, sigma, pts, seg, offsets, rho, normal, residual_floor)[3], n


def fit_lines(points: np.ndarray, u: np.ndarray, sigma: np.ndarray, threshold: np.ndarray,
              pts: np.ndarray, seg: np.ndarray, offsets: np.ndarray, bias_sigma: float = 0.0,
              residual_floor: float = 0.0) -> LineFits:
    """Fit a line by total least squares to each group of points; first-order covariance from range noise.

    ``pts`` (P,) concatenates the point indices of k segments, ``seg`` (P,) their segment
    id, ``offsets`` (k,) where each starts. alpha = 1/2 atan2(-2 Sxy, Syy - Sxx),
    rho = x_mean cos alpha + y_mean sin alpha, normalised to rho >= 0.
    Covariance: with delta_i the noise across the line (variance sigma_i^2 (u_i . n)^2),
    d alpha = -sum (s_i - s_mean) delta_i / S_ss and d rho = mean(delta) + s_mean d alpha.
    A range offset b common to all beams (1 sigma ``bias_sigma``) moves point i by
    b (u_i . n) across the line: it adds bias_sigma^2 g g^T with g = sum_i [b_i, a_i] (u_i . n).
    chi2 = sum_i d_i^2 / (var_perp_i + residual_floor^2) tests the straight-line hypothesis.
    """
    p = points[pts]
    n, rho, alpha, normal = _normal_form(p, seg, offsets)
    tangent = np.stack((-normal[:, 1], normal[:, 0]), axis=1)
    s = np.einsum('ij,ij->i', p, tangent[seg])
    s_mean = np.add.reduceat(s, offsets) / n
    ds = s - s_mean[seg]
    s_ss = np.add.reduceat(ds ** 2, offsets)
    incidence, var_perp, residual, chi2 = _residual_chi2(p, u, sigma, pts, seg, offsets, rho, normal, residual_floor)
    a = -ds / s_ss[seg]
    b = 1.0 / n[seg] + s_mean[seg] * a
    cov = np.empty((n.size, 2, 2))
    cov[:, 0, 0] = np.add.reduceat(b * b * var_perp, offsets)
    cov[:, 1, 1] = np.add.reduceat(a * a * var_perp, offsets)
    cov[:, 0, 1] = cov[:, 1, 0] = np.add.reduceat(a * b * var_perp, offsets)
    gain = np.stack((np.add.reduceat(b * incidence, offsets), np.add.reduceat(a * incidence, offsets)), axis=1)
    cov += bias_sigma ** 2 * gain[:, :, None] * gain[:, None, :]
    rms_residual = np.sqrt(np.add.reduceat(residual ** 2, offsets) / n)
    rms_sigma = np.sqrt(np.add.reduceat(sigma[pts] ** 2, offsets) / n)
    max_ratio = np.maximum.reduceat(np.abs(residual) / threshold[pts], offsets)
    last = np.append(offsets[1:], pts.size) - 1
    foot = rho[:, None] * normal
    e0 = foot + s[offsets, None] * tangent
    e1 = foot + s[last, None] * tangent
    return LineFits(rho, alpha, cov, np.concatenate((e0, e1), axis=1), np.abs(s[last] - s[offsets]),
                    n, rms_residual, rms_sigma, max_ratio, gain, chi2)


def _fit_groups(groups: list[np.ndarray], points: np.ndarray, u: np.ndarray, sigma: np.ndarray,
                threshold: np.ndarray, bias_sigma: float = 0.0, residual_floor: float = 0.0) -> LineFits:
    """Fit one line to each index array of ``groups``."""
    lengths = np.array([g.size for g in groups])
    offsets = np.cumsum(lengths) - lengths
    return fit_lines(points, u, sigma, threshold, np.concatenate(groups),
                     np.repeat(np.arange(len(groups)), lengths), offsets, bias_sigma, residual_floor)


def refine_boundaries(points: np.ndarray, cluster: np.ndarray, start: np.ndarray, stop: np.ndarray,
                      fits: LineFits, window: int) -> tuple[np.ndarray, np.ndarray]:
    """Move each split boundary between touching pieces to where the two fitted lines explain the points best.

    The farthest-from-chord point is a noisy estimate of a shallow bend's vertex; a few
    points of the neighbouring line would bias the fit. For each boundary, the split
    index m in a window of ``window`` points either side minimises
    sum_{j<m} d_A(j)^2 + sum_{j>=m} d_B(j)^2 (perpendicular distances to lines A and B).
    Boundaries at a range jump (different ``cluster`` (m,) ids) are left alone.
    """
    start, stop = start.copy(), stop.copy()
    normal = np.stack((np.cos(fits.alpha), np.sin(fits.alpha)), axis=1)
    touching = (start[1:] - stop[:-1] <= 1) & (cluster[stop[:-1] - 1] == cluster[start[1:]])
    for i in np.flatnonzero(touching):
        lo, hi = max(start[i] + 2, stop[i] - window), min(stop[i + 1] - 2, start[i + 1] + window)
        if hi <= lo:
            continue
        cand = points[lo:hi]
        da = (cand @ normal[i] - fits.rho[i]) ** 2
        db = (cand @ normal[i + 1] - fits.rho[i + 1]) ** 2
        # cost[m] for boundary before cand[m], m = 0..len: A takes cand[:m], B takes cand[m:].
        cost = np.concatenate(([0.0], np.cumsum(da))) + np.concatenate((np.cumsum(db[::-1])[::-1], [0.0]))
        m = lo + int(np.argmin(cost))
        stop[i], start[i + 1] = m, m
    return start, stop


def merge_collinear(groups: list[np.ndarray], points: np.ndarray, u: np.ndarray, sigma: np.ndarray,
                    threshold: np.ndarray, params: ExtractionParams) -> list[np.ndarray]:
    """Merge consecutive groups whose joint fit keeps every point within its threshold and passes chi2."""
    if not groups:
        return groups
    z = NormalDist().inv_cdf(params.fit_confidence)
    merged = [groups[0]]
    for group in groups[1:]:
        current = merged[-1]
        gap = float(np.linalg.norm(points[group[0]] - points[current[-1]]))
        if gap <= params.merge_max_gap:
            joint = np.concatenate((current, group))
            fit = _fit_groups([joint], points, u, sigma, threshold, 0.0, params.residual_floor)
            if fit.max_ratio[0] <= 1.0 and fit.fits_well(z)[0]:
                merged[-1] = joint
                continue
        merged.append(group)
    return merged


def line_intersections(rho: np.ndarray, alpha: np.ndarray, cov_a: np.ndarray,
                       rho_b: np.ndarray, alpha_b: np.ndarray, cov_b: np.ndarray,
                       cov_ab: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Return intersection points (k, 2) of line pairs and their covariances (k, 2, 2).

    A p = r with rows [cos a_i, sin a_i]; dp = A^-1 [d rho_1 - s_1 d alpha_1, d rho_2 - s_2 d alpha_2]
    with s_i = p . [-sin a_i, cos a_i]. ``cov_ab`` (k, 2, 2): cross covariance of the two lines
    (zero when they share no error source; a common range offset correlates them).
    """
    c1, s1, c2, s2 = np.cos(alpha), np.sin(alpha), np.cos(alpha_b), np.sin(alpha_b)
    det = c1 * s2 - s1 * c2
    inv = np.stack((np.stack((s2, -s1), axis=1), np.stack((-c2, c1), axis=1)), axis=1) / det[:, None, None]
    p = np.einsum('kij,kj->ki', inv, np.stack((rho, rho_b), axis=1))
    along1 = -s1 * p[:, 0] + c1 * p[:, 1]
    along2 = -s2 * p[:, 0] + c2 * p[:, 1]
    j1 = inv[:, :, 0:1] * np.stack((np.ones_like(along1), -along1), axis=1)[:, None, :]
    j2 = inv[:, :, 1:2] * np.stack((np.ones_like(along2), -along2), axis=1)[:, None, :]
    cov = j1 @ cov_a @ np.swapaxes(j1, 1, 2) + j2 @ cov_b @ np.swapaxes(j2, 1, 2)
    if cov_ab is not None:
        cross = j1 @ cov_ab @ np.swapaxes(j2, 1, 2)
        cov = cov + cross + np.swapaxes(cross, 1, 2)
    return p, 0.5 * (cov + np.swapaxes(cov, 1, 2))


def find_corners(lines: LineFits, params: ExtractionParams) -> tuple[np.ndarray, np.ndarray]:
    """Return corner points (c, 2) and covariances (c, 2, 2) of consecutive lines meeting at a large angle."""
    if lines.rho.size < 2:
        return np.zeros((0, 2)), np.zeros((0, 2, 2))
    diff = np.abs(np.pi - np.mod(np.pi - (lines.alpha[1:] - lines.alpha[:-1]), 2.0 * np.pi))
    acute = np.minimum(diff, np.pi - diff)
    end_a, start_b = lines.endpoints[:-1, 2:], lines.endpoints[1:, :2]
    near = np.linalg.norm(end_a - start_b, axis=1) <= params.corner_max_gap
    cand = np.flatnonzero((acute >= params.corner_min_angle) & near)
    if cand.size == 0:
        return np.zeros((0, 2)), np.zeros((0, 2, 2))
    cross = params.range_bias_sigma ** 2 * lines.bias_gain[cand, :, None] * lines.bias_gain[cand + 1, None, :]
    p, cov = line_intersections(lines.rho[cand], lines.alpha[cand], lines.covariances[cand],
                                lines.rho[cand + 1], lines.alpha[cand + 1], lines.covariances[cand + 1], cross)
    ok = (np.linalg.norm(p - end_a[cand], axis=1) <= params.corner_max_gap) & \
        (np.linalg.norm(p - start_b[cand], axis=1) <= params.corner_max_gap)
    return p[ok], cov[ok]


def extract_features(ranges: np.ndarray, angle_min: float, angle_increment: float, range_min: float,
                     range_max: float, params: ExtractionParams) -> FeatureSet:
    """Return lines (then corners) seen in one scan, in the robot frame, each with its 2x2 covariance."""
    index, points, u, sigma = scan_points(ranges, angle_min, angle_increment, range_min, range_max, params)
    if index.size < params.min_points:
        return FeatureSet.empty()
    threshold = np.maximum(params.split_threshold, params.split_sigma_factor * sigma)
    run_start, run_stop = breakpoint_segments(index, points, sigma, angle_increment, params)
    start, stop = split_segments(points, u, sigma, threshold, run_start, run_stop, params)
    if start.size == 0:
        return FeatureSet.empty()
    pts, seg, offsets = _ranges_to_indices(start, stop)
    fits = fit_lines(points, u, sigma, threshold, pts, seg, offsets)
    run_id = np.zeros(points.shape[0], dtype=int)
    run_id[run_start[1:]] = 1
    start, stop = refine_boundaries(points, np.cumsum(run_id), start, stop, fits, params.min_points)
    pts, seg, offsets = _ranges_to_indices(start, stop)
    fits = fit_lines(points, u, sigma, threshold, pts, seg, offsets)
    good = (fits.length >= params.min_length) & \
        (fits.rms_residual <= params.max_residual_ratio * fits.rms_sigma)
    groups = [np.arange(a, b) for a, b, g in zip(start, stop, good) if g]
    groups = merge_collinear(groups, points, u, sigma, threshold, params)
    if not groups:
        return FeatureSet.empty()
    lines = _fit_groups(groups, points, u, sigma, threshold, params.range_bias_sigma)
    k = lines.rho.size
    corners, corner_cov = (find_corners(lines, params) if params.extract_corners
                           else (np.zeros((0, 2)), np.zeros((0, 2, 2))))
    c = corners.shape[0]
    features = FeatureSet(
        types=np.concatenate((np.full(k, LINE), np.full(c, POINT))),
        params=np.concatenate((np.stack((lines.rho, lines.alpha), axis=1), corners)),
        covariances=np.concatenate((lines.covariances, corner_cov)),
        endpoints=np.concatenate((lines.endpoints, np.zeros((c, 4)))),
    )
    return features.subset(well_conditioned(features))


def well_conditioned(features: FeatureSet) -> np.ndarray:
    """Return a mask (n,) of features with finite values and a positive definite covariance."""
    cov = features.covariances
    finite = np.isfinite(features.params).all(axis=1) & np.isfinite(cov).all(axis=(1, 2)) & \
        np.isfinite(features.endpoints).all(axis=1)
    det = cov[:, 0, 0] * cov[:, 1, 1] - cov[:, 0, 1] ** 2
    with np.errstate(invalid='ignore'):
        return finite & (cov[:, 0, 0] > 0.0) & (det > 0.0)


def _benchmark_scan(n_beams: int, fov: float, range_max: float, sigma: float,
                    rng: np.random.Generator) -> tuple[np.ndarray, float, float]:
    """Return (ranges, angle_min, angle_increment) of a 10 m x 6 m room with two pillars and a person."""
    walls = np.array([[-3, -3, 7, -3], [7, -3, 7, 3], [7, 3, -3, 3], [-3, 3, -3, -3],
                      [2, 1, 2.5, 1], [2.5, 1, 2.5, 1.5], [2.5, 1.5, 2, 1.5], [2, 1.5, 2, 1],
                      [4, -1.5, 4.4, -1.1]], dtype=float)
    angle_min = -fov / 2
    inc = fov / (n_beams - 1)
    phi = angle_min + inc * np.arange(n_beams)
    d = np.stack((np.cos(phi), np.sin(phi)), axis=1)
    a, e = walls[:, :2], walls[:, 2:] - walls[:, :2]
    den = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]
    with np.errstate(divide='ignore', invalid='ignore'):
        t = (a[None, :, 0] * e[None, :, 1] - a[None, :, 1] * e[None, :, 0]) / den
        w = (a[None, :, 0] * d[:, None, 1] - a[None, :, 1] * d[:, None, 0]) / den
    t = np.where((t > 0) & (w >= 0) & (w <= 1), t, np.inf).min(axis=1)
    ranges = t + sigma * rng.standard_normal(n_beams)
    ranges[~np.isfinite(t) | (t >= range_max)] = range_max
    return ranges, angle_min, inc


def main(argv: list[str] | None = None) -> None:
    """Benchmark extraction time per scan for the SICK (361 beams) and Hokuyo (683 beams) geometries."""
    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument('--repeats', type=int, default=300)
    parser.add_argument('--out', default='extraction_benchmark.json')
    args = parser.parse_args(argv)
    rng = np.random.default_rng(0)
    cases = [('SICK LMS-200', 361, math.pi, 8.0, ExtractionParams(range_sigma=0.005)),
             ('Hokuyo URG-04LX', 683, math.radians(239.77), 5.6,
              ExtractionParams(range_sigma=0.01, range_sigma_relative=0.01))]
    rows = []
    for name, beams, fov, rmax, params in cases:
        scans = [_benchmark_scan(beams, fov, rmax, params.range_sigma, rng) for _ in range(20)]
        extract_features(*scans[0], 0.02, rmax, params)  # warm up
        times = []
        for i in range(args.repeats):
            ranges, amin, inc = scans[i % len(scans)]
            t0 = time.perf_counter()
            feats = extract_features(ranges, amin, inc, 0.02, rmax, params)
            times.append(time.perf_counter() - t0)
        ms = 1e3 * np.array(times)
        rows.append({'laser': name, 'beams': beams, 'features': len(feats), 'mean_ms': float(ms.mean()),
                     'median_ms': float(np.median(ms)), 'p95_ms': float(np.percentile(ms, 95)),
                     'max_ms': float(ms.max()), 'repeats': args.repeats})
    print(f"{'laser':<16} {'beams':>5} {'features':>8} {'mean ms':>8} {'median':>7} {'p95':>7} {'max':>7}")
    for r in rows:
        print(f"{r['laser']:<16} {r['beams']:>5} {r['features']:>8} {r['mean_ms']:>8.2f} "
              f"{r['median_ms']:>7.2f} {r['p95_ms']:>7.2f} {r['max_ms']:>7.2f}")
    with open(args.out, 'w', encoding='utf-8') as fh:
        json.dump(rows, fh, indent=2)


if __name__ == '__main__':
    main()
