"""The robustness lab: maps of tracking and torque smoothness for five laws side by side.

Each map is a grid over two of four perturbation axes, every cell one closed-loop run of each
law on the arm's nominal scenario with that perturbation added:

* ``payload``: kg at the tool point (:class:`~anat_control.arms.base.ArmPerturbation`);
* ``friction``: a multiple f of the ``robust`` preset's friction pattern (viscous
  f × (0.4, 0.3, 0.2) N·m·s/rad and Coulomb f × (0.3, 0.25, 0.15) N·m, the pattern repeated
  over the arm's joints);
* ``noise``: a multiple ν of the ``robust`` preset's sensor noise (white Gaussian,
  ν × 1e-4 rad on q and ν × 2e-3 rad/s on q̇);
* ``rate``: the control rate (Hz), the sample period 1/rate.

Two maps: payload × friction and rate × noise (the ``fast`` and rate findings of
docs/offline.md §4, generalised). The axis a map does not show is at its nominal value
(no payload, no added friction, exact sensors, the scenario's rate); there is no sample
jitter and no delay, so that the rate axis shows the stroboscopic effect of eq. (31) cleanly.

Per cell and law: the RMS of |ε| after the settling time (5 s) and the torque's total
variation per second after it, per joint (the definitions of docs/offline.md §2.1), and the
map shows the worst joint of each (the largest). A run that diverges is a result: not finite,
its metrics inf, drawn as a grey cell with a cross.

The laws (:data:`LAB_LAWS`): NTSOSM-TDE, SMC-TDE, TDC, STA-TDE (registry laws, with the arm's
own settings: ``config/arms/<arm>.yaml`` or, for ANAT-3, the paper's) and computed torque with
the nominal model and a stated model error (:mod:`anat_control.laws.computed_torque`, default
+10 % on every mass and inertia), which runs through the closed loop of
:func:`anat_control.sim.simulate.simulate` (:func:`simulate_computed_torque`).

The runs go through the Engine (:mod:`anat_control.tuning.engine`) in chunks; the TDE laws'
chunks through :func:`anat_control.sim.montecarlo.run_specs`. Every cell of a map has its
own seed (the map's base seed plus the cell's index), the same for every law, so the laws
see the same noise; results do not depend on the number of workers.
"""
from __future__ import annotations

from dataclasses import dataclass
import json
import math
from pathlib import Path
import time

import numpy as np

from ..analysis.trace import Trace
from ..arms import is_shipped, model_path
from ..json_values import finite_or_none, to_json
from ..laws import LawSettings
from ..laws.computed_torque import ComputedTorqueSettings, make_computed_torque
from ..sim.montecarlo import RunMetrics, RunSpec, loop_metrics, run_specs, scenario_of
from ..sim.scenario import (
    ROBUST_COULOMB,
    ROBUST_VISCOUS,
    Scenario,
    get_scenario,
)
from ..sim.simulate import closed_loop
from .engine import SERIAL, Engine, chunks

#: The laws of the lab, in panel order, with their labels.
LAB_LAWS = ('ntsosm', 'smc', 'tdc', 'sta', 'ct')
LAW_LABELS = {'ntsosm': 'NTSOSM-TDE', 'smc': 'SMC-TDE', 'tdc': 'TDC', 'sta': 'STA-TDE',
              'ct': 'computed torque'}
TDE_LAWS = ('ntsosm', 'smc', 'tdc', 'sta')
#: The computed torque baseline's model error in the lab: every mass and inertia +10 %.
DEFAULT_MODEL_ERROR = 0.1
#: The robust preset's sensor noise, which the noise axis multiplies (rad, rad/s).
NOISE_Q_STD, NOISE_DQ_STD = 1e-4, 2e-3
SETTLE_TIME_S = 5.0

AXES = {
    'payload': ('payload (kg)', 'kg'),
    'friction': ('friction × robust preset', '×'),
    'noise': ('sensor noise × robust preset', '×'),
    'rate': ('control rate (Hz)', 'Hz'),
}
#: The maps: (name, x axis, y axis).
MAPS = (('payload_friction', 'payload', 'friction'), ('rate_noise', 'rate', 'noise'))
#: Panels per row of a figure, and its resolution (small PNGs for the docs).
PANELS_PER_ROW, DPI = 3, 90
METRICS = {'rms': ('rms_after', 'RMS |ε| after {settle:g} s, worst joint (rad)'),
           'tv': ('tv_per_s', 'torque TV per second after {settle:g} s, worst joint (N·m/s)')}


@dataclass(frozen=True)
class Budget:
    """How much the lab runs: the axes' values, the run length, the chunking.

    Attributes
    ----------
    name : ``small``, ``full`` or any label.
    axes : ``{axis: values}`` for each axis of :data:`AXES`.
    duration : s, each run's length (the settling time is 5 s, so > 5).
    chunk : runs per engine task.
    """

    name: str
    axes: dict
    duration: float = 20.0
    chunk: int = 6

    def __post_init__(self):
        missing = set(AXES) - set(self.axes)
        if missing:
            raise ValueError(f'budget {self.name!r}: no values for axes {sorted(missing)}')
        for axis, values in self.axes.items():
            if axis not in AXES:
                raise ValueError(f'budget {self.name!r}: unknown axis {axis!r}; axes are '
                                 f'{list(AXES)}')
            values = tuple(float(v) for v in values)
            if not values or not all(math.isfinite(v) and v >= 0 for v in values):
                raise ValueError(f'budget {self.name!r}: axis {axis!r} needs finite values '
                                 f'>= 0, got {values!r}')
            if axis == 'rate' and min(values) <= 0:
                raise ValueError(f'budget {self.name!r}: rates must be > 0 Hz, got {values!r}')
        if not self.duration > SETTLE_TIME_S:
            raise ValueError(f'budget {self.name!r}: duration must exceed the settling time '
                             f'{SETTLE_TIME_S:g} s, got {self.duration!r}')
        if int(self.chunk) < 1:
            raise ValueError(f'budget {self.name!r}: chunk must be >= 1, got {self.chunk!r}')


BUDGETS = {
    'small': Budget('small', {'payload': (0.0, 1.0), 'friction': (0.0, 2.0),
                              'noise': (0.0, 1.0), 'rate': (100.0, 500.0)}, duration=10.0),
    'full': Budget('full', {'payload': (0.0, 0.25, 0.5, 1.0, 2.0, 4.0),
                            'friction': (0.0, 0.5, 1.0, 2.0, 4.0, 8.0),
                            'noise': (0.0, 0.25, 0.5, 1.0, 2.0, 4.0),
                            'rate': (50.0, 100.0, 200.0, 250.0, 500.0, 1000.0)}, duration=20.0),
}


# --- the runs -----------------------------------------------------------------------------

def simulate_computed_torque(scenario: Scenario,
                             settings: ComputedTorqueSettings | None = None,
                             delay_samples: int | None = None) -> Trace:
    """Computed torque on the scenario's plant, through the loop of
    :func:`sim.simulate.simulate` (:func:`~anat_control.sim.simulate.closed_loop`).

    The law's model is the nominal arm of ``scenario.arm`` with the settings' model error;
    the plant has the scenario's payload, friction, disturbance, sensor noise and actuation
    delay (``delay_samples``, if given, replaces the scenario's: the torque computed at
    sample k acts from sample k + d, zero before).

    Raises
    ------
    LawError
        When the law refuses a sample (a non-finite state: the run diverged).
    FloatingPointError
        When a MuJoCo plant's state stops being finite.
    """
    settings = settings or ComputedTorqueSettings()
    if delay_samples is not None:
        scenario = scenario.replace(delay_samples=delay_samples)
    run = closed_loop(scenario, lambda n: _computed_torque_law(scenario, settings, n))
    return run.trace('ct', {'scenario': scenario.to_dict(), 'gains': settings.to_dict()})


def _computed_torque_law(scenario: Scenario, settings: ComputedTorqueSettings, n: int):
    law = make_computed_torque(scenario.arm, settings)
    if law.n_joints != n:
        raise ValueError(f'the model has {law.n_joints} joints, the plant {n}')
    return law


def run_computed_torque(scenario: Scenario, settings: ComputedTorqueSettings | None,
                        specs, settle_time_s: float = SETTLE_TIME_S) -> RunMetrics:
    """:func:`anat_control.sim.montecarlo.run_specs` for computed torque: each spec applied
    to the scenario as there (:func:`~anat_control.sim.montecarlo.scenario_of`), run as
    :func:`simulate_computed_torque` runs it and measured as
    :func:`~anat_control.sim.montecarlo.run_one` measures a run
    (:func:`~anat_control.sim.montecarlo.loop_metrics`); a divergent run has ``finite``
    False and inf metrics."""
    settings = settings or ComputedTorqueSettings()
    results = []
    for spec in specs:
        if not isinstance(spec, RunSpec):
            raise TypeError(f'a spec is a {type(spec).__name__}, not a RunSpec')
        run = scenario_of(scenario, spec)
        results.append(loop_metrics(closed_loop(
            run, lambda n, run=run: _computed_torque_law(run, settings, n), diverge=True),
            settle_time_s))
    return RunMetrics.from_rows(results, len(scenario.q0), settle_time_s)


def run_chunk(task: dict) -> RunMetrics:
    """One engine task: ``task['specs']`` run with one law.

    ``task``: ``law`` (a registry law or ``ct``), ``scenario``, ``settings`` (LawSettings or
    ComputedTorqueSettings), ``specs``, ``settle_time_s``. Module level, so it pickles.
    """
    law, scenario, specs = task['law'], task['scenario'], task['specs']
    if law == 'ct':
        return run_computed_torque(scenario, task['settings'], specs, task['settle_time_s'])
    return run_specs(scenario, task['settings'].replace(law=law), specs,
                     settle_time_s=task['settle_time_s'])


def make_engine(scheduler: str | None = None, workers: int | None = None,
                **options) -> Engine:
    """The :class:`~anat_control.tuning.engine.Engine` the lab runs on, its workers warmed
    with the TDE laws' compiled kernels (``options``: the Engine's progress and log)."""
    return Engine(scheduler=scheduler, workers=workers, warm=list(TDE_LAWS), **options)


# --- the maps -----------------------------------------------------------------------------

def nominal_setup(arm: str = 'anat3') -> tuple[Scenario, LawSettings]:
    """The arm's nominal scenario and law settings: the paper's on ANAT-3, the arm file's
    (``config/arms/<arm>.yaml``) on a shipped arm, the first-run parameters on a model file."""
    if arm == 'anat3':
        return get_scenario('paper'), LawSettings()
    from ..configuration import arm_file, model_file_parameters, offline_run, offline_run_nodes

    if is_shipped(arm):
        return offline_run(arm_file(arm), scenario='paper')
    model_path(arm)  # a clear error for a missing file or a wrong suffix
    return offline_run_nodes(model_file_parameters(arm), f'--arm {arm}', scenario='paper')


def cell_spec(scenario: Scenario, point: dict, seed: int) -> RunSpec:
    """The RunSpec of one cell: ``point`` gives the map's two axes, the others are nominal."""
    n = len(scenario.q0)
    friction = float(point.get('friction', 0.0))
    noise = float(point.get('noise', 0.0))
    rate = point.get('rate')
    return RunSpec(
        payload_mass=float(point.get('payload', 0.0)),
        viscous_friction=tuple((friction * np.resize(ROBUST_VISCOUS, n)).tolist()),
        coulomb_friction=tuple((friction * np.resize(ROBUST_COULOMB, n)).tolist()),
        noise_q_std=noise * NOISE_Q_STD, noise_dq_std=noise * NOISE_DQ_STD,
        control_period=None if rate is None else 1.0 / float(rate), seed=int(seed))


def robustness_maps(arm: str = 'anat3', budget: Budget | str = 'small', engine=None,
                    laws=LAB_LAWS, model_error: float = DEFAULT_MODEL_ERROR, seed: int = 0,
                    maps=MAPS) -> dict:
    """Run every map of the budget for every law; the JSON-ready result.

    Parameters
    ----------
    arm : str
        ``anat3``, ``ur5e``, ``panda`` or a URDF/MJCF file.
    budget : Budget or str
        A :class:`Budget` or a name of :data:`BUDGETS`.
    engine : Engine, optional
        Where the chunks run (default: ``Engine('serial')``, in this process).
    laws : sequence of str
        Some of :data:`LAB_LAWS`.
    model_error : float
        The computed torque model's error e (every inertial parameter × (1 + e)).
    seed : int
        Base seed; cell i of map m has seed ``seed + 1000 m + i``, the same for every law.

    Returns
    -------
    dict
        ``arm``, ``budget``, ``axes``, ``maps``, ``laws``, ``settings`` and ``cells``: one
        entry per (map, law, cell) with the axis values, the seed, per-joint metrics and the
        worst joint's (see the module docstring).
    """
    budget = BUDGETS[budget] if isinstance(budget, str) else budget
    unknown = [law for law in laws if law not in LAB_LAWS]
    if unknown:
        raise ValueError(f'unknown lab law(s) {unknown}; the lab runs {list(LAB_LAWS)}')
    scenario, base = nominal_setup(arm)
    scenario = scenario.replace(duration=float(budget.duration))
    n = len(scenario.q0)
    base.arrays(n)
    ct_settings = ComputedTorqueSettings(kp=base.tdc_kp, kd=base.tdc_kd,
                                         model_error=float(model_error))
    nominal_rate = 1.0 / scenario.control_period
    tasks, where = [], []
    for m, (map_name, x_axis, y_axis) in enumerate(maps):
        points = [(x, y) for y in budget.axes[y_axis] for x in budget.axes[x_axis]]
        specs = [cell_spec(scenario, {x_axis: x, y_axis: y}, seed + 1000 * m + i)
                 for i, (x, y) in enumerate(points)]
        for law in laws:
            settings = ct_settings if law == 'ct' else base
            for part_points, part in zip(chunks(points, budget.chunk),
                                         chunks(specs, budget.chunk), strict=True):
                tasks.append({'law': law, 'scenario': scenario, 'settings': settings,
                              'specs': part, 'settle_time_s': SETTLE_TIME_S})
                where.append((map_name, x_axis, y_axis, law, part_points, part))
    own_engine = engine is None
    engine = engine or Engine(SERIAL)
    started = time.perf_counter()
    try:
        results = engine.map(run_chunk, tasks, sizes=[len(task['specs']) for task in tasks],
                             label='robustness runs')
    finally:
        if own_engine:
            engine.close()
    wall = time.perf_counter() - started
    cells = []
    for (map_name, x_axis, y_axis, law, points, part), result in zip(where, results, strict=True):
        for r, ((x, y), spec) in enumerate(zip(points, part, strict=True)):
            entry = {'map': map_name, 'law': law, x_axis: x, y_axis: y,
                     'seed': spec.seed, 'finite': bool(result.finite[r])}
            for key in ('rms_after', 'max_abs_after', 'tv_per_s', 'peak_torque'):
                row = np.asarray(getattr(result, key)[r], dtype=float)
                entry[key] = [finite_or_none(v) for v in row]
                entry[f'{key}_worst'] = finite_or_none(np.max(row)) if entry['finite'] else None
            cells.append(entry)
    return {
        'arm': arm,
        'budget': budget.name,
        'duration_s': float(budget.duration),
        'settle_time_s': SETTLE_TIME_S,
        'axes': {axis: {'label': AXES[axis][0], 'values': list(map(float, budget.axes[axis]))}
                 for axis in AXES},
        'nominal': {'payload': 0.0, 'friction': 0.0, 'noise': 0.0, 'rate': nominal_rate},
        'maps': [{'name': name, 'x': x, 'y': y} for name, x, y in maps],
        'laws': {law: (f'{LAW_LABELS[law]} (model {100 * model_error:+g} %)' if law == 'ct'
                       else LAW_LABELS[law]) for law in laws},
        'settings': {'scenario': to_json(scenario.to_dict()),
                     'law_settings': to_json(base.to_dict()),
                     'computed_torque': to_json(ct_settings.to_dict()),
                     'noise_std_at_1': [NOISE_Q_STD, NOISE_DQ_STD],
                     'friction_at_1': {'viscous': list(ROBUST_VISCOUS),
                                       'coulomb': list(ROBUST_COULOMB)},
                     'seed': int(seed)},
        'runs': len(cells),
        'wall_s': wall,
        'workers': int(getattr(engine, 'workers', 1)),
        'cells': cells,
    }


def grid(result: dict, map_name: str, law: str, metric: str) -> tuple[list, list, np.ndarray]:
    """(x values, y values, values[y, x]) of one map, law and metric (``rms``/``tv`` or a
    cell key such as ``rms_after_worst``); NaN where the run diverged."""
    spec = next(m for m in result['maps'] if m['name'] == map_name)
    key = f'{METRICS[metric][0]}_worst' if metric in METRICS else metric
    xs, ys = result['axes'][spec['x']]['values'], result['axes'][spec['y']]['values']
    values = np.full((len(ys), len(xs)), math.nan)
    for cell in result['cells']:
        if cell['map'] == map_name and cell['law'] == law and cell[key] is not None:
            values[ys.index(cell[spec['y']]), xs.index(cell[spec['x']])] = cell[key]
    return xs, ys, values


# --- figures and files --------------------------------------------------------------------

def _tick(value: float) -> str:
    return f'{value:g}'


def _short(value: float) -> str:
    """Two significant digits, compactly: 3.5e-4, 0.22, 12, 1.2e3."""
    if 0.01 <= abs(value) < 100:
        return f'{value:.2g}'
    mantissa, exponent = f'{value:.1e}'.split('e')
    return f'{mantissa}e{int(exponent)}'


def plot_map(result: dict, map_name: str, metric: str, path) -> Path:
    """One heat map per law, side by side, on a shared logarithmic colour scale."""
    import matplotlib

    matplotlib.use('Agg')
    from matplotlib.colors import LogNorm
    import matplotlib.pyplot as plt

    spec = next(m for m in result['maps'] if m['name'] == map_name)
    laws = list(result['laws'])
    grids = [grid(result, map_name, law, metric) for law in laws]
    finite = np.concatenate([g[2][np.isfinite(g[2])] for g in grids] or [np.array([])])
    positive = finite[finite > 0]
    low, high = (positive.min(), positive.max()) if positive.size else (1e-6, 1.0)
    if high <= low:
        high = low * 10.0
    norm = LogNorm(vmin=low, vmax=high)
    cmap = plt.get_cmap('viridis').with_extremes(bad='0.85')
    xs, ys = grids[0][0], grids[0][1]
    columns = min(PANELS_PER_ROW, len(laws))
    rows = math.ceil(len(laws) / columns)
    fig, axes = plt.subplots(rows, columns, squeeze=False, constrained_layout=True,
                             figsize=(0.6 + columns * (0.9 + 0.5 * len(xs)),
                                      0.5 + rows * (1.0 + 0.36 * len(ys))))
    image = None
    for index, ax in enumerate(axes.flat):
        if index >= len(laws):  # an empty slot of the last row
            ax.set_axis_off()
            continue
        law, values = laws[index], grids[index][2]
        shown = np.ma.masked_invalid(np.where(values > 0, values, np.nan))
        image = ax.imshow(shown, origin='lower', cmap=cmap, norm=norm, aspect='auto')
        for (i, j), value in np.ndenumerate(values):
            if math.isfinite(value):
                light = norm(max(value, low)) < 0.55
                ax.text(j, i, _short(value), ha='center', va='center', fontsize=6.5,
                        color='white' if light else 'black')
            else:
                ax.text(j, i, '×', ha='center', va='center', fontsize=10, color='0.3')
        ax.set_title(result['laws'][law], fontsize=9)
        ax.set_xticks(range(len(xs)), [_tick(v) for v in xs], fontsize=7)
        ax.set_yticks(range(len(ys)), [_tick(v) for v in ys], fontsize=7)
        if index // columns == rows - 1 or index + columns >= len(laws):
            ax.set_xlabel(result['axes'][spec['x']]['label'], fontsize=8)
        if index % columns == 0:
            ax.set_ylabel(result['axes'][spec['y']]['label'], fontsize=8)
    bar = fig.colorbar(image, ax=axes.ravel().tolist(), shrink=0.85, pad=0.01)
    bar.ax.tick_params(labelsize=7)
    title = METRICS[metric][1].format(settle=result['settle_time_s'])
    bar.set_label(title, fontsize=7)
    fig.suptitle(f'{result["arm"]}, robustness map {spec["name"].replace("_", " × ")}: '
                 f'{title}  (× = diverged)', fontsize=9)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def write_results(result: dict, out_dir, prefix: str | None = None) -> dict[str, Path]:
    """``robustness.json`` (every cell) and one PNG per map and metric in ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    prefix = prefix or f'robustness_{Path(result["arm"]).stem}'
    written = {'json': out_dir / f'{prefix}.json'}
    written['json'].write_text(json.dumps(result, indent=1, allow_nan=False) + '\n')
    for spec in result['maps']:
        for metric in METRICS:
            key = f'{spec["name"]}_{metric}'
            written[key] = plot_map(result, spec['name'], metric,
                                    out_dir / f'{prefix}_{key}.png')
    return written


def summary(result: dict) -> list[str]:
    """A few lines per map and law: the median and worst cell of each metric, divergences."""
    lines = []
    for spec in result['maps']:
        for law, label in result['laws'].items():
            rms = grid(result, spec['name'], law, 'rms')[2]
            tv = grid(result, spec['name'], law, 'tv')[2]
            diverged = int(np.count_nonzero(~np.isfinite(rms)))
            ok = np.isfinite(rms)
            lines.append(
                f'{spec["name"]:<17} {label:<16} RMS median {np.median(rms[ok]):.3g} max '
                f'{np.max(rms[ok]):.3g} rad | TV/s median {np.median(tv[ok]):.3g} max '
                f'{np.max(tv[ok]):.3g} | diverged {diverged}/{rms.size}' if ok.any() else
                f'{spec["name"]:<17} {label:<16} every run diverged ({rms.size})')
    return lines


__all__ = ['AXES', 'BUDGETS', 'Budget', 'DEFAULT_MODEL_ERROR', 'LAB_LAWS',
           'LAW_LABELS', 'MAPS', 'RunSpec', 'cell_spec', 'grid',
           'make_engine', 'nominal_setup', 'plot_map', 'robustness_maps',
           'run_computed_torque', 'run_chunk', 'simulate_computed_torque',
           'summary', 'write_results']
