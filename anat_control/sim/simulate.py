"""Offline closed loop: an arm (ANAT-3 or a MuJoCo model) under a sampled law.

The command line (``python -m anat_control.simulate``) is :mod:`anat_control.tools.simulate`.
The loop here is the loop the ROS 2 nodes run, with DDS in the middle:
:class:`~anat_control.sim.plant.Plant` is the plant node's core and
:class:`~anat_control.laws.TdeLaw` the controller node's.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..analysis.trace import Trace
from ..arms import load_arm
from ..arms.anat3 import MAX_STEP, ArmParameters, rk4_hold_batch
from ..laws import LawSettings, make_law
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
    return None if law.supervisor is None else law.supervisor.stop_reason


def simulate(scenario: Scenario, settings: LawSettings | None = None) -> Trace:
    """Run one law on one plant; returns the sampled :class:`Trace`.

    A stop asked for by the law's supervisor ends the run there, as the controller stops (the
    trace is shorter; ``settings['supervisor']`` says why and lists the supervisor's events).
    """
    settings = settings or LawSettings()
    plant = Plant(scenario)
    clock = SampleClock(scenario)
    n = plant.n_joints
    law = scenario_law(scenario, settings, n)
    reference = reference_of(scenario)
    if reference.n_joints != n:
        raise ValueError(f'the reference has {reference.n_joints} joints, the arm {n}')
    samples = scenario.steps + 1
    rows = {name: np.empty((samples, n)) for name in
            ('q', 'dq', 'q_d', 'dq_d', 'tau', 'sigma', 'S', 'h_hat')}
    t = np.empty(samples)
    for k in range(samples):
        t[k] = plant.time
        q, dq = plant.measure()
        q_d, dq_d, ddq_d, _ = reference.evaluate(t[k])
        # plant.applied: the torque that acted over the last period, as a driver reports it
        tau = law.update(t[k], q, dq, q_d, dq_d, ddq_d, effort=plant.applied)
        signals = law.signals
        for name, value in (('q', q), ('dq', dq), ('q_d', q_d), ('dq_d', dq_d), ('tau', tau),
                            ('sigma', signals['sigma']), ('S', signals['S']),
                            ('h_hat', signals['h_hat'])):
            rows[name][k] = value
        if supervisor_stop(law):
            samples = k + 1
            break
        plant.advance(tau, clock.next_period_ns())
    info = run_settings(scenario, settings)
    if law.supervisor is not None:
        info['supervisor'] = {'stop': supervisor_stop(law), 'events': [
            event.to_dict(plant.joint_names) for event in law.supervisor.events]}
    return Trace(t=t[:samples], joint_names=list(plant.joint_names), law=settings.law,
                 settings=info, **{name: row[:samples] for name, row in rows.items()})


def run_settings(scenario: Scenario, settings: LawSettings) -> dict:
    return {'scenario': scenario.to_dict(), 'gains': settings.to_dict()}


@dataclass
class BatchResult:
    """Tracking error and torque of B perturbed plants: eps, tau (K, B, 3), t (K,)."""

    t: np.ndarray
    eps: np.ndarray
    tau: np.ndarray
    arms: list


def perturbed_arms(count: int, spread: float = 0.2, seed: int = 0) -> list[ArmParameters]:
    """Plants around ANAT-3: masses and armatures ×(1 ± spread), payload, friction, random."""
    rng = np.random.default_rng(seed)
    nominal = ArmParameters()
    arms = []
    for _ in range(count):
        scale = rng.uniform(1 - spread, 1 + spread, size=(2, 3))
        arms.append(ArmParameters(
            link_masses=tuple(np.multiply(nominal.link_masses, scale[0])),
            armature=tuple(np.multiply(nominal.armature, scale[1])),
            payload_mass=float(rng.uniform(0.0, 0.5)),
            viscous_friction=tuple(rng.uniform(0.0, 0.4, 3)),
            coulomb_friction=tuple(rng.uniform(0.0, 0.3, 3))))
    return arms


def simulate_batch(scenario: Scenario, arms: list[ArmParameters],
                   settings: LawSettings | None = None) -> BatchResult:
    """Monte-Carlo form of :func:`simulate`: one law per plant, all plants stepped together.

    Noise and jitter are not applied here (the batch is for model uncertainty). ANAT-3 only:
    its closed-form kernel steps every plant in one compiled loop.
    """
    if scenario.arm != 'anat3':
        raise ValueError(f'simulate_batch runs ANAT-3 plants only, not {scenario.arm!r}')
    settings = settings or LawSettings()
    count = len(arms)
    coefs = np.stack([arm.coefficients() for arm in arms])
    law = make_law(settings, n_joints=3, batch=count)
    reference = reference_of(scenario)
    q = np.tile(np.asarray(scenario.q0, dtype=float), (count, 1))
    dq = np.tile(np.asarray(scenario.initial_velocities, dtype=float), (count, 1))
    samples = scenario.steps + 1
    period_ns = scenario.period_ns
    t = np.arange(samples) * period_ns * 1e-9
    eps = np.empty((samples, count, 3))
    torque = np.empty((samples, count, 3))
    for k in range(samples):
        q_d, dq_d, ddq_d, _ = reference.evaluate(t[k])
        tile = (count, 1)
        tau = law.update(t[k], q, dq, np.tile(q_d, tile), np.tile(dq_d, tile),
                         np.tile(ddq_d, tile))
        eps[k] = q - q_d
        torque[k] = tau
        rk4_hold_batch(coefs, q, dq, tau, t[k], period_ns * 1e-9, scenario.inner_step or MAX_STEP,
                       scenario.disturbance_scale)
    return BatchResult(t=t, eps=eps, tau=torque, arms=arms)


def run_laws(scenario: Scenario, laws, base: LawSettings | None = None) -> dict[str, Trace]:
    base = base or LawSettings()
    return {law: simulate(scenario, base.replace(law=law)) for law in laws}
