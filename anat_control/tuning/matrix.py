"""The robustness matrix: each law and option on arms that are not their model.

A :class:`Cell` is one closed-loop run: an arm's parameter file (its M̄ and gains as shipped)
on a *perturbed* copy of its model (:data:`PERTURBATIONS`: no rotor inertia, more of it,
lighter or heavier links and wrists, a payload), with an actuation delay of 0 to 2 samples,
at 100, 500 or 1000 Hz, in one of four modes (:data:`MODES`): holding still at two poses,
the file's sinusoid, and a three-point trajectory. Each cell runs through the reference loop
(:func:`anat_control.sim.simulate.simulate`, the loop the lockstep nodes run) and is judged
by :data:`CRITERIA`; :func:`run_cells` is the engine's task, so a matrix runs on a Dask
cluster as the rest of the lab does (``bench/bench_matrix.py``, docs/mismatch.md §4).

The controller is never told about the perturbation nor, except in the ``aligned`` option,
about the delay: that is the point.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
import math
import time

import numpy as np

from ..arms import load_arm
from ..arms.base import ArmPerturbation
from ..json_values import finite_or_none
from ..laws import LawError, LawSettings
from ..reference.trajectory import TrajectoryGoal, waypoints_reference
from ..sim.scenario import Scenario
from ..sim.simulate import simulate

#: Arms that are not their model: keyword arguments of ArmPerturbation. ``ur5_like`` is the
#: issue's similar arm (lighter wrists, no rotor inertia).
PERTURBATIONS = {
    'model': {},
    'armature_0': {'armature': 0.0},
    'armature_0.3': {'armature': 0.3},
    'armature_0.6': {'armature': 0.6},
    'masses_x0.5': {'mass_scale': 0.5},
    'masses_x2': {'mass_scale': 2.0},
    'wrist_x0.5': {'wrist_inertia_scale': 0.5},
    'wrist_x2': {'wrist_inertia_scale': 2.0},
    'payload': {'payload_mass': 1.0},
    'ur5_like': {'armature': 0.0, 'wrist_inertia_scale': 0.5},
}
DELAYS = (0, 1, 2)
RATES_HZ = (100.0, 500.0, 1000.0)
MODES = ('hold_a', 'hold_b', 'sinusoid', 'trajectory')

#: The options compared: law settings put over the arm file's. ``paper`` is the file as
#: shipped (the paper's NTSOSM-TDE, constant M̄); ``aligned`` also knows the delay;
#: ``default`` is what the shipped files now use; SMC-TDE and TDC run with the same TDE part.
DEFAULT_OPTIONS = {'tde_torque': 'measured', 'delay_compensation': 'predict',
                   'command_delay_samples': 1, 'estimate_delay': True, 'supervisor': 'adapt',
                   'supervisor_start_scale': 0.01, 'supervisor_ramp_s': 1.0}
OPTIONS = {
    'paper': {'tde_torque': 'commanded', 'delay_compensation': 'none', 'supervisor': 'off',
              'command_delay_samples': 0, 'estimate_delay': False},
    'aligned': {'tde_torque': 'measured', 'delay_compensation': 'predict',
                'supervisor': 'off', 'estimate_delay': False},  # d = the cell's delay
    'default': DEFAULT_OPTIONS,
    'smc': {**DEFAULT_OPTIONS, 'law': 'smc'},
    'tdc': {**DEFAULT_OPTIONS, 'law': 'tdc'},
}

#: Pass criteria (issue 12): a hold moves at most HOLD_LIMIT over the run, a tracking mode
#: has RMS |ε| after SETTLE_S at most TRACK_LIMIT on every joint, and no torque stays at its
#: effort limit PINNED_S in a row.
HOLD_LIMIT = 1e-3
TRACK_LIMIT = 2e-3
PINNED_S = 0.02
SETTLE_S = 5.0
HOLD_DURATION_S = 5.0
TRACK_DURATION_S = 7.0
#: Sensor noise of every cell (std): a fine encoder and its differentiated velocity, so that
#: a hold is not an exact equilibrium that no real arm is in.
NOISE_Q_STD = 1e-6
NOISE_DQ_STD = 1e-4
#: The three-point trajectory: offsets from pose A (rad, every joint) at these times (s).
TRAJECTORY_POINTS = ((1.5, 0.2), (3.0, -0.2), (4.5, 0.0))
POSE_B_OFFSET = 0.25


@dataclass(frozen=True)
class Cell:
    """One run of the matrix (plain data, picklable)."""

    arm: str
    perturbation: str
    delay: int
    rate_hz: float
    mode: str
    option: str

    def to_dict(self) -> dict:
        return asdict(self)


def cells(arms=('ur5e', 'panda', 'anat3'), perturbations=tuple(PERTURBATIONS),
          delays=DELAYS, rates_hz=RATES_HZ, modes=MODES, options=tuple(OPTIONS)) -> list[Cell]:
    """Every combination, in a fixed order."""
    for name in perturbations:
        if name not in PERTURBATIONS:
            raise ValueError(f'unknown perturbation {name!r}; known: {list(PERTURBATIONS)}')
    for name in options:
        if name not in OPTIONS:
            raise ValueError(f'unknown option {name!r}; known: {list(OPTIONS)}')
    return [Cell(arm, p, int(d), float(r), mode, option)
            for arm in arms for p in perturbations for d in delays for r in rates_hz
            for mode in modes for option in options]


def _nominal(arm: str) -> tuple[Scenario, LawSettings]:
    from .robustness import nominal_setup

    return nominal_setup(arm)


def poses(scenario: Scenario, arm) -> dict[str, np.ndarray]:
    """Pose A (the sinusoid's centre, or the paper's q0 on ANAT-3) and pose B (A moved by
    ±POSE_B_OFFSET joint by joint, inside the joint ranges)."""
    reference = scenario.reference
    centre = np.asarray(reference.get('offset') or scenario.q0, dtype=float)
    if not np.any(centre):
        centre = np.asarray(scenario.q0, dtype=float)
    signs = np.resize([1.0, -1.0], centre.size)
    other = centre + POSE_B_OFFSET * signs
    low, high = arm.position_limits[:, 0], arm.position_limits[:, 1]
    return {'hold_a': centre, 'hold_b': np.clip(other, low + 0.1, high - 0.1)}


def cell_setup(cell: Cell) -> tuple[Scenario, LawSettings]:
    """The Scenario (perturbed arm, delay, rate, mode) and law settings of a cell."""
    scenario, settings = _nominal(cell.arm)
    perturbation = ArmPerturbation(**PERTURBATIONS[cell.perturbation])
    period = 1.0 / cell.rate_hz
    scenario = scenario.replace(
        perturbation=perturbation, delay_samples=cell.delay, control_period=period,
        inner_step=min(scenario.inner_step or period, period), noise_q_std=NOISE_Q_STD,
        noise_dq_std=NOISE_DQ_STD, jitter_std=0.0, seed=0)
    options = dict(OPTIONS[cell.option])
    factor = options.pop('m_bar_factor', 1.0)
    if factor != 1.0:
        options['m_bar'] = (np.asarray(settings.m_bar, dtype=float) * factor).tolist()
    if cell.option == 'aligned':
        options['command_delay_samples'] = cell.delay
    settings = settings.replace(**options)
    if cell.mode == 'sinusoid':
        return scenario.replace(duration=TRACK_DURATION_S), settings
    real = load_arm(scenario.arm, perturbation, scenario.inner_step)
    pose = poses(scenario, real)['hold_a' if cell.mode == 'trajectory' else cell.mode]
    n = pose.size
    holding = real.gravity(pose) if hasattr(real, 'gravity') else np.zeros(n)
    if cell.mode == 'trajectory':
        goal = TrajectoryGoal(real.joint_names, [
            (t, (pose + offset).tolist(), [0.0] * n, [0.0] * n)
            for t, offset in TRAJECTORY_POINTS])
        reference = waypoints_reference(goal, real.joint_names, pose, t_start=0.5,
                                        position_min=real.position_limits[:, 0],
                                        position_max=real.position_limits[:, 1])
        duration = TRACK_DURATION_S
    else:  # hold: a quintic from the pose to itself is q_d = pose
        reference = {'kind': 'quintic', 'start': pose.tolist(), 'goal': pose.tolist(),
                     'duration': 1.0, 't_start': 0.0}
        duration = HOLD_DURATION_S
    scenario = scenario.replace(q0=tuple(pose), dq0=None, reference=reference,
                                duration=duration, initial_effort=tuple(holding.tolist()),
                                disturbance_scale=0.0 if cell.arm != 'anat3' else
                                scenario.disturbance_scale)
    return scenario, settings


def _pinned(tau: np.ndarray, limits: np.ndarray, period: float) -> bool:
    """Whether a torque stayed at its limit PINNED_S (or more) in a row."""
    at_limit = np.abs(tau) >= limits * (1 - 1e-9)
    run = max(1, int(round(PINNED_S / period)))
    if at_limit.shape[0] < run:
        return False
    window = np.lib.stride_tricks.sliding_window_view(at_limit, run, axis=0)
    return bool(np.any(np.all(window, axis=-1)))


def run_cell(cell: Cell) -> dict:
    """Run one cell; its figures and verdict (JSON-ready).

    ``moved`` is the largest |q − q_d| of a hold over the run, ``rms`` the worst joint's RMS
    after SETTLE_S of a tracking mode (rad); ``pinned`` whether a torque stayed at its limit;
    ``stopped`` the supervisor's reason if it stopped the run; ``events`` its M̄ changes.
    """
    started = time.perf_counter()
    scenario, settings = cell_setup(cell)
    result = {**cell.to_dict(), 'moved': None, 'rms': None, 'pinned': False, 'stopped': None,
              'events': 0, 'finite': True}
    try:
        trace = simulate(scenario, settings)
    except (LawError, ValueError, FloatingPointError) as error:
        result.update(finite=False, passed=False, error=str(error)[:200],
                      seconds=time.perf_counter() - started)
        return result
    eps = trace.q - trace.q_d
    finite = bool(np.all(np.isfinite(eps)) and np.all(np.isfinite(trace.tau)))
    limits = np.broadcast_to(np.asarray(settings.effort_limits, dtype=float), (eps.shape[1],))
    supervisor = trace.settings.get('supervisor') or {}
    result.update(finite=finite, pinned=_pinned(trace.tau, limits, scenario.control_period),
                  stopped=supervisor.get('stop'), events=len(supervisor.get('events', [])))
    ended_early = trace.t.size < scenario.steps + 1
    if cell.mode.startswith('hold'):
        moved = float(np.max(np.abs(eps))) if finite else math.inf
        result['moved'] = moved
        ok = moved <= HOLD_LIMIT
    else:
        after = trace.t >= SETTLE_S
        rms = float(np.sqrt(np.mean(eps[after] ** 2, axis=0)).max()) \
            if finite and after.any() else math.inf
        result['rms'] = rms
        ok = rms <= TRACK_LIMIT
    result['passed'] = bool(ok and finite and not result['pinned'] and not ended_early)
    result['seconds'] = time.perf_counter() - started
    return {k: finite_or_none(v) if isinstance(v, float) else v for k, v in result.items()}


def run_cells(task: list[Cell]) -> list[dict]:
    """The engine's task: a chunk of cells, each run in turn."""
    return [run_cell(cell) for cell in task]


def summary(results: list[dict], by=('option',)) -> dict:
    """The share of cells passed, grouped by the fields ``by`` (e.g. option, arm)."""
    groups: dict = {}
    for result in results:
        key = tuple(result[name] for name in by)
        passed, total = groups.get(key, (0, 0))
        groups[key] = (passed + bool(result['passed']), total + 1)
    return {' / '.join(str(k) for k in key): {'passed': p, 'cells': t, 'share': p / t}
            for key, (p, t) in groups.items()}


def figure(results: list[dict], path, options=tuple(OPTIONS)):
    """A pass/fail grid per option: rows = arm × perturbation, columns = rate × delay × mode."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    options = [o for o in options if any(r['option'] == o for r in results)]
    rows = sorted({(r['arm'], r['perturbation']) for r in results},
                  key=lambda k: (k[0], list(PERTURBATIONS).index(k[1])))
    columns = sorted({(r['rate_hz'], r['delay'], r['mode']) for r in results},
                     key=lambda k: (k[0], k[1], MODES.index(k[2])))
    fig, axes = plt.subplots(1, len(options), figsize=(3.2 * len(options) + 2, 0.28 * len(rows)
                                                       + 2.5), squeeze=False, sharey=True)
    index = {(r['option'], r['arm'], r['perturbation'], r['rate_hz'], r['delay'], r['mode']):
             r for r in results}
    for ax, option in zip(axes[0], options, strict=True):
        grid = np.full((len(rows), len(columns)), np.nan)
        for i, row in enumerate(rows):
            for j, column in enumerate(columns):
                cell = index.get((option, *row, *column))
                if cell is not None:
                    grid[i, j] = 1.0 if cell['passed'] else 0.0
        ax.imshow(grid, cmap='RdYlGn', vmin=0, vmax=1, aspect='auto', interpolation='none')
        share = np.nanmean(grid)
        ax.set_title(f'{option}: {share:.0%} pass')
        ax.set_xticks(range(len(columns)))
        ax.set_xticklabels([f'{int(r)} Hz d{d} {m}' for r, d, m in columns], rotation=90,
                           fontsize=6)
        ax.set_yticks(range(len(rows)))
        ax.set_yticklabels([f'{a} {p}' for a, p in rows], fontsize=7)
    fig.suptitle('Robustness matrix: green = holds / tracks, torque not pinned '
                 '(rows: arm and how it differs from its model)')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
