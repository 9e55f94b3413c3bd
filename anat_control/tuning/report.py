"""What ``tune`` reports: the tuning rule over the workspace, the search, and the tuned gains
against the paper's per perturbation; JSON, markdown and figures.

The rule study (:func:`workspace_rule`) is the paper's rule of Section 4.2,
``max_q ‖I − M(q)⁻¹M̄‖₂ < 1``, computed with :mod:`anat_control.tuning.rule` over seeded
configurations within the joint limits (or a given region) plus poses along the reference:
its maximum and distribution for each M̄ compared, the admissible interval of each diagonal
entry of M̄ with the others held, the admissible scale of ``s · diag M(q₀)``, and the
practical band of the eigenvalues of M⁻¹M̄ (docs/tuning.md §2) with the scales it allows.
Figures are written with matplotlib's Agg backend (no display needed).
"""
from __future__ import annotations

from collections.abc import Sequence
import json
import math
from pathlib import Path

import numpy as np

from ..json_values import finite_or_none, to_json
from .rule import (
    admissible_joint_range,
    admissible_scale,
    evaluate_rule,
    mass_matrices,
    practical_tde_band,
    rule_norms,
    sample_configurations,
    scale_range,
    tde_gains,
)


def workspace_rule(arm, m_bars: dict, path: np.ndarray, shape: np.ndarray,
                   bands: dict, samples: int = 2000, seed: int = 0,
                   region=None, joint_ranges_of: Sequence[str] | None = None) -> dict:
    """The rule for each M̄ of ``m_bars`` ({label: diagonal}) over the workspace.

    Parameters
    ----------
    arm : ArmModel (``mass_matrix``, ``position_limits``).
    m_bars : {label: M̄ diagonal}.
    path : (c, n) poses along the reference (added to the samples, and evaluated alone).
    shape : diag M(q₀), the shape the scales multiply.
    bands : {label: the practical band of the eigenvalues of M⁻¹M̄ for that M̄'s gains and
        rate} (:func:`band_of`); the first label's band also gives the band's scales.
    samples, seed, region : the sampled configurations (:func:`~.rule.evaluate_rule`).
    joint_ranges_of : the labels whose per-joint admissible intervals are computed (each
        entry of M̄ with the others of that M̄ held; default the first label).

    Returns
    -------
    dict
        ``{'m_bar': {label: {...rule, 'norms' (the distribution), 'along_reference',
        'tde_gain_range_along_reference', 'band', 'in_band', and for the labels of
        ``joint_ranges_of`` 'joint_ranges': [[low, high] per joint] (None, None where no
        value of the entry meets the rule)}}, 'admissible_scale': [0, s_max],
        'band_scales': [...], ...}``.
    """
    configurations = np.vstack([path, sample_configurations(arm.position_limits, samples, seed,
                                                            region)])
    masses = mass_matrices(arm.mass_matrix, configurations)
    path_masses = masses[:len(path)]
    out = {'samples': int(samples), 'seed': int(seed), 'reference_poses': len(path),
           'region': None if region is None else np.asarray(region).tolist(), 'm_bar': {}}
    for label, m_bar in m_bars.items():
        result = evaluate_rule(arm.mass_matrix, arm.position_limits, m_bar, samples, seed,
                               region=region, include=path)
        norms = rule_norms(masses, m_bar)
        gains = tde_gains(path_masses, m_bar)
        entry = result.to_dict()
        band = bands[label]
        entry.update(norms=norms.tolist(), band=list(band),
                     along_reference=float(rule_norms(path_masses, m_bar).max()),
                     tde_gain_range_along_reference=[float(gains[:, 0].min()),
                                                     float(gains[:, -1].max())],
                     in_band=bool(gains[:, 0].min() > band[0] and gains[:, -1].max() < band[1]))
        out['m_bar'][label] = entry
    labels = list(joint_ranges_of or [next(iter(m_bars))])
    out['joint_ranges_of'] = labels
    for label in labels:
        out['m_bar'][label]['joint_ranges'] = [
            [finite_or_none(v) for v in admissible_joint_range(masses, m_bars[label], j)]
            for j in range(len(shape))]
    out['admissible_scale'] = list(admissible_scale(masses, shape))
    first = next(iter(m_bars))
    out['band'] = list(bands[first])
    out['band_of'] = first
    out['band_scales'] = list(scale_range(path_masses, shape, bands[first]))
    out['shape'] = np.asarray(shape).tolist()
    return out


def band_of(lambda1: float, lambda3: float, period: float) -> tuple[float, float]:
    return practical_tde_band(lambda1, lambda3, period)


# --- figures --------------------------------------------------------------------------------
def _pyplot():
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    return plt



def rule_figure(study: dict, joint_names, path: Path, title: str = '') -> Path:
    """Left: the distribution of ‖I − M⁻¹M̄‖₂ per M̄ (violins; the rule asks < 1). Right, per
    joint: the admissible interval of m̄_j with the others held, the band's interval
    (s · diag M(q₀), s in the band's scales) and the M̄ compared (log scale)."""
    plt = _pyplot()
    from matplotlib.ticker import NullFormatter

    labels = list(study['m_bar'])
    figure, (left, right) = plt.subplots(1, 2, figsize=(12, 4.5),
                                         gridspec_kw={'width_ratios': [1, 1.4]})
    data = [study['m_bar'][label]['norms'] for label in labels]
    left.violinplot(data, showmedians=True, showextrema=True)
    left.axhline(1.0, color='k', linestyle='--', linewidth=1)
    left.set_xticks(range(1, len(labels) + 1), labels, rotation=15)
    left.set_ylabel('‖I − M(q)⁻¹M̄‖₂ over sampled q')
    left.set_title(f"the paper's rule ({study['samples']} samples + reference)")
    n = len(joint_names)
    y = np.arange(n)
    shape = np.asarray(study['shape'])
    low_s, high_s = study['band_scales']
    if low_s <= high_s:
        right.barh(y + 0.18, (high_s - low_s) * shape, left=low_s * shape, height=0.3,
                   color='tab:green', alpha=0.5, label='band: s·diag M(q₀)')
    colours = ('tab:blue', 'tab:orange', 'tab:purple', 'tab:brown')
    for i, label in enumerate(study['joint_ranges_of']):
        width = 0.3 / len(study['joint_ranges_of'])
        shown = False
        for j, (low, high) in enumerate(study['m_bar'][label]['joint_ranges']):
            if low is not None and high is not None:
                right.barh(j - 0.3 + (i + 0.5) * width, high - max(low, 1e-6),
                           left=max(low, 1e-6), height=width, color=colours[i % 4], alpha=0.5,
                           label=None if shown else f'rule < 1 (others of {label} held)')
                shown = True
    markers = 'o^sDv<>'
    for i, label in enumerate(labels):
        right.scatter(study['m_bar'][label]['m_bar'], y, marker=markers[i % len(markers)],
                      zorder=3, label=label)
    right.set_xscale('log')
    right.xaxis.set_minor_formatter(NullFormatter())
    right.set_yticks(y, joint_names)
    right.invert_yaxis()
    right.set_xlabel('m̄_j (kg·m²)')
    right.set_title('admissible diagonal M̄ per joint')
    right.legend(fontsize=7, loc='upper left', bbox_to_anchor=(1.01, 1.0))
    if title:
        figure.suptitle(title, fontsize=9)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path


def perturbation_figure(table: dict, labels: list[str], rms_target: float, path: Path,
                        title: str = 'each gain set') -> Path:
    """Worst-joint RMS after the settling time and peak torque over the limit, per
    perturbation, for each gain set of ``table`` ({gain set: {'rms': [...], 'peak': [...]}})."""
    plt = _pyplot()
    sets = list(table)
    figure, (top, bottom) = plt.subplots(2, 1, figsize=(max(8, 0.55 * len(labels)), 6.5),
                                         sharex=True)
    x = np.arange(len(labels))
    width = 0.8 / len(sets)
    for i, name in enumerate(sets):
        rms = np.array([np.nan if v is None else v for v in table[name]['rms']], dtype=float)
        peak = np.array([np.nan if v is None else v for v in table[name]['peak']], dtype=float)
        offset = (i - (len(sets) - 1) / 2) * width
        top.bar(x + offset, np.where(np.isfinite(rms), rms, 1.0), width, label=name)
        bottom.bar(x + offset, np.where(np.isfinite(peak), peak, 1.0), width, label=name)
    top.axhline(rms_target, color='k', linestyle='--', linewidth=1)
    top.set_yscale('log')
    top.set_ylabel('max_j RMS |ε| after settle (rad)')
    top.set_title(f'{title} over the validation perturbations (dashed: the target; '
                  'bars at 1: diverged)', fontsize=8)
    top.legend(fontsize=8, loc='upper left', bbox_to_anchor=(1.01, 1.0))
    bottom.axhline(1.0, color='k', linestyle='--', linewidth=1)
    bottom.set_ylabel('max_j peak |τ| / limit')
    bottom.set_xticks(x, labels, rotation=60, ha='right', fontsize=7)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path


def search_figure(history: list[dict], infeasible: float, path: Path,
                  title: str = 'the tuning search') -> Path:
    """Cost of every evaluated candidate in order, per stage, and the best so far; the
    legend outside the axes (right), the cost's meaning under the title."""
    plt = _pyplot()
    figure, axis = plt.subplots(figsize=(9.5, 4.2))
    costs = np.array([h['cost'] for h in history], dtype=float)
    stages = [h['stage'] for h in history]
    for stage in dict.fromkeys(stages):
        index = [i for i, s in enumerate(stages) if s == stage]
        axis.scatter(index, np.minimum(costs[index], 10 * infeasible), s=12, label=stage)
    axis.plot(np.minimum.accumulate(costs), color='k', linewidth=1, label='best so far')
    axis.axhline(infeasible, color='r', linestyle=':', linewidth=1, label='infeasible above')
    axis.set_yscale('log')
    axis.set_xlabel('evaluation (candidate gain set, in the order tried)')
    axis.set_ylabel('cost (1 = RMS target met, lower is better)')
    axis.set_title(f'{title}\ncost: worst-joint RMS |ε| / target + torque variation and '
                   f'peak terms; ≥ {infeasible:g}: a run hit a limit or diverged',
                   fontsize=8)
    axis.legend(fontsize=7, loc='upper left', bbox_to_anchor=(1.01, 1.0))
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path


# --- text -----------------------------------------------------------------------------------
def _fmt(value, spec: str = '.3g') -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return '—'
    if isinstance(value, float) and not math.isfinite(value):
        return 'inf'
    return format(value, spec)


def markdown(report: dict) -> str:
    """The report in markdown (from the JSON's contents)."""
    lines = [f"# Tuning report: {report['arm']}", '',
             f"`{report['command']}`", '',
             f"Reference {report['reference']['kind']}, {report['duration_s']:g} s at "
             f"{1 / report['control_period']:g} Hz; budget {report['budget']['name']}, seed "
             f"{report['seed']}, {report['engine_workers']} engine worker(s); search "
             f"{report['search']['wall_s']:.1f} s wall, {len(report['search']['evaluations'])} "
             f"candidates x {report['search_runs']} runs; total {report['wall_s']:.1f} s.", '',
             '## Cost', '', report['cost_text'], '',
             '## Gains', '',
             '| | ' + ' | '.join(report['gain_sets']) + ' |',
             '|---|' + '---|' * len(report['gain_sets'])]
    sets = report['gain_sets']
    for key in ('m_bar', 'lambda1', 'lambda2', 'lambda3', 'switching_gain', 'alpha', 'beta',
                'terminal_gain_limit'):
        row = []
        for name in sets:
            value = sets[name][key]
            row.append(', '.join(_fmt(v) for v in value) if isinstance(value, list)
                       else _fmt(value))
        lines.append(f'| {key} | ' + ' | '.join(row) + ' |')
    lines += ['', '## Per perturbation (validation set)', '',
              f"Worst joint's RMS |ε| after {report['settle_time_s']:g} s (rad) / peak |τ| over "
              f"the effort limit; target RMS ≤ {report['rms_target']:g} rad and torque below "
              'the limits. "pass" counts the runs meeting both.', '',
              '| perturbation | ' + ' | '.join(sets) + ' |',
              '|---|' + '---|' * len(sets)]
    validation = report['validation']
    for i, label in enumerate(validation['labels']):
        cells = []
        for name in sets:
            run = validation['sets'][name]
            cells.append(f"{_fmt(run['worst_rms'][i], '.2e')} / "
                         f"{_fmt(run['peak_ratio'][i], '.2f')}")
        lines.append(f'| {label} | ' + ' | '.join(cells) + ' |')
    lines.append('| **pass** | ' + ' | '.join(
        f"{validation['sets'][name]['passed']}/{len(validation['labels'])}" for name in sets)
        + ' |')
    lines.append('| **cost** | ' + ' | '.join(
        _fmt(validation['sets'][name]['cost']) for name in sets) + ' |')
    rule = report['rule']
    lines += ['', '## The rule over the workspace', '',
              f"‖I − M(q)⁻¹M̄‖₂ over {rule['samples']} seeded configurations within the joint "
              f"limits{'' if rule['region'] is None else ' (region given)'} plus "
              f"{rule['reference_poses']} poses along the reference (the rule asks < 1), and the "
              f"eigenvalues of M⁻¹M̄ along the reference against the practical band of each "
              f"gain set at the nominal rate (docs/tuning.md §2).", '',
              '| M̄ | max (median; 90 %; 99 %) | along the reference | eigenvalues along the '
              'reference | band | in the band |', '|---|---|---:|---|---|---|']
    for label, entry in rule['m_bar'].items():
        q = entry['quantiles']
        lines.append(f"| {label} | {entry['max_norm']:.3f} ({q['0.5']:.2f}; {q['0.9']:.2f}; "
                     f"{q['0.99']:.2f}) | {entry['along_reference']:.3f} | "
                     f"[{entry['tde_gain_range_along_reference'][0]:.3f}, "
                     f"{entry['tde_gain_range_along_reference'][1]:.3f}] | "
                     f"[{entry['band'][0]:.3g}, {entry['band'][1]:.3g}] | "
                     f"{'yes' if entry['in_band'] else 'no'} |")
    s_low, s_high = rule['band_scales']
    lines += ['', f"Admissible scale of M̄ = s · diag M(q₀) for the rule: s in "
              f"({rule['admissible_scale'][0]:.3g}, {rule['admissible_scale'][1]:.3g})"
              f"{' (none)' if rule['admissible_scale'][1] == 0 else ''}; for the "
              f"{rule['band_of']} gains' band: s in "
              f"[{s_low:.3g}, {s_high:.3g}]{' (none)' if s_low > s_high else ''}.", '',
              "Per joint, the interval of m̄_j meeting the rule with the other entries of that "
              "M̄ held (— : no value of the entry meets it), and the entry itself:", '',
              '| joint | ' + ' | '.join(f'{label}: interval | {label}: m̄_j'
                                       for label in rule['joint_ranges_of']) + ' |',
              '|---|' + '---|---:|' * len(rule['joint_ranges_of'])]
    for j, name in enumerate(report['joint_names']):
        cells = []
        for label in rule['joint_ranges_of']:
            entry = rule['m_bar'][label]
            low, high = entry['joint_ranges'][j]
            cells.append('—' if low is None else f'({_fmt(low)}, {_fmt(high)})')
            cells.append(f"{entry['m_bar'][j]:.3g}")
        lines.append(f'| {name} | ' + ' | '.join(cells) + ' |')
    lines += ['', '## Files', '']
    for name, path in report['files'].items():
        lines.append(f'- {name}: `{path}`')
    for name in report['figures']:
        lines += ['', f'![{name}]({report["figures"][name]})']
    check = report.get('file_check')
    if check:
        lines += ['', '## The written file, run offline', '',
                  f"`{report['files']['parameters']}` passes the configuration checker; run "
                  f"through the offline loop (the objects the nodes build) its nominal RMS after "
                  f"{report['settle_time_s']:g} s is at most {check['worst_rms']:.2e} rad and its "
                  f"peak torque {check['peak_ratio']:.2f} of the limit."]
    return '\n'.join(lines) + '\n'


def write_json(path: Path, data: dict) -> Path:
    path.write_text(json.dumps(to_json(data), indent=1, allow_nan=False) + '\n')
    return path
