"""Monte-Carlo runs: the compiled ANAT-3 loop is the offline simulator, run for run, whatever
batch a run is in; specs, sets and metrics; MuJoCo arms run by run; divergence is a result."""
from dataclasses import replace
import math

import numpy as np
import pytest

from anat_control.analysis import metrics
from anat_control.arms import load_arm
from anat_control.arms.anat3 import ArmParameters, rk4_hold, rk4_hold_unrolled
from anat_control.configuration import arm_file, offline_run
from anat_control.laws import LAWS, LawSettings
from anat_control.laws.tde import MAX_DELAY_SAMPLES
from anat_control.reference.trajectory import TrajectoryGoal, waypoints_reference
from anat_control.sim import montecarlo
from anat_control.sim.montecarlo import (
    CHUNK,
    RunMetrics,
    RunSpec,
    monte_carlo_set,
    run_one,
    run_specs,
    scenario_of,
)
from anat_control.sim.scenario import get_scenario
from anat_control.sim.simulate import simulate

pytestmark = pytest.mark.unit

SETTLE = 1.0
PERTURBED = RunSpec(payload_mass=0.3, viscous_friction=0.2, coulomb_friction=(0.1, 0.2, 0.05),
                    noise_q_std=1e-4, noise_dq_std=1e-3, jitter_std=4e-4,
                    control_period=0.009, seed=7)


def _same_metrics(a: RunMetrics, b: RunMetrics) -> bool:
    return all(np.array_equal(getattr(a, name), getattr(b, name))
               for name in (*RunMetrics.ARRAYS, 'finite'))


@pytest.mark.parametrize('preset', ['paper', 'robust', 'quintic'])
@pytest.mark.slow
def test_compiled_run_is_the_simulate_trace_bit_for_bit(preset):
    """No delay: the compiled loop gives simulate()'s ε and τ exactly, for the spec's
    scenario (payload, friction, noise, jitter and rate added to the preset's)."""
    scenario = get_scenario(preset, duration=2.5)
    for spec in (RunSpec(), PERTURBED):
        result, traces = montecarlo._anat3_runs(scenario, LawSettings(), [spec], SETTLE,
                                                record=True)
        trace = simulate(scenario_of(scenario, spec), LawSettings())
        eps, tau = traces[0]
        assert np.array_equal(eps, trace.eps) and np.array_equal(tau, trace.tau)
        expected = metrics.compute(trace, settle_time=SETTLE)
        for ours, theirs in (('rms_after', 'rms_after'), ('max_abs_after', 'max_after'),
                             ('tv_per_s', 'torque_tv_per_s'), ('peak_torque', 'peak_torque')):
            np.testing.assert_allclose(getattr(result, ours)[0], expected[theirs], rtol=1e-12)


@pytest.mark.slow
def test_a_run_does_not_depend_on_its_batch():
    """The same spec alone, first, last and past a chunk boundary of a larger batch."""
    scenario = get_scenario('paper', duration=1.5)
    settings = LawSettings()
    others = monte_carlo_set(CHUNK + 6, seed=11)
    alone = run_specs(scenario, settings, [PERTURBED], settle_time_s=SETTLE)
    batch = run_specs(scenario, settings, [PERTURBED, *others, PERTURBED],
                      settle_time_s=SETTLE)
    for row in (0, CHUNK + 7):
        assert _same_metrics(alone, _rows(batch, [row]))
    assert not np.array_equal(batch.rms_after[1], batch.rms_after[2])  # runs do differ


def _rows(result: RunMetrics, rows) -> RunMetrics:
    return RunMetrics(**{name: getattr(result, name)[rows] for name in RunMetrics.ARRAYS},
                      finite=result.finite[rows], settle_time_s=result.settle_time_s)


def _waypoints_scenario(duration: float):
    """A waypoint goal (the table kind of the compiled loop's references) on ANAT-3."""
    start = (0.15, -0.1, 0.1)
    goal = TrajectoryGoal(('joint2', 'joint3'), [(0.4, [0.3, -0.2], [0.0, 0.0]), (0.9, [0.0, 0.1])])
    reference = waypoints_reference(goal, load_arm('anat3').joint_names, start, t_start=0.2)
    return get_scenario('paper', duration=duration, q0=start, reference=reference)


REFERENCES = {'sinusoid': lambda duration: get_scenario('paper', duration=duration),
              'quintic': lambda duration: get_scenario('quintic', duration=duration),
              'waypoints': _waypoints_scenario}
#: The law's view of an actuation delay d: the paper's τ_{k−1}, the command d samples back,
#: the measured effort with the state prediction.
DELAY_OPTIONS = ({}, {'tde_torque': 'delayed'},
                 {'tde_torque': 'measured', 'delay_compensation': 'predict'})
HEAVY = replace(PERTURBED, mass_scale=1.15)


@pytest.mark.parametrize('reference', sorted(REFERENCES))
@pytest.mark.parametrize('law', LAWS)
@pytest.mark.slow
def test_compiled_loop_is_the_reference_loop_bit_for_bit(law, reference):
    """The compiled ANAT-3 loop against the reference loop (run_one: sim.simulate.closed_loop
    and analysis.metrics.tracking_metrics), with np.array_equal on ε, τ and the four metrics:
    every law, every reference kind, no perturbation and all of them (payload, friction,
    masses, noise, jitter, another rate), actuation delays of 0 to MAX_DELAY_SAMPLES with
    each way the law can take a delay. A run that diverges must diverge at the same sample."""
    scenario = REFERENCES[reference](1.5)
    cases = [(replace(spec, delay_samples=d),
              LawSettings(law=law, m_bar=0.05, command_delay_samples=d, **options))
             for spec in (RunSpec(), HEAVY) for d in range(MAX_DELAY_SAMPLES + 1)
             for options in DELAY_OPTIONS]
    finite = []
    for spec, settings in cases:
        result, traces = montecarlo._anat3_runs(scenario, settings, [spec], 0.5, record=True)
        rows, ok, (t, eps, tau) = run_one(scenario, settings, spec, 0.5, record=True)
        where = f'{spec} {settings.tde_torque} {settings.delay_compensation}'
        assert bool(result.finite[0]) == ok, where
        compiled_eps, compiled_tau = traces[0]
        samples = t.shape[0]
        assert np.array_equal(compiled_eps[:samples], eps), where
        assert np.array_equal(compiled_tau[:samples], tau), where
        assert np.isnan(compiled_eps[samples:]).all(), where  # nothing after a divergence
        for name, row in zip(RunMetrics.ARRAYS, rows, strict=True):
            assert np.array_equal(getattr(result, name)[0], row), (where, name)
        finite.append(ok)
    assert any(finite)  # the comparison is not between divergent runs only


@pytest.mark.slow
def test_a_set_of_perturbed_plants_stays_stable():
    """Model uncertainty around ANAT-3 (links ±20 % heavier or lighter, payload, friction;
    exact sensors, no jitter): the paper's law tracks on every plant."""
    scenario = get_scenario('paper', duration=8.0)
    specs = monte_carlo_set(16, seed=2, ranges={
        'mass_scale': (0.8, 1.2), 'noise_q_std': None, 'noise_dq_std': None,
        'jitter_std': None, 'control_period': None})
    assert len({spec.mass_scale for spec in specs}) == 16
    result = run_specs(scenario, LawSettings(), specs, settle_time_s=5.0)
    assert result.finite.all() and result.rms_after.max() < 5e-3


def test_a_divergent_run_is_a_result_not_an_exception():
    """The paper's M̄ with a one-sample delay diverges on ANAT-3 (the TDE loop's gain r up
    to 1.26 is too much once the torque acts a sample late)."""
    scenario = get_scenario('paper', duration=3.0)
    specs = [RunSpec(), RunSpec(delay_samples=1)]
    for method in ('auto', 'loop'):
        result = run_specs(scenario, LawSettings(), specs, settle_time_s=SETTLE, method=method)
        assert result.finite.tolist() == [True, False]
        assert np.all(np.isinf(result.rms_after[1])) and np.all(np.isinf(result.peak_torque[1]))
        assert np.all(np.isfinite(result.rms_after[0]))
    assert result.to_dict()['rms_after'][1] == [None, None, None]


@pytest.mark.slow
def test_rk4_unrolled_is_rk4_hold_bit_for_bit():
    rng = np.random.default_rng(4)
    for _ in range(400):
        coef = ArmParameters(payload_mass=rng.uniform(0, 1),
                             viscous_friction=tuple(rng.uniform(0, 0.4, 3)),
                             coulomb_friction=tuple(rng.uniform(0, 0.3, 3)
                                                    * rng.integers(0, 2, 3))).coefficients()
        # velocities where the Coulomb tanh saturates (|q̇| > 0.22 rad/s) and where it does not
        q, dq, tau = rng.normal(size=3), rng.choice([0.01, 2.0]) * rng.normal(size=3), \
            5 * rng.normal(size=3)
        args = (tau, rng.uniform(0, 20), rng.uniform(1e-3, 0.015), rng.choice([2e-4, 5e-4]),
                rng.choice([0.0, 1.0]))
        a, b = (q.copy(), dq.copy()), (q.copy(), dq.copy())
        rk4_hold(coef, *a, *args)
        rk4_hold_unrolled(coef, *b, *args)
        assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


def test_monte_carlo_set_is_seeded_and_takes_ranges():
    first, again = monte_carlo_set(20, seed=5), monte_carlo_set(20, seed=5)
    assert first == again and first != monte_carlo_set(20, seed=6)
    assert len({spec.seed for spec in first}) == 20
    for spec in first:
        assert 0 <= spec.payload_mass <= 0.5 and 0 <= spec.jitter_std <= 5e-4
        assert 0.008 - 1e-12 <= spec.control_period <= 0.0125 + 1e-12
        assert spec.delay_samples == 0 and isinstance(spec.viscous_friction, float)
        assert spec.mass_scale == 1.0  # not drawn unless asked for
    heavier = monte_carlo_set(20, seed=5, ranges={'mass_scale': (1.0, 1.5)})
    assert all(1.0 <= s.mass_scale <= 1.5 for s in heavier)
    # drawn after the other fields: a set asks for it without changing them
    assert [replace(s, mass_scale=1.0) for s in heavier] == first
    wide = monte_carlo_set(50, seed=5, ranges={'payload_mass': (2.0, 3.0), 'jitter_std': None,
                                               'delay_samples': (0, 1),
                                               'control_period': None}, n_joints=7)
    assert all(2.0 <= s.payload_mass <= 3.0 and s.jitter_std == 0 for s in wide)
    assert {s.delay_samples for s in wide} == {0, 1}
    assert all(s.control_period is None and len(s.coulomb_friction) == 7 for s in wide)
    with pytest.raises(ValueError, match='payload'):
        monte_carlo_set(3, ranges={'payload': (0, 1)})
    with pytest.raises(ValueError, match='low <= high'):
        monte_carlo_set(3, ranges={'payload_mass': (1, 0)})


def test_spec_checks_and_how_it_adds_to_the_scenario():
    with pytest.raises(ValueError, match='delay_samples'):
        RunSpec(delay_samples=MAX_DELAY_SAMPLES + 1)
    with pytest.raises(ValueError, match='noise_q_std'):
        RunSpec(noise_q_std=-1.0)
    with pytest.raises(ValueError, match='viscous_friction'):
        RunSpec(viscous_friction=(0.1, math.nan))
    robust = get_scenario('robust')
    assert scenario_of(robust, RunSpec(seed=1)) == robust  # the robust preset has seed 1
    sc = scenario_of(robust, RunSpec(payload_mass=0.25, viscous_friction=0.1,
                                     noise_q_std=1e-4, control_period=0.02))
    assert sc.perturbation.payload_mass == 0.75
    assert sc.perturbation.viscous_friction == pytest.approx((0.5, 0.4, 0.3))
    assert sc.noise_q_std == pytest.approx(math.sqrt(2) * 1e-4)
    assert sc.control_period == 0.02 and sc.noise_dq_std == robust.noise_dq_std
    with pytest.raises(ValueError, match='3 joints'):
        scenario_of(robust, RunSpec(coulomb_friction=(0.1, 0.1)))
    assert RunSpec.from_dict(PERTURBED.to_dict()) == PERTURBED
    with pytest.raises(ValueError, match='mass_scale'):
        RunSpec(mass_scale=0.0)
    heavy = scenario_of(robust, RunSpec(mass_scale=1.5, payload_mass=0.25))
    assert heavy.perturbation.mass_scale == 1.5 and heavy.perturbation.payload_mass == 0.75
    assert load_arm('anat3', heavy.perturbation).params.link_masses == (3.0, 2.25, 1.5)


def test_metrics_round_trip_and_concatenate():
    scenario = get_scenario('paper', duration=1.5)
    result = run_specs(scenario, LawSettings(), [RunSpec(), RunSpec(delay_samples=1)],
                       settle_time_s=SETTLE)
    back = RunMetrics.from_dict(result.to_dict())
    assert _same_metrics(back, result)
    both = RunMetrics.concatenate([result, back])
    assert both.runs == 4 and both.finite.tolist() == [True, False, True, False]
    empty = run_specs(scenario, LawSettings(), [], settle_time_s=SETTLE)
    assert empty.runs == 0 and empty.rms_after.shape == (0, 3)
    with pytest.raises(ValueError, match='settle_time_s'):
        run_specs(scenario, LawSettings(), [RunSpec()], settle_time_s=2.0)
    with pytest.raises(TypeError, match='RunSpec'):
        run_specs(scenario, LawSettings(), [{'payload_mass': 1.0}])


@pytest.mark.slow
def test_mujoco_arm_runs_run_by_run_like_simulate():
    """The UR5e of its parameter file: a perturbed spec gives simulate()'s metrics of the
    spec's scenario; a delay runs too."""
    scenario, settings = offline_run(arm_file('ur5e'))
    scenario = scenario.replace(duration=1.5)
    spec = RunSpec(payload_mass=1.0, coulomb_friction=0.5, noise_q_std=1e-4, jitter_std=3e-4,
                   seed=2)
    result = run_specs(scenario, settings, [spec, RunSpec(delay_samples=1)],
                       settle_time_s=SETTLE)
    assert result.rms_after.shape == (2, 6) and result.finite[0]
    expected = metrics.compute(simulate(scenario_of(scenario, spec), settings),
                               settle_time=SETTLE)
    np.testing.assert_allclose(result.rms_after[0], expected['rms_after'], rtol=1e-12)
    np.testing.assert_allclose(result.peak_torque[0], expected['peak_torque'], rtol=1e-12)
    rows, finite, (t, eps, tau) = run_one(scenario, settings, RunSpec(delay_samples=1),
                                          SETTLE, record=True)
    assert finite == result.finite[1]
    np.testing.assert_array_equal(tau[0], simulate(scenario, settings).tau[0])
    with pytest.raises(ValueError, match='ANAT-3 only'):
        run_specs(scenario, settings, [spec], settle_time_s=SETTLE, method='compiled')
