"""The discrete laws of docs/method.md, checked step by step by hand and in closed loop."""
import importlib
import json
import math
import types

import numpy as np
import pytest

from anat_control.analysis import metrics
from anat_control.arms import load_arm
from anat_control.laws import (
    LAW_MODULES,
    LAW_PARAMETERS,
    LAWS,
    LawError,
    LawSettings,
    get_law,
    layout,
    make_law,
    ntsosm,
    registry,
    smc,
    tde,
)
from anat_control.reference import Hold, make_reference
from anat_control.sim.plant import Plant, SampleClock
from anat_control.sim.scenario import Scenario, get_scenario
from anat_control.sim.simulate import simulate
from anat_control.tuning.rule import ntsosm_pd_gains, tde_gains, tde_loop_radius

pytestmark = pytest.mark.unit

ZERO = np.zeros(1)


def test_ntsosm_first_three_samples_by_hand():
    """One joint, q_d ≡ 0, τ_init = 0, default mode (c = 0), steps of 0.01 s."""
    lam1, lam2, lam3, K, m, alpha, beta = 5.0, 2.0, 30.0, 2.0, 0.15, 0.25, 0.4
    law = make_law(LawSettings(rho_min=1e-12), n_joints=1)
    samples = [(0.00, 0.10, 0.00), (0.01, 0.099, -0.2), (0.02, 0.097, -0.25)]
    sigma_prev = phi = None
    dq_prev = tau_prev = None
    for k, (t, q, dq) in enumerate(samples):
        tau = law.update(t, np.array([q]), np.array([dq]), ZERO, ZERO, ZERO)[0]
        # by hand, docs/method.md section 4
        rho = q * q + 1e-12
        g = math.exp(-beta * t) * rho ** -alpha
        sigma = dq + lam1 * q + lam2 * g * q
        E = g * (dq - beta * q - 2 * alpha * (q * dq) / rho * q)
        W = 0.0 - lam1 * dq - lam2 * E - lam3 * sigma  # λ1 ε̇, not λ1 ε (the erratum)
        if k == 0:
            S, phi = 0.0, 0.0  # the designed S(0) = −c, c = 0 by default
            expected = m * W
        else:
            h = t - samples[k - 1][0]
            S = (sigma - sigma_prev) / h + lam3 * sigma
            phi += h * np.sign(S)
            a = (dq - dq_prev) / h
            expected = tau_prev - m * a + m * (W - K * phi)
        assert tau == pytest.approx(expected, rel=1e-12)
        signals = law.signals
        assert signals['sigma'][0] == pytest.approx(sigma, rel=1e-12)
        assert signals['S'][0] == pytest.approx(S, rel=1e-12)
        sigma_prev, dq_prev, tau_prev = sigma, dq, tau


def test_literal_integration_constant_starts_from_tau_init():
    law = make_law(integration_constant='literal', tau_init=[0.5, -0.2, 0.1])
    q = np.array([0.15, -0.1, 0.1])
    tau0 = law.update(0.0, q, np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))
    np.testing.assert_allclose(tau0, [0.5, -0.2, 0.1])  # ∫u_0 = W_0 − W_0 = 0
    default = make_law(tau_init=[0.5, -0.2, 0.1])
    step = default.update(0.0, q, np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))
    assert np.all(np.abs(step - tau0) > 0.1)  # S(0) = 0 costs a torque step M̄ W(0)


@pytest.mark.slow
def test_reaching_phase_follows_the_integration_constant_and_eq_20():
    """Literal c = W(0): S(0) = −W(0), and S reaches 0 within |S(0)|/K (eq. 20, δ ≈ 0).

    Default c = 0: S(0) = 0, so there is no reaching phase at all.
    """
    scenario = get_scenario('paper', duration=15.0)
    literal = simulate(scenario, LawSettings(integration_constant='literal'))
    lit = metrics.compute(literal, switching_gain=[2.0] * 3)
    # K dominates the TDE error (δ small), so S reaches 0 close to |S(0)|/K ...
    for j in (0, 2):
        assert lit['reaching_time_s'][j] == pytest.approx(lit['reaching_bound_s'][j], rel=0.1)
    # ... and joint 2's |S(0)|/K exceeds the run: no reaching within it
    assert lit['reaching_bound_s'][1] > 15.0 and lit['reaching_time_s'][1] is None
    assert lit['rms_after'][1] > 0.05  # still reaching: poor tracking (docs/method.md)
    default = metrics.compute(simulate(scenario, LawSettings()), switching_gain=[2.0] * 3)
    assert default['s0'] == [0.0, 0.0, 0.0] and max(default['reaching_time_s']) == 0.0
    assert max(default['rms_after']) < 1e-3


def test_literal_s0_is_minus_w0():
    law = make_law(integration_constant='literal')
    q = np.array([0.15, -0.1, 0.1])
    law.update(0.0, q, np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))
    np.testing.assert_array_equal(law.signals['S'], -law._state[ntsosm.STATE.w0])


def test_settings_survive_a_json_round_trip():
    settings = LawSettings(effort_limits=[10.0, math.inf, 5.0], lambda1=[4.0, 5.0, 6.0])
    text = json.dumps(settings.to_dict()).replace('Infinity', 'null')  # as metrics.json
    assert LawSettings.from_dict(json.loads(text)).arrays(3)[0].tolist() == \
        settings.arrays(3)[0].tolist()


def test_sliding_mode_is_kept_once_reached():
    """Once e^(−βt) has tamed the terminal term, S and σ stay near 0 (eqs. 9, 10)."""
    trace = simulate(get_scenario('paper', duration=10.0), LawSettings())
    late = trace.t > 6.0
    assert np.max(np.abs(trace.S[late])) < 0.2
    assert np.max(np.abs(trace.sigma[late])) < 0.005
    assert np.max(np.abs(trace.S[trace.t < 0.1])) > 10  # and they were not at the start


def test_smc_and_tdc_first_samples_by_hand():
    q, dq = np.array([0.1]), np.array([0.3])
    qd, dqd, ddqd = np.array([0.05]), np.array([0.1]), np.array([-0.4])
    e, ed = 0.05, 0.2
    smc = make_law(LawSettings(law='smc'), n_joints=1)
    tau0 = smc.update(0.0, q, dq, qd, dqd, ddqd)[0]
    assert tau0 == pytest.approx(0.15 * (-0.4 - 5 * ed - 2 * np.sign(ed + 5 * e)))
    tau1 = smc.update(0.01, q + 0.003, dq + 0.02, qd, dqd, ddqd)[0]
    e1, ed1 = e + 0.003, ed + 0.02
    assert tau1 == pytest.approx(tau0 - 0.15 * 0.02 / 0.01
                                 + 0.15 * (-0.4 - 5 * ed1 - 2 * np.sign(ed1 + 5 * e1)))
    tdc = make_law(LawSettings(law='tdc', tdc_kp=25, tdc_kd=10), n_joints=1)
    assert tdc.update(0.0, q, dq, qd, dqd, ddqd)[0] == \
        pytest.approx(0.15 * (-0.4 - 10 * ed - 25 * e))
    assert np.isnan(tdc.signals['S'][0])


def test_acceleration_estimates_as_printed():
    """Default: the interval τ_{k−1} acted in; eq. (17): the one before; eq. (16): positions."""
    samples = [(0.0, 0.0, 0.0), (0.01, 0.001, 0.2), (0.02, 0.004, 0.5), (0.03, 0.009, 0.7)]
    for mode, accel in (('velocity', (0.7 - 0.5) / 0.01), ('eq17', (0.5 - 0.2) / 0.01),
                        ('eq16', (0.004 - 2 * 0.001 + 0.0) / 1e-4)):
        law = make_law(LawSettings(law='tdc', accel_estimate=mode), n_joints=1)
        taus = [law.update(t, np.array([q]), np.array([dq]), ZERO, ZERO, ZERO)[0]
                for t, q, dq in samples]
        assert law.signals['h_hat'][0] == pytest.approx(taus[2] - 0.15 * accel), mode


def test_effort_limit_clamps_and_the_clamped_torque_is_fed_back():
    law = make_law(LawSettings(law='tdc', effort_limits=0.05), n_joints=1)
    big = np.array([1.0])
    assert law.update(0.0, big, ZERO, ZERO, ZERO, ZERO)[0] == pytest.approx(-0.05)
    # next Ĥ = τ_{k−1} − M̄ a uses the clamped −0.05, not the raw value
    law.update(0.01, big, ZERO, ZERO, ZERO, ZERO)
    assert law.signals['h_hat'][0] == pytest.approx(-0.05)
    law.applied(np.array([0.02]))
    law.update(0.02, big, ZERO, ZERO, ZERO, ZERO)
    assert law.signals['h_hat'][0] == pytest.approx(0.02)


def test_lowpass_of_eq_28():
    plain = make_law(LawSettings(law='tdc'), n_joints=1)
    filtered = make_law(LawSettings(law='tdc', lowpass_gamma=50.0), n_joints=1)
    for law in (plain, filtered):
        law.update(0.0, np.array([0.1]), ZERO, ZERO, ZERO, ZERO)
    raw = plain.update(0.01, np.array([0.1]), ZERO, ZERO, ZERO, ZERO)[0]
    tau = filtered.update(0.01, np.array([0.1]), ZERO, ZERO, ZERO, ZERO)[0]
    prev = 0.15 * (-25 * 0.1)
    assert tau == pytest.approx(0.5 / 1.5 * raw + 1 / 1.5 * prev)


@pytest.mark.parametrize('bad', [
    (0.01, [math.nan], [0.0]),    # non-finite state
    (0.0, [0.1], [0.0]),          # same stamp again
    (-0.01, [0.1], [0.0]),        # stamp going back
])
def test_a_refused_sample_leaves_the_law_untouched(bad):
    law = make_law(n_joints=1)
    law.update(0.0, np.array([0.1]), ZERO, ZERO, ZERO, ZERO)
    twin = make_law(n_joints=1)
    twin.update(0.0, np.array([0.1]), ZERO, ZERO, ZERO, ZERO)
    t, q, dq = bad
    with pytest.raises(LawError):
        law.update(t, np.array(q), np.array(dq), ZERO, ZERO, ZERO)
    good = (0.02, np.array([0.09]), np.array([-0.1]), ZERO, ZERO, ZERO)
    assert law.update(*good)[0] == twin.update(*good)[0]


@pytest.mark.parametrize('field,value', [
    ('lambda1', -1.0), ('m_bar', [0.1, 0.2]), ('alpha', 0.6), ('beta', 0.0),
    ('switching_gain', math.nan), ('law', 'pid'), ('accel_estimate', 'eq99'),
    ('effort_limits', 0.0), ('lowpass_gamma', -1.0), ('integration_constant', 'x')])
def test_bad_settings_are_refused_with_their_name(field, value):
    with pytest.raises(ValueError, match=field):
        make_law(**{field: value})


def test_configure_keeps_old_gains_when_new_ones_are_bad():
    law = make_law()
    with pytest.raises(ValueError, match='lambda3'):
        law.configure(law.settings.replace(lambda3=-2.0))
    assert law.settings.lambda3 == 30.0


def test_batch_rows_equal_single_runs():
    rng = np.random.default_rng(3)
    batch = make_law(batch=4)
    singles = [make_law() for _ in range(4)]
    for k in range(5):
        q, dq, qd = rng.normal(size=(3, 4, 3)) * 0.1
        taus = batch.update(0.01 * k, q, dq, qd, np.zeros((4, 3)), np.zeros((4, 3)))
        for b, law in enumerate(singles):
            np.testing.assert_array_equal(
                taus[b], law.update(0.01 * k, q[b], dq[b], qd[b], np.zeros(3), np.zeros(3)))


def test_reset_starts_afresh():
    law = make_law()
    args = (np.array([0.15, -0.1, 0.1]), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))
    first = law.update(0.0, *args)
    law.update(0.01, *args)
    law.reset()
    np.testing.assert_array_equal(law.update(5.0, *args), first)


def test_laws_are_found_by_name_in_the_registry():
    assert LAWS == tuple(LAW_MODULES) == ('ntsosm', 'smc', 'tdc', 'sta')
    for name in LAWS:
        law = get_law(name)
        assert name == law.NAME
        assert make_law(law=name).name == name


@pytest.mark.parametrize('build', [
    lambda: get_law('pid'),
    lambda: make_law(law='pid'),
    lambda: make_law().configure(LawSettings(law='pid')),
    lambda: LawSettings(law='PID').arrays(3),
])
def test_an_unknown_law_is_an_error_naming_the_known_ones(build):
    with pytest.raises(ValueError, match="'ntsosm', 'smc', 'tdc'"):
        build()


def test_every_setting_is_one_param_with_the_settings_default():
    fields = LawSettings.__dataclass_fields__
    assert [p.name for p in LAW_PARAMETERS] == list(fields)
    defaults = LawSettings()
    for param in LAW_PARAMETERS:
        assert getattr(defaults, param.name) == param.default, param.name
        assert param.description and not param.read_only, param.name
        if param.type == 'per_joint':  # the default itself passes the definition
            assert param.validate(param.default, n_joints=2) == param.default
    assert defaults.effort_limits == math.inf  # inf is the one encoding of "no limit"


def test_gains_sit_in_the_rows_their_layout_names():
    settings = LawSettings(lambda1=[4.0, 5.0], switching_gain=3.0, m_bar=[0.1, 0.2],
                           tau_init=-1.0, alpha=0.3, integration_constant='literal',
                           accel_estimate='eq16', lowpass_gamma=7.0)
    gains, scalars = settings.arrays(2)
    assert gains.shape == (len(ntsosm.GAINS), 2) and scalars.shape == (len(ntsosm.SCALARS),)
    assert gains[ntsosm.GAINS.lambda1].tolist() == [4.0, 5.0]
    assert gains[ntsosm.GAINS.switching_gain].tolist() == [3.0, 3.0]
    assert gains[tde.GAINS.m_bar].tolist() == [0.1, 0.2]
    assert gains[tde.GAINS.tau_init].tolist() == [-1.0, -1.0]
    assert gains[tde.GAINS.effort_limits].tolist() == [math.inf, math.inf]
    assert scalars[ntsosm.SCALARS.alpha] == 0.3
    assert scalars[ntsosm.SCALARS.integration_constant] == ntsosm.LITERAL
    assert scalars[tde.SCALARS.accel_estimate] == tde.EQ16
    assert scalars[tde.SCALARS.lowpass_gamma] == 7.0
    smc_gains, _ = settings.replace(law='smc', smc_lambda=[6.0, 8.0]).arrays(2)
    assert smc_gains.shape == (len(smc.GAINS), 2)
    assert smc_gains[smc.GAINS.smc_lambda].tolist() == [6.0, 8.0]
    assert smc_gains[tde.GAINS.m_bar].tolist() == [0.1, 0.2]


def test_every_law_layout_extends_the_tde_layouts():
    for law in LAW_MODULES.values():
        for mine, shared in ((law.GAINS, tde.GAINS), (law.SCALARS, tde.SCALARS),
                             (law.STATE, tde.STATE), (law.OUT, tde.OUT)):
            assert mine[:len(shared)] == tuple(range(len(shared)))
            assert mine._fields[:len(shared)] == shared._fields
        assert tde.OUT._fields[:len(tde.SIGNALS)] == tde.SIGNALS


def test_a_law_module_whose_layout_does_not_match_its_settings_is_refused():
    bad = types.SimpleNamespace(
        __name__='broken_law', PARAMETERS=smc.PARAMETERS, SCALARS=smc.SCALARS,
        GAINS=layout.extend('G', tde.GAINS, 'smc_switching_gain', 'smc_lambda'),  # swapped
        STATE=layout.extend('X', tde.STATE, 'memory'), OUT=tde.OUT)           # not staged
    with pytest.raises(TypeError, match='GAINS must name.*OUT must stage'):
        registry.check_layouts(bad)


def test_settings_round_trip_with_inf_effort_limits():
    for limits in (math.inf, [10.0, math.inf, 5.0]):
        settings = LawSettings(effort_limits=limits, lambda1=[4.0, 5.0, 6.0])
        assert LawSettings.from_dict(settings.to_dict()) == settings
        text = json.dumps(settings.to_dict(), allow_nan=True).replace('Infinity', 'null')
        assert LawSettings.from_dict(json.loads(text)) == settings


class NumpyNtsosm:
    """NTSOSM-TDE for n joints written from the equations with numpy (default mode)."""

    def __init__(self, lam1, lam2, lam3, K, m_bar, alpha=0.25, beta=0.4, rho_min=1e-12,
                 terminal_gain_limit=0.0):
        self.lam1, self.lam2, self.lam3, self.K, self.m_bar = lam1, lam2, lam3, K, m_bar
        self.alpha, self.beta, self.rho_min = alpha, beta, rho_min
        self.limit = np.asarray(terminal_gain_limit, dtype=float)  # 0 = no bound
        self.past = None

    def update(self, t, q, dq, q_d, dq_d, ddq_d):
        e, ed = q - q_d, dq - dq_d
        t0 = t if self.past is None else self.past['t0']
        decay = math.exp(-self.beta * (t - t0))
        # docs/hold.md §5: ρ_h = (λ2 e^(−βt) / G)^(1/α) per joint, 0 where G = 0
        bounded = self.limit > 0
        rho_h = np.where(bounded, (self.lam2 * decay / np.where(bounded, self.limit, 1.0))
                         ** (1 / self.alpha), 0.0)
        rho = e @ e + self.rho_min + rho_h
        g = decay * rho ** -self.alpha
        sigma = ed + self.lam1 * e + self.lam2 * g * e
        E = g * (ed - self.beta * (1 - rho_h / rho) * e
                 - 2 * self.alpha * (e @ ed) / rho * e)
        W = ddq_d - self.lam1 * ed - self.lam2 * E - self.lam3 * sigma
        if self.past is None:
            phi = np.zeros_like(e)
            tau = self.m_bar * W
        else:
            h = t - self.past['t']
            S = (sigma - self.past['sigma']) / h + self.lam3 * sigma
            phi = self.past['phi'] + h * np.sign(S)
            tau = self.past['tau'] - self.m_bar * (dq - self.past['dq']) / h \
                + self.m_bar * (W - self.K * phi)
        self.past = dict(t0=t0, t=t, sigma=sigma, phi=phi, dq=dq, tau=tau)
        return tau


def test_a_seven_joint_law_matches_the_equations_and_its_batch():
    rng = np.random.default_rng(7)
    n = 7
    gains = dict(lambda1=rng.uniform(3, 6, n), lambda2=rng.uniform(1, 3, n),
                 lambda3=rng.uniform(20, 40, n), switching_gain=rng.uniform(1, 3, n),
                 m_bar=rng.uniform(0.05, 2.0, n))
    law = make_law(n_joints=n, **{k: v.tolist() for k, v in gains.items()})
    reference = NumpyNtsosm(gains['lambda1'], gains['lambda2'], gains['lambda3'],
                            gains['switching_gain'], gains['m_bar'])
    batch = {name: make_law(n_joints=n, batch=3, law=name, m_bar=gains['m_bar'].tolist())
             for name in LAWS}
    singles = {name: [make_law(n_joints=n, law=name, m_bar=gains['m_bar'].tolist())
                      for _ in range(3)] for name in LAWS}
    for k in range(30):
        t = 0.002 * k + 0.0001 * rng.uniform()  # non-uniform steps
        q, dq, q_d, dq_d, ddq_d = rng.normal(size=(5, n)) * 0.1
        np.testing.assert_allclose(law.update(t, q, dq, q_d, dq_d, ddq_d),
                                   reference.update(t, q, dq, q_d, dq_d, ddq_d),
                                   rtol=1e-9, atol=1e-9)
        inputs = rng.normal(size=(5, 3, n)) * 0.1
        for name in LAWS:
            taus = batch[name].update(t, *inputs)
            assert taus.shape == (3, n)
            for b, single in enumerate(singles[name]):
                np.testing.assert_array_equal(taus[b], single.update(t, *inputs[:, b]))
    assert law.samples == 30 and law.signals['sigma'].shape == (n,)


FEEDFORWARD_LAW = '''
"""A law in one module: pure feed-forward, v_k = q̈_d (for the registry test)."""
import numba
from anat_control.laws import tde

NAME = 'feedforward'
PARAMETERS = ()
GAINS, SCALARS, STATE, OUT = tde.GAINS, tde.SCALARS, tde.STATE, tde.OUT


@numba.njit(cache=True)
def command(k, h, elapsed, gains, scalars, state, q, dq, q_d, dq_d, ddq_d, out):
    for j in range(q.shape[0]):
        out[OUT.v, j] = ddq_d[j]
        out[OUT.sigma, j] = 0.0
        out[OUT.S, j] = 0.0


def _kernels(stamp):
    @numba.njit(cache=True)
    def step_row(gains, scalars, state, clock, t, q, dq, q_d, dq_d, ddq_d, out):
        return tde.step_row(command, stamp, gains, scalars, state, clock, t, q, dq, q_d, dq_d,
                            ddq_d, out)
    return step_row


step_row = _kernels(tde.source_stamp(__file__))
'''


@pytest.mark.slow
def test_a_new_law_is_one_module_on_the_shared_tde_part(tmp_path, monkeypatch):
    """What a law module must define, checked by the registry, and the TDE it gets."""
    (tmp_path / 'feedforward_law.py').write_text(FEEDFORWARD_LAW)
    monkeypatch.syspath_prepend(str(tmp_path))
    law = importlib.import_module('feedforward_law')
    registry.check_layouts(law)
    gains, scalars = LawSettings(law='tdc', m_bar=[0.2, 0.5], tau_init=[1.0, -1.0]).arrays(2)
    gains, scalars = gains[:len(law.GAINS)], scalars[:len(law.SCALARS)]  # the shared rows
    state = np.zeros((len(law.STATE), 2))
    clock = np.zeros(len(tde.CLOCK))
    out = np.full((len(law.OUT), 2), math.nan)
    ddq_d, zeros = np.array([2.0, -4.0]), np.zeros(2)
    assert law.step_row(gains, scalars, state, clock, 0.0, zeros, zeros, zeros, zeros, ddq_d,
                        out) == tde.OK
    tau0 = out[tde.OUT.tau].copy()
    np.testing.assert_array_equal(tau0, [1.0 + 0.2 * 2.0, -1.0 + 0.5 * -4.0])  # τ_init + M̄v
    dq = np.array([0.01, 0.03])
    assert law.step_row(gains, scalars, state, clock, 0.01, zeros, dq, zeros, zeros, ddq_d,
                        out) == tde.OK
    np.testing.assert_allclose(out[tde.OUT.tau], tau0 - [0.2, 0.5] * dq / 0.01
                               + [0.2, 0.5] * ddq_d, rtol=1e-12)  # eqs. (15), (18)
    assert clock[tde.CLOCK.count] == 2


@pytest.mark.parametrize('name', LAWS)
def test_a_non_finite_torque_is_refused_and_nothing_is_committed(name):
    law = make_law(law=name, m_bar=1e300, n_joints=2)
    q, zeros = np.array([0.1, -0.1]), np.zeros(2)
    law.update(0.0, q * 1e-300, zeros, zeros, zeros, zeros)  # tiny error: a finite torque
    state, clock = law._state.copy(), law._clock.copy()
    with pytest.raises(LawError, match='non-finite torque'):
        law.update(0.01, q * 1e10, q * 1e10, zeros, zeros, zeros)  # M̄ v overflows
    np.testing.assert_array_equal(law._state, state)
    np.testing.assert_array_equal(law._clock, clock)
    assert law.samples == 1


# --- holding still: the sampled boundary layer of the terminal term (docs/hold.md) -------
HOLD_POSE = (0.6, -0.4, 0.5)


def anat3_terminal_gain_limit() -> float:
    """The rule of docs/hold.md §6: half of ntsosm.terminal_gain_bound for the paper's gains
    at 100 Hz and the eigenvalues of M(q)⁻¹M̄ over the paper's sinusoid and HOLD_POSE."""
    arm, reference = load_arm('anat3'), make_reference('sinusoid')
    poses = [reference.evaluate(t)[0] for t in np.linspace(0.0, 2 * math.pi, 100)]
    gains = tde_gains(np.array([arm.mass_matrix(q) for q in [*poses, HOLD_POSE]]), 0.15)
    return 0.5 * ntsosm.terminal_gain_bound(5.0, 30.0, 0.01, (gains.min(), gains.max()))


def hold_deviation(settings: LawSettings, duration: float = 5.0) -> np.ndarray:
    """Max |q − q0| per joint of ANAT-3 holding HOLD_POSE: q_d = the first measured pose,
    τ_init = 1.001 × the gravity torque (a small error in the first torque), sensor noise of
    1e-6 rad and rad/s, 100 Hz, no eq. (31) disturbance."""
    scenario = Scenario(name='hold', q0=HOLD_POSE, duration=duration, disturbance_scale=0.0,
                        noise_q_std=1e-6, noise_dq_std=1e-6, seed=3)
    plant, clock = Plant(scenario), SampleClock(scenario)
    gravity = plant.arm.gravity(np.array(HOLD_POSE))
    law = make_law(settings.replace(tau_init=(1.001 * gravity).tolist()), n_joints=3)
    reference, deviation = None, np.zeros(3)
    for _ in range(scenario.steps + 1):
        q, dq = plant.measure()
        reference = reference or Hold(q)
        q_d, dq_d, ddq_d, _ = reference.evaluate(plant.time)
        plant.advance(law.update(plant.time, q, dq, q_d, dq_d, ddq_d),
                      clock.next_period_ns())
        deviation = np.maximum(deviation, np.abs(plant.q - HOLD_POSE))
    return deviation


def test_ntsosm_holds_anat3_within_1e_3_rad_with_its_terminal_gain_limit():
    """docs/hold.md: with the paper's surface the sampled loop is unstable at ε = 0 (its
    terminal term's local gain is λ2 ρ_min^(−α) = 2000/s at t = 0) and the arm moves by
    1.3e-3 rad; bounded by the rule of §6 (40/s), by 1.1e-4 rad."""
    limit = anat3_terminal_gain_limit()
    deviation = hold_deviation(LawSettings(terminal_gain_limit=limit))
    assert np.all(deviation <= 1e-3), (limit, deviation)


@pytest.mark.parametrize('t', [0.0, 0.5, 3.0])
def test_terminal_gain_limit_bounds_the_local_gain_of_the_surface(t):
    """Near ε = 0, σ = ε̇ + (λ1 + λ2 e^(−βt) ρ^(−α)) ε: the slope is λ1 + G at most, and
    reaches it (the layer ρ_h dominates ρ_min) at any time; without a limit it is
    λ1 + λ2 e^(−βt) ρ_min^(−α) (G = 0, no bound)."""
    eps = np.array([1e-9, -2e-9, 5e-10])
    limits = [40.0, 15.0, 8.0]
    slopes = {}
    for limit in (limits, 0.0):
        law = make_law(terminal_gain_limit=limit)
        if t > 0:  # a first sample starts the clock (at t = 0), away from ε = 0
            law.update(0.0, np.full(3, 0.1), np.zeros(3), np.zeros(3), np.zeros(3),
                       np.zeros(3))
        law.update(t, eps, np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))
        slopes[str(limit)] = law.signals['sigma'] / eps - 5.0
    np.testing.assert_allclose(slopes[str(limits)], limits, rtol=1e-4)
    assert np.all(slopes[str(limits)] <= limits)
    np.testing.assert_allclose(slopes['0.0'], 2.0 * math.exp(-0.4 * t) * 1e-12 ** -0.25,
                               rtol=1e-4)


def test_the_boundary_layer_keeps_e_the_time_derivative_of_the_terminal_term():
    """E of eq. (7) with the layer (dρ_h/dt = −(β/α) ρ_h) is d(g ε)/dt: compare with a
    finite difference of g ε = (σ − ε̇ − λ1 ε)/λ2 over 1e-7 s, inside the layer."""
    lam1, lam2, lam3, m_bar = 5.0, 2.0, 30.0, 0.15
    eps = np.array([2e-3, -1e-3, 5e-4])     # ρ_h = (2/40)^4 = 6.25e-6 ≈ εᵀε
    deps = np.array([1e-3, 2e-3, -1e-3])
    delta = 1e-7
    law = make_law(terminal_gain_limit=40.0)
    zeros = np.zeros(3)
    tau0 = law.update(0.0, eps, deps, zeros, zeros, zeros)
    sigma0 = law.signals['sigma']
    law.update(delta, eps + delta * deps, deps, zeros, zeros, zeros)
    sigma1 = law.signals['sigma']
    term0 = (sigma0 - deps - lam1 * eps) / lam2
    term1 = (sigma1 - deps - lam1 * (eps + delta * deps)) / lam2
    # first sample, S(0) = 0: τ_0 = M̄ W_0 and W_0 = −λ1 ε̇ − λ2 E − λ3 σ
    big_e = (-lam1 * deps - lam3 * sigma0 - tau0 / m_bar) / lam2
    np.testing.assert_allclose(big_e, (term1 - term0) / delta, rtol=1e-4)


RANGES = [(0.2164, 1.2649), (0.1505, 1.0059), (0.1203, 1.0652), (0.3, 0.9), (0.05, 1.6)]


@pytest.mark.parametrize('period', [0.01, 0.002])
@pytest.mark.parametrize('tde_range', RANGES)
def test_terminal_gain_bound_is_where_the_sampled_loop_turns_unstable(tde_range, period):
    """The closed form against the eigenvalues of the loop (tuning.rule.tde_loop_radius):
    below the bound every mode of the range is stable, above it one end is not."""
    lam1, lam3 = 5.0, 30.0
    bound = ntsosm.terminal_gain_bound(lam1, lam3, period, tde_range)
    assert 0 < bound < math.inf

    def worst(gain):
        kp, kd = ntsosm_pd_gains(lam1 + gain, 0.0, lam3)
        return max(tde_loop_radius(r, kp, kd, period) for r in np.linspace(*tde_range, 50))

    assert worst(0.98 * bound) < 1.0 < worst(1.02 * bound)


def test_terminal_gain_bound_is_zero_when_even_the_linear_surface_is_unstable():
    assert ntsosm.terminal_gain_bound(5.0, 30.0, 0.01, (0.01, 1.0)) == 0.0


@pytest.mark.parametrize('args', [(0.0, 30.0, 0.01, (0.2, 1.0)), (5.0, 30.0, -0.01, (0.2, 1.0)),
                                  (5.0, 30.0, 0.01, (0.0, 1.0)), (5.0, 30.0, 0.01, (0.9, 0.2)),
                                  (5.0, 30.0, 0.01, (0.2, 2.0)), (5.0, math.nan, 0.01, (0.2, 1))])
def test_terminal_gain_bound_refuses_bad_input(args):
    with pytest.raises(ValueError):
        ntsosm.terminal_gain_bound(*args)


@pytest.mark.parametrize('value', [-1.0, math.nan, math.inf, [40.0, -1.0, 8.0]])
def test_a_negative_or_infinite_terminal_gain_limit_is_refused(value):
    with pytest.raises(ValueError, match='terminal_gain_limit'):
        make_law(terminal_gain_limit=value)


def test_a_seven_joint_law_with_terminal_gain_limits_matches_the_equations():
    """Per-joint bounds (one joint without), errors inside and outside the layer."""
    rng = np.random.default_rng(11)
    n = 7
    gains = dict(lambda1=rng.uniform(3, 6, n), lambda2=rng.uniform(1, 3, n),
                 lambda3=rng.uniform(20, 40, n), switching_gain=rng.uniform(1, 3, n),
                 m_bar=rng.uniform(0.05, 2.0, n))
    limits = np.array([40.0, 15.0, 8.0, 0.0, 100.0, 3.0, 25.0])
    law = make_law(n_joints=n, terminal_gain_limit=limits.tolist(),
                   **{k: v.tolist() for k, v in gains.items()})
    reference = NumpyNtsosm(gains['lambda1'], gains['lambda2'], gains['lambda3'],
                            gains['switching_gain'], gains['m_bar'],
                            terminal_gain_limit=limits)
    for k in range(40):
        t = 0.01 * k + 0.001 * rng.uniform()
        scale = 10.0 ** rng.uniform(-6, -1)  # inside and outside the layer
        q, dq, q_d, dq_d, ddq_d = rng.normal(size=(5, n)) * scale
        np.testing.assert_allclose(law.update(t, q, dq, q_d, dq_d, ddq_d),
                                   reference.update(t, q, dq, q_d, dq_d, ddq_d),
                                   rtol=1e-9, atol=1e-12)
