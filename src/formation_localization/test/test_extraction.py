"""Feature extractor: known walls, statistical consistency, corners, clutter and bad beams."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from formation_localization.core.extraction import (ExtractionParams, extract_features, line_intersections,
                                                    validate_scan)
from formation_localization.core.features import LINE, POINT, validate_feature_set

SICK_BEAMS = 361  # 0.5 deg over 180 deg
SICK_FOV = math.pi  # [rad]
SICK_RANGE_MAX = 8.0  # [m]
RANGE_MIN = 0.02  # [m]
SIGMA = 0.005  # SICK range noise [m]


def cast(walls: np.ndarray, angles: np.ndarray, range_max: float, origin=(0.0, 0.0),
         discs: np.ndarray | None = None) -> np.ndarray:
    """Return exact ranges (n,) of rays from ``origin`` at ``angles`` against segments (k, 4) and discs (d, 3)."""
    ox, oy = origin
    d = np.stack((np.cos(angles), np.sin(angles)), axis=1)
    best = np.full(angles.size, np.inf)
    if walls.size:
        a = walls[:, :2] - np.array([ox, oy])
        e = walls[:, 2:] - walls[:, :2]
        den = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]
        with np.errstate(divide='ignore', invalid='ignore'):
            t = (a[None, :, 0] * e[None, :, 1] - a[None, :, 1] * e[None, :, 0]) / den
            w = (a[None, :, 0] * d[:, None, 1] - a[None, :, 1] * d[:, None, 0]) / den
        best = np.minimum(best, np.where((t > 0) & (w >= 0) & (w <= 1), t, np.inf).min(axis=1))
    if discs is not None and discs.size:
        c = discs[:, :2] - np.array([ox, oy])
        proj = d @ c.T
        disc2 = proj ** 2 - (c ** 2).sum(axis=1)[None, :] + discs[None, :, 2] ** 2
        with np.errstate(invalid='ignore'):
            t = proj - np.sqrt(disc2)
        best = np.minimum(best, np.where((disc2 >= 0) & (t > 0), t, np.inf).min(axis=1))
    return np.where(best < range_max, best, range_max)


def noisy(exact: np.ndarray, sigma: np.ndarray | float, rng: np.random.Generator,
          range_max: float = SICK_RANGE_MAX, bias: float = 0.0) -> np.ndarray:
    """Return ranges with Gaussian noise (+ a common offset) on the hits; no-return beams stay at range_max."""
    sigma = np.broadcast_to(sigma, exact.shape)
    return np.where(exact < range_max, exact + bias + sigma * rng.standard_normal(exact.size), range_max)


def sick_angles() -> tuple[np.ndarray, float, float]:
    """Return (angles, angle_min, angle_increment) of a SICK LMS-200 at 0.5 deg."""
    inc = SICK_FOV / (SICK_BEAMS - 1)
    angle_min = -SICK_FOV / 2
    return angle_min + inc * np.arange(SICK_BEAMS), angle_min, inc


def line_of(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    """Return the true (rho, alpha) of the infinite line through two points."""
    alpha = math.atan2(x1 - x0, -(y1 - y0))
    rho = x0 * math.cos(alpha) + y0 * math.sin(alpha)
    if rho < 0:
        rho, alpha = -rho, alpha + math.pi
    return np.array([rho, math.atan2(math.sin(alpha), math.cos(alpha))])


def line_error(est: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Return [d rho, wrapped d alpha]."""
    da = (est[1] - truth[1] + math.pi) % (2 * math.pi) - math.pi
    return np.array([est[0] - truth[0], da])


def nearest_line(features, truth: np.ndarray) -> int:
    """Return the index of the extracted line closest to ``truth`` (or -1)."""
    lines = np.flatnonzero(features.types == LINE)
    if lines.size == 0:
        return -1
    cost = [np.abs(line_error(features.params[i], truth) * [1.0, 3.0]).sum() for i in lines]
    return int(lines[int(np.argmin(cost))])


def nees_bounds(dof_per_sample: int, samples: int, confidence: float = 0.99) -> tuple[float, float]:
    """Return two-sided bounds of the mean NEES over ``samples`` draws of a chi2(dof) variable."""
    tail = (1 - confidence) / 2
    total = dof_per_sample * samples
    return stats.chi2.ppf(tail, total) / samples, stats.chi2.ppf(1 - tail, total) / samples


def test_single_wall_recovered_within_tolerance():
    rng = np.random.default_rng(1)
    angles, amin, inc = sick_angles()
    wall = np.array([[3.0, -2.0, 1.0, 4.0]])
    truth = line_of(*wall[0])
    ranges = noisy(cast(wall, angles, SICK_RANGE_MAX), SIGMA, rng)
    feats = extract_features(ranges, amin, inc, RANGE_MIN, SICK_RANGE_MAX, ExtractionParams(range_sigma=SIGMA))
    validate_feature_set(feats)
    assert np.count_nonzero(feats.types == LINE) == 1
    err = line_error(feats.params[0], truth)
    assert abs(err[0]) < 0.01 and abs(err[1]) < math.radians(0.5)
    # End points: projections of the extreme hits, close to the true wall ends.
    ends = feats.endpoints[0].reshape(2, 2)
    true_ends = wall[0].reshape(2, 2)
    dist = np.linalg.norm(ends[:, None, :] - true_ends[None, :, :], axis=2).min(axis=1)
    assert np.all(dist < 0.1)  # within ~one beam spacing on the wall at 4 m


@pytest.mark.parametrize('wall, mount, sigma, sigma_rel, bias', [
    # Wall far from the foot of the perpendicular: strong rho-alpha correlation (tests its sign).
    ((3.0, 1.0, 3.0, 4.5), (0.0, 0.0, 0.0), SIGMA, 0.0, 0.0),
    ((-1.0, 2.5, 4.0, 1.0), (0.0, 0.0, 0.0), SIGMA, 0.0, 0.0),
    # Range-proportional (Hokuyo-like) noise and a laser mounted off the robot origin.
    ((2.0, -3.0, 2.5, 3.0), (0.2, -0.05, 0.1), 0.01, 0.01, 0.0),
    # A range offset common to the whole scan (SICK systematic error) dominates rho.
    ((3.0, 1.0, 3.0, 4.5), (0.0, 0.0, 0.0), SIGMA, 0.0, 0.015 / math.sqrt(3)),
])
def test_line_nees_consistent_with_covariance(wall, mount, sigma, sigma_rel, bias):
    """Mean NEES of (rho, alpha) over 500 scans inside the two-sided 99 % chi2(1000)/500 bounds."""
    rng = np.random.default_rng(7)
    angles, amin, inc = sick_angles()
    walls = np.array([wall])
    truth = line_of(*wall)
    # Cast from the laser: its pose in base_link is `mount`.
    exact = cast(walls, angles + mount[2], SICK_RANGE_MAX, origin=mount[:2])
    params = ExtractionParams(range_sigma=sigma, range_sigma_relative=sigma_rel, range_bias_sigma=bias,
                              mount=mount)
    runs = 500
    nees, errors, covs = [], [], []
    for _ in range(runs):
        ranges = noisy(exact, np.maximum(sigma, sigma_rel * exact), rng, bias=bias * rng.standard_normal())
        feats = extract_features(ranges, amin, inc, RANGE_MIN, SICK_RANGE_MAX, params)
        i = nearest_line(feats, truth)
        assert i >= 0
        e = line_error(feats.params[i], truth)
        nees.append(e @ np.linalg.solve(feats.covariances[i], e))
        errors.append(e)
        covs.append(feats.covariances[i])
    low, high = nees_bounds(2, runs, 0.99)
    assert low < np.mean(nees) < high, (np.mean(nees), low, high)
    # The sample rho-alpha covariance has the sign of the propagated one (the s convention).
    sample = np.cov(np.array(errors).T)
    predicted = np.mean(covs, axis=0)
    if abs(predicted[0, 1]) > 0.3 * math.sqrt(predicted[0, 0] * predicted[1, 1]):
        assert np.sign(sample[0, 1]) == np.sign(predicted[0, 1])


@pytest.mark.parametrize('bias', [0.0, 0.015 / math.sqrt(3)])
def test_l_junction_corner_found_and_consistent(bias):
    """Room corner at (3, 2): one corner point, NEES over 500 scans inside the 99 % bounds."""
    rng = np.random.default_rng(3)
    angles, amin, inc = sick_angles()
    walls = np.array([[3.0, -3.0, 3.0, 2.0], [3.0, 2.0, -2.0, 2.0]])
    corner = np.array([3.0, 2.0])
    exact = cast(walls, angles, SICK_RANGE_MAX)
    params = ExtractionParams(range_sigma=SIGMA, range_bias_sigma=bias)
    runs = 500
    nees = []
    for _ in range(runs):
        ranges = noisy(exact, SIGMA, rng, bias=bias * rng.standard_normal())
        feats = extract_features(ranges, amin, inc, RANGE_MIN,
                                 SICK_RANGE_MAX, params)
        points = np.flatnonzero(feats.types == POINT)
        assert points.size == 1 and np.count_nonzero(feats.types == LINE) == 2
        e = feats.params[points[0]] - corner
        assert np.linalg.norm(e) < 0.03 + 4 * bias
        nees.append(e @ np.linalg.solve(feats.covariances[points[0]], e))
    low, high = nees_bounds(2, runs, 0.99)
    assert low < np.mean(nees) < high, (np.mean(nees), low, high)


def test_no_corner_where_one_wall_occludes_another():
    angles, amin, inc = sick_angles()
    # A near wall ending at y = 0 in front of a far, perpendicular-ish wall: a jump, not a junction.
    walls = np.array([[2.0, -3.0, 2.0, 0.0], [5.0, 0.5, 0.0, 5.0]])
    feats = extract_features(cast(walls, angles, SICK_RANGE_MAX), amin, inc, RANGE_MIN, SICK_RANGE_MAX,
                             ExtractionParams(range_sigma=SIGMA))
    assert np.count_nonzero(feats.types == LINE) == 2
    assert np.count_nonzero(feats.types == POINT) == 0


def test_intersection_jacobian_matches_finite_differences():
    rho = np.array([2.0])
    alpha = np.array([0.3])
    rho_b, alpha_b = np.array([1.5]), np.array([1.9])
    eye = np.eye(2)[None]
    p0, _ = line_intersections(rho, alpha, eye, rho_b, alpha_b, eye)
    x = np.array([2.0, 0.3, 1.5, 1.9])
    h = 1e-6
    jac = np.zeros((2, 4))
    for k in range(4):
        dx = np.zeros(4)
        dx[k] = h
        pp, _ = line_intersections(*[np.array([v]) for v in (x + dx)[:2]], eye,
                                   *[np.array([v]) for v in (x + dx)[2:]], eye)
        pm, _ = line_intersections(*[np.array([v]) for v in (x - dx)[:2]], eye,
                                   *[np.array([v]) for v in (x - dx)[2:]], eye)
        jac[:, k] = (pp[0] - pm[0]) / (2 * h)
    ca = np.diag([0.01, 0.002])
    cb = np.diag([0.02, 0.004])
    _, cov = line_intersections(rho, alpha, ca[None], rho_b, alpha_b, cb[None])
    full = np.zeros((4, 4))
    full[:2, :2], full[2:, 2:] = ca, cb
    np.testing.assert_allclose(cov[0], jac @ full @ jac.T, rtol=1e-6, atol=1e-12)
    # The point lies on both lines.
    assert abs(p0[0, 0] * math.cos(0.3) + p0[0, 1] * math.sin(0.3) - 2.0) < 1e-12
    assert abs(p0[0, 0] * math.cos(1.9) + p0[0, 1] * math.sin(1.9) - 1.5) < 1e-12


def test_no_lines_from_isolated_clutter_and_people():
    """Scattered returns and people (discs) in open space: no line, no corner."""
    rng = np.random.default_rng(11)
    angles, amin, inc = sick_angles()
    params = ExtractionParams(range_sigma=SIGMA)
    for _ in range(50):
        people = np.column_stack((rng.uniform(0.8, 5.0, 4), rng.uniform(-4.0, 4.0, 4), rng.uniform(0.15, 0.3, 4)))
        ranges = cast(np.zeros((0, 4)), angles, SICK_RANGE_MAX, discs=people)
        hit = ranges < SICK_RANGE_MAX
        ranges[hit] += SIGMA * rng.standard_normal(np.count_nonzero(hit))
        isolated = rng.choice(SICK_BEAMS, 15, replace=False)
        ranges[isolated] = rng.uniform(0.5, 7.5, 15)
        feats = extract_features(ranges, amin, inc, RANGE_MIN, SICK_RANGE_MAX, params)
        assert len(feats) == 0, feats.params


def test_person_in_front_of_wall_leaves_one_wall_line():
    rng = np.random.default_rng(5)
    angles, amin, inc = sick_angles()
    walls = np.array([[4.0, -4.0, 4.0, 4.0]])
    person = np.array([[3.5, 0.3, 0.2]])  # its shadow on the wall (~0.45 m) is below merge_max_gap
    ranges = noisy(cast(walls, angles, SICK_RANGE_MAX, discs=person), SIGMA, rng)
    feats = extract_features(ranges, amin, inc, RANGE_MIN, SICK_RANGE_MAX, ExtractionParams(range_sigma=SIGMA))
    assert np.count_nonzero(feats.types == LINE) == 1  # the two wall pieces are merged
    assert np.all(np.abs(line_error(feats.params[0], line_of(*walls[0]))) < [0.01, 0.01])


def test_invalid_beams_are_ignored():
    rng = np.random.default_rng(2)
    angles, amin, inc = sick_angles()
    walls = np.array([[3.0, -3.0, 3.0, 3.0]])
    ranges = noisy(cast(walls, angles, SICK_RANGE_MAX), SIGMA, rng)
    ranges[::10] = np.nan
    ranges[5::17] = np.inf
    ranges[7::23] = -np.inf
    ranges[3::29] = 0.0  # below range_min
    ranges[9::31] = SICK_RANGE_MAX + 1.0
    feats = extract_features(ranges, amin, inc, RANGE_MIN, SICK_RANGE_MAX, ExtractionParams(range_sigma=SIGMA))
    validate_feature_set(feats)
    assert np.count_nonzero(feats.types == LINE) == 1
    assert np.all(np.abs(line_error(feats.params[0], line_of(*walls[0]))) < [0.01, 0.01])
    for bad in (np.full(SICK_BEAMS, np.nan), np.full(SICK_BEAMS, np.inf), np.full(SICK_BEAMS, SICK_RANGE_MAX),
                np.zeros(SICK_BEAMS)):
        assert len(extract_features(bad, amin, inc, RANGE_MIN, SICK_RANGE_MAX, ExtractionParams())) == 0


def test_reversed_scan_direction_gives_the_same_lines():
    rng = np.random.default_rng(4)
    angles, amin, inc = sick_angles()
    walls = np.array([[3.0, -3.0, 3.0, 2.0], [3.0, 2.0, -2.0, 2.0]])
    ranges = noisy(cast(walls, angles, SICK_RANGE_MAX), SIGMA, rng)
    params = ExtractionParams(range_sigma=SIGMA)
    fwd = extract_features(ranges, amin, inc, RANGE_MIN, SICK_RANGE_MAX, params)
    rev = extract_features(ranges[::-1], angles[-1], -inc, RANGE_MIN, SICK_RANGE_MAX, params)
    assert len(fwd) == len(rev) == 3
    order_f, order_r = np.lexsort(fwd.params.T), np.lexsort(rev.params.T)
    np.testing.assert_allclose(fwd.params[order_f], rev.params[order_r], atol=1e-9)


@pytest.mark.parametrize('args, word', [
    ((361, -1.5, 1.5, float('nan'), 0.02, 8.0), 'angle_increment'),
    ((361, -1.5, 1.5, 0.0, 0.02, 8.0), 'zero'),
    ((361, -1.5, 1.5, 3.0 / 360, 0.02, -8.0), 'range'),
    ((361, -1.5, 1.5, 3.0 / 360, 9.0, 8.0), 'range'),
    ((300, -1.5, 1.5, 3.0 / 360, 0.02, 8.0), 'inconsistent'),
    ((362, -1.5, 1.5, 3.0 / 360, 0.02, 8.0), 'inconsistent'),
    ((361, float('inf'), 1.5, 3.0 / 360, 0.02, 8.0), 'angle_min'),
])
def test_validate_scan_rejects_malformed_geometry(args, word):
    with pytest.raises(ValueError, match=word):
        validate_scan(*args)


def test_validate_scan_accepts_lms200_and_urg04lx():
    validate_scan(361, -math.pi / 2, math.pi / 2, math.pi / 360, 0.0, 8.19)
    inc = 2 * math.pi / 1024
    validate_scan(683, -341 * inc, 341 * inc, inc, 0.02, 5.6)


@pytest.mark.parametrize('kwargs, word', [
    ({'range_sigma': 0.0}, 'range_sigma'),
    ({'min_points': 2}, 'min_points'),
    ({'min_length': float('nan')}, 'min_length'),
    ({'break_angle': 2.0}, 'break_angle'),
    ({'mount': (0.0, 0.0)}, 'mount'),
])
def test_invalid_params_are_named(kwargs, word):
    with pytest.raises(ValueError, match=word):
        ExtractionParams(**kwargs).validate()


def test_split_test_chi2_is_fit_lines_chi2():
    """split_segments' light straight-line test gives fit_lines' chi2 and point counts, bit for bit."""
    from formation_localization.core.extraction import fit_lines, straight_line_chi2
    rng = np.random.default_rng(5)
    points = rng.normal(size=(60, 2)) * [3.0, 0.05] + [2.0, 1.0]
    u = points / np.linalg.norm(points, axis=1, keepdims=True)
    sigma = rng.uniform(0.004, 0.02, 60)
    lengths = np.array([5, 17, 3, 35])
    offsets = np.cumsum(lengths) - lengths
    pts = rng.permutation(60)
    seg = np.repeat(np.arange(4), lengths)
    fits = fit_lines(points, u, sigma, np.full(60, 0.05), pts, seg, offsets, 0.0, 0.01)
    chi2, n = straight_line_chi2(points, u, sigma, pts, seg, offsets, 0.01)
    assert np.array_equal(chi2, fits.chi2) and np.array_equal(n, lengths)
