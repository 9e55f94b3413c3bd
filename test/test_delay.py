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

pytestmark = pytest.mark.unit

SETTLE_S = 5.0
#: What a driver that reports the torque that acted makes possible (docs/delay.md).
ALIGNED = {'tde_torque': 'measured', 'delay_compensation': 'predict'}


def worst_rms(trace, settle_s: float = SETTLE_S) -> float:
    after = trace.t >= settle_s
    return float(np.sqrt(np.mean((trace.q - trace.q_d)[after] ** 2, axis=0)).max())


def arm_run(arm: str, rate_hz: float, delay: int, duration: float = 6.0,
            perturbation: ArmPerturbation | None = None, **options):
    scenario, settings = offline_run(arm_file(arm), duration=duration)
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
    scenario, settings = offline_run(arm_file('ur5e'), duration=3.0)
    plain = simulate(scenario, settings)
    supervised = simulate(scenario, settings.replace(supervisor='adapt'))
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
    joint at 100 Hz, ≤ 1e-5 at 1 kHz, with the TDE taking the torque that acted and the
    prediction; the paper's τ_{k−1} misses both."""
    for rate_hz, limit in ((100.0, 2e-3), (1000.0, 1e-5)):
        aligned = arm_run(arm, rate_hz, 1, command_delay_samples=1, **ALIGNED)
        assert worst_rms(aligned) <= limit, (rate_hz, worst_rms(aligned))
        paper = arm_run(arm, rate_hz, 1)
        assert worst_rms(paper) > limit, (rate_hz, worst_rms(paper))


@pytest.mark.parametrize('delay', [0, 1])
@pytest.mark.slow
def test_the_supervisor_settles_a_wrist_whose_mbar_is_six_times_too_large(delay):
    """M̄ × 6 on the UR5e's last wrist joint puts its TDE gain (0.3 in the shipped file) at
    1.8, above the band (× 3 stays inside it): without the supervisor the arm oscillates;
    with it, the gain is measured and M̄ lowered within 0.5 s, and the arm tracks, with and
    without a sample of actuation delay."""
    scenario, settings = offline_run(arm_file('ur5e'), duration=6.0)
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
    scenario, settings = offline_run(arm_file('ur5e'), duration=3.0)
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
    scenario, settings = offline_run(arm_file('panda'), duration=6.0)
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
