"""Scenario presets: which arm, disturbance, reference, rates and sensor imperfections.

``paper`` is the setting of the paper as docs/method.md completes it; ``robust`` is harder
(friction, a payload, measurement noise, sample jitter); ``quintic`` tracks a point-to-point
move; ``fast`` runs the paper's setting at 500 Hz (a result that only holds at L = 0.01 s
exactly is fragile). The presets are written for ANAT-3; on another arm the arm's own file
(``config/arms/<arm>.yaml``) gives its pose, reference and disturbance, and the presets add
their perturbations (see :func:`get_scenario`).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
import math

import numpy as np

from ..arms.anat3 import MAX_STEP
from ..arms.base import ArmPerturbation
from ..laws.tde import MAX_DELAY_SAMPLES
from ..settings import check_known_keys

PAPER_Q0 = (0.15, -0.1, 0.1)


@dataclass(frozen=True)
class Scenario:
    """Everything about a run except the law.

    Attributes
    ----------
    duration : s.
    control_period : s, the nominal sample period L.
    inner_step : s, the largest integration step of the plant; None = the arm's default
        (RK4 at 0.5 ms for ANAT-3, 1 ms for MuJoCo arms).
    arm : a shipped arm (:data:`anat_control.arms.ARM_NAMES`) or the path of a URDF/MJCF file.
    perturbation : payload and friction the controller does not know of (ArmPerturbation).
    disturbance_scale : multiplies τ_d of eq. (31); 0 = none.
    q0, dq0 : initial state, one value per joint (dq0 None = at rest).
    reference : ``{'kind': 'sinusoid' | 'quintic', ...settings}``.
    noise_q_std, noise_dq_std : std of white Gaussian measurement noise (rad, rad/s).
    jitter_std : s, std of the sample period's deviation (truncated to ±L/2).
    seed : seeds noise and jitter, so runs are reproducible.
    delay_samples : actuation delay in whole samples: the command answering sample k acts
        from sample k + d (until then the plant applies the older commands, zero before the
        first). 0 = none (the paper). A real driver that forwards a command at its next
        cycle is one sample late.
    initial_effort : N·m per joint, or None (zero): what the plant applies until the first
        command acts (a driver holding the arm before the controller starts: its holding
        torque).
    """

    name: str = 'paper'
    duration: float = 20.0
    control_period: float = 0.01
    inner_step: float | None = MAX_STEP
    arm: str = 'anat3'
    perturbation: ArmPerturbation = field(default_factory=ArmPerturbation)
    disturbance_scale: float = 1.0
    q0: tuple = PAPER_Q0
    dq0: tuple | None = None
    reference: dict = field(default_factory=lambda: {'kind': 'sinusoid'})
    noise_q_std: float = 0.0
    noise_dq_std: float = 0.0
    jitter_std: float = 0.0
    seed: int = 0
    delay_samples: int = 0
    initial_effort: tuple | None = None

    def __post_init__(self):
        for name in ('duration', 'control_period'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f'{name} must be > 0 s, got {value!r}')
        if self.inner_step is not None:
            if not (isinstance(self.inner_step, (int, float)) and math.isfinite(self.inner_step)
                    and self.inner_step > 0):
                raise ValueError(f'inner_step must be > 0 s, got {self.inner_step!r}')
            if self.inner_step > self.control_period:
                raise ValueError(f'inner_step ({self.inner_step}) must not exceed '
                                 f'control_period ({self.control_period})')
        for name in ('disturbance_scale', 'noise_q_std', 'noise_dq_std', 'jitter_std'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f'{name} must be >= 0, got {value!r}')
        for name in ('q0', 'dq0', 'initial_effort'):
            value = getattr(self, name)
            if value is None:
                continue
            value = tuple(float(v) for v in value)
            if not value or not all(math.isfinite(v) for v in value):
                raise ValueError(f'{name} must be finite numbers, one per joint, got {value!r}')
            object.__setattr__(self, name, value)
        if self.initial_effort is not None and len(self.initial_effort) != len(self.q0):
            raise ValueError(f'initial_effort ({len(self.initial_effort)} values) and q0 '
                             f'({len(self.q0)}) differ in length')
        if self.dq0 is not None and len(self.dq0) != len(self.q0):
            raise ValueError(f'dq0 ({len(self.dq0)} values) and q0 ({len(self.q0)}) differ '
                             'in length')
        if not (isinstance(self.delay_samples, (int, np.integer))
                and not isinstance(self.delay_samples, bool)
                and 0 <= self.delay_samples <= MAX_DELAY_SAMPLES):
            raise ValueError(f'delay_samples must be a whole number from 0 to '
                             f'{MAX_DELAY_SAMPLES}, got {self.delay_samples!r}')
        object.__setattr__(self, 'delay_samples', int(self.delay_samples))
        if isinstance(self.perturbation, dict):
            object.__setattr__(self, 'perturbation',
                               ArmPerturbation.from_dict(self.perturbation))
        if not isinstance(self.arm, str) or not self.arm:
            raise ValueError(f'arm must be an arm name or a model file path, got {self.arm!r}')

    @property
    def period_ns(self) -> int:
        return int(round(self.control_period * 1e9))

    @property
    def steps(self) -> int:
        """Number of control periods; the run has steps + 1 samples."""
        return int(round(self.duration / self.control_period))

    @property
    def initial_velocities(self) -> tuple:
        return self.dq0 if self.dq0 is not None else (0.0,) * len(self.q0)

    def replace(self, **changes) -> Scenario:
        return replace(self, **changes)

    def to_dict(self) -> dict:
        values = asdict(self)
        values['perturbation'] = self.perturbation.to_dict()
        return values

    @classmethod
    def from_dict(cls, values: dict) -> Scenario:
        check_known_keys(cls, values, 'scenario setting')
        return cls(**values)


# The robust preset's perturbations, per joint; an arm with other than 3 joints takes the
# pattern repeated over its joints (np.resize), so every arm gets the same kind of change.
ROBUST_VISCOUS = (0.4, 0.3, 0.2)
ROBUST_COULOMB = (0.3, 0.25, 0.15)

SCENARIOS = {
    'paper': Scenario(),
    'robust': Scenario(
        name='robust',
        perturbation=ArmPerturbation(payload_mass=0.5, viscous_friction=ROBUST_VISCOUS,
                                     coulomb_friction=ROBUST_COULOMB),
        noise_q_std=1e-4, noise_dq_std=2e-3, jitter_std=5e-4, seed=1),
    'quintic': Scenario(
        name='quintic', duration=10.0, q0=(0.0, 0.0, 0.0),
        reference={'kind': 'quintic', 'start': [0.0, 0.0, 0.0], 'goal': [0.8, -0.5, 0.6],
                   'duration': 3.0, 't_start': 1.0}),
    'fast': Scenario(name='fast', control_period=0.002),
}


def fit_perturbation(perturbation: ArmPerturbation, n_joints: int) -> ArmPerturbation:
    """A preset's per-joint friction pattern repeated (or cut) to ``n_joints`` joints."""
    def fit(value):
        array = np.asarray(value, dtype=float)
        return float(array) if array.ndim == 0 else tuple(np.resize(array, n_joints).tolist())

    return replace(perturbation, viscous_friction=fit(perturbation.viscous_friction),
                   coulomb_friction=fit(perturbation.coulomb_friction))


def get_scenario(name: str, **overrides) -> Scenario:
    """A preset by name, with optional field overrides."""
    try:
        scenario = SCENARIOS[name]
    except KeyError:
        raise ValueError(f'scenario must be one of {sorted(SCENARIOS)}, got {name!r}') from None
    return scenario.replace(**overrides) if overrides else scenario
