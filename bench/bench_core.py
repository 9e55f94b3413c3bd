"""Core speed: law update cost (3 and 7 joints), simulator speed, Monte-Carlo batch throughput.

Run by hand: ``python bench/bench_core.py [--quick] [--out bench/results/core.json]``.

The machine this runs on may be a shared, noisy VM, so every figure is the median (with p10
and p90) over repeats, and variants that are compared with each other (the three laws and the
numpy reference; paper and robust; batch sizes and thread counts) are measured round-robin in
the same rounds, so that a burst of load from elsewhere hits all of them alike.
"""
from __future__ import annotations

import argparse
from collections.abc import Callable
import math
import os
from pathlib import Path
import sys
import time

from common import (
    format_table,
    machine_info,
    meets,
    no_gc,
    percentiles,
    run_result,
    write_json,
)
import numba
import numpy as np

from anat_control.laws import LAWS, LawSettings, make_law
from anat_control.sim.montecarlo import monte_carlo_set, run_specs
from anat_control.sim.scenario import get_scenario
from anat_control.sim.simulate import reference_of, simulate

ROOT = Path(__file__).resolve().parent
DEFAULT_OUT = ROOT / 'results' / 'core.json'

LAW_JOINTS = (3, 7)
LAW_TARGET_US = {3: 10.0, 7: 2.0}  # µs per TdeLaw.update, at most, by joints
SIM_TARGET_SPEED = 50.0       # simulated s per wall s, at least
BATCH_TARGET_SPEED = 2000.0   # simulated plant-s per wall s, at least
BATCH_SETTINGS = LawSettings(law='ntsosm')

TABLE = {'columns': (('median', 10), ('p10', 10), ('p90', 10)), 'name_width': 38,
         'unit_width': 15, 'target_width': 10}
FULL = {'law_repeats': 20, 'law_steps': 2000, 'sim_repeats': 7,
        'batch_repeats': 5, 'batch': {64: 20.0, 256: 5.0, 1024: 5.0}}
QUICK = {'law_repeats': 5, 'law_steps': 500, 'sim_repeats': 2,
         'batch_repeats': 2, 'batch': {64: 2.0, 256: 1.0}}


class NumpyNtsosm:
    """Plain numpy transcription of the discrete NTSOSM-TDE law (docs/method.md), for comparison.

    Default mode only: S(0) = 0, velocity acceleration estimate, no low-pass, no limits,
    τ_init = 0.
    """

    def __init__(self, s: LawSettings | None = None):
        s = s or LawSettings()
        self.lam1, self.lam2, self.lam3, self.K, self.m_bar = (
            np.asarray(v, dtype=float) for v in
            (s.lambda1, s.lambda2, s.lambda3, s.switching_gain, s.m_bar))
        self.alpha, self.beta, self.rho_min = s.alpha, s.beta, s.rho_min
        self.k = 0

    def update(self, t, q, dq, q_d, dq_d, ddq_d):
        e, ed = q - q_d, dq - dq_d
        if self.k == 0:
            self.t0, h = t, 0.0
        else:
            h = t - self.t_prev
        rho = e @ e + self.rho_min
        g = math.exp(-self.beta * (t - self.t0)) * rho ** -self.alpha
        sigma = ed + self.lam1 * e + self.lam2 * g * e                                 # (4)
        E = g * (ed - self.beta * e - 2.0 * self.alpha * (e @ ed) / rho * e)           # (7)
        w = ddq_d - self.lam1 * ed - self.lam2 * E - self.lam3 * sigma
        if self.k == 0:
            phi = np.zeros_like(e)
            tau = self.m_bar * w                                         # τ_0 = M̄ ∫u_0
        else:
            S = (sigma - self.sigma) / h + self.lam3 * sigma                           # (9)
            phi = self.phi + h * np.sign(S)
            accel = (dq - self.dq) / h
            tau = self.tau - self.m_bar * accel + self.m_bar * (w - self.K * phi)      # (18)
        self.sigma, self.phi, self.dq, self.tau = sigma, phi, dq, tau
        self.t_prev, self.k = t, self.k + 1
        return tau




def _wall(fn: Callable[[], object]) -> float:
    with no_gc():
        start = time.perf_counter()
        fn()
        return time.perf_counter() - start


def figure(samples, unit: str, target: float | None = None, better: str = 'lower',
           **extra) -> dict:
    """Median, p10 and p90 of samples, and whether the median meets the target."""
    p10, median, p90 = percentiles(samples, 10, 50, 90)
    return {'unit': unit, 'median': median, 'p10': p10, 'p90': p90,
            'repeats': int(np.size(samples)), 'target': target,
            'better': better if target is not None else None,
            'pass': meets(median, target, better), **extra}


def recorded_inputs(steps: int) -> tuple[list[tuple], np.ndarray]:
    """The law inputs of a 'paper' ntsosm closed-loop run, one tuple per sample, and its τ."""
    scenario = get_scenario('paper')
    trace = simulate(scenario, LawSettings(law='ntsosm'))
    if steps > len(trace):
        raise ValueError(f'the paper trace has {len(trace)} samples, asked for {steps}')
    reference = reference_of(scenario)
    inputs = [(float(trace.t[k]), trace.q[k].copy(), trace.dq[k].copy(), trace.q_d[k].copy(),
               trace.dq_d[k].copy(), np.array(reference.evaluate(trace.t[k])[2]))
              for k in range(steps)]
    return inputs, trace.tau[:steps]


def widened_inputs(inputs: list[tuple], n_joints: int) -> list[tuple]:
    """The recorded 3-joint inputs spread over n joints (joint j takes joint j mod 3, scaled
    so that no two joints are alike): realistic magnitudes for an n-joint law."""
    columns = np.arange(n_joints) % 3
    scale = 1.0 + 0.05 * np.arange(n_joints)
    return [(t, *(np.ascontiguousarray(x[columns] * scale) for x in arrays))
            for t, *arrays in inputs]


def _replay(update, inputs) -> None:
    for args in inputs:
        update(*args)


def bench_laws(cfg: dict) -> tuple[dict, dict]:
    """µs per update for each law (TdeLaw) at 3 and 7 joints, and for NumpyNtsosm at 3,
    all measured round-robin in the same rounds."""
    inputs_3, trace_tau = recorded_inputs(cfg['law_steps'])
    inputs = {n: inputs_3 if n == 3 else widened_inputs(inputs_3, n) for n in LAW_JOINTS}
    laws = {(name, n): make_law(LawSettings(law=name), n_joints=n)
            for n in LAW_JOINTS for name in LAWS}

    # Validate: the replay reproduces the closed loop, and the numpy transcription agrees.
    checks = {'steps': len(inputs_3)}
    for n in LAW_JOINTS:
        law = laws['ntsosm', n]
        law.reset()
        tde_tau = np.array([law.update(*args) for args in inputs[n]])
        reference = NumpyNtsosm()
        numpy_tau = np.array([reference.update(*args) for args in inputs[n]])
        numpy_error = float(np.max(np.abs(numpy_tau - tde_tau)))
        if not numpy_error <= 1e-9 * max(1.0, float(np.max(np.abs(tde_tau)))):
            raise AssertionError(f'NumpyNtsosm differs from TdeLaw by {numpy_error:.3g} N·m '
                                 f'at {n} joints')
        checks['numpy_vs_tdelaw_max_abs_nm' + ('' if n == 3 else f'.{n}joints')] = numpy_error
        if n == 3:
            replay_error = float(np.max(np.abs(tde_tau - trace_tau)))
            if not replay_error <= 1e-12:
                raise AssertionError(f'TdeLaw replay differs from the simulate() trace by '
                                     f'{replay_error:.3g} N·m')
            checks['replay_vs_trace_max_abs_nm'] = replay_error

    for (_, n), law in laws.items():  # warm-up (numba is compiled or loaded from cache already)
        law.reset()
        _replay(law.update, inputs[n][:50])

    steps = len(inputs_3)
    times = {key: [] for key in (*laws, ('numpy_ntsosm', 3))}
    for _ in range(cfg['law_repeats']):
        for (name, n), law in laws.items():
            law.reset()
            times[name, n].append(
                _wall(lambda law=law, n=n: _replay(law.update, inputs[n])) / steps * 1e6)
        reference = NumpyNtsosm()
        times['numpy_ntsosm', 3].append(
            _wall(lambda ref=reference: _replay(ref.update, inputs_3)) / steps * 1e6)

    figures = {}
    for (name, n), samples in times.items():
        key = f'law_update_us.{name}' + ('' if n == 3 else f'.{n}joints')
        target = None if name == 'numpy_ntsosm' else LAW_TARGET_US[n]
        figures[key] = figure(samples, 'us/step', target, steps=steps, joints=n)
    ratio = np.divide(times['numpy_ntsosm', 3], times['ntsosm', 3])  # paired by round
    figures['law_update_ratio.numpy_over_tdelaw'] = figure(ratio, 'x', better='higher')
    return figures, checks


def bench_simulator(cfg: dict) -> dict:
    """Simulated seconds per wall second of simulate(), ntsosm, for 'paper' and 'robust'."""
    scenarios = {name: get_scenario(name) for name in ('paper', 'robust')}
    settings = LawSettings(law='ntsosm')
    for scenario in scenarios.values():
        simulate(scenario.replace(duration=0.1), settings)  # warm-up
    speeds = {name: [] for name in scenarios}
    for _ in range(cfg['sim_repeats']):
        for name, scenario in scenarios.items():
            wall = _wall(lambda sc=scenario: simulate(sc, settings))
            speeds[name].append(scenario.duration / wall)
    return {f'sim_speed.{name}': figure(speeds[name], 'sim_s/wall_s', SIM_TARGET_SPEED,
                                        better='higher', duration_s=scenarios[name].duration)
            for name in scenarios}


def uncertain_plants(count: int) -> list:
    """Model uncertainty around ANAT-3: links ×U(0.8, 1.2) in mass and inertia, payload
    U(0, 0.5) kg, viscous U(0, 0.4) N·m·s/rad and Coulomb U(0, 0.3) N·m friction; exact
    sensors, no jitter, the nominal rate."""
    return monte_carlo_set(count, seed=0, ranges={
        'mass_scale': (0.8, 1.2), 'noise_q_std': None, 'noise_dq_std': None,
        'jitter_std': None, 'control_period': None})


def _batch(scenario, specs) -> None:
    run_specs(scenario, BATCH_SETTINGS, specs, settle_time_s=0.0)


def bench_batch(cfg: dict) -> dict:
    """Plant-seconds per wall second of the Monte-Carlo runs (run_specs, the compiled ANAT-3
    loop), at numba's default thread count and (for comparison, no target) on one thread."""
    default_threads = numba.get_num_threads()
    thread_counts = sorted({default_threads, 1}, reverse=True)
    cases = {size: (get_scenario('paper', duration=duration), uncertain_plants(size))
             for size, duration in cfg['batch'].items()}
    warm = get_scenario('paper', duration=0.1)
    for threads in thread_counts:
        numba.set_num_threads(threads)
        _batch(warm, uncertain_plants(8))  # warm-up: compile/load, start the pool
    speeds = {(size, threads): [] for size in cases for threads in thread_counts}
    try:
        for _ in range(cfg['batch_repeats']):
            for size, (scenario, arms) in cases.items():
                for threads in thread_counts:
                    numba.set_num_threads(threads)
                    wall = _wall(lambda sc=scenario, a=arms: _batch(sc, a))
                    speeds[size, threads].append(size * scenario.duration / wall)
    finally:
        numba.set_num_threads(default_threads)
    figures = {}
    for (size, threads), values in speeds.items():
        key = f'batch_speed.B{size}' + ('' if threads == default_threads else '.1thread')
        target = BATCH_TARGET_SPEED if threads == default_threads else None
        figures[key] = figure(values, 'plant_s/wall_s', target, better='higher', batch=size,
                              duration_s=cases[size][0].duration, threads=threads)
    return figures


def numba_info() -> dict:
    """numba's version, thread count and threading layer (for the machine description)."""
    try:
        layer = numba.threading_layer()
    except ValueError:  # no parallel region has run yet
        layer = None
    return {'numba': numba.__version__, 'numba_threads': numba.get_num_threads(),
            'numba_threading_layer': layer}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--quick', action='store_true',
                        help='few repeats and short runs (a smoke run of well under 20 s)')
    parser.add_argument('--out', type=Path, default=DEFAULT_OUT,
                        help=f'JSON output (default {DEFAULT_OUT.relative_to(ROOT.parent)})')
    args = parser.parse_args(argv)
    cfg = QUICK if args.quick else FULL
    started = time.perf_counter()
    load_before = os.getloadavg()

    figures, checks = {}, {}
    print('law update cost ...', flush=True)
    law_figures, checks['law'] = bench_laws(cfg)
    figures.update(law_figures)
    print('simulator speed ...', flush=True)
    figures.update(bench_simulator(cfg))
    print('batch throughput ...', flush=True)
    figures.update(bench_batch(cfg))

    result = run_result('core', quick=args.quick,
                        config={**cfg, 'batch': {str(k): v for k, v in cfg['batch'].items()}},
                        machine=machine_info(**numba_info()), load_before=load_before,
                        started=started, checks=checks, figures=figures)
    write_json(args.out, result)

    m = result['machine']
    print(f'\n{m["cpu_model"]}, {m["cpu_count"]} CPU(s), numba {m["numba"]} '
          f'({m["numba_threads"]} threads), numpy {m["numpy"]}, python {m["python"]}')
    print(f'NumpyNtsosm vs TdeLaw: max |Δτ| = '
          f'{checks["law"]["numpy_vs_tdelaw_max_abs_nm"]:.2g} N·m (3 joints), '
          f'{checks["law"]["numpy_vs_tdelaw_max_abs_nm.7joints"]:.2g} N·m (7 joints) over '
          f'{checks["law"]["steps"]} recorded samples')
    print(format_table(figures, **TABLE))
    print(f'\n{"all targets met" if result["all_pass"] else "SOME TARGETS MISSED"}; '
          f'{result["wall_s"]:.1f} s; wrote {args.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
