"""Spring-damper model: shapes, links, forces, energy, limits, NaN-safety."""
import dataclasses
import numpy as np
import pytest

from formation_control.core import spring_damper as sd
from formation_control.core.formation_model import unicycle_increment
from formation_control.core import se2

P = sd.SpringDamperParams()


@pytest.mark.parametrize('n', [2, 3, 4, 5])
def test_shapes_are_regular_with_leader_in_front(n):
    off = sd.formation_offsets(n, 2.0)
    assert np.allclose(off[0], 0.0)
    assert np.all(off[1:, 0] < -1e-9)  # every follower behind the leader
    ring = np.roll(off, -1, axis=0) - off
    sides = np.hypot(ring[:, 0], ring[:, 1])
    assert np.allclose(sides[: n if n > 2 else 1], 2.0)
    # Mirror symmetric about the leader's heading axis.
    assert np.allclose(np.sort(off[:, 1]), np.sort(-off[:, 1]))


def test_triangle_is_two_metres_wide():
    off = sd.formation_offsets(3, 2.0)
    assert np.isclose(off[:, 1].max() - off[:, 1].min(), 2.0)
    assert np.allclose(off[1], [-np.sqrt(3.0), 1.0])


@pytest.mark.parametrize('n,count', [(2, 1), (3, 3), (4, 5), (5, 7)])
def test_links_triangulate_the_polygon(n, count):
    links = sd.formation_links(n)
    assert links.shape == (count, 2)  # 2n-3 links: minimally rigid (Laman count)
    assert np.all(links[:, 0] < links[:, 1])
    assert {0} | set(range(1, n)) == set(links.ravel())


def test_bad_shape_arguments_raise():
    with pytest.raises(ValueError):
        sd.formation_offsets(6, 2.0)
    with pytest.raises(ValueError):
        sd.formation_offsets(3, 0.0)


def _state(formation, rng, scale):
    pos = formation.offsets + rng.normal(0.0, scale, formation.offsets.shape)
    vel = rng.normal(0.0, scale, formation.offsets.shape)
    return pos, vel


def test_forces_vanish_at_rest_and_obey_newtons_third_law():
    f = sd.Formation.regular(5, 2.0)
    rest = sd.link_forces(f.offsets, np.zeros_like(f.offsets), 0.0, f.links, f.d0, f.theta0, P)
    assert np.allclose(rest, 0.0, atol=1e-12)
    rng = np.random.default_rng(3)
    for _ in range(50):
        pos, vel = _state(f, rng, 0.5)
        forces = sd.link_forces(pos, vel, rng.uniform(-0.2, 0.2), f.links, f.d0, f.theta0, P)
        assert np.allclose(forces.sum(axis=0), 0.0, atol=1e-12)


def test_linear_spring_known_answer():
    f = sd.Formation.regular(2, 2.0)
    pos = np.array([[0.0, 0.0], [-2.5, 0.0]])  # stretched 0.5 m along the rest bearing
    forces = sd.link_forces(pos, np.zeros((2, 2)), 0.0, f.links, f.d0, f.theta0, P)
    assert np.allclose(forces[1], [P.k_link * 0.5, 0.0])  # pulled back towards the leader
    vel = np.array([[0.0, 0.0], [-0.2, 0.0]])  # separating at 0.2 m/s, at rest length
    forces = sd.link_forces(np.array([[0.0, 0.0], [-2.0, 0.0]]), vel, 0.0, f.links, f.d0, f.theta0, P)
    assert np.allclose(forces[1], [P.b_link * 0.2, 0.0])


def test_torsional_spring_turns_link_back():
    f = sd.Formation.regular(2, 2.0)
    angle = 0.3  # follower rotated counter-clockwise about the leader
    pos = np.array([[0.0, 0.0], [-2.0 * np.cos(angle), -2.0 * np.sin(angle)]])
    forces = sd.link_forces(pos, np.zeros((2, 2)), 0.0, f.links, f.d0, f.theta0, P)
    normal = np.array([-pos[1, 1], pos[1, 0]]) / 2.0  # counter-clockwise normal of d
    assert np.isclose(forces[1] @ normal, -P.k_torsion * angle / 2.0)


def test_energy_never_increases_without_external_forces():
    """Point masses joined by the links only: the dampers dissipate, so E(t) is non-increasing."""
    f = sd.Formation.regular(5, 2.0)
    rng = np.random.default_rng(7)
    pos, vel = _state(f, rng, 0.3)
    dt, steps = 1e-3, 8000
    energies = []
    for _ in range(steps):
        # Velocity Verlet-like midpoint step: second-order, so the energy error is O(dt^2) per unit time.
        acc = sd.link_forces(pos, vel, 0.0, f.links, f.d0, f.theta0, P) / P.mass
        vel_half = vel + 0.5 * dt * acc
        pos_new = pos + dt * vel_half
        acc_new = sd.link_forces(pos_new, vel_half, 0.0, f.links, f.d0, f.theta0, P) / P.mass
        vel = vel_half + 0.5 * dt * acc_new
        pos = pos_new
        energies.append(sd.spring_energy(pos, vel, 0.0, f, P))
    energies = np.array(energies)
    assert energies[-1] < 0.2 * energies[0]  # it really dissipates
    # Non-increasing within the integrator's error (1e-6 of the initial energy per step).
    assert np.all(np.diff(energies) <= 1e-6 * energies[0])


def test_commands_never_exceed_limits_over_random_inputs():
    rng = np.random.default_rng(11)
    dt = 0.1
    for _ in range(3000):
        force = rng.normal(0.0, 10.0, 2) * rng.choice([1e-3, 1.0, 1e3])
        pose = rng.uniform(-np.pi, np.pi, 3)
        u = rng.normal(0.0, 2.0, 2)
        prev = np.array([rng.uniform(-P.v_reverse_max, P.v_max), rng.uniform(-P.omega_max, P.omega_max)])
        v, w, _, u_new = sd.force_to_unicycle(force, pose, u, prev, dt, P)
        assert -P.v_reverse_max - 1e-12 <= v <= P.v_max + 1e-12
        assert abs(w) <= P.omega_max + 1e-12
        assert abs(v - prev[0]) <= P.a_max * dt + 1e-12
        assert abs(w - prev[1]) <= P.alpha_max * dt + 1e-12
        assert np.hypot(*u_new) <= P.v_max + 1e-12


def test_saturation_flags_and_handles_nan():
    v, w, clamped = sd.saturate_command(5.0, 10.0, np.array([0.7, 2.0]), 10.0, P)
    assert clamped and v <= P.v_max and abs(w) <= P.omega_max
    v, w, clamped = sd.saturate_command(float('nan'), 1.0, np.zeros(2), 0.1, P)
    assert clamped and v == 0.0 and w == 0.0
    v, w, clamped = sd.saturate_command(0.1, 0.1, np.array([np.nan, np.inf]), 0.1, P)
    assert np.isfinite(v) and np.isfinite(w)


def test_no_nan_for_coincident_robots_and_empty_scans():
    f = sd.Formation.regular(3, 2.0)
    column = sd.column_offsets(3, 2.0)
    poses = np.zeros((3, 3))  # all three robots on the same spot
    vel = np.zeros((3, 2))
    forces = sd.link_forces(poses[:, :2], vel, 0.0, f.links, f.d0, f.theta0, P)
    assert np.all(np.isfinite(forces)) and np.linalg.norm(forces[1:]) > 0.0  # pushed apart
    assert np.all(np.isfinite(sd.robot_repulsion(poses[:, :2], 0.0, P)))
    for scan in (np.zeros((0, 2)), np.array([[np.nan, 1.0], [np.inf, 0.0]]), np.zeros((5, 2))):
        for i in (1, 2):
            v, w, _, u, blend = sd.follower_step(i, poses, vel, 0.0, f, column, scan, np.zeros(2),
                                                 np.zeros(2), 1.0, 0.1, P)
            assert np.all(np.isfinite([v, w, blend])) and np.all(np.isfinite(u))
    assert np.all(sd.repulsion_force(np.zeros((0, 2)), P) == 0.0)


def test_repulsion_pushes_away_is_capped_and_resolution_independent():
    ahead = sd.repulsion_force(np.array([[0.6, 0.0]]), P)
    assert ahead[0] < 0.0 and abs(ahead[1]) < 1e-12
    assert np.all(sd.repulsion_force(np.array([[3.0, 0.0]]), P) == 0.0)  # beyond the influence radius
    touching = sd.repulsion_force(np.array([[0.36, 0.0], [0.0, 0.36], [0.0, -0.36]]), P)
    assert np.linalg.norm(touching) <= P.f_repulsion_max + 1e-12

    def wall(spacing):
        x = np.arange(-3.0, 3.0, spacing)
        return np.stack([x, np.full_like(x, 0.7)], axis=1)
    coarse, fine = sd.repulsion_force(wall(0.05), P), sd.repulsion_force(wall(0.005), P)
    assert coarse[1] < 0.0
    assert np.linalg.norm(coarse - fine) < 0.1 * np.linalg.norm(fine)


def test_slot_velocity_is_rigid_motion():
    f = sd.Formation.regular(3, 2.0)
    leader = np.array([1.0, 2.0, 0.4])
    v, w, dt = np.array([0.3, -0.1]), 0.5, 1e-6
    moved = leader + np.array([v[0] * dt, v[1] * dt, w * dt])
    numeric = (sd.slot_positions(moved, f.offsets) - sd.slot_positions(leader, f.offsets)) / dt
    assert np.allclose(sd.slot_velocities(leader, v, w, f.offsets), numeric, atol=1e-5)


def test_moving_points_detects_a_person_not_a_wall():
    wall = np.stack([np.linspace(-2, 2, 201), np.full(201, 1.0)], axis=1)
    increment = unicycle_increment(0.5, 0.2, 0.4)
    # The same wall seen from the moved robot: static, nothing may be flagged.
    wall3 = np.zeros((201, 3))
    wall3[:, :2] = wall
    seen_now = se2.relative(increment, wall3)[:, :2]
    assert not np.any(sd.moving_points(seen_now, wall, increment, 0.4, P))
    a = np.linspace(0, 2 * np.pi, 60, endpoint=False)
    disc_then = np.stack([2.0 + 0.3 * np.cos(a), -1.0 + 0.3 * np.sin(a)], axis=1)
    disc_now = disc_then + [0.0, 0.2]  # walked 0.2 m in 0.4 s, robot still
    mask = sd.moving_points(disc_now, disc_then, np.zeros(3), 0.4, P)
    assert mask.sum() >= 10


def test_shape_blend_narrows_and_recovers_at_bounded_rates():
    dt = 0.1
    b = sd.shape_blend(0.8, 1.0, 1.0, dt, P)  # corridor half-width 0.8 m, slot 1.0 m out
    assert np.isclose(b, 1.0 - P.blend_rate_down * dt)
    target = (0.8 - P.robot_radius - P.width_margin) / 1.0
    for _ in range(100):
        b = sd.shape_blend(0.8, 1.0, b, dt, P)
    assert np.isclose(b, target)
    b2 = sd.shape_blend(float('inf'), 1.0, b, dt, P)
    assert np.isclose(b2, b + P.blend_rate_up * dt)


def test_admissible_shape_error_is_zero_on_the_column_and_on_the_shape():
    f = sd.Formation.regular(3, 2.0)
    col = sd.column_offsets(3, 2.0)
    assert sd.admissible_shape_error(f.offsets, f, col) < 1e-12
    assert sd.admissible_shape_error(col, f, col) < 1e-12
    assert sd.admissible_shape_error(f.offsets + [[0, 0], [-1.0, 0], [-1.0, 0]], f, col) > 0.5


def test_no_reverse_drops_only_the_backward_speed_not_the_turn():
    """v_reverse_max = 0 and a command a hair backwards: v -> 0, omega kept (was scaled to 0 with v,
    which left the leader facing away from its path for good: the door_opens deadlock)."""
    params = dataclasses.replace(sd.SpringDamperParams(), v_reverse_max=0.0)
    v, w, clamped = sd.saturate_command(-1e-4, 1.5, np.array([0.0, 1.5]), 0.1, params)
    assert v == 0.0 and w == pytest.approx(1.5) and clamped
    v, w, _ = sd.saturate_command(-0.3, 0.4, np.array([-0.2, 0.27]), 0.1, dataclasses.replace(params, v_reverse_max=0.2))
    assert v == pytest.approx(-0.2) and w == pytest.approx(0.4 * 0.2 / 0.3)  # a reverse limit keeps the curvature
