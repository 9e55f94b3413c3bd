"""The two baselines of the robustness lab: STA-TDE (a registry law) and computed torque."""
import math

import numpy as np
import pytest

from anat_control.analysis import metrics
from anat_control.arms import load_arm
from anat_control.arms.anat3 import Anat3, ArmParameters
from anat_control.laws import LAW_PARAMETERS, LAWS, LawError, LawSettings, get_law, make_law
from anat_control.laws.computed_torque import (
    ComputedTorqueLaw,
    ComputedTorqueSettings,
    NominalModel,
    bias_force,
)
from anat_control.laws.super_twisting import DEFAULT_PERTURBATION_RATE, levant_gains
from anat_control.sim.scenario import PAPER_Q0, Scenario, get_scenario
from anat_control.sim.simulate import simulate
from anat_control.tuning.robustness import simulate_computed_torque

pytestmark = pytest.mark.unit

# --- STA-TDE --------------------------------------------------------------------------------

def numpy_sta(samples, lam, k1, k2, m_bar, tau_init):
    """The discrete equations of docs/robustness.md §2.1, transcribed in plain numpy, with the
    shared TDE of docs/method.md §4.3-4.5 (velocity estimate, no low-pass, no limits)."""
    torques, surfaces = [], []
    w = tau_prev = dq_prev = t_prev = None
    for k, (t, q, dq, q_d, dq_d, ddq_d) in enumerate(samples):
        h = 0.0 if k == 0 else t - t_prev
        s = (dq - dq_d) + lam * (q - q_d)
        w = (np.zeros_like(q) if k == 0 else w) - k2 * h * np.sign(s)
        v = ddq_d - lam * (dq - dq_d) - k1 * np.sqrt(np.abs(s)) * np.sign(s) + w
        tau = tau_init + m_bar * v if k == 0 else \
            tau_prev - m_bar * (dq - dq_prev) / h + m_bar * v
        torques.append(tau)
        surfaces.append(s)
        tau_prev, dq_prev, t_prev = tau, dq, t
    return np.array(torques), np.array(surfaces)


def random_samples(n, count, seed):
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.005, 0.015, count))  # jittered steps
    return [(t[k], rng.normal(0, 0.05, n), rng.normal(0, 0.3, n), rng.normal(0, 0.05, n),
             rng.normal(0, 0.3, n), rng.normal(0, 1.0, n)) for k in range(count)]


@pytest.mark.parametrize('n', [1, 3, 7])
def test_sta_kernel_matches_a_numpy_transcription_of_its_discrete_equations(n):
    rng = np.random.default_rng(n)
    lam, k1, k2 = rng.uniform(2, 8, n), rng.uniform(1, 4, n), rng.uniform(1, 5, n)
    m_bar, tau_init = rng.uniform(0.05, 0.5, n), rng.normal(0, 1, n)
    law = make_law(LawSettings(law='sta', sta_lambda=lam.tolist(), sta_k1=k1.tolist(),
                               sta_k2=k2.tolist(), m_bar=m_bar.tolist(),
                               tau_init=tau_init.tolist()), n_joints=n)
    samples = random_samples(n, 40, seed=10 + n)
    expected_tau, expected_s = numpy_sta(samples, lam, k1, k2, m_bar, tau_init)
    for k, sample in enumerate(samples):
        tau = law.update(*sample)
        np.testing.assert_allclose(tau, expected_tau[k], rtol=1e-12, atol=1e-12)
        signals = law.signals
        np.testing.assert_allclose(signals['sigma'], expected_s[k], rtol=1e-12, atol=1e-15)
        assert np.all(np.isnan(signals['S']))


def test_sta_is_a_registry_law_with_its_settings_defined_once():
    assert 'sta' in LAWS and get_law('sta').NAME == 'sta'
    names = {p.name: p for p in LAW_PARAMETERS}
    k1, k2 = levant_gains(DEFAULT_PERTURBATION_RATE)
    assert (names['sta_k1'].default, names['sta_k2'].default) == (k1, k2)
    assert k1 == pytest.approx(1.5 * math.sqrt(2.0)) and k2 == pytest.approx(2.2)
    for name in ('sta_lambda', 'sta_k1', 'sta_k2'):
        assert names[name].type == 'per_joint' and names[name].description
        with pytest.raises(ValueError, match=name):
            LawSettings(law='sta', **{name: 0.0}).arrays(3)
    with pytest.raises(ValueError, match='perturbation_rate'):
        levant_gains(-1.0)


@pytest.mark.parametrize('bad', ['nan_state', 'stamp', 'huge'])
def test_a_refused_sample_leaves_the_sta_integral_term_untouched(bad):
    samples = random_samples(3, 12, seed=3)
    law, twin = (make_law(LawSettings(law='sta'), n_joints=3) for _ in range(2))
    for sample in samples[:6]:
        law.update(*sample)
        twin.update(*sample)
    state, clock = law._state.copy(), law._clock.copy()
    t, q, dq, q_d, dq_d, ddq_d = samples[6]
    refused = {'nan_state': (t, q, dq * math.nan, q_d, dq_d, ddq_d),
               'stamp': (samples[5][0], q, dq, q_d, dq_d, ddq_d),
               # finite inputs whose torque is not: (q̇_k − q̇_(k−1))/h overflows
               'huge': (t, q, dq * 0 + 1e307, q_d, dq_d, ddq_d)}[bad]
    with pytest.raises(LawError):
        law.update(*refused)
    assert np.array_equal(law._state, state) and np.array_equal(law._clock, clock)
    w_row = get_law('sta').STATE.w
    assert np.any(state[w_row] != 0)  # the integral term had moved: a real check
    for sample in samples[6:]:
        np.testing.assert_array_equal(law.update(*sample), twin.update(*sample))


@pytest.mark.slow
def test_sta_tracks_anat3_on_the_paper_scenario_with_a_smooth_torque():
    scenario = get_scenario('paper')
    sta = metrics.compute(simulate(scenario, LawSettings(law='sta')))
    smc = metrics.compute(simulate(scenario, LawSettings(law='smc')))
    assert max(sta['rms_after']) < 1.5e-3  # measured 3.0e-4, 1.3e-4, 1.08e-3 rad
    assert all(c is not None and c < 1.0 for c in sta['convergence_time_s'])
    # the switching acts on ẇ, so the torque is continuous: far smoother than SMC-TDE's
    assert all(a < 0.2 * b for a, b in zip(sta['torque_tv_per_s'], smc['torque_tv_per_s'],
                                           strict=True))


# --- computed torque ------------------------------------------------------------------------

def hold_scenario(q_ref, q0=None, **changes):
    """At rest at q0 (default q_ref), the reference the constant pose q_ref, no eq. (31)."""
    q_ref = tuple(float(v) for v in q_ref)
    return Scenario(**{'duration': 2.0, 'disturbance_scale': 0.0, 'q0': q0 or q_ref,
                       'reference': {'kind': 'sinusoid', 'amplitude': [0.0] * len(q_ref),
                                     'offset': list(q_ref)}, **changes})


@pytest.mark.parametrize('arm', ['anat3', 'panda'])
@pytest.mark.slow
def test_the_nominal_model_is_the_plants_arm_scaled_by_its_stated_error(arm):
    plant_arm = load_arm(arm)
    n = plant_arm.n_joints
    rng = np.random.default_rng(1)
    exact, scaled = NominalModel(arm, 0.0), NominalModel(arm, 0.1)
    for _ in range(3):
        q, dq = rng.uniform(-1.0, 1.0, n), rng.normal(0, 1, n)
        mass = plant_arm.mass_matrix(q)
        assert np.array_equal(exact.mass_matrix(q), mass)
        np.testing.assert_allclose(scaled.mass_matrix(q), 1.1 * mass, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(scaled.bias(q, dq), 1.1 * exact.bias(q, dq), rtol=1e-12,
                                   atol=1e-12)
    # the forward dynamics of the arm: M q̈ + C q̇ + G = τ, so the bias force is τ − M q̈
    anat3 = Anat3(ArmParameters())
    q, dq, tau = rng.normal(0, 1, 3), rng.normal(0, 1, 3), rng.normal(0, 3, 3)
    ddq = anat3.forward_dynamics(q, dq, tau)
    np.testing.assert_allclose(anat3.mass_matrix(q) @ ddq + bias_force(anat3, q, dq), tau,
                               rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match='model_error'):
        NominalModel(arm, -1.0)


@pytest.mark.parametrize('arm', ['anat3', 'panda'])
@pytest.mark.slow
def test_computed_torque_with_the_exact_model_holds_a_pose_to_machine_precision(arm):
    q_ref = PAPER_Q0 if arm == 'anat3' else tuple(load_arm(arm).q)
    scenario = hold_scenario(q_ref, arm=arm, inner_step=None if arm != 'anat3' else 5e-4)
    trace = simulate_computed_torque(scenario, ComputedTorqueSettings(model_error=0.0))
    assert np.max(np.abs(trace.eps)) < 1e-12
    # with a 10 % model error the same pose sags under the misjudged gravity
    worse = simulate_computed_torque(scenario, ComputedTorqueSettings(model_error=0.1))
    assert np.max(np.abs(worse.eps)) > 1e-4


def test_computed_torque_error_decays_as_its_sampled_pd_says():
    offset = np.array([0.02, -0.03, 0.01])
    period = 0.01
    scenario = hold_scenario(PAPER_Q0, q0=tuple(np.add(PAPER_Q0, offset)), duration=3.0)
    trace = simulate_computed_torque(scenario, ComputedTorqueSettings(model_error=0.0))
    kp, kd = 25.0, 10.0
    # the PD law with the acceleration held over each period: ε_(k+1) = ε_k + h ε̇_k + h²/2 a_k
    step = np.array([[1 - period**2 * kp / 2, period - period**2 * kd / 2],
                     [-period * kp, 1 - period * kd]])
    state, predicted = np.stack([offset, np.zeros(3)]), []
    for _ in trace.t:
        predicted.append(state[0])
        state = step @ state
    deviation = np.max(np.abs(trace.eps - np.array(predicted)), axis=0) / np.abs(offset)
    assert np.all(deviation < 2e-3)  # measured 7e-6, 3.1e-4, 6.6e-4: M, G vary in a period
    continuous = offset * (1 + 5 * trace.t[:, None]) * np.exp(-5 * trace.t[:, None])
    assert np.all(np.max(np.abs(trace.eps - continuous), axis=0) < 2e-2 * np.abs(offset))
    assert np.max(np.abs(trace.eps[-1])) < 1e-4 * np.max(np.abs(offset))


@pytest.mark.slow
def test_a_stated_model_error_makes_computed_torque_track_worse():
    scenario = get_scenario('paper', disturbance_scale=0.0, duration=8.0)
    rms = {e: max(metrics.compute(simulate_computed_torque(
        scenario, ComputedTorqueSettings(model_error=e)))['rms_after']) for e in (0.0, 0.1)}
    assert rms[0.0] < 5e-4        # measured 2.5e-4 rad: the zero-order hold's error
    assert rms[0.1] > 10 * rms[0.0]


def test_computed_torque_refuses_bad_samples_and_keeps_its_last_time():
    law = ComputedTorqueLaw(NominalModel('anat3'))
    zeros = np.zeros(3)
    law.update(0.0, zeros + 0.1, zeros, zeros, zeros, zeros)
    for bad in [(0.01, zeros * math.nan, zeros, zeros, zeros, zeros),
                (0.0, zeros, zeros, zeros, zeros, zeros),
                (0.01, np.zeros(2), zeros, zeros, zeros, zeros)]:
        with pytest.raises(LawError):
            law.update(*bad)
    assert law.samples == 1
    law.update(0.01, zeros, zeros, zeros, zeros, zeros)
    assert np.all(np.isnan(law.signals['sigma'])) and law.signals['tau'].shape == (3,)
    with pytest.raises(ValueError, match='kp'):
        ComputedTorqueLaw(NominalModel('anat3'), ComputedTorqueSettings(kp=[1.0, 2.0]))
