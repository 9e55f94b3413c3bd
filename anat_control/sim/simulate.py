"""Offline closed loop: an arm (ANAT-3 or a MuJoCo model) under a sampled law.

The command line (``python -m anat_control.simulate``) is :mod:`anat_control.tools.simulate`.
:func:`closed_loop` is the one offline loop: :func:`simulate`, the Monte-Carlo runs of other
arms than ANAT-3 (:func:`anat_control.sim.montecarlo.run_one`) and computed torque
(:func:`anat_control.tuning.robustness.simulate_computed_torque`) run through it, and the
compiled ANAT-3 loop of :mod:`anat_control.sim.montecarlo` is tested against it bit for bit.
It is the loop the ROS 2 nodes run, with DDS in the middle:
:class:`~anat_control.sim.plant.Plant` is the plant node's core and
:class:`~anat_control.laws.TdeLaw` the controller node's.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from ..analysis.trace import Trace
from ..arms import load_arm
from ..laws import LawError, LawSettings, make_law
from ..reference import make_reference
from .plant import Plant, SampleClock
from .scenario import Scenario


def reference_of(scenario: Scenario):
    settings = dict(scenario.reference)
    return make_reference(settings.pop('kind'), **settings)


def scenario_law(scenario: Scenario, settings: LawSettings, n_joints: int):
    """The law of a run: with ``m_bar_source`` ``model`` it takes M(q) from the scenario's arm
    model as the controller has it, *without* the run's perturbation (the controller knows
    the model file, not the arm); a scenario's ``initial_effort`` is its τ_init, as the
    controller starts from the effort the driver reports."""
    if scenario.initial_effort is not None:
        # the controller starts bumpless from the effort the driver reports (ControllerCore)
        settings = settings.replace(tau_init=list(scenario.initial_effort))
    inertia_model = None
    if settings.m_bar_source == 'model':
        inertia_model = load_arm(scenario.arm, max_step=scenario.inner_step).mass_matrix
    return make_law(settings, n_joints=n_joints, inertia_model=inertia_model)


def supervisor_stop(law) -> str | None:
    """Why the law's supervisor asked for a stop at the last sample, or None."""
    supervisor = getattr(law, 'supervisor', None)
    return None if supervisor is None else supervisor.stop_reason


#: The rows of a closed loop's record, per sample and joint (a Trace's arrays).
ROWS = ('q', 'dq', 'q_d', 'dq_d', 'tau', 'sigma', 'S', 'h_hat')
#: Why a closed loop ended early (:attr:`ClosedLoop.end`): the supervisor asked for a stop,
#: the law refused a sample (a non-finite state or torque), the plant refused the torque.
END_SUPERVISOR, END_LAW, END_PLANT = 'supervisor', 'law', 'plant'


@dataclass
class ClosedLoop:
    """What :func:`closed_loop` recorded: ``t`` (K,) and ``rows`` (K, n) per name of
    :data:`ROWS` for the K samples that ran, the law and the plant as they ended, and
    ``end``: None for a run to its last sample, else why it stopped."""

    t: np.ndarray
    rows: dict
    law: object
    plant: Plant
    end: str | None

    @property
    def eps(self) -> np.ndarray:
        return self.rows['q'] - self.rows['q_d']

    def trace(self, law_name: str, settings: dict) -> Trace:
        return Trace(t=self.t, joint_names=list(self.plant.joint_names), law=law_name,
                     settings=settings, **self.rows)


def closed_loop(scenario: Scenario, law_of, *, diverge: bool = False) -> ClosedLoop:
    """The offline closed loop, the one every offline run goes through (the reference the
    compiled Monte-Carlo loop of :mod:`anat_control.sim.montecarlo` is tested against).

    Per sample k: the plant's measurement (with the scenario's noise), the reference at
    t_k, the law's torque (given the torque that acted over the last period as the driver's
    effort), then the plant holds it over the next period (with the scenario's jitter and
    actuation delay). A stop asked for by the law's supervisor ends the run at that sample,
    as the controller stops.

    Parameters
    ----------
    scenario : Scenario
    law_of : callable
        ``law_of(n_joints)`` gives the law (``update``, ``signals``; a TdeLaw, computed
        torque).
    diverge : bool
        False: a sample the law or the plant refuses raises (LawError, ValueError,
        FloatingPointError). True: it ends the run, ``end`` saying which refused.
    """
    plant = Plant(scenario)
    clock = SampleClock(scenario)
    n = plant.n_joints
    law = law_of(n)
    reference = reference_of(scenario)
    if reference.n_joints != n:
        raise ValueError(f'the reference has {reference.n_joints} joints, the arm {n}')
    samples = scenario.steps + 1
    rows = {name: np.full((samples, n), math.nan) for name in ROWS}
    t = np.empty(samples)
    end = None
    for k in range(samples):
        t[k] = plant.time
        q, dq = plant.measure()
        q_d, dq_d, ddq_d, _ = reference.evaluate(t[k])
        try:
            # plant.applied: the torque that acted over the last period, as a driver reports it
            tau = law.update(t[k], q, dq, q_d, dq_d, ddq_d, effort=plant.applied)
        except LawError:
            if not diverge:
                raise
            samples, end = k, END_LAW
            break
        signals = law.signals
        for name, value in (('q', q), ('dq', dq), ('q_d', q_d), ('dq_d', dq_d), ('tau', tau),
                            ('sigma', signals['sigma']), ('S', signals['S']),
                            ('h_hat', signals['h_hat'])):
            rows[name][k] = value
        if supervisor_stop(law):
            samples, end = k + 1, END_SUPERVISOR
            break
        try:
            plant.advance(tau, clock.next_period_ns())  # the plant applies the delay
        except (ValueError, FloatingPointError):  # a state or torque that is not finite
            if not diverge:
                raise
            samples, end = k + 1, END_PLANT
            break
    return ClosedLoop(t=t[:samples], rows={name: row[:samples] for name, row in rows.items()},
                      law=law, plant=plant, end=end)


def simulate(scenario: Scenario, settings: LawSettings | None = None) -> Trace:
    """Run one law on one plant (:func:`closed_loop`); returns the sampled :class:`Trace`.

    A stop asked for by the law's supervisor ends the run there, as the controller stops (the
    trace is shorter; ``settings['supervisor']`` says why and lists the supervisor's events).
    """
    settings = settings or LawSettings()
    run = closed_loop(scenario, lambda n: scenario_law(scenario, settings, n))
    info = run_settings(scenario, settings)
    law = run.law
    if law.supervisor is not None:
        info['supervisor'] = {'stop': supervisor_stop(law), 'events': [
            event.to_dict(run.plant.joint_names) for event in law.supervisor.events]}
    return run.trace(settings.law, info)


def run_settings(scenario: Scenario, settings: LawSettings) -> dict:
    return {'scenario': scenario.to_dict(), 'gains': settings.to_dict()}


def run_laws(scenario: Scenario, laws, base: LawSettings | None = None) -> dict[str, Trace]:
    base = base or LawSettings()
    return {law: simulate(scenario, base.replace(law=law)) for law in laws}
