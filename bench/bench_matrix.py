"""The robustness matrix of issue 12 through the lab's engine, and the law update's cost.

Run by hand: ``python bench/bench_matrix.py [--quick | --complete] [--workers N] [--scheduler ADDR]
[--out bench/results/matrix.json]``.

* ``matrix.<option>.pass_share``: the share of cells (:mod:`anat_control.tuning.matrix`:
  arms × perturbed models × actuation delay 0/1/2 × 100/500/1000 Hz × hold at two poses,
  the sinusoid and a three-point trajectory) that hold still, track and keep the torque off
  its limits, per law option; also by rate, by delay, by perturbation and by arm.
* ``matrix.wall_s``: the matrix's wall time on the engine (a local Dask cluster by default).
* ``update_us.<option>``: one law update for 7 joints (the Panda's file), median of many, in
  this process, per option (M̄ from MuJoCo's M(q) included).

Writes the JSON and ``docs/figures/robustness_matrix.png`` (the pass/fail grid per option).
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path
import sys
import time

from common import machine_info, percentiles, run_result, write_json
import numpy as np

from anat_control.arms import load_arm
from anat_control.configuration import arm_file, offline_run
from anat_control.laws import make_law
from anat_control.tuning import matrix
from anat_control.tuning.engine import Engine, chunks

HERE = Path(__file__).resolve().parent
TARGET_SHARE = 0.95
UPDATE_TARGET_US = 5.0


def update_costs(repeats: int) -> dict:
    """Median µs of one law update for the Panda's 7 joints, per option."""
    scenario, settings = offline_run(arm_file('panda'))
    arm = load_arm('panda')
    q0 = np.asarray(scenario.q0, dtype=float)
    zeros = np.zeros(q0.size)
    options = {
        'paper': {},
        'measured': {'tde_torque': 'measured'},
        'delayed_predict': {'tde_torque': 'delayed', 'command_delay_samples': 1,
                            'delay_compensation': 'predict'},
        'default': matrix.DEFAULT_OPTIONS,
        'm_bar_from_model': {'m_bar_source': 'model', 'm_bar_model_scale': 0.3},
    }
    costs = {}
    for name, option in options.items():
        law = make_law(settings.replace(**option), n_joints=q0.size,
                       inertia_model=arm.mass_matrix)
        effort = zeros + 1.0
        times = np.empty(repeats)
        for k in range(repeats + 50):  # 50 warm-up samples
            q = q0 + 1e-4 * np.sin(0.01 * k)
            started = time.perf_counter_ns()
            law.update(k * 1e-3, q, zeros, q0, zeros, zeros, effort=effort)
            if k >= 50:
                times[k - 50] = (time.perf_counter_ns() - started) * 1e-3
        p10, median, p90 = percentiles(times, 10, 50, 90)
        costs[name] = {'median_us': median, 'p10_us': p10, 'p90_us': p90}
    return costs


def write_partial(path: Path, results: list[dict], planned: int) -> None:
    """The cells done so far (a run cut short keeps them)."""
    write_json(path.with_suffix('.partial.json'),
               {'benchmark': 'matrix', 'partial': True, 'cells_planned': planned,
                'cells': results})


def shares(results: list[dict], by) -> dict:
    return {key: round(value['share'], 4) for key, value in matrix.summary(results, by).items()}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='bench_matrix', description=__doc__.split('\n')[0])
    parser.add_argument('--quick', action='store_true',
                        help='a small matrix (UR5e, four perturbations, 1 kHz) as a smoke run')
    parser.add_argument('--complete', action='store_true',
                        help='the whole matrix: 500 Hz and pose B too, SMC-TDE and TDC on every '
                        'arm (4320 cells, hours here)')
    parser.add_argument('--deadline-s', type=float, default=0.0,
                        help='start no new block after this many seconds (0 = run all)')
    parser.add_argument('--workers', type=int, default=2,
                        help='local Dask workers (default 2)')
    parser.add_argument('--scheduler', default=None,
                        help='a Dask scheduler address instead of a local cluster')
    parser.add_argument('--out', type=Path, default=HERE / 'results' / 'matrix.json',
                        help='JSON written (default bench/results/matrix.json)')
    parser.add_argument('--figure', type=Path,
                        default=HERE.parent / 'docs' / 'figures' / 'robustness_matrix.png',
                        help='the pass/fail grid (default docs/figures/robustness_matrix.png)')
    args = parser.parse_args(argv)
    started = time.perf_counter()
    load_before = os.getloadavg()
    if args.quick:
        cells = matrix.cells(arms=('ur5e',), perturbations=('model', 'armature_0', 'masses_x2',
                                                            'ur5_like'),
                             rates_hz=(1000.0,), options=('paper', 'default'))
    elif args.complete:
        cells = matrix.cells(options=('paper', 'default', 'smc', 'tdc'))
    else:
        # what fits an hour of this machine: every arm, perturbation and delay for the
        # paper's law and the default options at the two ends of the rates, holding at pose
        # A, the sinusoid and the trajectory; SMC-TDE and TDC on the UR5e beside them
        modes = ('hold_a', 'sinusoid', 'trajectory')
        cells = matrix.cells(rates_hz=(100.0, 1000.0), modes=modes,
                             options=('paper', 'default'))
        cells += matrix.cells(arms=('ur5e',), rates_hz=(100.0, 1000.0), modes=modes,
                              options=('smc', 'tdc'))
    costs = update_costs(2000 if args.quick else 5000)
    # Blocks of one arm, rate and option, the most telling first, each written out when done,
    # so a run cut short (--deadline-s) still leaves whole blocks; the cells of a block run
    # in parallel on the engine.
    arms = ('ur5e', 'panda', 'anat3')
    options = ('default', 'paper', 'smc', 'tdc', 'aligned')
    blocks: dict = {}
    for cell in cells:
        blocks.setdefault((cell.arm, cell.rate_hz, cell.option), []).append(cell)
    # the real arms' files first, 1 kHz before 100 Hz, the default options beside the paper's
    # law; ANAT-3 next; SMC-TDE and TDC last
    order = sorted(blocks, key=lambda key: (key[2] in ('smc', 'tdc'), key[0] == 'anat3',
                                            -key[1], arms.index(key[0]),
                                            options.index(key[2])))
    results: list[dict] = []
    planned = len(cells)
    matrix_wall = 0.0
    with Engine(scheduler=args.scheduler, workers=args.workers) as engine:
        engine.map(matrix.run_cells, [[cells[0]]])  # start and warm the workers
        workers = engine.workers
        for key in order:
            if args.deadline_s and time.perf_counter() - started > args.deadline_s:
                break
            begun = time.perf_counter()
            parts = engine.map(matrix.run_cells, chunks(blocks[key], 4))
            matrix_wall += time.perf_counter() - begun
            results += [r for part in parts for r in part]
            write_partial(args.out, results, planned)
            print(f'{key[2]:8s} {key[0]:6s} {key[1]:6.0f} Hz: '
                  f'{sum(r["passed"] for r in results[-len(blocks[key]):])}/'
                  f'{len(blocks[key])} pass ({time.perf_counter() - started:.0f} s)',
                  flush=True)
    figures = {}
    for option, value in matrix.summary(results, ('option',)).items():
        figures[f'matrix.{option}.pass_share'] = {
            'value': value['share'], 'unit': 'share',
            'target': TARGET_SHARE if option == 'default' else None, 'better': 'higher',
            'pass': value['share'] >= TARGET_SHARE if option == 'default' else None}
    figures['matrix.wall_s'] = {'value': matrix_wall, 'unit': 's', 'target': None,
                                'workers': workers, 'cells': len(results),
                                'cells_planned': planned}
    for name, cost in costs.items():
        target = UPDATE_TARGET_US if name == 'm_bar_from_model' else None
        figures[f'update_us.{name}'] = {'value': cost['median_us'], 'unit': 'µs',
                                        'target': target, 'better': 'lower',
                                        'pass': None if target is None else
                                        cost['median_us'] <= target, **cost}
    checks = {'by_rate': shares(results, ('option', 'rate_hz')),
              'by_delay': shares(results, ('option', 'delay')),
              'by_rate_and_delay': shares(results, ('option', 'rate_hz', 'delay')),
              'by_perturbation': shares(results, ('option', 'perturbation')),
              'by_arm': shares(results, ('option', 'arm')),
              'by_mode': shares(results, ('option', 'mode'))}
    result = run_result('matrix', quick=args.quick,
                        config={'cells': len(cells), 'criteria': {
                            'hold_limit_rad': matrix.HOLD_LIMIT,
                            'track_limit_rad': matrix.TRACK_LIMIT,
                            'pinned_s': matrix.PINNED_S, 'settle_s': matrix.SETTLE_S},
                            'default_options': matrix.DEFAULT_OPTIONS},
                        machine=machine_info(), load_before=load_before, started=started,
                        checks=checks, figures=figures)
    result['cells'] = results
    write_json(args.out, result)
    args.out.with_suffix('.partial.json').unlink(missing_ok=True)
    matrix.figure(results, args.figure)
    for name, figure in figures.items():
        print(f'{name:38s} {figure["value"]:.4g} {figure["unit"]}'
              + ('' if figure.get('pass') is None else
                 f'  (target {figure["target"]}: {"met" if figure["pass"] else "missed"})'))
    for name, table in checks.items():
        print(name)
        for key, value in table.items():
            print(f'  {key:40s} {value:.0%}')
    print(f'wrote {args.out} and {args.figure}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
