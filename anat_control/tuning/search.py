"""A seeded search for M̄ and NTSOSM-TDE's gains over a Monte-Carlo set of perturbed plants.

What is searched: a diagonal M̄ and the gains (λ1, λ2, λ3, K, α, β) of eqs. (4), (9), (10)
of Kali, Saad and Benjelloun (ICINCO 2017). M̄ is written as ``s · w · diag(M(q₀))``: the
mass matrix's diagonal at the reference's middle pose (the shape docs/tuning.md §3 starts
from), one scale s and per-joint weights w (1 until the last stage). The terminal term's bound
``terminal_gain_limit`` is not searched: it is set, as for the shipped files (docs/tuning.md
§3 step 6), to half of :func:`anat_control.laws.ntsosm.terminal_gain_bound` for the
candidate's gains and its TDE gains along the reference, so that the controller also holds
still at zero error.

The cost (:class:`CostSettings`), per run of the Monte-Carlo set::

    J_run = max_j rms_j / rms_target                       (tracking after the settling time)
          + w_tv   · mean_j TV_j / T_j                      (torque total variation per second)
          + w_peak · max_j (peak_j / limit_j)^p             (peak torque against the limits)

with ``T_j`` the joint's effort limit (the peak torque of the starting candidate's nominal run
on a joint without one). A run whose torque reaches an effort limit (the law clamps it
there), or that diverges, makes the candidate infeasible: its cost is then
:data:`INFEASIBLE` plus the number of such runs, so that the search still moves towards
feasible candidates. The runs' costs are aggregated by their maximum (``worst``, default) or
their mean.

The search (:func:`search`), within a budget of candidate evaluations (each a whole
Monte-Carlo set of closed-loop runs, seconds of simulation):

1. a seeded Latin hypercube over log-gains and log s, s inside the scale interval that puts
   every eigenvalue of M(q)⁻¹M̄ along the reference in the practical band
   (:func:`anat_control.tuning.rule.practical_tde_band`), plus the starting point: the paper's
   gains with s at the band's geometric middle. All of these are evaluated in one batch on
   the engine (they are independent);
2. Nelder-Mead from the best of them, on the same log coordinates (box-clipped);
3. a coordinate search on the per-joint weights w of M̄ (steps of ×/÷ 1.25).

Why this method: every evaluation costs a Monte-Carlo set of simulations, the cost has no
gradient and is not smooth (a maximum over runs, a barrier at the limits, the cliff at the
band's high end, docs/tuning.md §2), and it must be reproducible. A space-filling start
finds the basin with few points and parallelises; Nelder-Mead needs about one evaluation per
step and no derivatives; log coordinates because the gains act multiplicatively (the band
depends on ratios such as L λ1 λ3 / (λ1 + λ3)) and stay positive. The per-joint weights come
last and are searched one at a time because the band analysis says the shape diag M(q₀) is
already near right: only small corrections per joint are left.

Everything is seeded: the Monte-Carlo set (from ``seed``), the hypercube (from ``seed``), and
each run (its spec's seed). The result does not depend on the number of engine workers.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
import math
import time

import numpy as np

from ..arms import load_arm
from ..laws import LawSettings
from ..laws.ntsosm import terminal_gain_bound
from ..sim.montecarlo import RunMetrics, RunSpec, monte_carlo_set
from ..sim.scenario import ROBUST_COULOMB, ROBUST_VISCOUS, Scenario
from ..sim.simulate import reference_of
from .engine import Engine, chunks, run_specs_task
from .rule import mass_matrices, practical_tde_band, scale_range, tde_gains

#: The paper's gains (Section 4.3) and its M̄ = 0.15 I.
PAPER_GAINS = {'lambda1': 5.0, 'lambda2': 2.0, 'lambda3': 30.0, 'switching_gain': 2.0,
               'alpha': 0.25, 'beta': 0.4}
PAPER_M_BAR = 0.15
GAIN_NAMES = tuple(PAPER_GAINS)
#: Hard bounds of each searched gain (the hypercube's box and Nelder-Mead's clip).
GAIN_BOUNDS = {'lambda1': (1.0, 25.0), 'lambda2': (0.25, 10.0), 'lambda3': (5.0, 80.0),
               'switching_gain': (0.25, 10.0), 'alpha': (0.1, 0.45), 'beta': (0.1, 2.0)}
#: Per-joint weights of M̄ stay within ×/÷ this factor of the shape.
WEIGHT_SPAN = 2.0
WEIGHT_STEP = 1.25
#: Cost of an infeasible candidate (a limit reached, a run diverged, or a terminal bound of 0).
INFEASIBLE = 1000.0
#: A run reaches a limit when its peak torque is within this fraction of it.
LIMIT_REACHED = 1e-9
#: Significant digits of the written gains (the file and the final check use these).
DIGITS = 3


# --- candidates -----------------------------------------------------------------------------
@dataclass(frozen=True)
class Candidate:
    """One point of the search: M̄ (diagonal, kg·m²) and NTSOSM-TDE's gains."""

    m_bar: tuple
    lambda1: float
    lambda2: float
    lambda3: float
    switching_gain: float
    alpha: float
    beta: float

    def __post_init__(self):
        m_bar = tuple(float(v) for v in self.m_bar)
        if not m_bar or not all(math.isfinite(v) and v > 0 for v in m_bar):
            raise ValueError(f'm_bar must be finite numbers > 0, got {self.m_bar!r}')
        object.__setattr__(self, 'm_bar', m_bar)
        for name in GAIN_NAMES:
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f'{name} must be a finite number > 0, got {value!r}')
            object.__setattr__(self, name, value)
        if not self.alpha < 0.5:
            raise ValueError(f'alpha must be < 0.5 (eq. 4), got {self.alpha!r}')

    def gains(self) -> dict:
        return {name: getattr(self, name) for name in GAIN_NAMES}

    def rounded(self, digits: int = DIGITS) -> Candidate:
        """The candidate as a parameter file writes it (``digits`` significant digits)."""
        return Candidate(m_bar=tuple(significant(v, digits) for v in self.m_bar),
                         **{k: significant(v, digits) for k, v in self.gains().items()})

    def to_dict(self) -> dict:
        return {'m_bar': list(self.m_bar), **self.gains()}

    @classmethod
    def from_settings(cls, settings: LawSettings, n: int) -> Candidate:
        """The candidate of a law's settings (per-joint gains must be one value each)."""
        values = {}
        for name in GAIN_NAMES:
            value = np.unique(np.asarray(getattr(settings, name), dtype=float))
            if value.size != 1:
                raise ValueError(f'{name} differs between joints ({value.tolist()}): the search '
                                 'takes one value for every joint')
            values[name] = float(value[0])
        m_bar = np.broadcast_to(np.asarray(settings.m_bar, dtype=float), (n,))
        return cls(m_bar=tuple(m_bar.tolist()), **values)


def significant(value: float, digits: int = DIGITS) -> float:
    """``value`` rounded to ``digits`` significant digits."""
    if value == 0 or not math.isfinite(value):
        return float(value)
    return float(f'{value:.{digits - 1}e}')


@dataclass(frozen=True)
class Problem:
    """What the search tunes for: the nominal run, the arm's data and the Monte-Carlo set.

    Attributes
    ----------
    scenario : the nominal run (arm, pose, rate, reference); perturbations come from specs.
    base : the law settings every candidate starts from (effort limits, estimate, ...).
    specs : the Monte-Carlo set of perturbed runs (RunSpec).
    shape : diag M(q₀) at the reference's middle pose (kg·m²).
    path_masses : M(q) along the reference, (c, n, n): the TDE gains are checked there.
    effort_limits : (n,) N·m, inf where none.
    torque_scale : (n,) N·m, the TV normaliser T_j of the cost.
    cost : the cost's settings.
    """

    scenario: Scenario
    base: LawSettings
    specs: tuple
    shape: np.ndarray
    path_masses: np.ndarray
    effort_limits: np.ndarray
    torque_scale: np.ndarray
    cost: CostSettings

    @property
    def n_joints(self) -> int:
        return len(self.shape)


@dataclass(frozen=True)
class CostSettings:
    """The stated cost (module docstring).

    Attributes
    ----------
    rms_target : rad; the RMS after the settling time is counted in units of it.
    tv_weight : weight of the torque TV per second, in units of the joint's torque scale.
    peak_weight, peak_power : weight and power of (peak / limit).
    aggregate : ``worst`` (max over the runs) or ``mean``.
    settle_time_s : s; RMS and TV are taken after it.
    """

    rms_target: float = 2e-3
    tv_weight: float = 1.0
    peak_weight: float = 1.0
    peak_power: float = 4.0
    aggregate: str = 'worst'
    settle_time_s: float = 5.0

    def __post_init__(self):
        if self.aggregate not in AGGREGATES:
            raise ValueError(f'aggregate must be one of {AGGREGATES}, got {self.aggregate!r}')
        for name in ('rms_target', 'peak_power', 'settle_time_s'):
            if not getattr(self, name) > 0:
                raise ValueError(f'{name} must be > 0, got {getattr(self, name)!r}')
        for name in ('tv_weight', 'peak_weight'):
            if not getattr(self, name) >= 0:
                raise ValueError(f'{name} must be >= 0, got {getattr(self, name)!r}')


AGGREGATES = ('worst', 'mean')


def reference_path(scenario: Scenario, points: int = 64) -> np.ndarray:
    """Configurations along the reference, (points, n): one period of a periodic one (a
    reference kind with a ``period``: the sinusoid), or the duration of the run for
    another."""
    reference = reference_of(scenario)
    period = getattr(reference, 'period', None)   # a periodic kind: one period is all of it
    if period is not None:
        times = np.linspace(0.0, period, points, endpoint=False)
    else:
        times = np.linspace(0.0, scenario.duration, points)
    return np.array([reference.evaluate(t)[0] for t in times])


def middle_pose(path: np.ndarray) -> np.ndarray:
    """The middle of the box the reference sweeps (the offset of a sinusoid)."""
    return 0.5 * (path.min(axis=0) + path.max(axis=0))


def make_problem(scenario: Scenario, base: LawSettings, specs: Sequence,
                 cost: CostSettings | None = None) -> Problem:
    """The :class:`Problem` of a nominal run (its arm's mass matrix along the reference)."""
    arm = load_arm(scenario.arm)
    path = reference_path(scenario)
    n = arm.n_joints
    shape = np.diag(np.asarray(arm.mass_matrix(middle_pose(path)), dtype=float)).copy()
    limits = np.broadcast_to(np.asarray(base.effort_limits, dtype=float), (n,)).copy()
    if not specs:
        raise ValueError('the Monte-Carlo set is empty')
    return Problem(scenario=scenario, base=base, specs=tuple(specs), shape=shape,
                   path_masses=mass_matrices(arm.mass_matrix, path), effort_limits=limits,
                   torque_scale=limits.copy(), cost=cost or CostSettings())


def band_scales(problem: Problem, gains: dict | None = None) -> tuple[float, float]:
    """The interval of s for which every eigenvalue of M⁻¹ (s·diag M(q₀)) along the reference
    lies in the practical band of ``gains`` (default the paper's) at the nominal rate."""
    gains = gains or PAPER_GAINS
    band = practical_tde_band(gains['lambda1'], gains['lambda3'],
                              problem.scenario.control_period)
    return scale_range(problem.path_masses, problem.shape, band)


def terminal_limit(problem: Problem, candidate: Candidate) -> float:
    """``terminal_gain_limit`` of a candidate: half the bound of the sampled loop (0 if there
    is none: some TDE mode is then unstable even with the linear surface)."""
    gains = tde_gains(problem.path_masses, candidate.m_bar)
    low, high = float(gains[:, 0].min()), float(gains[:, -1].max())
    if not (0.0 < low <= high < 2.0):
        return 0.0
    return 0.5 * terminal_gain_bound(candidate.lambda1, candidate.lambda3,
                                     problem.scenario.control_period, (low, high))


def law_settings(problem: Problem, candidate: Candidate,
                 terminal: float | None = None) -> LawSettings:
    """NTSOSM-TDE settings of a candidate (the base's other settings kept)."""
    if terminal is None:
        terminal = significant(terminal_limit(problem, candidate), 2)
    return problem.base.replace(law='ntsosm', m_bar=list(candidate.m_bar),
                                terminal_gain_limit=float(terminal), **candidate.gains())


# --- cost -----------------------------------------------------------------------------------
def run_costs(metrics: RunMetrics, problem: Problem) -> tuple[np.ndarray, np.ndarray]:
    """(cost per run, infeasible per run) of a candidate's Monte-Carlo runs."""
    cost = problem.cost
    limits = problem.effort_limits
    limited = np.isfinite(limits)
    finite = np.asarray(metrics.finite, dtype=bool) & \
        np.all(np.isfinite(metrics.rms_after), axis=1) & \
        np.all(np.isfinite(metrics.peak_torque), axis=1)
    with np.errstate(invalid='ignore', over='ignore'):
        tracking = np.max(metrics.rms_after, axis=1) / cost.rms_target
        tv = np.mean(metrics.tv_per_s / problem.torque_scale, axis=1)
        if limited.any():
            utilisation = metrics.peak_torque[:, limited] / limits[limited]
            peak = np.max(utilisation ** cost.peak_power, axis=1)
            reached = np.any(utilisation >= 1.0 - LIMIT_REACHED, axis=1)
        else:
            peak = np.zeros(len(finite))
            reached = np.zeros(len(finite), dtype=bool)
        total = tracking + cost.tv_weight * tv + cost.peak_weight * peak
    infeasible = reached | ~finite
    total = np.where(finite, total, INFEASIBLE)
    return total, infeasible


def aggregate_cost(metrics: RunMetrics, problem: Problem) -> float:
    """The candidate's cost over its Monte-Carlo runs (module docstring)."""
    costs, infeasible = run_costs(metrics, problem)
    value = float(np.max(costs) if problem.cost.aggregate == 'worst' else np.mean(costs))
    if infeasible.any():
        return INFEASIBLE + float(np.count_nonzero(infeasible)) + min(value, INFEASIBLE)
    return value


def passes(metrics: RunMetrics, problem: Problem) -> np.ndarray:
    """Per run: finite, RMS after the settling time ≤ rms_target on every joint, and no
    effort limit reached (the issue's "what must hold")."""
    _, infeasible = run_costs(metrics, problem)
    with np.errstate(invalid='ignore'):
        tracked = np.all(metrics.rms_after <= problem.cost.rms_target, axis=1)
    return tracked & ~infeasible


# --- evaluation on the engine ---------------------------------------------------------------
def evaluate_settings(engine: Engine, scenario: Scenario, settings_list: Sequence[LawSettings],
                      specs: Sequence, settle_time_s: float,
                      chunk_size: int | None = None) -> list[RunMetrics]:
    """RunMetrics of each law setting over ``specs``, all on the engine in one map (tasks of
    ``chunk_size`` runs of one setting; default: the runs split evenly over the workers)."""
    specs = list(specs)
    size = chunk_size or max(1, math.ceil(len(specs) / max(1, engine.workers)))
    pieces = chunks(specs, size)
    tasks = [(scenario, settings, piece, settle_time_s) for settings in settings_list
             for piece in pieces]
    results = engine.map(run_specs_task, tasks, sizes=[len(task[2]) for task in tasks])
    per = len(pieces)
    return [RunMetrics.concatenate(results[i * per:(i + 1) * per])
            for i in range(len(settings_list))]


@dataclass
class Evaluation:
    """One evaluated candidate."""

    index: int
    stage: str
    candidate: Candidate
    terminal_gain_limit: float
    cost: float
    feasible: bool
    passed: int
    runs: int
    worst_rms: float
    metrics: RunMetrics | None = field(default=None, repr=False)

    def to_dict(self) -> dict:
        return {'index': self.index, 'stage': self.stage, 'candidate': self.candidate.to_dict(),
                'terminal_gain_limit': self.terminal_gain_limit, 'cost': self.cost,
                'feasible': self.feasible, 'passed': self.passed, 'runs': self.runs,
                'worst_rms': self.worst_rms}


class Evaluator:
    """Evaluates candidates on the engine and keeps every evaluation (a cache by candidate)."""

    def __init__(self, problem: Problem, engine: Engine):
        self.problem = problem
        self.engine = engine
        self.history: list[Evaluation] = []
        self._cache: dict[Candidate, Evaluation] = {}

    def evaluate(self, candidates: Sequence[Candidate], stage: str) -> list[Evaluation]:
        """Evaluate several candidates together (one engine map); cached ones are reused."""
        problem = self.problem
        new = []
        for candidate in candidates:
            if candidate not in self._cache and candidate not in new:
                new.append(candidate)
        simulate, pending = [], []
        for candidate in new:
            terminal = significant(terminal_limit(problem, candidate), 2)
            if terminal <= 0:  # a TDE mode unstable at zero error: not worth simulating
                self._record(candidate, stage, terminal, None)
            else:
                simulate.append(law_settings(problem, candidate, terminal))
                pending.append((candidate, terminal))
        if simulate:
            results = evaluate_settings(self.engine, problem.scenario, simulate,
                                        problem.specs, problem.cost.settle_time_s)
            for (candidate, terminal), metrics in zip(pending, results, strict=True):
                self._record(candidate, stage, terminal, metrics)
        return [self._cache[c] for c in candidates]

    def _record(self, candidate, stage, terminal, metrics) -> None:
        problem = self.problem
        if metrics is None:
            cost, feasible, passed, worst = 2 * INFEASIBLE, False, 0, math.inf
        else:
            cost = aggregate_cost(metrics, problem)
            feasible = cost < INFEASIBLE
            passed = int(np.count_nonzero(passes(metrics, problem)))
            worst = float(np.max(metrics.rms_after)) if np.all(metrics.finite) else math.inf
        evaluation = Evaluation(len(self.history), stage, candidate, terminal, cost, feasible,
                                passed, len(problem.specs), worst, metrics)
        self.history.append(evaluation)
        self._cache[candidate] = evaluation

    @property
    def best(self) -> Evaluation:
        return min(self.history, key=lambda e: (e.cost, e.index))


# --- coordinates ----------------------------------------------------------------------------
class Coordinates:
    """Log coordinates of a candidate: x = (log s, log λ1, log λ2, log λ3, log K,
    logit(2α), log β, log w_1 .. log w_n), M̄ = s · w · shape."""

    def __init__(self, shape: np.ndarray, scale_bounds: tuple[float, float]):
        self.shape = np.asarray(shape, dtype=float)
        self.n = len(self.shape)
        low = [math.log(scale_bounds[0])] + \
            [self._forward(name, GAIN_BOUNDS[name][0]) for name in GAIN_NAMES] + \
            [-math.log(WEIGHT_SPAN)] * self.n
        high = [math.log(scale_bounds[1])] + \
            [self._forward(name, GAIN_BOUNDS[name][1]) for name in GAIN_NAMES] + \
            [math.log(WEIGHT_SPAN)] * self.n
        self.low, self.high = np.array(low), np.array(high)

    @staticmethod
    def _forward(name: str, value: float) -> float:
        if name == 'alpha':  # α in (0, 1/2): the logit of 2α
            return math.log(2 * value / (1 - 2 * value))
        return math.log(value)

    @staticmethod
    def _inverse(name: str, value: float) -> float:
        if name == 'alpha':
            return 0.5 / (1.0 + math.exp(-value))
        return math.exp(value)

    def clip(self, x: np.ndarray) -> np.ndarray:
        return np.clip(x, self.low, self.high)

    def candidate(self, x: np.ndarray) -> Candidate:
        """The candidate at x (clipped to the box), rounded as a file writes it, so that the
        search evaluates exactly what it would write."""
        x = self.clip(np.asarray(x, dtype=float))
        scale = math.exp(x[0])
        gains = {name: self._inverse(name, x[1 + i]) for i, name in enumerate(GAIN_NAMES)}
        weights = np.exp(x[1 + len(GAIN_NAMES):])
        return Candidate(m_bar=tuple((scale * weights * self.shape).tolist()),
                         **gains).rounded()

    def point(self, scale: float, gains: dict, weights=None) -> np.ndarray:
        weights = np.ones(self.n) if weights is None else np.asarray(weights, dtype=float)
        return np.array([math.log(scale)] + [self._forward(n, gains[n]) for n in GAIN_NAMES] +
                        np.log(weights).tolist())

    def of(self, candidate: Candidate) -> np.ndarray:
        """x of a candidate: s is the geometric mean of M̄ / shape, w the rest."""
        ratio = np.asarray(candidate.m_bar) / self.shape
        scale = float(np.exp(np.mean(np.log(ratio))))
        return self.point(scale, candidate.gains(), ratio / scale)


def latin_hypercube(count: int, low: np.ndarray, high: np.ndarray,
                    rng: np.random.Generator) -> np.ndarray:
    """``count`` points of a Latin hypercube in the box [low, high] (one point per stratum
    of every coordinate, strata permuted independently)."""
    dims = len(low)
    strata = np.stack([rng.permutation(count) for _ in range(dims)], axis=1)
    unit = (strata + rng.random((count, dims))) / count
    return low + (high - low) * unit


def nelder_mead(function: Callable[[np.ndarray], float], start: np.ndarray, step: np.ndarray,
                max_evaluations: int, tolerance: float = 1e-3) -> tuple[np.ndarray, float]:
    """Deterministic Nelder-Mead (standard coefficients 1, 2, 1/2, 1/2) from an axis simplex.

    Stops after ``max_evaluations`` evaluations of ``function`` or when the simplex's costs
    agree within ``tolerance`` (relative). Returns (best x, its cost).
    """
    dims = len(start)
    simplex = [np.asarray(start, dtype=float)]
    for i in range(dims):
        vertex = simplex[0].copy()
        vertex[i] += step[i]
        simplex.append(vertex)
    values = []
    used = 0
    for vertex in simplex:
        if used >= max_evaluations:
            values.append(math.inf)
            continue
        values.append(function(vertex))
        used += 1
    while used < max_evaluations:
        order = np.argsort(values, kind='stable')
        simplex = [simplex[i] for i in order]
        values = [values[i] for i in order]
        if abs(values[-1] - values[0]) <= tolerance * max(abs(values[0]), 1e-12):
            break
        centroid = np.mean(simplex[:-1], axis=0)
        reflected = centroid + (centroid - simplex[-1])
        f_reflected = function(reflected)
        used += 1
        if f_reflected < values[0] and used < max_evaluations:
            expanded = centroid + 2.0 * (centroid - simplex[-1])
            f_expanded = function(expanded)
            used += 1
            if f_expanded < f_reflected:
                simplex[-1], values[-1] = expanded, f_expanded
            else:
                simplex[-1], values[-1] = reflected, f_reflected
        elif f_reflected < values[-2]:
            simplex[-1], values[-1] = reflected, f_reflected
        elif used < max_evaluations:
            outside = f_reflected < values[-1]
            contracted = centroid + 0.5 * ((reflected if outside else simplex[-1]) - centroid)
            f_contracted = function(contracted)
            used += 1
            if f_contracted < min(f_reflected, values[-1]):
                simplex[-1], values[-1] = contracted, f_contracted
            else:  # shrink towards the best vertex
                for i in range(1, len(simplex)):
                    if used >= max_evaluations:
                        break
                    simplex[i] = simplex[0] + 0.5 * (simplex[i] - simplex[0])
                    values[i] = function(simplex[i])
                    used += 1
    best = int(np.argmin(values))
    return simplex[best], float(values[best])


# --- the search -----------------------------------------------------------------------------
@dataclass(frozen=True)
class Budget:
    """How many candidates each stage may evaluate, and the Monte-Carlo set's size."""

    name: str
    random_runs: int       # random perturbed runs in the search set (plus the named cases)
    hypercube: int         # stage 1 points (plus the start)
    nelder_mead: int       # stage 2 evaluations
    weight_sweeps: int     # stage 3 sweeps over the joints (2 evaluations per joint each)
    validation_runs: int   # random runs of the final check (plus the named cases)
    named: bool = True     # the named single-perturbation cases in the sets

    def to_dict(self) -> dict:
        return asdict(self)


BUDGETS = {
    'small': Budget('small', random_runs=2, hypercube=5, nelder_mead=6, weight_sweeps=0,
                    validation_runs=2, named=False),
    'full': Budget('full', random_runs=8, hypercube=24, nelder_mead=80, weight_sweeps=2,
                   validation_runs=32),
}


def named_specs(scenario: Scenario, n: int, seed: int = 0) -> dict[str, RunSpec]:
    """One run per kind of perturbation, at the robust preset's size (docs/tuning.md §4), and
    all of them together; a slower and a faster control rate, a one-sample delay (alone and at
    the slower rate, the hardest pair), and the corner of the random runs' ranges."""
    period = scenario.control_period
    viscous = tuple(np.resize(ROBUST_VISCOUS, n).tolist())
    coulomb = tuple(np.resize(ROBUST_COULOMB, n).tolist())
    return {
        'nominal': RunSpec(seed=seed),
        'payload 1 kg': RunSpec(payload_mass=1.0, seed=seed),
        'friction': RunSpec(viscous_friction=viscous, coulomb_friction=coulomb, seed=seed),
        'noise': RunSpec(noise_q_std=1e-4, noise_dq_std=2e-3, seed=seed + 1),
        'jitter 0.5 ms': RunSpec(jitter_std=5e-4, seed=seed + 2),
        'rate x0.8': RunSpec(control_period=period / 0.8, seed=seed),
        'rate x2': RunSpec(control_period=period / 2.0, seed=seed),
        'delay 1 sample': RunSpec(delay_samples=1, seed=seed),
        'delay, rate x0.8': RunSpec(control_period=period / 0.8, delay_samples=1, seed=seed),
        'robust preset': RunSpec(payload_mass=0.5, viscous_friction=viscous,
                                 coulomb_friction=coulomb, noise_q_std=1e-4,
                                 noise_dq_std=2e-3, jitter_std=5e-4, seed=seed + 3),
        # the corner of the random runs' ranges: everything at its largest at once
        'robust, delay, rate x0.8': RunSpec(payload_mass=0.5, viscous_friction=viscous,
                                            coulomb_friction=coulomb, noise_q_std=1e-4,
                                            noise_dq_std=2e-3, jitter_std=5e-4,
                                            control_period=period / 0.8, delay_samples=1,
                                            seed=seed + 4),
    }


#: The random runs' ranges (:func:`anat_control.sim.montecarlo.monte_carlo_set`'s defaults,
#: the robust preset's sizes and 80-125 % of the rate) with the one-sample delay in half of
#: them: the issue's Monte-Carlo set.
RANDOM_RANGES = {'delay_samples': (0, 1)}


def tuning_set(scenario: Scenario, n: int, random_runs: int, seed: int,
               named: bool = True, ranges: dict | None = None
               ) -> tuple[list[str], list[RunSpec]]:
    """(labels, specs): the named cases (if ``named``) then ``random_runs`` seeded random
    perturbations (:func:`anat_control.sim.montecarlo.monte_carlo_set` with
    :data:`RANDOM_RANGES`, or ``ranges``), friction per joint."""
    labels, specs = [], []
    if named:
        for label, spec in named_specs(scenario, n, seed).items():
            labels.append(label)
            specs.append(spec)
    elif random_runs == 0:
        raise ValueError('an empty Monte-Carlo set: give random runs or the named cases')
    if random_runs:
        drawn = monte_carlo_set(random_runs, seed=seed,
                                ranges=RANDOM_RANGES if ranges is None else ranges,
                                n_joints=n, nominal_period=scenario.control_period)
        for i, spec in enumerate(drawn):
            labels.append(f'random {i}' + (' (delay)' if spec.delay_samples else ''))
            specs.append(spec)
    return labels, specs


@dataclass
class SearchResult:
    best: Evaluation
    start: Evaluation
    history: list
    scale_bounds: tuple
    wall_s: float
    budget: Budget
    seed: int

    def to_dict(self) -> dict:
        return {'best': self.best.to_dict(), 'start': self.start.to_dict(),
                'evaluations': [e.to_dict() for e in self.history],
                'scale_bounds': list(self.scale_bounds), 'wall_s': self.wall_s,
                'budget': self.budget.to_dict(), 'seed': self.seed}


def start_candidate(problem: Problem) -> Candidate:
    """The paper's gains with M̄ = s · diag M(q₀), s at the band's geometric middle."""
    low, high = band_scales(problem)
    scale = math.sqrt(low * high) if low <= high else high
    return Candidate(m_bar=tuple((scale * problem.shape).tolist()), **PAPER_GAINS).rounded()


def search(problem: Problem, engine: Engine, budget: Budget, seed: int = 0,
           extra: Sequence[Candidate] = (), log: Callable[[str], None] | None = None
           ) -> SearchResult:
    """The three stages of the module docstring; ``extra`` candidates (e.g. the arm file's
    own) join the first batch."""
    log = log or (lambda text: None)
    started = time.perf_counter()
    low, high = band_scales(problem)
    if low > high:  # no scale fits the band: search around the interval between them
        low, high = high, low
    coordinates = Coordinates(problem.shape, (0.5 * low, 1.2 * high))
    evaluator = Evaluator(problem, engine)
    start = start_candidate(problem)
    rng = np.random.default_rng(seed)

    # 1. the start, the extra candidates and a Latin hypercube, in one batch.
    box_low = coordinates.low.copy()
    box_high = coordinates.high.copy()
    box_low[0], box_high[0] = math.log(low), math.log(high)
    dims = 1 + len(GAIN_NAMES)
    points = latin_hypercube(budget.hypercube, box_low[:dims], box_high[:dims], rng) \
        if budget.hypercube else np.empty((0, dims))
    no_weights = np.zeros(problem.n_joints)
    first = [start, *extra] + [coordinates.candidate(np.concatenate([p, no_weights]))
                               for p in points]
    evaluator.evaluate(first, 'start+hypercube')
    best = evaluator.best
    log(f'stage 1: {len(evaluator.history)} candidates, best cost {best.cost:.4g} '
        f'({best.passed}/{best.runs} runs pass)')

    # 2. Nelder-Mead on (log s, log-gains), weights held at the best's.
    if budget.nelder_mead:
        x0 = coordinates.of(best.candidate)
        weights = x0[dims:]

        def cost_of(head: np.ndarray) -> float:
            candidate = coordinates.candidate(np.concatenate([head, weights]))
            return evaluator.evaluate([candidate], 'nelder-mead')[0].cost

        step = 0.1 * (coordinates.high[:dims] - coordinates.low[:dims])
        before = len(evaluator.history)
        nelder_mead(cost_of, coordinates.clip(x0)[:dims], step, budget.nelder_mead)
        best = evaluator.best
        log(f'stage 2: {len(evaluator.history) - before} new candidates, best cost '
            f'{best.cost:.4g} ({best.passed}/{best.runs} runs pass)')

    # 3. coordinate search on the per-joint weights of M̄.
    for sweep in range(budget.weight_sweeps):
        improved = False
        for joint in range(problem.n_joints):
            x = coordinates.of(best.candidate)
            trials = []
            for factor in (WEIGHT_STEP, 1.0 / WEIGHT_STEP):
                trial = x.copy()
                trial[dims + joint] += math.log(factor)
                trials.append(coordinates.candidate(trial))
            results = evaluator.evaluate(trials, f'weights {sweep + 1}')
            better = min(results, key=lambda e: (e.cost, e.index))
            if better.cost < best.cost:
                best, improved = better, True
        log(f'stage 3 sweep {sweep + 1}: best cost {best.cost:.4g} '
            f'({best.passed}/{best.runs} runs pass)')
        if not improved:
            break
    start_evaluation = evaluator.evaluate([start], 'start')[0]
    return SearchResult(best=evaluator.best, start=start_evaluation,
                        history=list(evaluator.history),
                        scale_bounds=(float(low), float(high)),
                        wall_s=time.perf_counter() - started, budget=budget, seed=seed)


def with_torque_scale(problem: Problem, engine: Engine, candidate: Candidate) -> Problem:
    """The problem with T_j (the TV normaliser) set on joints without an effort limit: the
    peak torque of ``candidate``'s nominal run there (1 N·m if that is 0)."""
    if np.all(np.isfinite(problem.effort_limits)):
        return problem
    metrics = evaluate_settings(engine, problem.scenario, [law_settings(problem, candidate)],
                                [RunSpec()], problem.cost.settle_time_s)[0]
    peak = np.asarray(metrics.peak_torque[0], dtype=float)
    peak = np.where(np.isfinite(peak) & (peak > 0), peak, 1.0)
    scale = np.where(np.isfinite(problem.effort_limits), problem.effort_limits, peak)
    return replace(problem, torque_scale=scale)
