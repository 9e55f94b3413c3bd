"""The delayed TDE loop's band (anat_control.tuning.delay_band) against closed forms and a
direct simulation.

Closed forms: docs/hold.md's band at d = 0 (``stable_tde_gains``), the pure TDE loop's
``2 sin(π / (2 (2d + 1)))`` and the polynomials of docs/delay.md §2. The simulation steps the
scalar plant ``m q̈ = τ − H`` with its own FIFO of torques and the TDE written out in torque
units as docs/delay.md §1 states it (C′'s acceleration from the last two velocities, as the
law takes it), independently of the module's matrix. The ANAT-3 checks run the package's
simulator with the law's own options for A, B and C′.
"""
import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from anat_control.laws.ntsosm import terminal_gain_bound as undelayed_terminal_gain_bound
from anat_control.tuning.delay_band import (
    LAW_VARIANTS,
    VARIANTS,
    characteristic_polynomial,
    law_variant,
    loop_matrix,
    loop_radius,
    pure_tde_limit,
    scaled_gain_bound,
    stable_band,
    stable_intervals,
    terminal_gain_bound,
)
from anat_control.tuning.rule import ntsosm_pd_gains, stable_tde_gains, tde_loop_matrix

pytestmark = pytest.mark.unit

LAMBDA1, LAMBDA3 = 5.0, 30.0
BENCH = Path(__file__).resolve().parents[1] / 'bench'


def pd_gains(c):
    """(k_d, k_p) = (c + λ3, c λ3) of docs/hold.md §2.1."""
    return c + LAMBDA3, c * LAMBDA3


def simulate(r, period, kd, kp, delay, variant, samples=2000, mass=2.0, load=3.0,
             error=1e-3):
    """|ε_k| of the scalar loop started at ε_0 = error, ε̇_0 = 0, holding against a constant
    load H; every torque sent before the start is the holding torque H."""
    m_bar = r * mass
    q, dq, dq_before = error, 0.0, 0.0
    sent = {}

    def torque(j):
        return sent.get(j, load)

    trace = np.empty(samples)
    for k in range(samples):
        accel = (dq - dq_before) / period          # over the last period: τ_{k−1−d} acted
        fed_back = torque(k - 1) if variant == 'commanded' else torque(k - 1 - delay)
        h_hat = fed_back - m_bar * accel           # eq. (15)
        q_pred, dq_pred = q, dq
        if variant == 'predicted':                 # the commands that act before τ_k does
            for j in range(k - delay, k):
                a = (torque(j) - h_hat) / m_bar
                q_pred, dq_pred = (q_pred + dq_pred * period + 0.5 * a * period ** 2,
                                   dq_pred + a * period)
        elif variant == 'held_acceleration':       # the measured motion carried over d h
            lead = delay * period
            q_pred, dq_pred = q + dq * lead + 0.5 * accel * lead ** 2, dq + accel * lead
        sent[k] = h_hat + m_bar * (-kd * dq_pred - kp * q_pred)   # eq. (18)
        acting = (torque(k - delay) - load) / mass
        dq_before = dq
        q, dq = q + dq * period + 0.5 * acting * period ** 2, dq + acting * period
        trace[k] = abs(q)
    return trace


@pytest.mark.parametrize('variant', VARIANTS)
@pytest.mark.slow
def test_no_delay_is_the_loop_and_band_of_hold_md(variant):
    for r, h, c in ((0.3, 0.01, 5.0), (1.2, 0.002, 45.0), (0.05, 0.001, 130.0)):
        kd, kp = pd_gains(c)
        assert np.array_equal(loop_matrix(r, h, kd, kp, 0, variant),
                              tde_loop_matrix(r, kp, kd, h))
    for h, c in ((0.01, 5.0), (0.01, 45.0), (0.01, 86.0), (0.002, 20.0), (0.001, 5.0)):
        low, high = stable_band(h, LAMBDA1, LAMBDA3, c=c, delay_samples=0, variant=variant)
        exact = stable_tde_gains(*ntsosm_pd_gains(c, 0.0, LAMBDA3), h)
        assert low == pytest.approx(exact[0], rel=1e-9)
        assert high == pytest.approx(exact[1], rel=1e-9)
    assert stable_band(0.01, LAMBDA1, LAMBDA3) == \
        stable_band(0.01, LAMBDA1, LAMBDA3, c=LAMBDA1, variant=variant)


@pytest.mark.parametrize('variant', ['commanded', 'delayed', 'held_acceleration'])
@pytest.mark.parametrize('delay', [0, 1, 2, 3])
def test_the_closed_form_polynomials_are_the_matrix_polynomials(variant, delay):
    for r, h, c in ((0.4, 0.01, 5.0), (1.1, 0.001, 45.0), (0.08, 0.01, 20.0)):
        kd, kp = pd_gains(c)
        matrix = loop_matrix(r, h, kd, kp, delay, variant)
        np.testing.assert_allclose(characteristic_polynomial(r, h, kd, kp, delay, variant),
                                   np.poly(matrix), rtol=0, atol=1e-10)


def test_exact_prediction_leaves_the_loop_of_no_delay_and_d_poles_at_zero():
    # r = 1: Ĥ is exact, so the prediction is the state at t_{k+d}: z^d × the d = 0 polynomial
    kd, kp = pd_gains(LAMBDA1)
    undelayed = characteristic_polynomial(1.0, 0.01, kd, kp, 0, 'predicted')
    for delay in (1, 2, 3):
        np.testing.assert_allclose(
            characteristic_polynomial(1.0, 0.01, kd, kp, delay, 'predicted'),
            np.r_[undelayed, np.zeros(delay)], rtol=0, atol=1e-12)


@pytest.mark.parametrize('delay', [0, 1, 2, 3])
@pytest.mark.slow
def test_the_pure_tde_loop_with_the_commanded_torque_is_stable_below_2_sin(delay):
    limit = 2.0 * math.sin(math.pi / (2.0 * (2 * delay + 1)))
    assert pure_tde_limit(delay, 'commanded') == pytest.approx(limit, rel=1e-15)
    assert pure_tde_limit(delay, 'delayed') == pure_tde_limit(delay, 'predicted') == \
        pure_tde_limit(delay, 'held_acceleration') == 2.0
    # the TDE alone, u_k = u_{k−1} − r u_{k−1−d}: the roots of z^{d+1} − z^d + r
    for r, inside in ((0.99 * limit, True), (1.01 * limit, False)):
        roots = np.roots(np.r_[1.0, -1.0, np.zeros(delay - 1), r] if delay else [1.0, r - 1.0])
        assert (np.abs(roots).max() < 1.0) == inside
    # closed around the outer loop, the band tends to (0, limit) as h k_d, h k_p → 0
    kd, kp = pd_gains(LAMBDA1)
    (low, high), = stable_intervals(1e-7, kd, kp, delay, 'commanded')
    assert low < 1e-3
    assert high == pytest.approx(limit, rel=1e-3)
    (low, high), = stable_intervals(1e-7, kd, kp, delay, 'delayed')
    assert high == pytest.approx(2.0, rel=1e-3)
    # and at 100 Hz the commanded torque's band sits below it
    band = stable_band(0.01, LAMBDA1, LAMBDA3, delay_samples=delay, variant='commanded')
    assert math.isnan(band.high) or band.high < limit


@pytest.mark.slow
def test_the_band_is_an_interval_and_shrinks_with_the_delay():
    for h in (0.01, 0.001):
        for variant in VARIANTS:
            bands = [stable_band(h, LAMBDA1, LAMBDA3, delay_samples=d, variant=variant)
                     for d in (0, 1, 2)]
            for shorter, longer in itertools.pairwise(bands):
                if not math.isnan(longer.low):
                    assert shorter.low <= longer.low < longer.high <= shorter.high
    # the commanded torque at 100 Hz with 2 samples of delay: no r at all
    band = stable_band(0.01, LAMBDA1, LAMBDA3, delay_samples=2, variant='commanded')
    assert math.isnan(band.low) and math.isnan(band.high)


CASES = [(0.01, 5.0, d, v) for d in (1, 2) for v in VARIANTS if (d, v) != (2, 'commanded')]
CASES += [(0.01, 45.0, 1, 'delayed'), (0.001, 5.0, 1, 'commanded'),
          (0.001, 5.0, 2, 'predicted'), (0.01, 45.0, 2, 'held_acceleration'),
          (0.001, 45.0, 2, 'held_acceleration')]


@pytest.mark.parametrize('period, c, delay, variant', CASES)
@pytest.mark.slow
def test_a_direct_simulation_decays_inside_the_band_and_grows_outside(period, c, delay,
                                                                      variant):
    low, high = stable_band(period, LAMBDA1, LAMBDA3, c=c, delay_samples=delay,
                            variant=variant)
    kd, kp = pd_gains(c)
    samples = round(20.0 / period)     # 20 s: 2000 samples at 100 Hz, as many seconds at 1 kHz
    tenth = samples // 10
    for r, inside in ((0.9 * low, False), (1.1 * low, True), (0.98 * high, True),
                      (1.02 * high, False)):
        trace = simulate(r, period, kd, kp, delay, variant, samples)
        radius = loop_radius(r, period, kd, kp, delay, variant)
        assert (radius < 1.0) == inside
        late = trace[-tenth:].max() / trace[0]
        if inside:
            assert late < 0.1, (r, late)
        else:
            assert late > 10.0, (r, late)
            # and it grows at the rate the spectral radius says, per sample
            rate = math.log(trace[-tenth:].max() / trace[-6 * tenth:-5 * tenth].max()) / \
                (5 * tenth)
            assert rate == pytest.approx(math.log(radius), rel=0.1), (r, rate)


@pytest.mark.parametrize('variant', VARIANTS)
@pytest.mark.slow
def test_anat3_held_with_a_one_sample_delay_is_stable_where_the_band_says(variant,
                                                                         monkeypatch):
    # The package's simulator (ANAT-3 one sample late, TDC with the loop's PD gains at
    # c = λ1, 100 Hz, M̄ = s · diag M(q0)) with the law's options for A, B and C′ (C
    # emulated; bench/bench_delay_band.py runs the same check with a bisection on s): the hold
    # decays for s 5 % inside either end of the scales the band predicts and grows 5 % outside.
    monkeypatch.syspath_prepend(str(BENCH))
    from bench_delay_band import hold_growth, mode_gains

    gains = mode_gains()
    low, high = stable_band(0.01, LAMBDA1, LAMBDA3, delay_samples=1, variant=variant)
    s_low, s_high = low / gains[0], high / gains[-1]
    assert s_low < s_high
    for scale, inside in ((s_low / 1.05, False), (s_low * 1.05, True),
                          (s_high / 1.05, True), (s_high * 1.05, False)):
        growth = hold_growth(scale, 100.0, 1, variant)
        assert (growth < 0) == inside, (scale, growth)


@pytest.mark.slow
def test_the_held_acceleration_prediction_widens_the_low_end_on_anat3_two_samples_late(
        monkeypatch):
    # 100 Hz, d = 2: at a scale below B's low end and above C′'s, the law's predict option
    # holds ANAT-3 where delayed alone lets it grow, as the bands say.
    monkeypatch.syspath_prepend(str(BENCH))
    from bench_delay_band import hold_growth, mode_gains

    gains = mode_gains()
    delayed = stable_band(0.01, LAMBDA1, LAMBDA3, delay_samples=2, variant='delayed')
    held = stable_band(0.01, LAMBDA1, LAMBDA3, delay_samples=2, variant='held_acceleration')
    scale = math.sqrt(held.low * delayed.low) / gains[0]
    assert held.low < scale * gains[0] < delayed.low
    assert scale * gains[-1] < held.high
    assert hold_growth(scale, 100.0, 2, 'delayed') > 0
    assert hold_growth(scale, 100.0, 2, 'held_acceleration') < 0


@pytest.mark.parametrize('tde_torque, compensation', sorted(LAW_VARIANTS))
@pytest.mark.slow
def test_the_bench_hold_is_the_simulator_run_and_the_law_options_are_their_variants(
        tde_torque, compensation, monkeypatch):
    # The bench's hold loop is simulate()'s to the bit, and with the plant reporting the torque
    # it applied, tde_torque measured is delayed (LAW_VARIANTS): the same trace.
    monkeypatch.syspath_prepend(str(BENCH))
    from bench_delay_band import hold_deviation, hold_scenario, hold_settings

    from anat_control.sim.simulate import simulate

    scenario = hold_scenario(100.0, 1, run_s=2.0)
    variant = law_variant(tde_torque, compensation)
    settings = hold_settings(0.5, 1, variant).replace(tde_torque=tde_torque,
                                                      delay_compensation=compensation)
    trace = simulate(scenario, settings)
    deviation = np.max(np.abs(trace.q - np.array(scenario.reference['start'])), axis=1)
    assert np.array_equal(deviation[1:], hold_deviation(0.5, 100.0, 1, variant, run_s=2.0,
                                                        stop_at=math.inf))
    same = simulate(scenario, hold_settings(0.5, 1, variant))
    assert np.array_equal(trace.q, same.q) and np.array_equal(trace.tau, same.tau)


@pytest.mark.slow
def test_the_terminal_gain_bound_is_hold_md_s_at_no_delay_and_keeps_the_range_stable():
    for gains in ((0.216, 1.265), (0.150, 1.006), (0.120, 1.065)):   # hold.md §6's arms
        for h in (0.01, 0.002):
            assert terminal_gain_bound(LAMBDA1, LAMBDA3, h, gains) == pytest.approx(
                undelayed_terminal_gain_bound(LAMBDA1, LAMBDA3, h, gains), rel=1e-8)
            for variant in VARIANTS:
                bound = terminal_gain_bound(LAMBDA1, LAMBDA3, h, gains, 1, variant)
                if bound == 0.0:     # even c = λ1 leaves an end of the range unstable
                    low, high = stable_band(h, LAMBDA1, LAMBDA3, delay_samples=1,
                                            variant=variant)
                    assert math.isnan(low) or not (low < gains[0] and gains[1] < high)
                    continue
                for c, inside in ((LAMBDA1 + 0.99 * bound, True),
                                  (LAMBDA1 + 1.01 * bound, False)):
                    low, high = stable_band(h, LAMBDA1, LAMBDA3, c=c, delay_samples=1,
                                            variant=variant)
                    assert (low < gains[0] and gains[1] < high) == inside, (variant, c)


@pytest.mark.parametrize('variant', ['delayed', 'held_acceleration'])
@pytest.mark.slow
def test_the_scaled_gain_bound_is_where_no_factor_on_m_bar_fits_any_more(variant):
    # The UR5e file's range of r (docs/hold.md §6), 100 Hz, one sample late.
    gains = (0.150, 1.006)
    bound, scale = scaled_gain_bound(LAMBDA1, LAMBDA3, 0.01, gains, 1, variant)
    assert 0 < bound < 100
    for c in (LAMBDA1, LAMBDA1 + 0.5 * bound, LAMBDA1 + 0.98 * bound):   # the factor fits
        low, high = stable_band(0.01, LAMBDA1, LAMBDA3, c=c, delay_samples=1, variant=variant)
        assert low < scale * gains[0] * 1.001 and scale * gains[1] < high
    low, high = stable_band(0.01, LAMBDA1, LAMBDA3, c=LAMBDA1 + 1.02 * bound, delay_samples=1,
                            variant=variant)
    assert high / low < gains[1] / gains[0]                             # no factor fits
    # with the factor free the bound is at least terminal_gain_bound's (factor 1)
    assert bound >= terminal_gain_bound(LAMBDA1, LAMBDA3, 0.01, gains, 1, variant)


def test_bad_arguments_are_refused():
    kd, kp = pd_gains(LAMBDA1)
    with pytest.raises(ValueError, match='variant'):
        loop_matrix(0.5, 0.01, kd, kp, 1, 'aligned')
    with pytest.raises(ValueError, match='delay_samples'):
        loop_matrix(0.5, 0.01, kd, kp, -1)
    with pytest.raises(ValueError, match='r and period'):
        loop_radius(0.0, 0.01, kd, kp)
    with pytest.raises(ValueError, match='lambda3'):
        stable_band(0.01, LAMBDA1, 0.0)
    with pytest.raises(ValueError, match='no variant'):
        law_variant('commanded', 'predict')
