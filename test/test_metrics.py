"""Metrics on synthetic runs whose answers are known in closed form."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from anat_control.analysis import metrics
from anat_control.analysis.trace import Trace

pytestmark = pytest.mark.unit

DT = 1e-3
JOINTS = ['joint1', 'joint2', 'joint3']


def make_trace(t, eps, tau=None, S=None, law='ntsosm', settings=None) -> Trace:
    """A Trace whose error is eps, on top of an arbitrary reference."""
    t = np.asarray(t, dtype=float)
    eps = np.asarray(eps, dtype=float)
    q_d = 0.5 * np.sin(t)[:, None] * np.ones_like(eps)
    nan = np.full_like(eps, np.nan)
    return Trace(
        t=t, q=q_d + eps, dq=np.zeros_like(eps), q_d=q_d, dq_d=np.zeros_like(eps),
        tau=np.zeros_like(eps) if tau is None else np.asarray(tau, dtype=float),
        sigma=nan.copy(), S=nan.copy() if S is None else np.asarray(S, dtype=float),
        h_hat=nan.copy(), joint_names=JOINTS[:eps.shape[1]], law=law,
        settings=settings or {})


def uniform_time(duration=20.0, dt=DT):
    return np.arange(int(round(duration / dt)) + 1) * dt


def jittered_time(duration=20.0, dt=DT, jitter=0.3, seed=0):
    """Steps of dt·(1 ± jitter), uniformly random: a driver that jitters by 30 %."""
    steps = dt * (1.0 + jitter * np.random.default_rng(seed).uniform(-1, 1, int(duration / dt)))
    t = np.concatenate([[0.0], np.cumsum(steps)])
    return t[t <= duration]


def test_convergence_time_of_an_exponential_is_log_of_ratio():
    t = uniform_time(10.0)
    a = np.array([0.5, 0.2, 0.05])
    band = 1e-2
    m = metrics.compute(make_trace(t, a * np.exp(-t)[:, None]), band=band)
    assert m['convergence_time_s'] == pytest.approx(np.log(a / band), abs=2 * DT)


def test_convergence_time_none_when_last_sample_outside_band_and_zero_when_always_inside():
    t = uniform_time(10.0)
    eps = np.stack([np.full_like(t, 0.1),                  # never inside
                    np.full_like(t, 1e-3),                 # always inside
                    np.where(t < 9.999, 1e-3, 0.1)], 1)    # leaves the band at the very end
    m = metrics.compute(make_trace(t, eps))
    assert m['convergence_time_s'] == [None, 0.0, None]


def test_convergence_time_counts_the_last_entry_into_the_band():
    t = uniform_time(10.0)
    bump = np.where((t > 6.0) & (t < 7.0), 0.05, 0.0)  # leaves the band during (6, 7)
    m = metrics.compute(make_trace(t, (0.5 * np.exp(-t) + bump)[:, None]))
    assert m['convergence_time_s'][0] == pytest.approx(7.0, abs=2 * DT)


def test_rms_max_and_total_variation_of_a_sine():
    t = uniform_time(20.0)
    amplitude, freq = np.array([1e-3, 2e-3, 4e-3]), 3.0
    wave = np.sin(2 * np.pi * freq * t)[:, None]
    m = metrics.compute(make_trace(t, amplitude * wave, tau=2.0 * amplitude / 1e-3 * wave))
    assert m['rms_after'] == pytest.approx(amplitude / math.sqrt(2), rel=1e-4)
    assert m['max_after'] == pytest.approx(amplitude, rel=1e-4)
    # A sine of amplitude A at f Hz travels 4A per period, so 4Af per second.
    torque_amplitude = 2.0 * amplitude / 1e-3
    assert m['torque_tv_per_s'] == pytest.approx(4 * torque_amplitude * freq, rel=1e-3)


def test_steady_state_metrics_ignore_the_transient_but_peak_torque_does_not():
    t = uniform_time(10.0)
    eps = np.where(t < 4.0, 1.0, 1e-3)[:, None]
    tau = np.where(np.abs(t - 1.0) < 0.01, -50.0, 1.0)[:, None]
    m = metrics.compute(make_trace(t, eps, tau=tau), settle_time=5.0)
    assert m['max_after'] == pytest.approx([1e-3])
    assert m['rms_after'] == pytest.approx([1e-3])
    assert m['torque_tv_per_s'] == [0.0]
    assert m['peak_torque'] == [50.0]


@pytest.mark.parametrize('time', [uniform_time, jittered_time], ids=['uniform', 'jittered'])
def test_hf_power_share_separates_chattering_from_tracking_torque(time):
    t = time()
    slow, fast = np.sin(2 * np.pi * 1.0 * t), np.sin(2 * np.pi * 25.0 * t)
    a_slow, a_fast = 2.0, 0.5
    tau = np.stack([fast, slow, a_slow * slow + a_fast * fast + 3.0], 1)  # + offset: mean removed
    share = metrics.compute(make_trace(t, np.zeros_like(tau), tau=tau))['hf_power_share']
    assert share[0] > 0.999
    assert share[1] < 1e-3
    # Power of a sine is A²/2, so the share of the 25 Hz part is a_fast² / (a_slow² + a_fast²).
    assert share[2] == pytest.approx(a_fast**2 / (a_slow**2 + a_fast**2), abs=1e-3)


def test_hf_power_share_of_a_constant_torque_is_undefined():
    t = uniform_time(10.0)
    m = metrics.compute(make_trace(t, np.zeros((t.size, 1)), tau=np.ones((t.size, 1))))
    assert m['hf_power_share'] == [None]


def test_jittered_sampling_gives_the_same_steady_state_numbers():
    t = jittered_time()
    amplitude, freq = 1e-3, 3.0
    wave = np.sin(2 * np.pi * freq * t)[:, None]
    m = metrics.compute(make_trace(t, amplitude * wave, tau=wave))
    assert m['rms_after'][0] == pytest.approx(amplitude / math.sqrt(2), rel=5e-3)
    assert m['max_after'][0] == pytest.approx(amplitude, rel=1e-3)
    assert m['torque_tv_per_s'][0] == pytest.approx(4 * freq, rel=5e-3)
    assert m['n_samples'] == t.size
    assert m['duration_s'] == pytest.approx(t[-1])


def test_reaching_time_bound_and_initial_surface():
    t = uniform_time(10.0)
    S = np.stack([1.0 - t / 2,                # crosses zero at t = 2
                  -(3.0 - t),                 # crosses zero at t = 3, from below
                  np.exp(-t) + 0.1], 1)       # never reaches zero
    m = metrics.compute(make_trace(t, np.zeros_like(S), S=S), switching_gain=[2.0, 2.0, 4.0])
    assert m['reaching_time_s'][:2] == pytest.approx([2.0, 3.0], abs=2 * DT)
    assert m['reaching_time_s'][2] is None
    assert m['s0'] == pytest.approx([1.0, 3.0, 1.1])
    # Eq. (20) with δ = 0: |S(0)| / K.
    assert m['reaching_bound_s'] == pytest.approx([0.5, 1.5, 0.275])


def test_reaching_time_is_zero_when_surface_starts_on_zero_and_gain_broadcasts():
    t = uniform_time(8.0)
    S = np.stack([np.zeros_like(t), np.sin(t) + 0.5], 1)
    m = metrics.compute(make_trace(t, np.zeros_like(S), S=S), switching_gain=2.0)
    assert m['reaching_time_s'][0] == 0.0
    assert m['reaching_time_s'][1] == pytest.approx(np.pi + np.pi / 6, abs=2 * DT)
    assert m['reaching_bound_s'] == pytest.approx([0.0, 0.25])


def test_nan_surface_and_missing_gain_give_none():
    t = uniform_time(8.0)
    no_surface = metrics.compute(make_trace(t, np.zeros((t.size, 3)), law='tdc'),
                                 switching_gain=[2, 2, 2])
    for key in ('reaching_time_s', 'reaching_bound_s', 's0'):
        assert no_surface[key] == [None, None, None]
    S = np.ones((t.size, 3))
    no_gain = metrics.compute(make_trace(t, np.zeros((t.size, 3)), S=S))
    assert no_gain['reaching_bound_s'] == [None, None, None]
    assert no_gain['s0'] == [1.0, 1.0, 1.0]


def test_times_are_measured_from_the_first_sample():
    t = uniform_time(10.0)
    eps = (0.5 * np.exp(-t))[:, None]
    S = (1.0 - t / 2)[:, None]
    fresh = metrics.compute(make_trace(t, eps, S=S))
    from_bag = metrics.compute(make_trace(t + 1234.5, eps, S=S))
    for key in ('convergence_time_s', 'reaching_time_s', 'rms_after', 'duration_s'):
        assert from_bag[key] == pytest.approx(fresh[key], abs=1e-6)


@pytest.mark.parametrize('duration', [4.0, 5.0])
def test_too_short_trace_is_rejected(duration):
    t = uniform_time(duration, dt=0.01)
    with pytest.raises(ValueError, match='settle_time'):
        metrics.compute(make_trace(t, np.zeros((t.size, 3))), settle_time=5.0)


def test_scalar_entries_and_settings():
    t = uniform_time(10.0)
    m = metrics.compute(make_trace(t, np.zeros((t.size, 2)), settings={'rate_hz': 100}),
                        settle_time=3.0, band=2e-3, hf_cutoff_hz=20.0)
    assert (m['settle_time_s'], m['band_rad'], m['hf_cutoff_hz']) == (3.0, 2e-3, 20.0)
    assert m['n_samples'] == t.size
    assert m['duration_s'] == pytest.approx(10.0)
    assert m['settings'] == {'rate_hz': 100}
    assert all(len(m[key]) == 2 for key in metrics.PER_JOINT_COLUMNS)


def _two_laws():
    t = uniform_time(10.0, dt=0.01)
    eps = 1e-3 * np.sin(t)[:, None] * np.ones((1, 3))
    settings = {'gains': {'lam1': np.array([5.0, 5.0, 5.0]), 'K': np.float64(2.0),
                          'alpha': 0.25, 'floor': float('nan')},
                'rate_hz': np.int64(100), 'scenario': ('sine', 20.0), 'ok': np.bool_(True)}
    ntsosm = make_trace(t, eps, tau=np.cos(t)[:, None] * np.ones((1, 3)),
                        S=(1.0 - t)[:, None] * np.ones((1, 3)), settings=settings)
    smc = make_trace(t, 2 * eps, tau=np.sign(np.sin(30 * t))[:, None] * np.ones((1, 3)),
                     law='smc', settings={'gains': {'lam': 5.0}})
    return {'ntsosm': metrics.compute(ntsosm, switching_gain=[2, 2, 2]),
            'smc': metrics.compute(smc)}


def test_json_round_trip(tmp_path):
    results = _two_laws()
    path = metrics.write_json(tmp_path / 'metrics.json', results,
                              extra={'scenario': {'duration_s': np.float64(10.0)}})
    text = path.read_text()

    def reject(constant):
        raise AssertionError(f'non-standard JSON constant {constant}')

    loaded = json.loads(text, parse_constant=reject)
    assert set(loaded) == {'ntsosm', 'smc', 'scenario'}
    assert loaded['scenario'] == {'duration_s': 10.0}
    for law in ('ntsosm', 'smc'):
        assert set(metrics.PER_JOINT_COLUMNS) <= set(loaded[law])
        assert loaded[law]['rms_after'] == pytest.approx(results[law]['rms_after'])
    assert loaded['smc']['reaching_time_s'] == [None, None, None]
    assert loaded['ntsosm']['reaching_bound_s'] == pytest.approx([0.5, 0.5, 0.5])
    assert loaded['ntsosm']['settings'] == {
        'gains': {'lam1': [5.0, 5.0, 5.0], 'K': 2.0, 'alpha': 0.25, 'floor': None},
        'rate_hz': 100, 'scenario': ['sine', 20.0], 'ok': True}


def test_write_json_refuses_extra_keys_that_shadow_a_law(tmp_path):
    with pytest.raises(ValueError, match='smc'):
        metrics.write_json(tmp_path / 'm.json', _two_laws(), extra={'smc': 1})


def test_format_table_has_one_row_per_law_and_joint():
    table = metrics.format_table(_two_laws())
    lines = table.splitlines()
    assert len(lines) == 3 + 2 * 3  # header, units, rule, rows
    assert 'rms|e|' in lines[0] and 'bound(20)' in lines[0]
    assert '[rad]' in lines[1] and '[N·m]' in lines[1] and '[s]' in lines[1]
    smc_rows = [line for line in lines if line.lstrip().startswith('smc')]
    # no surface S for SMC: the reaching columns and S(0) blank, never a made-up number
    reaching = lines[0].index('t_reach')
    assert len(smc_rows) == 3 and all(row[reaching:].strip() == '' for row in smc_rows)
    assert 'joint2' in table
    assert '5.00e-01' in table  # the reaching bound, engineering format
    assert len({len(line) for line in lines}) == 1  # aligned columns


def test_format_table_leaves_the_reaching_time_blank_when_s_starts_on_the_surface():
    results = _two_laws()
    ntsosm = results['ntsosm']
    ntsosm['s0'] = [0.0] * 3  # NTSOSM-TDE's zero_s0 start: S(0) = 0 by design
    rows = [line for line in metrics.format_table(results).splitlines()
            if line.startswith('ntsosm')]
    header = metrics.format_table(results).splitlines()[0]
    start, end = header.index('t_reach'), header.index('bound(20)') + len('bound(20)')
    assert all(row[start - 1:end].strip() == '' for row in rows), rows
