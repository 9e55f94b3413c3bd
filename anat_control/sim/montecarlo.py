"""Monte-Carlo runs: one law on many perturbed plants, each run seeded on its own.

A :class:`RunSpec` is one perturbed closed-loop run of a scenario (payload, friction, link
masses, sensor noise, sample jitter, another rate, an actuation delay, a seed);
:func:`scenario_of` applies it to the scenario, :func:`monte_carlo_set` draws a seeded set of
them, :func:`run_specs` runs a set under one law and returns its :class:`RunMetrics`. A run
that diverges is a result (``finite`` False, its metrics inf), never an exception.

ANAT-3 runs go through one compiled loop (:func:`_make_loop`: the reference, the law's
registry kernel, :func:`anat_control.arms.anat3.rk4_hold_unrolled`, the metrics), the fast
path; it gives bit for bit the ε, τ and metrics of the reference loop,
:func:`~anat_control.sim.simulate.closed_loop` measured by
:func:`~anat_control.analysis.metrics.tracking_metrics` (:func:`run_one`, which runs every
other arm and setting). How, and what the tests hold it to: docs/lab.md.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, fields, replace
import math
import types

import numba
import numpy as np

from ..analysis.metrics import tracking_metrics
from ..arms import anat3, disturbance
from ..arms.anat3 import MAX_STEP, Anat3Arm, rk4_hold_unrolled
from ..arms.base import per_joint_array
from ..json_values import inf_from_none, to_json
from ..laws import LawSettings, get_law, tde
from ..laws.tde import MAX_DELAY_SAMPLES
from ..reference import QuinticMove, Sinusoid
from .plant import measurement_noise, sample_periods
from .scenario import Scenario
from .simulate import ClosedLoop, closed_loop, reference_of, scenario_law

#: ANAT-3 runs per call of the compiled loop: bounds the memory of the pre-drawn noise.
CHUNK = 64


@dataclass(frozen=True)
class RunSpec:
    """One perturbed closed-loop run; plain data, picklable.

    Attributes
    ----------
    payload_mass : kg at the tool (ArmPerturbation semantics), added to the scenario's.
    viscous_friction : N·m·s/rad, one value or one per joint, added to the scenario's.
    coulomb_friction : N·m, one value or one per joint, added to the scenario's.
    noise_q_std : rad, white Gaussian noise on the measured positions.
    noise_dq_std : rad/s, white Gaussian noise on the measured velocities.
    jitter_std : s, std of the sample period's deviation (truncated to ±L/2).
    control_period : s, the nominal sample period L; None = the scenario's.
    delay_samples : 0 to MAX_DELAY_SAMPLES, the actuation delay d (Scenario.delay_samples):
        the torque computed from the state of sample k acts from sample k+d (zero torque
        before). Whether the law knows is its own setting (``tde_torque``,
        ``command_delay_samples``).
    seed : seeds the run's noise and jitter (as Scenario.seed).
    mass_scale : multiplies the mass and inertia of every link (on the scenario's
        ``mass_scale``): model uncertainty the controller does not know of.
    """

    payload_mass: float = 0.0
    viscous_friction: tuple | float = 0.0
    coulomb_friction: tuple | float = 0.0
    noise_q_std: float = 0.0
    noise_dq_std: float = 0.0
    jitter_std: float = 0.0
    control_period: float | None = None
    delay_samples: int = 0
    seed: int = 0
    mass_scale: float = 1.0

    def __post_init__(self):
        for name in ('payload_mass', 'noise_q_std', 'noise_dq_std', 'jitter_std'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f'RunSpec.{name} must be a finite number >= 0, got {value!r}')
            object.__setattr__(self, name, float(value))
        if not (isinstance(self.mass_scale, (int, float)) and math.isfinite(self.mass_scale)
                and self.mass_scale > 0):
            raise ValueError(f'RunSpec.mass_scale must be a finite number > 0, '
                             f'got {self.mass_scale!r}')
        object.__setattr__(self, 'mass_scale', float(self.mass_scale))
        for name in ('viscous_friction', 'coulomb_friction'):
            value = getattr(self, name)
            array = np.asarray(value, dtype=float)
            if array.ndim > 1 or array.size == 0 or not np.all(np.isfinite(array)) \
                    or np.any(array < 0):
                raise ValueError(f'RunSpec.{name} must be one number or one per joint, '
                                 f'finite and >= 0, got {value!r}')
            object.__setattr__(self, name, float(array) if array.ndim == 0
                               else tuple(float(v) for v in array))
        if self.control_period is not None:
            value = self.control_period
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f'RunSpec.control_period must be > 0 s or None, '
                                 f'got {value!r}')
            object.__setattr__(self, 'control_period', float(value))
        if self.delay_samples not in range(MAX_DELAY_SAMPLES + 1):
            raise ValueError(f'RunSpec.delay_samples must be a whole number from 0 to '
                             f'{MAX_DELAY_SAMPLES}, got {self.delay_samples!r}')
        object.__setattr__(self, 'delay_samples', int(self.delay_samples))
        if not (isinstance(self.seed, (int, np.integer)) and self.seed >= 0):
            raise ValueError(f'RunSpec.seed must be an integer >= 0, got {self.seed!r}')
        object.__setattr__(self, 'seed', int(self.seed))

    def to_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, values: dict) -> RunSpec:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f'unknown RunSpec field(s) {unknown}; known: {sorted(known)}')
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in values.items()})


#: The default ranges of :func:`monte_carlo_set`: (low, high) of a uniform draw per run;
#: ``control_period`` is a factor on the nominal period, drawn log-uniformly; ``delay_samples``
#: an integer drawn uniformly in [low, high]. The upper ends of payload, friction, noise and
#: jitter are the ``robust`` preset's (docs/offline.md).
DEFAULT_RANGES = {
    'payload_mass': (0.0, 0.5),          # kg
    'viscous_friction': (0.0, 0.4),      # N·m·s/rad, per joint
    'coulomb_friction': (0.0, 0.3),      # N·m, per joint
    'noise_q_std': (0.0, 1e-4),          # rad
    'noise_dq_std': (0.0, 2e-3),         # rad/s
    'jitter_std': (0.0, 5e-4),           # s
    'control_period': (0.8, 1.25),       # × the nominal period (80 % to 125 % of the rate)
    'delay_samples': (0, 0),             # off: (0, 1) delays half the runs (docs/lab.md)
    'mass_scale': None,                  # off (1): (0.8, 1.2) is ±20 % model uncertainty
}


def monte_carlo_set(count: int, seed: int = 0, ranges: dict | None = None, *,
                    n_joints: int | None = None, nominal_period: float = 0.01,
                    control_period_scale: bool = True) -> list[RunSpec]:
    """A seeded set of ``count`` perturbed runs.

    Parameters
    ----------
    count : int
        Number of runs (>= 0).
    seed : int
        Seeds the draws and each run's own seed: the same arguments give the same set.
    ranges : dict, optional
        ``{field: (low, high)}`` overriding :data:`DEFAULT_RANGES` field by field; a field
        given ``None`` or ``(0, 0)`` is not perturbed (``control_period``: None keeps the
        scenario's period).
    n_joints : int, optional
        With a number, friction is drawn per joint (a tuple of n); without, one value per run
        applies to every joint (a set that fits any arm).
    nominal_period : float
        s, the period the ``control_period`` factors multiply (the scenario's; 0.01 s, the
        paper's 100 Hz, by default).
    control_period_scale : bool
        True (default): the ``control_period`` range holds factors on ``nominal_period``;
        False: it holds periods in seconds.

    Returns
    -------
    list of RunSpec
        Run i has ``seed`` drawn from the master seed, so runs differ in noise and jitter.
    """
    if int(count) != count or count < 0:
        raise ValueError(f'count must be an integer >= 0, got {count!r}')
    count = int(count)
    chosen = dict(DEFAULT_RANGES)
    for name, value in (ranges or {}).items():
        if name not in DEFAULT_RANGES:
            raise ValueError(f'unknown Monte-Carlo range {name!r}; known: '
                             f'{sorted(DEFAULT_RANGES)}')
        if value is not None:
            low, high = (float(v) for v in value)
            if not (math.isfinite(low) and math.isfinite(high) and 0 <= low <= high):
                raise ValueError(f'range {name!r} must be (low, high) with 0 <= low <= high, '
                                 f'got {value!r}')
            value = (low, high)
        chosen[name] = value
    if n_joints is not None and int(n_joints) < 1:
        raise ValueError(f'n_joints must be >= 1, got {n_joints!r}')
    if not (math.isfinite(nominal_period) and nominal_period > 0):
        raise ValueError(f'nominal_period must be > 0 s, got {nominal_period!r}')
    rng = np.random.default_rng(seed)
    width = 1 if n_joints is None else int(n_joints)

    def uniform(name, shape=()):
        bounds = chosen[name]
        if bounds is None:
            return np.zeros((count, *shape))
        return rng.uniform(bounds[0], bounds[1], size=(count, *shape))

    payload = uniform('payload_mass')
    viscous = uniform('viscous_friction', (width,))
    coulomb = uniform('coulomb_friction', (width,))
    noise_q = uniform('noise_q_std')
    noise_dq = uniform('noise_dq_std')
    jitter = uniform('jitter_std')
    if chosen['control_period'] is None:
        periods = [None] * count
    else:
        low, high = chosen['control_period']
        if low <= 0:
            raise ValueError('the control_period range must be > 0')
        draw = np.exp(rng.uniform(math.log(low), math.log(high), size=count))
        periods = (draw * nominal_period if control_period_scale else draw).tolist()
    if chosen['delay_samples'] is None:
        delays = np.zeros(count, dtype=int)
    else:
        low, high = (int(round(v)) for v in chosen['delay_samples'])
        if not 0 <= low <= high <= MAX_DELAY_SAMPLES:
            raise ValueError(f'the delay_samples range must lie in [0, {MAX_DELAY_SAMPLES}]')
        delays = rng.integers(low, high + 1, size=count)
    seeds = rng.integers(0, 2**31 - 1, size=count)
    # drawn last, and only when asked for: the sets drawn without it stay as they were
    masses = np.ones(count) if chosen['mass_scale'] is None else uniform('mass_scale')

    def friction(row):
        return float(row[0]) if n_joints is None else tuple(float(v) for v in row)

    return [RunSpec(payload_mass=float(payload[i]), viscous_friction=friction(viscous[i]),
                    coulomb_friction=friction(coulomb[i]), mass_scale=float(masses[i]),
                    noise_q_std=float(noise_q[i]),
                    noise_dq_std=float(noise_dq[i]), jitter_std=float(jitter[i]),
                    control_period=periods[i], delay_samples=int(delays[i]),
                    seed=int(seeds[i]))
            for i in range(count)]


@dataclass
class RunMetrics:
    """Metrics of a set of runs, arrays (runs, n_joints) unless said.

    The definitions are :func:`anat_control.analysis.metrics.tracking_metrics`' (ε from the
    positions as measured, the window t ≥ settle_time_s from the first sample, RMS by the
    trapezoid rule over time); a run that diverged has ``finite`` False and inf everywhere.

    Attributes
    ----------
    rms_after : RMS |ε| after settle_time_s (rad).
    max_abs_after : max |ε| after settle_time_s (rad).
    tv_per_s : torque total variation per second after settle_time_s (N·m/s).
    peak_torque : max |τ| over the whole run (N·m), τ the law's command.
    finite : (runs,) bool, the run stayed finite.
    settle_time_s : float.
    """

    rms_after: np.ndarray
    max_abs_after: np.ndarray
    tv_per_s: np.ndarray
    peak_torque: np.ndarray
    finite: np.ndarray
    settle_time_s: float

    ARRAYS = ('rms_after', 'max_abs_after', 'tv_per_s', 'peak_torque')

    @property
    def runs(self) -> int:
        return int(self.finite.shape[0])

    def to_dict(self) -> dict:
        """Plain lists (inf written as None, as JSON has no infinity) and the settle time."""
        values = {name: to_json(getattr(self, name)) for name in self.ARRAYS}
        values['finite'] = [bool(v) for v in self.finite]
        values['settle_time_s'] = float(self.settle_time_s)
        return values

    @classmethod
    def from_dict(cls, values: dict) -> RunMetrics:
        return cls(**{name: np.array(inf_from_none(values[name]), dtype=float)
                      for name in cls.ARRAYS},
                   finite=np.array(values['finite'], dtype=bool),
                   settle_time_s=float(values['settle_time_s']))

    @classmethod
    def from_rows(cls, results: Sequence, n: int, settle_time_s: float) -> RunMetrics:
        """The metrics of runs of n joints given as ``(rows, finite)`` (:func:`loop_metrics`)."""
        return cls(**{name: np.array([rows[i] for rows, _ in results], dtype=float).reshape(
                          len(results), n) for i, name in enumerate(cls.ARRAYS)},
                   finite=np.array([ok for _, ok in results], dtype=bool),
                   settle_time_s=float(settle_time_s))

    @classmethod
    def concatenate(cls, parts: Sequence[RunMetrics]) -> RunMetrics:
        """The metrics of several sets, in order (e.g. the chunks an Engine ran)."""
        if not parts:
            raise ValueError('nothing to concatenate')
        settle = {p.settle_time_s for p in parts}
        if len(settle) != 1:
            raise ValueError(f'the parts have different settle times {sorted(settle)}')
        return cls(**{name: np.concatenate([getattr(p, name) for p in parts])
                      for name in cls.ARRAYS},
                   finite=np.concatenate([p.finite for p in parts]),
                   settle_time_s=parts[0].settle_time_s)


# --- a spec applied to a scenario ---------------------------------------------------------

def _added(name: str, base, extra, n: int):
    total = per_joint_array(name, base, n) + per_joint_array(name, extra, n)
    return tuple(float(v) for v in total)


def scenario_of(scenario: Scenario, spec: RunSpec) -> Scenario:
    """The scenario a spec runs (see the module docstring for how the two combine).

    ``simulate(scenario_of(scenario, spec))`` is the spec's run; the spec's delay, if not 0,
    replaces the scenario's.
    """
    n = len(scenario.q0)
    base = scenario.perturbation
    viscous = spec.viscous_friction
    coulomb = spec.coulomb_friction
    for name, value in (('viscous_friction', viscous), ('coulomb_friction', coulomb)):
        if isinstance(value, tuple) and len(value) != n:
            raise ValueError(f'RunSpec.{name} has {len(value)} values, the arm {n} joints')
    perturbation = base  # nothing added: the scenario's own, as it was written
    if spec.payload_mass != 0 or np.any(np.asarray(viscous)) or np.any(np.asarray(coulomb)):
        perturbation = replace(  # the scenario's armature and link scales kept
            base, payload_mass=base.payload_mass + spec.payload_mass,
            viscous_friction=_added('viscous_friction', base.viscous_friction, viscous, n),
            coulomb_friction=_added('coulomb_friction', base.coulomb_friction, coulomb, n))
    if spec.mass_scale != 1:
        perturbation = replace(perturbation, mass_scale=base.mass_scale * spec.mass_scale)

    def combined(a, b):
        return a if b == 0 else (b if a == 0 else math.hypot(a, b))

    changes = {'perturbation': perturbation, 'seed': spec.seed,
               'noise_q_std': combined(scenario.noise_q_std, spec.noise_q_std),
               'noise_dq_std': combined(scenario.noise_dq_std, spec.noise_dq_std),
               'jitter_std': combined(scenario.jitter_std, spec.jitter_std)}
    if spec.delay_samples:
        changes['delay_samples'] = spec.delay_samples
    if spec.control_period is not None:
        changes['control_period'] = spec.control_period
        if scenario.inner_step is not None and scenario.inner_step > spec.control_period:
            changes['inner_step'] = spec.control_period
    return replace(scenario, **changes)


# --- the compiled ANAT-3 loop -------------------------------------------------------------

REFERENCE_SINUSOID, REFERENCE_QUINTIC, REFERENCE_TABLE = 0, 1, 2


@numba.njit(cache=True, inline='always')
def _reference(kind, params, table, k, t, n, q_d, dq_d, ddq_d):
    """q_d, q̇_d, q̈_d at time t (sample k), as the reference classes compute them.

    params rows: sinusoid (amplitude, offset, [ω]), quintic (start, goal − start,
    [duration, t_start]); a table holds (K, 3, n) precomputed values.
    """
    if kind == REFERENCE_SINUSOID:  # reference.Sinusoid.evaluate, operation for operation
        w = params[2, 0]
        s, c = math.sin(w * t), math.cos(w * t)
        for j in range(n):
            a = params[0, j]
            q_d[j] = params[1, j] + a * s
            dq_d[j] = a * (w * c)
            ddq_d[j] = a * (-w * w * s)
    elif kind == REFERENCE_QUINTIC:  # reference.QuinticMove.evaluate
        duration, t_start = params[2, 0], params[2, 1]
        tau = min(max((t - t_start) / duration, 0.0), 1.0)
        p = math.pow(tau, 3.0) * (10.0 - 15.0 * tau + 6.0 * math.pow(tau, 2.0))
        dp = 30.0 * math.pow(tau, 2.0) * math.pow(1.0 - tau, 2.0) / duration
        ddp = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / math.pow(duration, 2.0)
        for j in range(n):
            d = params[1, j]
            q_d[j] = params[0, j] + d * p
            dq_d[j] = d * dp
            ddq_d[j] = d * ddp
    else:
        for j in range(n):
            q_d[j] = table[k, 0, j]
            dq_d[j] = table[k, 1, j]
            ddq_d[j] = table[k, 2, j]


def _make_loop(_stamp):
    """The loop, with the cell ``_stamp`` (see :func:`_kernel`)."""

    def _anat3_loop(coefs, q0, dq0, samples, periods_ns, max_step, disturbance_scale,
                    ref_kind, ref_params, ref_tables, gains, scalars, measured, n_state, n_out,
                    noise_std, noise, delay, settle_time, rms, max_abs, tv, peak, finite,
                    record_eps, record_tau):
        """R ANAT-3 runs of one law, each from start to end (the loop of ``simulate``).

        Per run r: coefs[r] (17,) the plant, samples[r] the number of samples, periods_ns[r, k]
        the k-th sample period, noise_std[r] (q, q̇), noise[r, k] (2n,) standard normals,
        delay[r] the actuation delay in samples, ref_tables[r] its reference table (table
        kind). Writes the metrics
        rows r, and with record arrays of shape (R, K, n) the run's ε and τ.

        The law arithmetic is ``_law_step_row``: the registry kernel of the law, bound per law
        by :func:`_kernel` (``TdeLaw.update`` calls the same kernel).
        """
        _ = _stamp  # in numba's cache key: the law's and the plant's source (see _kernel)
        n = 3
        runs = coefs.shape[0]
        record = record_eps.shape[0] > 0
        for r in numba.prange(runs):  # runs are independent: each its own arrays and rows
            coef = coefs[r]
            q = q0.copy()
            dq = dq0.copy()
            q_meas = np.empty(n)
            dq_meas = np.empty(n)
            q_d = np.empty(n)
            dq_d = np.empty(n)
            ddq_d = np.empty(n)
            applied = np.zeros(n)
            d = delay[r]
            in_flight = np.zeros((d + 1, n))  # a ring: the command of sample k at k mod (d+1)
            state = np.zeros((n_state, n))
            clock = np.zeros(5)
            out = np.full((n_out, n), np.nan)
            status = np.zeros(1, dtype=np.int64)
            ref_table = ref_tables[min(np.int64(r), ref_tables.shape[0] - 1)]  # one, or one per run
            std_q, std_dq = noise_std[r, 0], noise_std[r, 1]
            noisy = std_q != 0.0 or std_dq != 0.0
            time_ns = 0
            t_prev = 0.0
            t_first = -1.0
            e2_prev = np.zeros(n)
            tau_prev = np.zeros(n)
            acc = np.zeros(n)
            tvs = np.zeros(n)
            maxs = np.zeros(n)
            peaks = np.zeros(n)
            ok = True
            t_last = 0.0
            for k in range(samples[r]):
                t = time_ns * 1e-9
                if noisy:  # Plant.measure: q + normal(0, std_q, n), then q̇ + normal(0, std_dq, n)
                    for j in range(n):
                        q_meas[j] = q[j] + (0.0 + std_q * noise[r, k, j])
                        dq_meas[j] = dq[j] + (0.0 + std_dq * noise[r, k, n + j])
                else:
                    for j in range(n):
                        q_meas[j] = q[j]
                        dq_meas[j] = dq[j]
                _reference(ref_kind, ref_params, ref_table, k, t, n, q_d, dq_d, ddq_d)
                if measured:  # TdeLaw.update with effort = Plant.applied (always finite here)
                    for j in range(n):
                        state[tde.STATE.tau, j] = applied[j]
                status[0] = _law_step_row(gains, scalars, state, clock, t, q_meas, dq_meas, q_d,
                                          dq_d, ddq_d, out)
                if status[0] != 0:  # the law refused the sample: the run diverged
                    ok = False
                    break
                in_window = t >= settle_time
                for j in range(n):
                    tau = out[0, j]
                    e = q_meas[j] - q_d[j]
                    if record:
                        record_eps[r, k, j] = e
                        record_tau[r, k, j] = tau
                    a_tau = abs(tau)
                    if a_tau > peaks[j]:
                        peaks[j] = a_tau
                    if in_window:
                        e2 = abs(e) ** 2
                        if t_first >= 0.0:
                            acc[j] += 0.5 * (e2 + e2_prev[j]) * (t - t_prev)
                            tvs[j] += abs(tau - tau_prev[j])
                        if abs(e) > maxs[j]:
                            maxs[j] = abs(e)
                        e2_prev[j] = e2
                    tau_prev[j] = tau
                if in_window:
                    if t_first < 0.0:
                        t_first = t
                    t_last = t
                t_prev = t
                # Plant.advance: the command of sample k − d (the arm has no effort limits;
                # zero before the first), then RK4.
                slot = k % (d + 1)
                for j in range(n):
                    in_flight[slot, j] = out[0, j]
                    applied[j] = in_flight[(k - d) % (d + 1), j] if k >= d else 0.0
                period = periods_ns[r, k]
                rk4_hold_unrolled(coef, q, dq, applied, t, period * 1e-9, max_step,
                              disturbance_scale)
                time_ns += period
            window = t_last - t_first
            if ok and t_first >= 0.0 and window > 0.0:
                for j in range(n):
                    rms[r, j] = math.sqrt(acc[j] / window)
                    max_abs[r, j] = maxs[j]
                    tv[r, j] = tvs[j] / window
                    peak[r, j] = peaks[j]
                ok = math.isfinite(rms[r, 0] + rms[r, 1] + rms[r, 2])
            finite[r] = ok
            if not ok:
                for j in range(n):
                    rms[r, j] = math.inf
                    max_abs[r, j] = math.inf
                    tv[r, j] = math.inf
                    peak[r, j] = math.inf

    return _anat3_loop


_KERNELS: dict[str, object] = {}
# The law kernel the loop calls: each compiled copy of the loop binds its own (see _kernel).
_law_step_row = None


def _kernel(law_name: str):
    """The ANAT-3 loop (:func:`_make_loop`) compiled with the law's registry kernel, cached on disk.

    numba's cache keys a function by its own source file, not by the code it calls: the
    law's ``step_row`` is bound as a global of a copy of the loop (a dispatcher cannot be an
    argument or a closure cell of a cached function: numba's cache would miss every time),
    and a closure cell holds :func:`tde.source_stamp` of the law module and the plant's files,
    which numba's cache key includes, so editing either compiles afresh.
    """
    kernel = _KERNELS.get(law_name)
    if kernel is None:
        module = get_law(law_name)
        stamp = tde.source_stamp(module.__file__, anat3.__file__, disturbance.__file__)
        template = _make_loop(stamp)
        namespace = dict(template.__globals__)
        namespace['_law_step_row'] = module.step_row
        function = types.FunctionType(template.__code__, namespace, template.__name__,
                                      template.__defaults__, template.__closure__)
        function.__qualname__ = template.__qualname__
        kernel = _KERNELS[law_name] = numba.njit(cache=True, parallel=True)(function)
    return kernel


# --- running a set ------------------------------------------------------------------------

def _reference_arrays(reference, n: int) -> tuple[int, np.ndarray]:
    """The kernel's (kind, params) of a reference; the table kind for any other class."""
    params = np.zeros((3, n))
    if type(reference) is Sinusoid:
        params[0] = np.atleast_1d(np.asarray(reference.amplitude, dtype=float))
        if reference.offset is not None:
            params[1] = np.atleast_1d(np.asarray(reference.offset, dtype=float))
        params[2, 0] = reference.omega
        return REFERENCE_SINUSOID, params
    if type(reference) is QuinticMove:
        start = np.atleast_1d(np.asarray(reference.start, dtype=float))
        params[0] = start
        params[1] = np.atleast_1d(np.asarray(reference.goal, dtype=float)) - start
        params[2, 0], params[2, 1] = reference.duration, reference.t_start
        return REFERENCE_QUINTIC, params
    return REFERENCE_TABLE, params


def _anat3_runs(scenario: Scenario, settings: LawSettings, specs: Sequence[RunSpec],
                settle_time_s: float, record: bool = False):
    """ANAT-3 specs through the compiled loop, CHUNK runs per call; with ``record`` also the
    per-run (ε, τ) arrays."""
    n = anat3.N_JOINTS
    gains, scalars = settings.arrays(n)
    module = get_law(settings.law)
    kernel = _kernel(settings.law)
    reference = reference_of(scenario)
    ref_kind, ref_params = _reference_arrays(reference, n)
    q0 = np.asarray(scenario.q0, dtype=float)
    dq0 = np.asarray(scenario.initial_velocities, dtype=float)
    count = len(specs)
    metrics = {name: np.full((count, n), math.inf) for name in RunMetrics.ARRAYS}
    finite = np.zeros(count, dtype=bool)
    traces = []
    for first in range(0, count, CHUNK):
        chunk = [scenario_of(scenario, spec) for spec in specs[first:first + CHUNK]]
        size = len(chunk)
        samples = np.array([sc.steps + 1 for sc in chunk], dtype=np.int64)
        longest = int(samples.max())
        coefs = np.stack([Anat3Arm(perturbation=sc.perturbation).model.coef for sc in chunk])
        max_steps = {sc.inner_step or MAX_STEP for sc in chunk}
        periods = np.zeros((size, longest), dtype=np.int64)
        noises = [measurement_noise(sc, n) for sc in chunk]
        noise = np.zeros((size, longest if any(z is not None for z in noises) else 1, 2 * n))
        noise_std = np.zeros((size, 2))
        for i, sc in enumerate(chunk):
            periods[i, :samples[i]] = sample_periods(sc)
            if noises[i] is not None:
                noise[i, :samples[i]] = noises[i]
                noise_std[i] = sc.noise_q_std, sc.noise_dq_std
        delay = np.array([sc.delay_samples for sc in chunk], dtype=np.int64)
        if ref_kind == REFERENCE_TABLE:
            tables = np.zeros((size, longest, 3, n))
            for i in range(size):
                times = np.concatenate([[0], np.cumsum(periods[i, :samples[i] - 1])]) * 1e-9
                for k, t in enumerate(times):
                    tables[i, k] = reference.evaluate(float(t))[:3]
        else:
            tables = np.zeros((1, 1, 3, n))
        rows = {name: np.empty((size, n)) for name in RunMetrics.ARRAYS}
        ok = np.zeros(size, dtype=np.bool_)
        shape = (size, longest, n) if record else (0, 1, n)
        record_eps, record_tau = np.full(shape, np.nan), np.full(shape, np.nan)
        for max_step in sorted(max_steps):  # a faster rate may shorten the inner step
            chosen = np.array([(sc.inner_step or MAX_STEP) == max_step for sc in chunk])
            index = np.flatnonzero(chosen)
            part = {name: np.empty((index.size, n)) for name in RunMetrics.ARRAYS}
            part_ok = np.zeros(index.size, dtype=np.bool_)
            part_shape = (index.size, longest, n) if record else (0, 1, n)
            part_eps, part_tau = np.full(part_shape, np.nan), np.full(part_shape, np.nan)
            kernel(coefs[index], q0, dq0, samples[index], periods[index], float(max_step),
                   float(scenario.disturbance_scale), ref_kind, ref_params,
                   tables[index] if ref_kind == REFERENCE_TABLE else tables, gains, scalars,
                   settings.tde_torque == 'measured', len(module.STATE), len(module.OUT),
                   noise_std[index], noise[index],
                   delay[index], float(settle_time_s), part['rms_after'],
                   part['max_abs_after'], part['tv_per_s'], part['peak_torque'], part_ok,
                   part_eps, part_tau)
            for name in RunMetrics.ARRAYS:
                rows[name][index] = part[name]
            ok[index] = part_ok
            if record:
                record_eps[index], record_tau[index] = part_eps, part_tau
        for name in RunMetrics.ARRAYS:
            metrics[name][first:first + size] = rows[name]
        finite[first:first + size] = ok
        if record:
            traces.extend((record_eps[i, :samples[i]], record_tau[i, :samples[i]])
                          for i in range(size))
    result = RunMetrics(**metrics, finite=finite, settle_time_s=float(settle_time_s))
    return (result, traces) if record else result


#: The keys of analysis.metrics.tracking_metrics, in the order of RunMetrics.ARRAYS.
TRACKING_KEYS = ('rms_after', 'max_after', 'torque_tv_per_s', 'peak_torque')


def loop_metrics(run: ClosedLoop, settle_time_s: float, record: bool = False):
    """The metrics rows (in :attr:`RunMetrics.ARRAYS` order) and the finite flag of a run of
    :func:`~anat_control.sim.simulate.closed_loop` (with ``record`` also (t, ε, τ)). A run
    that ended early (a sample refused; a supervisor's stop, where the controller would stop:
    not a pass) or whose metrics are not finite has finite False and inf rows."""
    n = run.rows['tau'].shape[1]
    finite = run.end is None
    if finite:
        try:
            values = tracking_metrics(run.t, run.eps, run.rows['tau'], settle_time_s)
        except ValueError:  # fewer than two samples in the window
            values = dict.fromkeys(TRACKING_KEYS, np.full(n, math.nan))
        rows = tuple(values[key] for key in TRACKING_KEYS)
        finite = all(np.all(np.isfinite(row)) for row in rows)
    if not finite:
        rows = tuple(np.full(n, math.inf) for _ in RunMetrics.ARRAYS)
    return (rows, finite, (run.t, run.eps, run.rows['tau'])) if record else (rows, finite)


def run_one(scenario: Scenario, settings: LawSettings, spec: RunSpec,
            settle_time_s: float = 5.0, record: bool = False):
    """One spec on any arm through :func:`~anat_control.sim.simulate.closed_loop`, the loop of
    ``simulate`` (the reference the compiled loop is tested against): the metrics row of
    each kind, the finite flag, and with ``record`` (t, ε, τ) of the samples that ran."""
    sc = scenario_of(scenario, spec)
    run = closed_loop(sc, lambda n: scenario_law(sc, settings, n), diverge=True)
    return loop_metrics(run, settle_time_s, record)


def compiled_runs(settings: LawSettings) -> bool:
    """Whether the compiled ANAT-3 loop runs these settings: it has the law's kernel only, not
    the supervisor nor an M̄ taken from the model (those run run by run)."""
    return settings.supervisor == 'off' and settings.m_bar_source == 'constant'


def run_specs(scenario: Scenario, settings: LawSettings | None, specs: Sequence[RunSpec],
              settle_time_s: float = 5.0, *, method: str = 'auto') -> RunMetrics:
    """Run ``specs`` on ``scenario`` under one law, in this process.

    Parameters
    ----------
    scenario : Scenario
        Any arm; the specs perturb it (:func:`scenario_of`).
    settings : LawSettings
        Any law of the registry (None: the defaults).
    specs : sequence of RunSpec
    settle_time_s : float
        Start of the metrics' window (s from the first sample).
    method : ``'auto'``, ``'compiled'`` or ``'loop'``
        ``auto``: ANAT-3 through the compiled loop, other arms run by run; ``loop`` runs
        every spec through :func:`run_one` (the reference the compiled loop is tested
        against).

    Returns
    -------
    RunMetrics
        One row per spec, in order; divergent runs have ``finite`` False and inf metrics.
    """
    settings = settings or LawSettings()
    specs = list(specs)
    for i, spec in enumerate(specs):
        if not isinstance(spec, RunSpec):
            raise TypeError(f'specs[{i}] is a {type(spec).__name__}, not a RunSpec')
    if not (math.isfinite(settle_time_s) and 0 <= settle_time_s < scenario.duration):
        raise ValueError(f'settle_time_s must lie in [0, duration = {scenario.duration:g} s), '
                         f'got {settle_time_s!r}')
    if method not in ('auto', 'compiled', 'loop'):
        raise ValueError(f"method must be 'auto', 'compiled' or 'loop', got {method!r}")
    settings.arrays(len(scenario.q0))  # a bad setting is an error, not a divergent run
    if method == 'compiled' and not (scenario.arm == 'anat3' and compiled_runs(settings)):
        raise ValueError(f'the compiled loop runs ANAT-3 only, without supervisor or M̄ '
                         f'from the model, not {scenario.arm!r} with {settings.supervisor!r}, '
                         f'{settings.m_bar_source!r}')
    if specs and scenario.arm == 'anat3' and method != 'loop' and compiled_runs(settings):
        return _anat3_runs(scenario, settings, specs, settle_time_s)
    return RunMetrics.from_rows([run_one(scenario, settings, spec, settle_time_s)
                                 for spec in specs], len(scenario.q0), settle_time_s)


def warm_up(laws: Sequence[str] | None = None) -> None:
    """Compile (or load from numba's cache) the ANAT-3 loop of each law now."""
    from ..laws import LAWS

    scenario = Scenario(duration=0.05)
    for law in laws or LAWS:
        run_specs(scenario, LawSettings(law=law), [RunSpec()], settle_time_s=0.0)
