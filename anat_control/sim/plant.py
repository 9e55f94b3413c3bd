"""The simulated arm as a sampled plant: what the offline loop and the plant node both step.

Time is kept in integer nanoseconds, as in a ROS header stamp, so the offline simulator and
a lockstep ROS run see bit-identical sample times.
"""
from __future__ import annotations

import collections

import numpy as np

from ..arms import load_arm
from ..arms.disturbance import disturbance
from .scenario import Scenario

#: Seed offset of a run's jitter generator: the noise generator takes the scenario's seed,
#: the jitter generator the seed plus this, so the two streams are independent.
JITTER_SEED_OFFSET = 1_000_003


class Plant:
    """An arm (any :class:`~anat_control.arms.base.ArmModel`) under the scenario's
    disturbance, with the torque held between samples (zero-order hold).

    Parameters
    ----------
    scenario : Scenario
        Arm, perturbation, disturbance, initial state, inner step and measurement noise.

    Notes
    -----
    The torque applied is the command clamped to the arm's effort limits: that is what
    ``applied`` holds and what a driver reports as the joint effort. With the scenario's
    ``delay_samples`` d, :meth:`advance` applies the command it was given d calls earlier
    (the scenario's ``initial_effort``, zero by default, before that): an actuation delay of
    d samples.
    """

    def __init__(self, scenario: Scenario):
        self.scenario = scenario
        self.arm = load_arm(scenario.arm, scenario.perturbation, scenario.inner_step)
        n = self.arm.n_joints
        if len(scenario.q0) != n:
            raise ValueError(f'q0 has {len(scenario.q0)} values but arm {scenario.arm!r} has '
                             f'{n} joints {list(self.arm.joint_names)}')
        self.reset()

    @property
    def n_joints(self) -> int:
        return self.arm.n_joints

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(self.arm.joint_names)

    def reset(self) -> None:
        self.time_ns = 0
        self.arm.reset(self.scenario.q0, self.scenario.initial_velocities)
        self._noise = noise_generator(self.scenario)
        before = np.zeros(self.n_joints) if self.scenario.initial_effort is None else \
            np.asarray(self.scenario.initial_effort, dtype=float)
        self.applied = self.arm.clamp(before)  # what a driver reports before any command
        self._in_flight = collections.deque(before.copy()
                                            for _ in range(self.scenario.delay_samples))

    @property
    def time(self) -> float:
        return self.time_ns * 1e-9

    @property
    def q(self) -> np.ndarray:
        return self.arm.q

    @property
    def dq(self) -> np.ndarray:
        return self.arm.dq

    def measure(self) -> tuple[np.ndarray, np.ndarray]:
        """Positions and velocities as a sensor reports them (with the scenario's noise)."""
        sc = self.scenario
        q, dq = self.arm.q, self.arm.dq
        if sc.noise_q_std == 0 and sc.noise_dq_std == 0:
            return q, dq
        n = self.n_joints
        return (q + self._noise.normal(0.0, sc.noise_q_std, n),
                dq + self._noise.normal(0.0, sc.noise_dq_std, n))

    def advance(self, tau, duration_ns: int) -> None:
        """Hold ``tau`` (clamped to the effort limits) for ``duration_ns`` and integrate.

        A torque of the wrong length or not finite is refused (ValueError), and nothing moves.
        """
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (self.n_joints,) or not np.isfinite(tau).all():
            raise ValueError(f'torque must be {self.n_joints} finite values, got {tau!r}')
        if duration_ns <= 0:
            raise ValueError(f'duration must be > 0 ns, got {duration_ns}')
        if self._in_flight:  # an actuation delay: the oldest command acts now
            self._in_flight.append(tau.copy())
            tau = self._in_flight.popleft()
        self.applied = self.arm.clamp(tau)
        self.arm.advance(self.applied, self.time, duration_ns * 1e-9,
                         self.scenario.disturbance_scale)
        self.time_ns += int(duration_ns)

    def brake(self) -> None:
        """Stop the arm where it is (an ideal brake: the velocity drops to zero at once, the
        position stays); nothing is applied until the next :meth:`advance`."""
        self.arm.reset(self.arm.q.copy(), np.zeros(self.n_joints))
        self.applied = np.zeros(self.n_joints)
        for command in self._in_flight:  # the commands in flight are dropped
            command[...] = 0.0

    def disturbance(self) -> np.ndarray:
        return disturbance(self.time, self.scenario.disturbance_scale, self.n_joints)


class SampleClock:
    """Sample instants of a run: the nominal period plus the scenario's jitter, in ns."""

    def __init__(self, scenario: Scenario):
        self.period_ns = scenario.period_ns
        self.jitter_ns = scenario.jitter_std * 1e9
        self._rng = jitter_generator(scenario)

    def next_period_ns(self) -> int:
        if self.jitter_ns == 0:
            return self.period_ns
        half = self.period_ns / 2
        deviation = float(np.clip(self._rng.normal(0.0, self.jitter_ns), -half, half))
        return int(round(self.period_ns + deviation))


# --- the same draws at once, for the compiled Monte-Carlo loop ----------------------------
# Plant and SampleClock draw sample by sample; the compiled loop (sim.montecarlo) takes the
# same numbers drawn at once from the same generators: normal(0, s, n) is 0 + s ·
# standard_normal(n), whether drawn n at a time or all together (tested bit for bit).

def noise_generator(scenario: Scenario) -> np.random.Generator:
    """The generator of a run's measurement noise (:meth:`Plant.measure`)."""
    return np.random.default_rng(scenario.seed)


def jitter_generator(scenario: Scenario) -> np.random.Generator:
    """The generator of a run's sample jitter (:class:`SampleClock`)."""
    return np.random.default_rng(scenario.seed + JITTER_SEED_OFFSET)


def sample_periods(scenario: Scenario) -> np.ndarray:
    """The ns periods a run's :class:`SampleClock` gives, all ``steps + 1`` of them, drawn at
    once from the same generator (the same numbers, in the same order)."""
    samples = scenario.steps + 1
    period_ns = scenario.period_ns
    if scenario.jitter_std == 0:
        return np.full(samples, period_ns, dtype=np.int64)
    half = period_ns / 2
    deviation = np.clip(0.0 + scenario.jitter_std * 1e9
                        * jitter_generator(scenario).standard_normal(samples), -half, half)
    return np.round(period_ns + deviation).astype(np.int64)


def measurement_noise(scenario: Scenario, n: int) -> np.ndarray | None:
    """The standard normals a run's :class:`Plant` draws, (steps + 1, 2n): per sample n for
    the positions then n for the velocities; None when the scenario has no noise."""
    if scenario.noise_q_std == 0 and scenario.noise_dq_std == 0:
        return None
    return noise_generator(scenario).standard_normal((scenario.steps + 1, 2 * n))
