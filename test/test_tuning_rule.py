"""The tuning rule of Section 4.2 against independent computations of the same norm.

The module computes ‖I − M⁻¹M̄‖₂ as a largest singular value; the references here use the
eigenvalues of (I − M⁻¹M̄)ᵀ(I − M⁻¹M̄), closed forms of 1- and 2-DOF arms, and ANAT-3's
closed-form mass matrix on a grid.
"""
import itertools
import math

import numpy as np
import pytest

from anat_control.arms import load_arm
from anat_control.arms.anat3 import Anat3
from anat_control.tuning import (
    LOW_END_MARGIN,
    admissible_joint_range,
    admissible_scale,
    evaluate_rule,
    mass_matrices,
    ntsosm_pd_gains,
    practical_tde_band,
    rule_norms,
    sample_configurations,
    sampling_box,
    scale_range,
    stable_tde_gains,
    tde_gain_bounds,
    tde_gains,
    tde_loop_matrix,
    tde_loop_radius,
)

pytestmark = pytest.mark.unit


def norm_by_eigenvalues(mass, m_bar):
    """‖A‖₂ = sqrt(λ_max(AᵀA)) with A = I − M⁻¹ diag(m_bar)."""
    a = np.eye(len(m_bar)) - np.linalg.inv(mass) @ np.diag(m_bar)
    return math.sqrt(np.linalg.eigvalsh(a.T @ a)[-1])


def planar_2dof(q, m1=1.2, m2=0.8, l1=0.5, lc1=0.25, lc2=0.2, i1=0.03, i2=0.02):
    """The textbook mass matrix of a planar 2R arm (Spong, Robot Modeling and Control §7.4)."""
    c2 = math.cos(q[1])
    m11 = m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * c2) + i1 + i2
    m12 = m2 * (lc2**2 + l1 * lc2 * c2) + i2
    m22 = m2 * lc2**2 + i2
    return np.array([[m11, m12], [m12, m22]])


LIMITS_2DOF = np.array([[-math.pi, math.pi], [-math.pi, math.pi]])


@pytest.mark.slow
def test_anat3_value_is_the_documented_0_78():
    """docs/offline.md §1: max over q of ‖I − M(q)⁻¹ 0.15 I‖₂ = 0.784 for ANAT-3."""
    arm = load_arm('anat3')
    result = evaluate_rule(arm.mass_matrix, arm.position_limits, 0.15, samples=3000, seed=3)
    # The independent maximum: ANAT-3's M depends on q2 and q3 only (joint 1 is vertical);
    # a dense grid of both with the eigenvalue form of the norm.
    model = Anat3()
    grid = np.linspace(-math.pi, math.pi, 121)
    reference = max(norm_by_eigenvalues(model.mass_matrix([0.0, q2, q3]), [0.15] * 3)
                    for q2, q3 in itertools.product(grid, grid))
    assert reference == pytest.approx(0.784, abs=1e-3)
    # A sampled maximum is a lower bound; with 3000 samples it is within 0.3 % of the grid's.
    assert reference - 3e-3 < result.max_norm <= reference + 1e-4
    assert result.holds
    assert result.quantiles[0.5] <= result.quantiles[0.9] <= result.quantiles[0.99] \
        <= result.max_norm
    # The norm at the reported worst sample is the reported maximum.
    worst = norm_by_eigenvalues(model.mass_matrix(result.argmax_q), [0.15] * 3)
    assert worst == pytest.approx(result.max_norm, rel=1e-9)


def test_norms_agree_with_the_eigenvalue_form_on_random_arms():
    rng = np.random.default_rng(11)
    masses, m_bars = [], []
    for _ in range(50):
        n = int(rng.integers(1, 8))
        root = rng.normal(size=(n, n))
        masses.append(root @ root.T + 0.1 * np.eye(n))
        m_bars.append(rng.uniform(0.05, 2.0, n))
    for mass, m_bar in zip(masses, m_bars, strict=True):
        assert rule_norms(mass[None], m_bar)[0] == pytest.approx(
            norm_by_eigenvalues(mass, m_bar), rel=1e-9)
        # tde_gains: the eigenvalues of M⁻¹M̄ (real, positive), ascending.
        direct = np.sort(np.linalg.eigvals(np.linalg.inv(mass) @ np.diag(m_bar)).real)
        np.testing.assert_allclose(tde_gains(mass[None], m_bar)[0], direct, rtol=1e-8)
        assert np.all(direct > 0)


def test_one_joint_closed_form():
    """1 DOF, constant inertia m: ‖1 − m̄/m‖ < 1 exactly for 0 < m̄ < 2m."""
    m = 0.37
    masses = np.full((4, 1, 1), m)
    for m_bar in (0.01, 0.2, m, 0.7):
        np.testing.assert_allclose(rule_norms(masses, m_bar), abs(1 - m_bar / m))
    low, high = admissible_scale(masses)
    assert low == 0.0 and high == pytest.approx(2 * m, rel=1e-5)
    low, high = admissible_joint_range(masses, 0.2, joint=0)
    assert low == pytest.approx(0.0, abs=1e-5) and high == pytest.approx(2 * m, rel=1e-5)


def test_constant_diagonal_arm_closed_form():
    """M = diag(m_i): the norm is max_i |1 − m̄_i/m_i|, so m̄ = s I holds for s < 2 min m_i,
    and entry j, the others held inside the rule, for 0 < m̄_j < 2 m_j."""
    m = np.array([0.9, 0.25, 0.6])
    masses = np.diag(m)[None]
    assert rule_norms(masses, [0.3, 0.3, 0.3])[0] == pytest.approx(
        max(abs(1 - 0.3 / m)))
    assert admissible_scale(masses)[1] == pytest.approx(2 * 0.25, rel=1e-5)
    # Scaled by the diagonal itself, every entry reaches 2 m_i at s = 2.
    assert admissible_scale(masses, shape=m)[1] == pytest.approx(2.0, rel=1e-5)
    for j in range(3):
        low, high = admissible_joint_range(masses, 0.1, joint=j)
        assert low == pytest.approx(0.0, abs=1e-5) and high == pytest.approx(2 * m[j], rel=1e-5)


@pytest.mark.slow
def test_planar_2dof_admissible_scale_is_the_boundary():
    q = sample_configurations(LIMITS_2DOF, 400, seed=5)
    masses = mass_matrices(planar_2dof, q)
    _, s_max = admissible_scale(masses)
    # Independent check at the boundary with the eigenvalue form of the norm.
    inside = max(norm_by_eigenvalues(mass, [s_max * (1 - 1e-4)] * 2) for mass in masses)
    outside = max(norm_by_eigenvalues(mass, [s_max * (1 + 1e-3)] * 2) for mass in masses)
    assert inside < 1.0 <= outside
    # Per joint, holding the other at 0.5 s_max: the interval's ends are where the worst
    # norm crosses 1.
    low, high = admissible_joint_range(masses, [0.5 * s_max, 0.5 * s_max], joint=1)
    assert 0 < low < 0.5 * s_max < high

    def worst(x):
        return max(norm_by_eigenvalues(mass, [0.5 * s_max, x]) for mass in masses)

    assert worst(low * 1.001) < 1.0 <= worst(low * 0.99)
    assert worst(high * 0.999) < 1.0 <= worst(high * 1.01)


def test_no_admissible_scale_when_the_symmetric_part_is_indefinite():
    """A diagonal shape far from M makes ‖I − s M⁻¹D‖ grow from s = 0: no scale works."""
    mass = np.array([[1.0, 0.9], [0.9, 1.0]])
    shape = [1.0, 100.0]
    assert admissible_scale(mass[None], shape) == (0.0, 0.0)
    for s in (1e-6, 1e-3, 1e-2):
        assert norm_by_eigenvalues(mass, [s * v for v in shape]) > 1.0


def test_sampling_is_seeded_bounded_and_uses_one_turn_without_limits():
    limits = np.array([[-1.0, 0.5], [-np.inf, np.inf], [-10.0, 10.0]])
    a = sample_configurations(limits, 500, seed=2)
    b = sample_configurations(limits, 500, seed=2)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, sample_configurations(limits, 500, seed=3))
    box = sampling_box(limits)
    np.testing.assert_allclose(box, [[-1.0, 0.5], [-math.pi, math.pi], [-math.pi, math.pi]])
    assert np.all(a >= box[:, 0]) and np.all(a <= box[:, 1])
    region = np.array([[0.0, 2.0], [0.1, 0.2], [-1.0, 1.0]])
    np.testing.assert_allclose(sampling_box(limits, region),
                               [[0.0, 0.5], [0.1, 0.2], [-1.0, 1.0]])


def test_evaluate_rule_includes_given_poses_and_is_reproducible():
    pose = np.array([[0.0, 0.0]])  # the stretched-out 2R arm: M11 largest
    first = evaluate_rule(planar_2dof, LIMITS_2DOF, 0.05, samples=200, seed=1, include=pose)
    again = evaluate_rule(planar_2dof, LIMITS_2DOF, 0.05, samples=200, seed=1, include=pose)
    assert first == again
    assert first.samples == 201
    assert first.max_norm >= norm_by_eigenvalues(planar_2dof([0.0, 0.0]), [0.05, 0.05])
    assert first.to_dict()['holds'] is first.holds


@pytest.mark.parametrize('bad, message', [
    (dict(m_bar=[0.1, -0.1]), 'm_bar'),
    (dict(m_bar=[0.1, 0.1, 0.1]), 'm_bar'),
    (dict(m_bar=0.1, region=[[0.0, 1.0]]), 'region'),
    (dict(m_bar=0.1, region=[[2.0, 3.0], [4.0, 5.0]]), 'empty'),
])
def test_bad_input_is_named(bad, message):
    with pytest.raises(ValueError, match=message):
        evaluate_rule(planar_2dof, [[-1.0, 1.0], [-1.0, 1.0]], samples=10, **bad)


def test_mass_matrix_that_is_not_positive_definite_is_refused():
    with pytest.raises(ValueError, match='positive definite'):
        mass_matrices(lambda q: np.array([[1.0, 2.0], [2.0, 1.0]]), [[0.0, 0.0]])
    with pytest.raises(ValueError, match='non-symmetric'):
        mass_matrices(lambda q: np.array([[1.0, 0.5], [0.0, 1.0]]), [[0.0, 0.0]])


def run_tdc_on_one_inertia(inertia, m_bar, kp, kd, period, steps, load=3.0, q0=0.01):
    """TDC (anat_control.laws) on ``inertia · q̈ = τ − load``, torque held, exact integration.

    Returns the states (ε_k, ε̇_k, α_{k−1}) from k = 1 on, α the acceleration held over
    [t_{k−1}, t_k] (the reference is 0, so ε = q).
    """
    from anat_control.laws import make_law

    law = make_law({'law': 'tdc', 'tdc_kp': kp, 'tdc_kd': kd, 'm_bar': m_bar}, n_joints=1)
    q, dq, zero = np.array([q0]), np.array([0.0]), np.zeros(1)
    states = []
    alpha = math.nan
    for k in range(steps):
        if k >= 1:
            states.append([q[0], dq[0], alpha])
        tau = law.update(k * period, q, dq, zero, zero, zero)
        alpha = (tau[0] - load) / inertia
        q = q + period * dq + 0.5 * period**2 * alpha
        dq = dq + period * alpha
    return np.array(states)


@pytest.mark.parametrize('r', [0.02, 0.3, 1.0, 1.8])
def test_loop_matrix_is_the_implemented_law_on_one_inertia(r):
    """From the second sample on, the sampled loop is exactly tde_loop_matrix (r = m̄/m)."""
    inertia, kp, kd, period = 0.8, 150.0, 35.0, 0.01
    states = run_tdc_on_one_inertia(inertia, r * inertia, kp, kd, period, steps=200)
    matrix = tde_loop_matrix(r, kp, kd, period)
    predicted = [states[0]]
    for _ in range(len(states) - 1):
        predicted.append(matrix @ predicted[-1])
    scale = np.max(np.abs(states), axis=0)
    np.testing.assert_allclose(np.array(predicted) / scale, states / scale, atol=1e-9)


@pytest.mark.slow
def test_stable_tde_gains_closed_form_matches_the_eigenvalues():
    rng = np.random.default_rng(4)
    for _ in range(40):
        period = rng.uniform(1e-3, 2e-2)
        c, lambda3 = rng.uniform(1.0, 80.0), rng.uniform(5.0, 80.0)
        kp, kd = ntsosm_pd_gains(c, 0.0, lambda3)
        assert (kp, kd) == pytest.approx((c * lambda3, c + lambda3))
        low, high = stable_tde_gains(kp, kd, period)
        assert tde_gain_bounds(kp, kd, period) == pytest.approx((low, high), rel=1e-6)
        # Inside, the loop is stable; just outside either end, it is not.
        assert tde_loop_radius(low * 1.01, kp, kd, period) < 1.0
        assert tde_loop_radius(high * 0.99, kp, kd, period) < 1.0
        assert tde_loop_radius(low * 0.99, kp, kd, period) > 1.0
        assert tde_loop_radius(high * 1.01, kp, kd, period) > 1.0
    # Without an outer loop it is the TDE alone: |1 − r| < 1.
    assert stable_tde_gains(0.0, 1e-12, 0.01) == pytest.approx((0.0, 2.0))


@pytest.mark.slow
def test_a_slow_tde_mode_destabilises_the_implemented_law():
    """r below the low end: the law's error grows; above it: it decays (TDC, one inertia)."""
    kp, kd, period = 900.0, 60.0, 0.01  # poles at 30 and 30 rad/s
    low, _ = stable_tde_gains(kp, kd, period)
    for r, grows in ((0.7 * low, True), (1.5 * low, False)):
        states = run_tdc_on_one_inertia(0.8, r * 0.8, kp, kd, period, steps=3000)
        late = np.abs(states[-200:, 0]).max()
        early = np.abs(states[:200, 0]).max()
        assert bool(late > early) is grows, (r, low, early, late)


def test_scale_range_puts_the_extreme_eigenvalues_on_the_band_edges():
    q = sample_configurations(LIMITS_2DOF, 300, seed=8)
    masses = mass_matrices(planar_2dof, q)
    shape = np.diag(planar_2dof([0.0, 1.0]))
    band = practical_tde_band(5.0, 30.0, 0.01)
    assert band == pytest.approx((LOW_END_MARGIN * stable_tde_gains(150.0, 35.0, 0.01)[0],
                                  stable_tde_gains(150.0, 35.0, 0.01)[1]))
    low, high = scale_range(masses, shape, band)
    assert 0 < low < high
    # Independently: the eigenvalues of M⁻¹(s D) by numpy's general eigen-solver.
    def extreme(s):
        values = np.concatenate([np.linalg.eigvals(np.linalg.inv(m) @ np.diag(s * shape)).real
                                 for m in masses])
        return values.min(), values.max()

    assert extreme(low)[0] == pytest.approx(band[0], rel=1e-9)
    assert extreme(high)[1] == pytest.approx(band[1], rel=1e-9)
    # A constant diagonal M scaled by its own diagonal: every eigenvalue is s.
    m = np.diag([0.9, 0.2, 0.5])[None]
    assert scale_range(m, [0.9, 0.2, 0.5], (0.1, 1.5)) == pytest.approx((0.1, 1.5))


@pytest.mark.parametrize('arm', ['ur5e', 'panda'])
def test_shipped_m_bar_puts_every_tde_mode_in_the_band(arm):
    """The per-arm file's M̄, gains, rate and reference are consistent with docs/tuning.md:
    every eigenvalue of M(q)⁻¹M̄ along the file's reference lies in the practical band."""
    from anat_control.configuration import arm_file, offline_run
    from anat_control.sim.simulate import reference_of

    scenario, settings = offline_run(arm_file(arm))
    model = load_arm(scenario.arm)
    reference = reference_of(scenario)
    omega = float(scenario.reference.get('omega', 1.0))
    path = [reference.evaluate(t)[0]
            for t in np.linspace(0.0, 2 * math.pi / omega, 64, endpoint=False)]
    gains = tde_gains(mass_matrices(model.mass_matrix, path), settings.m_bar)
    lambda1, lambda3 = (float(np.max(settings.lambda1)), float(np.max(settings.lambda3)))
    low, high = practical_tde_band(lambda1, lambda3, scenario.control_period)
    assert low < gains.min() and gains.max() < high, (gains.min(), gains.max(), low, high)


def test_diagonal_m_bar_is_a_fraction_of_the_mass_diagonal_rounded():
    from anat_control.tuning import diagonal_m_bar

    arm = Anat3()
    q = np.array([0.0, 0.3, -0.5])
    m_bar = diagonal_m_bar(arm.mass_matrix, q)
    raw = 0.3 * np.diag(arm.mass_matrix(q))
    np.testing.assert_allclose(m_bar, raw, rtol=0.05)  # 2 significant digits
    assert all(len(f'{v:.6g}'.replace('0.', '').lstrip('0')) <= 2 for v in m_bar)
    with pytest.raises(ValueError, match='fraction'):
        diagonal_m_bar(arm.mass_matrix, q, fraction=0.0)
