"""ANAT-3 against first principles: energies built body by body, Lagrange's equations."""
import itertools
import math

import numpy as np
import pytest

from anat_control.arms.anat3 import Anat3, ArmParameters, rk4_hold
from anat_control.arms.disturbance import disturbance

pytestmark = pytest.mark.unit

RNG = np.random.default_rng(7)
LOADED = ArmParameters(payload_mass=0.7, viscous_friction=(0.3, 0.2, 0.1),
                       coulomb_friction=(0.2, 0.3, 0.1))


def _rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rot_y(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _bodies(params, q):
    """(mass, COM position, rotation, body inertia) per body, from docs/offline.md §1."""
    l1, l2, l3 = params.link_lengths
    m1, m2, m3 = params.link_masses
    ax1, ax2, ax3 = params.axial_inertia
    r1 = _rot_z(q[0])
    r2 = r1 @ _rot_y(q[1])
    r3 = r2 @ _rot_y(q[2])
    joint2 = np.array([0.0, 0.0, l1])
    joint3 = joint2 + r2 @ np.array([l2, 0.0, 0.0])
    tip = joint3 + r3 @ np.array([l3, 0.0, 0.0])
    rod_z = np.diag([m1 * l1**2 / 12, m1 * l1**2 / 12, ax1])
    rod_x2 = np.diag([ax2, m2 * l2**2 / 12, m2 * l2**2 / 12])
    rod_x3 = np.diag([ax3, m3 * l3**2 / 12, m3 * l3**2 / 12])
    return [
        (m1, np.array([0.0, 0.0, l1 / 2]), r1, rod_z),
        (m2, joint2 + r2 @ np.array([l2 / 2, 0.0, 0.0]), r2, rod_x2),
        (m3, joint3 + r3 @ np.array([l3 / 2, 0.0, 0.0]), r3, rod_x3),
        (params.payload_mass, tip, r3, np.zeros((3, 3))),
    ]


def kinetic_energy_from_bodies(params, q, dq, h=1e-5):
    """Σ ½ m v² + ½ ωᵀ I ω, velocities by central differences along q̇, plus rotor inertia."""
    before, after = _bodies(params, q - h * dq), _bodies(params, q + h * dq)
    energy = 0.5 * float(np.sum(np.asarray(params.armature) * dq**2))
    for (m, p0, r0, inertia), (_, p1, r1, _) in zip(before, after, strict=True):
        v = (p1 - p0) / (2 * h)
        r = 0.5 * (r0 + r1)
        omega_hat = (r1 - r0) / (2 * h) @ r.T
        omega = np.array([omega_hat[2, 1], omega_hat[0, 2], omega_hat[1, 0]])
        energy += 0.5 * m * v @ v + 0.5 * omega @ (r @ inertia @ r.T) @ omega
    return energy


def potential_energy_from_bodies(params, q):
    return sum(m * params.gravity * p[2] for m, p, _, _ in _bodies(params, q))


def random_states(count):
    for _ in range(count):
        yield RNG.uniform(-math.pi, math.pi, 3), RNG.uniform(-2, 2, 3)


@pytest.mark.parametrize('params', [ArmParameters(), LOADED])
@pytest.mark.slow
def test_mass_matrix_matches_kinetic_energy_of_the_bodies(params):
    arm = Anat3(params)
    for q, dq in random_states(20):
        assert arm.kinetic_energy(q, dq) == pytest.approx(
            kinetic_energy_from_bodies(params, q, dq), rel=1e-7, abs=1e-10)


@pytest.mark.slow
def test_mass_matrix_is_symmetric_positive_definite():
    arm = Anat3(LOADED)
    for q, _ in random_states(200):
        mass = arm.mass_matrix(q)
        np.testing.assert_array_equal(mass, mass.T)
        assert np.linalg.eigvalsh(mass).min() > 0


def test_mdot_minus_2c_is_skew_symmetric():
    arm = Anat3(LOADED)
    h = 1e-6
    for q, dq in random_states(30):
        mdot = (arm.mass_matrix(q + h * dq) - arm.mass_matrix(q - h * dq)) / (2 * h)
        n = mdot - 2 * arm.coriolis_matrix(q, dq)
        np.testing.assert_allclose(n, -n.T, atol=1e-7)


def test_gravity_is_the_gradient_of_the_potential_energy():
    arm = Anat3(LOADED)
    h = 1e-6
    for q, _ in random_states(30):
        grad = [(potential_energy_from_bodies(LOADED, q + h * e)
                 - potential_energy_from_bodies(LOADED, q - h * e)) / (2 * h) for e in np.eye(3)]
        np.testing.assert_allclose(arm.gravity(q), grad, atol=1e-6)
        # and the model's own V is the bodies' V up to a constant
        assert arm.potential_energy(q) - potential_energy_from_bodies(LOADED, q) == \
            pytest.approx(arm.potential_energy(np.zeros(3))
                          - potential_energy_from_bodies(LOADED, np.zeros(3)), abs=1e-9)


@pytest.mark.slow
def test_dynamics_satisfy_lagranges_equations():
    """d/dt ∂T/∂q̇ − ∂T/∂q + ∂V/∂q = τ − F(q̇), with T and V built body by body."""
    params = LOADED
    arm = Anat3(params)
    h = 2e-4
    for q, dq in random_states(8):
        tau = RNG.uniform(-3, 3, 3)
        ddq = arm.forward_dynamics(q, dq, tau)

        def momentum(qq, vv):
            # T is quadratic in q̇, so a central difference of any step is exact: take 1.
            return np.array([(kinetic_energy_from_bodies(params, qq, vv + e)
                              - kinetic_energy_from_bodies(params, qq, vv - e)) / 2
                             for e in np.eye(3)])

        # along the motion: q(t ± h) ≈ q ± h q̇ + h²/2 q̈, q̇(t ± h) ≈ q̇ ± h q̈
        ahead = momentum(q + h * dq + 0.5 * h * h * ddq, dq + h * ddq)
        behind = momentum(q - h * dq + 0.5 * h * h * ddq, dq - h * ddq)
        dp_dt = (ahead - behind) / (2 * h)
        dt_dq = np.array([(kinetic_energy_from_bodies(params, q + h * e, dq)
                           - kinetic_energy_from_bodies(params, q - h * e, dq)) / (2 * h)
                          for e in np.eye(3)])
        dv_dq = np.array([(potential_energy_from_bodies(params, q + h * e)
                           - potential_energy_from_bodies(params, q - h * e)) / (2 * h)
                          for e in np.eye(3)])
        np.testing.assert_allclose(dp_dt - dt_dq + dv_dq, tau - arm.friction(dq), atol=1e-5)


def test_free_motion_conserves_energy():
    arm = Anat3()
    q, dq = np.array([0.3, -0.4, 0.9]), np.array([1.5, -1.0, 2.0])
    energy0 = arm.kinetic_energy(q, dq) + arm.potential_energy(q)
    for _ in range(200):  # 2 s
        rk4_hold(arm.coef, q, dq, np.zeros(3), 0.0, 0.01, 5e-4, 0.0)
    energy = arm.kinetic_energy(q, dq) + arm.potential_energy(q)
    assert abs(energy - energy0) < 1e-8 * abs(energy0)


def test_tuning_rule_of_section_4_2_holds_on_a_grid():
    """max_q ‖I − M(q)⁻¹ M̄‖₂ < 1 for M̄ = 0.15 I (docs/offline.md: 0.784)."""
    arm = Anat3()
    m_bar = 0.15 * np.eye(3)
    grid = np.linspace(-math.pi, math.pi, 25)
    worst = max(np.linalg.norm(np.eye(3) - np.linalg.solve(arm.mass_matrix([0.0, a, b]), m_bar),
                               2) for a, b in itertools.product(grid, grid))
    assert worst < 1
    assert worst == pytest.approx(0.78, abs=0.01)


@pytest.mark.slow
def test_disturbance_is_eq_31():
    t = 0.123
    fast = 0.5 * math.sin(200 * math.pi * t)
    np.testing.assert_allclose(disturbance(t), [2 * math.sin(t) + fast, math.cos(2 * t) + fast,
                                                math.sin(t) + fast])


@pytest.mark.parametrize('bad', [dict(link_lengths=(0.3, -0.4, 0.35)), dict(link_masses=(1, 2)),
                                 dict(payload_mass=float('nan')), dict(coulomb_velocity=0.0)])
def test_bad_parameters_are_refused_by_name(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        ArmParameters(**bad)


def test_unknown_yaml_key_is_refused():
    with pytest.raises(ValueError, match='link_lenghts'):
        ArmParameters.from_dict({'link_lenghts': [1, 2, 3]})
