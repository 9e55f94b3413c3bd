"""The law on an arm that is not its model: actuation delay (tde_torque, the state
prediction), the supervisor of M̄, M̄ from the model; offline, through the reference loop."""
from __future__ import annotations

import numpy as np
import pytest

from anat_control.arms import load_arm
from anat_control.arms.base import ArmPerturbation
from anat_control.configuration import arm_file, offline_run
from anat_control.laws import LawSettings
from anat_control.sim.scenario import get_scenario
from anat_control.sim.simulate import simulate
from anat_control.tuning.matrix import OPTIONS

pytestmark = pytest.mark.unit

SETTLE_S = 5.0
#: What a driver that reports the torque that acted makes possible (docs/delay.md).
ALIGNED = {'tde_torque': 'measured', 'delay_compensation': 'predict'}
#: The paper's law with an arm file's gains (the shipped real-arm files turn the options on).
PAPER = OPTIONS['paper']


def paper_file(arm: str, **options):
    """An arm file's scenario and its gains with the paper's law (no option on)."""
    scenario, settings = offline_run(arm_file(arm), **options)
    return scenario, settings.replace(**PAPER)


def worst_rms(trace, settle_s: float = SETTLE_S) -> float:
    after = trace.t >= settle_s
    return float(np.sqrt(np.mean((trace.q - trace.q_d)[after] ** 2, axis=0)).max())


def arm_run(arm: str, rate_hz: float, delay: int, duration: float = 6.0,
            perturbation: ArmPerturbation | None = None, shipped: bool = False, **options):
    """A run of the arm file, with the paper's law (or as ``shipped``) plus ``options``."""
    scenario, settings = offline_run(arm_file(arm), duration=duration)
    if not shipped:
        settings = settings.replace(**PAPER)
    scenario = scenario.replace(control_period=1.0 / rate_hz, delay_samples=delay,
                                inner_step=min(scenario.inner_step or 1e-3, 1.0 / rate_hz),
                                perturbation=perturbation or ArmPerturbation())
    return simulate(scenario, settings.replace(**options))


def test_the_new_options_leave_the_papers_run_bit_identical():
    """Without a delay, ``delayed`` (d = 0) and ``measured`` (the plant reports the torque it
    applied, which is the command) give the paper's trace to the bit, as does the prediction
    (nothing to predict)."""
    scenario = get_scenario('paper', duration=3.0)
    paper = simulate(scenario)
    for options in ({'tde_torque': 'delayed'}, {'tde_torque': 'measured'}, ALIGNED):
        trace = simulate(scenario, LawSettings(**options))
        np.testing.assert_array_equal(trace.tau, paper.tau, err_msg=str(options))
        np.testing.assert_array_equal(trace.q, paper.q, err_msg=str(options))


@pytest.mark.slow
def test_the_supervisor_changes_nothing_on_an_arm_that_is_its_model():
    """The shipped UR5e file on its own model: no measured gain above the band, so no event
    and the run of the law alone, to the bit. (On ANAT-3 the paper's eq. (31) disturbance
    has a term at half the sample rate, which the supervisor does see.)"""
    scenario, settings = paper_file('ur5e', duration=3.0)
    plain = simulate(scenario, settings)
    # (no soft start: that changes M̄ on purpose)
    supervised = simulate(scenario, settings.replace(supervisor='adapt',
                                                     supervisor_start_scale=1.0))
    assert supervised.settings['supervisor'] == {'stop': None, 'events': []}
    np.testing.assert_array_equal(supervised.tau, plain.tau)


def test_a_delayed_plant_applies_each_command_d_samples_late():
    scenario = get_scenario('paper', duration=0.2)
    plain = simulate(scenario)
    late = simulate(scenario.replace(delay_samples=2), LawSettings(tde_torque='delayed',
                                                                   command_delay_samples=2))
    # The first two periods run under zero torque: the arm falls as it would unpowered.
    unpowered = load_arm('anat3')
    unpowered.reset(scenario.q0, scenario.initial_velocities)
    unpowered.advance(np.zeros(3), 0.0, 0.02, scenario.disturbance_scale)
    np.testing.assert_allclose(late.q[2], unpowered.q, atol=1e-12)
    assert not np.array_equal(late.q[2], plain.q[2])
    with pytest.raises(ValueError, match='delay_samples'):
        scenario.replace(delay_samples=4)


@pytest.mark.parametrize('arm', ['ur5e', 'panda'])
@pytest.mark.slow
def test_the_shipped_files_track_one_sample_late_with_the_aligned_tde(arm):
    """The issue's targets, one sample of actuation delay: RMS after 5 s ≤ 2e-3 rad on every
    joint at 100 Hz, ≤ 1e-5 at 1 kHz, with the files as shipped (the TDE taking the torque
    that acted, the prediction, the delay estimated, the supervisor); the paper's τ_{k−1}
    misses both."""
    for rate_hz, limit in ((100.0, 2e-3), (1000.0, 1e-5)):
        shipped = arm_run(arm, rate_hz, 1, shipped=True)
        assert worst_rms(shipped) <= limit, (rate_hz, worst_rms(shipped))
        assert shipped.settings['supervisor']['stop'] is None
        paper = arm_run(arm, rate_hz, 1)
        assert worst_rms(paper) > limit, (rate_hz, worst_rms(paper))


@pytest.mark.parametrize('delay', [0, 1])
@pytest.mark.slow
def test_the_supervisor_settles_a_wrist_whose_mbar_is_six_times_too_large(delay):
    """M̄ × 6 on the UR5e's last wrist joint puts its TDE gain (0.3 in the shipped file) at
    1.8, above the band (× 3 stays inside it): without the supervisor the arm oscillates;
    with it, the gain is measured and M̄ lowered within 0.5 s, and the arm tracks, with and
    without a sample of actuation delay."""
    scenario, settings = paper_file('ur5e', duration=6.0)
    scenario = scenario.replace(delay_samples=delay)
    if delay:
        settings = settings.replace(command_delay_samples=delay, **ALIGNED)
    m_bar = np.array(settings.m_bar, dtype=float)
    m_bar[5] *= 6.0
    wrong = settings.replace(m_bar=m_bar.tolist())
    unsupervised = simulate(scenario, wrong)
    assert worst_rms(unsupervised) > 1e-2
    supervised = simulate(scenario, wrong.replace(supervisor='adapt'))
    report = supervised.settings['supervisor']
    assert report['stop'] is None
    first = [e for e in report['events'] if e['joint'] == 'wrist_3_joint'][0]
    assert first['t'] <= 0.5 and first['m_bar'] < m_bar[5], report['events']
    assert worst_rms(supervised) <= 2e-3


def test_the_supervisor_stops_when_its_floor_is_not_enough():
    """With its floor at the configured M̄ (min scale 1) it can lower nothing: the run ends
    with its reason, as the controller stops."""
    scenario, settings = paper_file('ur5e', duration=3.0)
    m_bar = np.array(settings.m_bar, dtype=float)
    m_bar[5] *= 6.0
    trace = simulate(scenario, settings.replace(m_bar=m_bar.tolist(), supervisor='adapt',
                                                supervisor_min_scale=1.0))
    assert trace.settings['supervisor']['stop'] is not None
    assert trace.t[-1] < 0.5 and np.all(np.isfinite(trace.tau))


@pytest.mark.slow
def test_mbar_from_the_model_follows_the_pose_and_needs_the_model():
    """m_bar_source model: M̄ = s · diag(M(q)) of the model file at every sample (the arm's
    own model here: its TDE gains are then s on the diagonal)."""
    scenario, settings = paper_file('panda', duration=6.0)
    trace = simulate(scenario, settings.replace(m_bar_source='model', m_bar_model_scale=0.4))
    assert worst_rms(trace) <= 2e-3
    from anat_control.laws import make_law
    with pytest.raises(ValueError, match='model'):
        make_law(settings.replace(m_bar_source='model'), n_joints=7)
    arm = load_arm('panda')
    law = make_law(settings.replace(m_bar_source='model', m_bar_model_scale=0.4), n_joints=7,
                   inertia_model=arm.mass_matrix)
    q = np.array(scenario.q0)
    zeros = np.zeros(7)
    law.update(0.0, q, zeros, q, zeros, zeros)
    np.testing.assert_allclose(law.m_bar, 0.4 * np.diagonal(arm.mass_matrix(q)), rtol=1e-12)


def test_perturbed_arms_change_what_they_say():
    nominal = load_arm('ur5e')
    light = load_arm('ur5e', ArmPerturbation(armature=0.0, wrist_inertia_scale=0.5))
    q = np.array([0.0, -1.2, 1.4, -1.77, -1.57, 0.0])
    m0, m1 = np.diagonal(nominal.mass_matrix(q)), np.diagonal(light.mass_matrix(q))
    assert np.all(m1 < m0) and m1[5] < 0.1 * m0[5]
    np.testing.assert_array_equal(light.model.dof_armature, 0.0)
    heavy = load_arm('anat3', ArmPerturbation(mass_scale=2.0, armature=0.3))
    assert heavy.params.armature == (0.3, 0.3, 0.3)
    assert heavy.params.link_masses == (4.0, 3.0, 2.0)
    with pytest.raises(ValueError, match='mass_scale'):
        ArmPerturbation(mass_scale=0.0)


def test_a_torque_held_at_its_limit_stops_the_arm_after_pinned_stop_s():
    """Limits far below the arm's gravity: halving M̄ cannot free the torque, so after
    supervisor_pinned_stop_s in a row the supervisor stops (the offline run ends there)."""
    scenario, settings = paper_file('ur5e')
    settings = settings.replace(supervisor='adapt', effort_limits=[5.0] * 6,
                                supervisor_pinned_s=0.05, supervisor_pinned_stop_s=0.3)
    trace = simulate(scenario.replace(duration=2.0), settings)
    report = trace.settings['supervisor']
    assert 'in a row' in report['stop']
    joint = int(report['stop'].split()[1].rstrip(':'))
    pinned = np.abs(trace.tau[:-1, joint]) >= 5.0 * (1 - 1e-9)  # the commands sent
    assert pinned[-1]
    free = np.flatnonzero(~pinned)
    first = trace.t[free[-1] + 1 if free.size else 0]  # that joint's run at its limit began
    # judged on the command sent at the previous sample: stopped one period after 0.3 s
    assert trace.t[-1] - first == pytest.approx(0.3 + scenario.control_period, abs=1e-6)
    assert any('torque at its limit' in event['what'] for event in report['events'])


@pytest.mark.parametrize('arm', ['ur5e', 'panda'])
def test_the_shipped_real_arm_files_carry_the_matrix_defaults(arm):
    """The options the robustness matrix calls default are the shipped files' own."""
    from anat_control.tuning.matrix import DEFAULT_OPTIONS

    _, settings = offline_run(arm_file(arm))
    assert {key: getattr(settings, key) for key in DEFAULT_OPTIONS} == DEFAULT_OPTIONS
