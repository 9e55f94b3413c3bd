"""The tuning study behind docs/tuning.md: the rule's values, the M̄ sweep, the per-arm results.

Run by hand (each part writes JSON to bench/results/ and its figures to docs/figures/)::

    python bench/study_tuning.py rule     # tuning_rule.json: the rule for each arm's M̄
    python bench/study_tuning.py sweep    # tuning_sweep.json, tuning_sweep_*.png (Panda)
    python bench/study_tuning.py arms     # tuning_arms.json, <arm>_*.png: the results table
    python bench/study_tuning.py table    # that table in markdown, from the JSON files
    python bench/study_tuning.py plot     # the sweep's figures again, from its JSON
    python bench/study_tuning.py all

Every run starts from the shipped per-arm parameter file (``config/arms/<arm>.yaml``, through
:func:`anat_control.configuration.offline_run`, the objects the nodes build), so the study and
the shipped gains are one source of truth; the sweep changes only M̄, λ3 and the rate. The
``robust`` rows add the robust preset's payload, friction, noise and jitter to the file's
scenario (its friction pattern fitted to the arm's joints), as ``scenario: robust`` does in
the file.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys
import tempfile
import time

from common import git_commit, machine_info, utc_date, write_json
import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from anat_control.analysis import figures  # noqa: E402
from anat_control.analysis.metrics import compute  # noqa: E402
from anat_control.arms import load_arm, model_path  # noqa: E402
from anat_control.configuration import arm_file, offline_run  # noqa: E402
from anat_control.json_values import to_json  # noqa: E402
from anat_control.laws import LawSettings  # noqa: E402
from anat_control.sim.scenario import get_scenario  # noqa: E402
from anat_control.sim.simulate import reference_of, simulate  # noqa: E402
from anat_control.tuning import (  # noqa: E402
    LOW_END_MARGIN,
    evaluate_rule,
    mass_matrices,
    ntsosm_pd_gains,
    practical_tde_band,
    rule_norms,
    stable_tde_gains,
    tde_gains,
)

ROOT = Path(__file__).resolve().parent
RESULTS = ROOT / 'results'
FIGURES = ROOT.parent / 'docs' / 'figures'
ARMS = ('ur5e', 'panda')
SETTLE_S = 5.0
RMS_LIMIT = 2e-3         # rad, "What must hold" (issue 6)
TV_RATIO_LIMIT = 1 / 3   # NTSOSM-TDE's torque TV/s over SMC-TDE's, every joint
RULE_SAMPLES = 4000
SEED = 0


# --- scenarios ------------------------------------------------------------------------------

def arm_run(arm: str, robust: bool = False):
    """(Scenario, LawSettings) of the shipped file, as the nodes build them; ``robust`` runs
    the file with ``scenario: robust`` (the preset's payload, friction, noise and jitter)."""
    return offline_run(arm_file(arm), scenario='robust' if robust else None)


def trajectory(scenario, points: int = 64) -> np.ndarray:
    """Configurations along the reference over one period of 2π/ω, (points, n)."""
    reference = reference_of(scenario)
    omega = float(scenario.reference.get('omega', 1.0))
    times = np.linspace(0.0, 2 * np.pi / omega, points, endpoint=False)
    return np.array([reference.evaluate(t)[0] for t in times])


def trajectory_box(scenario) -> np.ndarray:
    """The box the reference sweeps, (n, 2)."""
    path = trajectory(scenario, 256)
    return np.stack([path.min(axis=0), path.max(axis=0)], axis=1)


def rule_summary(arm_model, scenario, m_bar) -> dict:
    """The rule over the joint limits, over the reference's box and along the reference, and
    the range of the TDE gains (eigenvalues of M⁻¹M̄) along the reference."""
    path = trajectory(scenario)
    full = evaluate_rule(arm_model.mass_matrix, arm_model.position_limits, m_bar,
                         RULE_SAMPLES, SEED, include=path)
    box = evaluate_rule(arm_model.mass_matrix, arm_model.position_limits, m_bar,
                        RULE_SAMPLES, SEED, region=trajectory_box(scenario), include=path)
    masses = mass_matrices(arm_model.mass_matrix, path)
    gains = tde_gains(masses, m_bar)
    return {'joint_limits': full.to_dict(), 'reference_box': box.to_dict(),
            'along_reference': float(rule_norms(masses, m_bar).max()),
            'tde_gain_range_along_reference': [float(gains[:, 0].min()),
                                               float(gains[:, -1].max())]}


def run_pair(scenario, settings) -> dict:
    """NTSOSM-TDE and SMC-TDE on the same scenario and M̄; metrics or the failure."""
    out = {}
    for law in ('ntsosm', 'smc'):
        try:
            trace = simulate(scenario, settings.replace(law=law))
            metrics = compute(trace, settle_time=SETTLE_S)
            out[law] = {k: metrics[k] for k in ('rms_after', 'max_after', 'torque_tv_per_s',
                                                'peak_torque')}
            out[law]['trace'] = trace
        except (FloatingPointError, ValueError) as error:  # diverged or refused
            out[law] = {'error': str(error)}
    return out


def verdict(pair: dict) -> dict:
    a, b = pair['ntsosm'], pair['smc']
    if 'error' in a or any(v is None for v in a['rms_after']):
        return {'rms_max': None, 'tv_ratio_max': None, 'passes': False}
    rms = max(a['rms_after'])
    ratio = None
    if 'error' not in b:
        ratio = max(x / y for x, y in zip(a['torque_tv_per_s'], b['torque_tv_per_s'],
                                          strict=True))
    return {'rms_max': rms, 'tv_ratio_max': ratio,
            'passes': bool(rms <= RMS_LIMIT and ratio is not None and ratio <= TV_RATIO_LIMIT)}


def _strip(pair: dict) -> dict:
    return {law: {k: v for k, v in r.items() if k != 'trace'} for law, r in pair.items()}


# --- rule -----------------------------------------------------------------------------------

def study_rule() -> dict:
    """The rule for the shipped M̄ of each arm and for the paper's 0.15 I."""
    result = {}
    for arm in ('anat3', *ARMS):
        if arm == 'anat3':
            scenario = get_scenario('paper')
            settings = LawSettings()
        else:
            scenario, settings = arm_run(arm)
        model = load_arm(arm)
        n = model.n_joints
        shipped = np.broadcast_to(np.asarray(settings.m_bar, dtype=float), (n,))
        result[arm] = {'m_bar': shipped.tolist(),
                       'shipped': rule_summary(model, scenario, shipped),
                       'paper_0.15': rule_summary(model, scenario, np.full(n, 0.15))}
        print(f'{arm:6s} shipped M̄ {np.round(shipped, 3).tolist()}: rule over limits '
              f'{result[arm]["shipped"]["joint_limits"]["max_norm"]:.3f}, over the reference '
              f'box {result[arm]["shipped"]["reference_box"]["max_norm"]:.3f}, TDE gains '
              f'{np.round(result[arm]["shipped"]["tde_gain_range_along_reference"], 3)}')
    return result


# --- sweep ----------------------------------------------------------------------------------

def no_armature_panda(directory: Path) -> Path:
    """The shipped Panda with armature 0 (the ideal link-side torque interface)."""
    text = model_path('panda').read_text()
    path = directory / 'panda_no_armature.xml'
    path.write_text(text.replace('armature="0.1"', 'armature="0"'))
    return path


def study_sweep(quick: bool = False) -> dict:
    """Panda: M̄ = s·diag(M(q_offset)) and M̄ = s·I, × λ3 × rate; then, at λ3 = 30 and 100 and
    500 Hz, the Panda without armature and the UR5e (each on its own file's scenario)."""
    scales = np.geomspace(0.05, 1.0, 7 if quick else 14)
    uniform = np.geomspace(0.01, 0.5, 7 if quick else 14)
    lambda3s = (30.0,) if quick else (10.0, 30.0, 60.0)
    rates = (100.0,) if quick else (100.0, 200.0, 500.0)
    cases = []
    with tempfile.TemporaryDirectory() as tmp:
        # variant: (arm, the file whose scenario and gains it runs, λ3 values, rates, M̄ = m I)
        variants = {
            'panda': ('panda', 'panda', lambda3s, rates, uniform),
            'panda_no_armature': (str(no_armature_panda(Path(tmp))), 'panda', (30.0,),
                                  (100.0, 500.0), np.geomspace(0.002, 0.5, 7 if quick else 12)),
            'ur5e': ('ur5e', 'ur5e', (30.0,), (100.0, 500.0), uniform),
        }
        for variant, (arm, file_arm, variant_lambda3s, variant_rates, m_values) in \
                variants.items():
            base_scenario, base = arm_run(file_arm)
            model = load_arm(arm)
            offset = np.asarray(base_scenario.reference['offset'])
            diagonal = np.diag(model.mass_matrix(offset))
            path_masses = mass_matrices(model.mass_matrix, trajectory(base_scenario))
            box = trajectory_box(base_scenario)
            shapes = {'diag': (diagonal, scales), 'identity': (np.ones_like(diagonal), m_values)}
            for shape_name, (shape, values) in shapes.items():
                for rate in variant_rates:
                    period = 1.0 / rate
                    scenario = base_scenario.replace(arm=arm, control_period=period,
                                                     inner_step=min(1e-3, period))
                    for s in values:
                        m_bar = s * shape
                        gains = tde_gains(path_masses, m_bar)
                        rule_box = evaluate_rule(model.mass_matrix, model.position_limits, m_bar,
                                                 500, SEED, region=box).max_norm
                        # SMC-TDE does not use λ3: one run per M̄ and rate.
                        smc = _single(scenario, base.replace(m_bar=m_bar.tolist()), 'smc')
                        for lambda3 in variant_lambda3s:
                            settings = base.replace(m_bar=m_bar.tolist(), lambda3=lambda3)
                            pair = {'ntsosm': _single(scenario, settings, 'ntsosm'),
                                    'smc': smc}
                            v = verdict(pair)
                            cases.append({
                                'arm': variant, 'shape': shape_name, 'scale': float(s),
                                'm_bar': m_bar.tolist(), 'lambda3': lambda3, 'rate_hz': rate,
                                'rule_along_reference': float(rule_norms(path_masses,
                                                                         m_bar).max()),
                                'rule_reference_box': float(rule_box),
                                'tde_gain_min': float(gains[:, 0].min()),
                                'tde_gain_max': float(gains[:, -1].max()),
                                'stable_gains_late': list(stable_tde_gains(
                                    *ntsosm_pd_gains(base.lambda1, 0.0, lambda3), period)),
                                'stable_gains_c_eq_lambda3': list(stable_tde_gains(
                                    *ntsosm_pd_gains(lambda3, 0.0, lambda3), period)),
                                **v, 'ntsosm_rms': pair['ntsosm'].get('rms_after')})
                            print(f"{variant:17s} {shape_name:8s} s={s:7.4f} λ3={lambda3:4.0f} "
                                  f"{rate:4.0f} Hz rule(box)={rule_box:6.2f} "
                                  f"r∈[{gains[:, 0].min():.3f}, {gains[:, -1].max():.3f}] "
                                  f"rms={_fmt(v['rms_max'])} tv={_fmt(v['tv_ratio_max'])} "
                                  f"{'PASS' if v['passes'] else 'fail'}", flush=True)
    return {'cases': cases, 'scales': scales.tolist(), 'lambda3': list(lambda3s),
            'rates_hz': list(rates)}


def _single(scenario, settings, law):
    try:
        metrics = compute(simulate(scenario, settings.replace(law=law)), settle_time=SETTLE_S)
        return {k: metrics[k] for k in ('rms_after', 'max_after', 'torque_tv_per_s',
                                        'peak_torque')}
    except (FloatingPointError, ValueError) as error:
        return {'error': str(error)}


def _fmt(x):
    return '   -    ' if x is None else f'{x:8.2e}'


def plot_sweep(result: dict) -> list[Path]:
    """tuning_sweep_panda.png: max RMS against the TDE's slowest and fastest gains."""
    written = []
    cases = [c for c in result['cases'] if c['arm'] == 'panda']
    rates = sorted({c['rate_hz'] for c in cases})
    lambda3s = sorted({c['lambda3'] for c in cases})
    fig, axes = plt.subplots(2, len(rates), figsize=(4.2 * len(rates), 7.0), squeeze=False,
                             sharey=True)
    for col, rate in enumerate(rates):
        for row, shape in enumerate(('identity', 'diag')):
            ax = axes[row, col]
            for lambda3, marker in zip(lambda3s, 'os^', strict=False):
                sel = sorted((c for c in cases if c['rate_hz'] == rate
                              and c['shape'] == shape and c['lambda3'] == lambda3),
                             key=lambda c: c['scale'])
                x = [c['scale'] for c in sel]
                y = [c['rms_max'] if c['rms_max'] is not None and c['rms_max'] < 1 else 1.0
                     for c in sel]
                line, = ax.loglog(x, y, marker=marker, ms=4, lw=1, label=f'λ3 = {lambda3:g}')
                passed = [c['scale'] for c in sel if c['passes']]
                if passed:
                    ax.axvspan(min(passed), max(passed), color=line.get_color(), alpha=0.07)
            # The practical band (λ3 = 30) mapped to scales: the eigenvalues scale with s.
            sel = [c for c in cases if c['rate_hz'] == rate and c['shape'] == shape
                   and c['lambda3'] == 30.0]
            if sel:
                low, high = practical_tde_band(5.0, 30.0, 1.0 / rate)
                e_min = min(c['tde_gain_min'] / c['scale'] for c in sel)
                e_max = max(c['tde_gain_max'] / c['scale'] for c in sel)
                for edge in (low / e_min, high / e_max):
                    ax.axvline(edge, color='k', ls=':', lw=1.0)
            holds = sorted(c['scale'] for c in cases if c['rate_hz'] == rate
                           and c['shape'] == shape and c['rule_reference_box'] < 1)
            for s in holds:
                ax.plot(s, 1.6, 'k|', ms=8)
            ax.axhline(RMS_LIMIT, color='r', lw=0.8, ls='--')
            ax.set_title(f'{rate:g} Hz, M̄ = s·{"I" if shape == "identity" else "diag M(q₀)"}',
                         fontsize='medium')
            ax.set_xlabel('s')
            ax.grid(True, alpha=0.3, which='both')
            if col == 0:
                ax.set_ylabel('max RMS |ε| after 5 s (rad)')
    axes[0, 0].legend(fontsize='small', loc='lower left')
    fig.suptitle('Panda: NTSOSM-TDE tracking against the M̄ scale s. Shaded: runs that pass; '
                 '| on top: the rule < 1 over the reference box;\n'
                 'dotted: the practical TDE band (λ3 = 30) mapped to s; red: 2e-3 rad',
                 fontsize='medium')
    fig.tight_layout()
    path = FIGURES / 'tuning_sweep_panda.png'
    fig.savefig(path, dpi=110)
    plt.close(fig)
    written.append(path)

    # Pass/fail against the TDE gains: slowest gain r_min / (L k_p/k_d) and fastest r_max.
    fig, ax = plt.subplots(figsize=(6.5, 4.8))
    for c in result['cases']:
        low, high = c['stable_gains_late']
        holds = c['rule_reference_box'] < 1
        ax.loglog(c['tde_gain_min'] / low, c['tde_gain_max'] / high, 'o' if holds else '^',
                  color='tab:green' if c['passes'] else 'tab:red', ms=4.5, alpha=0.7,
                  mfc='none' if holds else None)
    ax.axvline(1.0, color='k', lw=0.8)
    ax.axvline(LOW_END_MARGIN, color='k', lw=0.8, ls='--')
    ax.axhline(1.0, color='k', lw=0.8)
    ax.set_xlabel('slowest TDE gain r_min / r_lo  (late loop, c = λ1; dashed: ×1.5)')
    ax.set_ylabel('fastest TDE gain r_max / r_hi')
    ax.set_title('Panda (with, without armature), UR5e, every sweep run: green passes, red fails;\n'
                 'hollow o: the rule holds on the reference box, filled ^: it does not',
                 fontsize='medium')
    ax.grid(True, alpha=0.3, which='both')
    fig.tight_layout()
    path = FIGURES / 'tuning_sweep_gains.png'
    fig.savefig(path, dpi=110)
    plt.close(fig)
    written.append(path)
    return written


# --- per-arm results ------------------------------------------------------------------------

def study_arms() -> dict:
    """The results table: each arm's shipped file, nominal and robust, both laws."""
    result = {}
    for arm in ('anat3', *ARMS):
        for robust in (False, True):
            if arm == 'anat3':
                scenario = get_scenario('robust' if robust else 'paper')
                settings = LawSettings()
            else:
                scenario, settings = arm_run(arm, robust)
            started = time.perf_counter()
            pair = run_pair(scenario, settings)
            wall = time.perf_counter() - started
            key = f'{arm}/{"robust" if robust else "nominal"}'
            model = load_arm(arm)
            result[key] = {'arm': arm, 'scenario': scenario.name, **_strip(pair),
                           **verdict(pair), 'wall_s': wall,
                           'effort_limits': np.broadcast_to(
                               np.asarray(settings.effort_limits, dtype=float),
                               (model.n_joints,)).tolist(),
                           'joint_names': list(model.joint_names),
                           'settings': settings.to_dict()}
            print_row(key, result[key])
            if arm != 'anat3' and not robust and 'trace' in pair['ntsosm']:
                traces = {law: pair[law]['trace'] for law in ('ntsosm', 'smc')
                          if 'trace' in pair[law]}
                plot_arm_figures(arm, scenario, traces)
    return result


def plot_arm_figures(arm: str, scenario, traces: dict) -> None:
    """The docs' figures of an arm's nominal run (docs/tuning.md)."""
    context = f'{arm}, scenario {scenario.name}'
    figures.plot_error(traces['ntsosm'], FIGURES / f'{arm}_ntsosm_error.png', context)
    figures.plot_torque(traces['ntsosm'], FIGURES / f'{arm}_ntsosm_torque.png', context)
    if 'smc' in traces:
        figures.plot_torque(traces['smc'], FIGURES / f'{arm}_smc_torque.png', context)
    figures.plot_comparison(traces, FIGURES / f'{arm}_comparison.png', context)


def print_row(key: str, row: dict) -> None:
    print(f'\n{key}: passes={row["passes"]} rms_max={_fmt(row["rms_max"])} '
          f'tv_ratio_max={_fmt(row["tv_ratio_max"])}')
    a, b = row['ntsosm'], row['smc']
    if 'error' in a or 'error' in b:
        print('  ', a.get('error'), b.get('error'))
        return
    print('  joint                 NT rms     SMC rms    NT TV/s   SMC TV/s  NT peak  limit')
    for i, name in enumerate(row['joint_names']):
        print(f'  {name:20s} {a["rms_after"][i]:9.2e} {b["rms_after"][i]:9.2e} '
              f'{a["torque_tv_per_s"][i]:9.2f} {b["torque_tv_per_s"][i]:9.2f} '
              f'{a["peak_torque"][i]:8.2f} {row["effort_limits"][i]:6g}')


def markdown_table(arms: dict, rules: dict | None = None) -> str:
    """The results table of docs/tuning.md from tuning_arms.json (and tuning_rule.json)."""
    lines = ['| arm | run | joint | NTSOSM-TDE RMS after 5 s (rad) | SMC-TDE RMS (rad) | '
             'NTSOSM-TDE TV/s (N·m/s) | SMC-TDE TV/s (N·m/s) | TV ratio | '
             'NTSOSM-TDE peak / limit (N·m) |',
             '|---|---|---|---:|---:|---:|---:|---:|---:|']
    for key, row in arms.items():
        arm, run = key.split('/')
        run = 'paper' if arm == 'anat3' and run == 'nominal' else run  # its preset's name
        a, b = row['ntsosm'], row['smc']
        for i, name in enumerate(row['joint_names']):
            limit = row['effort_limits'][i]
            limit_text = 'none' if limit is None or limit == float('inf') else f'{limit:g}'
            lines.append(
                f'| {arm if i == 0 else ""} | {run if i == 0 else ""} | {name} | '
                f'{a["rms_after"][i]:.2e} | {b["rms_after"][i]:.2e} | '
                f'{a["torque_tv_per_s"][i]:.2f} | {b["torque_tv_per_s"][i]:.2f} | '
                f'{a["torque_tv_per_s"][i] / b["torque_tv_per_s"][i]:.3f} | '
                f'{a["peak_torque"][i]:.1f} / {limit_text} |')
    if rules:
        lines += ['', '| arm | M̄ (diagonal, kg·m²) | rule over the joint limits: max (median; '
                  '90 %; 99 %) | rule along the reference | eigenvalues of M⁻¹M̄ along the '
                  'reference |', '|---|---|---|---:|---|']
        for arm, rule in rules.items():
            shipped = rule['shipped']
            q = shipped['joint_limits']['quantiles']
            lines.append(
                f'| {arm} | {", ".join(f"{v:g}" for v in rule["m_bar"])} | '
                f'{shipped["joint_limits"]["max_norm"]:.3f} ({q["0.5"]:.2f}; {q["0.9"]:.2f}; '
                f'{q["0.99"]:.2f}) | {shipped["along_reference"]:.3f} | '
                f'[{shipped["tde_gain_range_along_reference"][0]:.3f}, '
                f'{shipped["tde_gain_range_along_reference"][1]:.3f}] |')
    return '\n'.join(lines) + '\n'


def sweep_table(sweep: dict) -> str:
    """docs/tuning.md's sweep summary: per arm, M̄ shape, rate and λ3, the scales s that
    pass, that meet the rule (reference box), and that the practical TDE band predicts."""
    groups: dict = {}
    for c in sweep['cases']:
        groups.setdefault((c['arm'], c['shape'], c['rate_hz'], c['lambda3']), []).append(c)

    def span(values):
        return f'{min(values):.3g}–{max(values):.3g}' if values else 'none'

    lines = ['| arm | M̄ = s × | rate (Hz) | λ3 | s that pass | s where the rule holds | '
             's the band predicts | rule holds, fails | rule broken, passes |',
             '|---|---|---:|---:|---|---|---|---:|---:|']
    agree_band = agree_rule = 0
    for (arm, shape, rate, lambda3), cases in groups.items():
        cases.sort(key=lambda c: c['scale'])
        low, high = practical_tde_band(5.0, lambda3, 1.0 / rate)
        predicted = [c['tde_gain_min'] > low and c['tde_gain_max'] < high for c in cases]
        holds = [c['rule_reference_box'] < 1 for c in cases]
        agree_band += sum(p == c['passes'] for p, c in zip(predicted, cases, strict=True))
        agree_rule += sum(h == c['passes'] for h, c in zip(holds, cases, strict=True))
        lines.append(
            f'| {arm.replace("_no_armature", ", no armature")} | '
            f'{"I" if shape == "identity" else "diag M(q₀)"} | {rate:g} | '
            f'{lambda3:g} | {span([c["scale"] for c in cases if c["passes"]])} | '
            f'{span([c["scale"] for c, h in zip(cases, holds, strict=True) if h])} | '
            f'{span([c["scale"] for c, p in zip(cases, predicted, strict=True) if p])} | '
            f'{sum(h and not c["passes"] for h, c in zip(holds, cases, strict=True))} | '
            f'{sum(c["passes"] and not h for h, c in zip(holds, cases, strict=True))} |')
    total = len(sweep['cases'])
    lines += ['', f'Outcome predicted by the practical band: {agree_band} of {total} runs; '
              f'by the rule (< 1 over the reference box): {agree_rule} of {total}.']
    return '\n'.join(lines) + '\n'


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('part', choices=('rule', 'sweep', 'plot', 'arms', 'table', 'all'))
    parser.add_argument('--quick', action='store_true', help='a small sweep (smoke run)')
    args = parser.parse_args(argv)
    RESULTS.mkdir(exist_ok=True)
    FIGURES.mkdir(parents=True, exist_ok=True)
    meta = {'date': utc_date(), 'commit': git_commit(), 'machine': machine_info(),
            'settle_time_s': SETTLE_S, 'rms_limit_rad': RMS_LIMIT,
            'tv_ratio_limit': TV_RATIO_LIMIT}
    if args.part in ('rule', 'all'):
        write_json(RESULTS / 'tuning_rule.json', {**meta, 'rule': study_rule()})
    if args.part in ('arms', 'all'):
        write_json(RESULTS / 'tuning_arms.json', {**meta, 'arms': to_json(study_arms())})
    if args.part == 'table':  # docs/tuning.md's results table, from the JSON
        rules = json.loads((RESULTS / 'tuning_rule.json').read_text())['rule']
        sys.stdout.write(markdown_table(
            json.loads((RESULTS / 'tuning_arms.json').read_text())['arms'], rules))
        sys.stdout.write('\n' + sweep_table(
            json.loads((RESULTS / 'tuning_sweep.json').read_text())['sweep']))
    if args.part == 'plot':  # the sweep's figures again, from its JSON
        plot_sweep(json.loads((RESULTS / 'tuning_sweep.json').read_text())['sweep'])
    if args.part in ('sweep', 'all'):
        started = time.perf_counter()
        sweep = study_sweep(args.quick)
        sweep['wall_s'] = time.perf_counter() - started
        plot_sweep(sweep)
        write_json(RESULTS / ('tuning_sweep_quick.json' if args.quick else 'tuning_sweep.json'),
                   {**meta, 'sweep': sweep})
    return 0


if __name__ == '__main__':
    sys.exit(main())
