"""Ray caster against hand-computed distances, a loop reference, and the laser models."""
import math

import numpy as np
import pytest
from scipy import stats

from formation_sim.core.raycast import (HOKUYO_URG04LX, SICK_LMS200, cast_rays, laser_from_config,
                                        segments_block, simulate_scan)

WALL_X5 = np.array([[5.0, -10.0, 5.0, 10.0]])


def test_perpendicular_and_oblique_hits():
    r = cast_rays(np.zeros(2), np.array([0.0, math.pi / 4, -math.pi / 4]), WALL_X5)
    np.testing.assert_allclose(r, [5.0, 5.0 * math.sqrt(2), 5.0 * math.sqrt(2)], rtol=1e-12)


def test_miss_behind_parallel_and_past_end():
    r = cast_rays(np.zeros(2), np.array([math.pi, math.pi / 2, math.atan2(10.5, 5.0)]), WALL_X5)
    assert np.all(np.isinf(r))


def test_nearest_of_several_and_from_offset_origin():
    segs = np.array([[5.0, -1.0, 5.0, 1.0], [3.0, -1.0, 3.0, 1.0], [-2.0, -1.0, -2.0, 1.0]])
    r = cast_rays(np.array([1.0, 0.5]), np.array([0.0, math.pi]), segs)
    np.testing.assert_allclose(r, [2.0, 3.0])


def test_discs_hit_and_own_body_ignored():
    centers = np.array([[3.0, 0.0], [0.0, 0.0]])
    radii = np.array([0.5, 0.3])  # the second contains the origin: the sensor's own robot
    r = cast_rays(np.zeros(2), np.array([0.0, math.pi / 2, 0.1]), np.zeros((0, 4)), centers, radii)
    assert r[0] == pytest.approx(2.5)
    assert np.isinf(r[1])
    # oblique chord: t = 3 cos(0.1) - sqrt(0.5^2 - 3^2 sin^2(0.1))
    assert r[2] == pytest.approx(3 * math.cos(0.1) - math.sqrt(0.25 - 9 * math.sin(0.1) ** 2), abs=1e-12)
    # disc in front of a wall wins; wall in front of a disc wins
    r2 = cast_rays(np.zeros(2), np.array([0.0]), WALL_X5, np.array([[7.0, 0.0]]), np.array([0.5]))
    assert r2[0] == pytest.approx(5.0)


def test_max_range_gives_inf():
    r = cast_rays(np.zeros(2), np.array([0.0]), WALL_X5, max_range=4.0)
    assert np.isinf(r[0])


def test_matches_loop_reference_on_random_scene():
    rng = np.random.default_rng(3)
    segs = rng.uniform(-10, 10, (60, 4))
    centers = rng.uniform(-8, 8, (5, 2))
    radii = rng.uniform(0.2, 0.6, 5)
    origin = np.array([0.3, -0.2])
    angles = np.linspace(-math.pi, math.pi, 181)
    fast = cast_rays(origin, angles, segs, centers, radii)
    for a, got in zip(angles, fast):
        d = np.array([math.cos(a), math.sin(a)])
        best = math.inf
        for x0, y0, x1, y1 in segs:
            m = np.array([[d[0], x0 - x1], [d[1], y0 - y1]])
            if abs(np.linalg.det(m)) < 1e-12:
                continue
            t, u = np.linalg.solve(m, np.array([x0, y0]) - origin)
            if t >= 0 and 0 <= u <= 1:
                best = min(best, t)
        for c, rad in zip(centers, radii):
            oc = origin - c
            b = d @ oc
            disc = b * b - (oc @ oc - rad * rad)
            if disc >= 0 and oc @ oc > rad * rad and -b - math.sqrt(disc) >= 0:
                best = min(best, -b - math.sqrt(disc))
        assert got == pytest.approx(best, rel=1e-9) if math.isfinite(best) else math.isinf(got)


def test_segments_block():
    walls = np.array([[2.0, -1.0, 2.0, 1.0]])
    p0 = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    p1 = np.array([[4.0, 0.0], [1.0, 0.0], [4.0, 3.0], [2.0, 0.5]])  # through, short, above, ends on wall
    np.testing.assert_array_equal(segments_block(p0, p1, walls), [True, False, False, False])


def test_laser_specs():
    assert SICK_LMS200.beams == 361
    assert math.degrees(SICK_LMS200.angle_increment) == pytest.approx(0.5)
    assert math.degrees(SICK_LMS200.angle_min) == pytest.approx(-90.0)
    assert math.degrees(SICK_LMS200.angle_max) == pytest.approx(90.0)
    assert SICK_LMS200.range_max == 8.0 and SICK_LMS200.rate == 4.0
    assert HOKUYO_URG04LX.beams == 683
    assert math.degrees(HOKUYO_URG04LX.angle_increment) == pytest.approx(0.3515625)
    assert math.degrees(HOKUYO_URG04LX.angle_max - HOKUYO_URG04LX.angle_min) == pytest.approx(239.77, abs=0.01)
    assert HOKUYO_URG04LX.range_min == 0.02 and HOKUYO_URG04LX.range_max == 5.6
    np.testing.assert_allclose(HOKUYO_URG04LX.noise_sigma(np.array([0.5, 1.0, 3.0])), [0.01, 0.01, 0.03])


def test_laser_from_config_and_errors():
    m = laser_from_config('sick', {'fov_deg': 180.0, 'beams': 361, 'range_min': 0.0, 'range_max': 8.0,
                                   'sigma': 0.005, 'rate': 4.0})
    assert m.angle_increment == pytest.approx(SICK_LMS200.angle_increment)
    with pytest.raises(ValueError, match='missing beams'):
        laser_from_config('x', {'fov_deg': 180.0})
    with pytest.raises(ValueError, match='laser x'):
        laser_from_config('x', {'fov_deg': 180.0, 'beams': 361, 'range_min': 0.0, 'range_max': 8.0,
                                'sigma': float('nan'), 'rate': 4.0})


def test_scan_noise_statistics_and_limits():
    """Sample std of SICK ranges at 3 m matches 5 mm: chi-square 99 % interval on the variance."""
    rng = np.random.default_rng(11)
    pose = np.array([2.0, 0.0, 0.0])
    scans = np.array([simulate_scan(SICK_LMS200, pose, WALL_X5, np.zeros((0, 2)), np.zeros(0), rng)
                      for _ in range(200)])
    center = scans[:, 180]  # beam straight ahead, true range 3 m
    n = len(center)
    assert abs(center.mean() - 3.0) < 3 * 0.005 / math.sqrt(n)
    s2 = center.var(ddof=1)
    lo, hi = stats.chi2.ppf([0.005, 0.995], n - 1) * 0.005 ** 2 / (n - 1)
    assert lo < s2 < hi
    # beams beyond 8 m (wall hit farther away, e.g. along the wall) and behind read +inf
    far = simulate_scan(SICK_LMS200, pose, WALL_X5, np.zeros((0, 2)), np.zeros(0), rng)
    true = 3.0 / np.cos(SICK_LMS200.angles)
    assert np.all(np.isinf(far[np.abs(true) > 8.2]))
    too_close = simulate_scan(HOKUYO_URG04LX, np.array([4.99, 0.0, 0.0]), WALL_X5, np.zeros((0, 2)), np.zeros(0), rng)
    assert np.isneginf(too_close[341])
