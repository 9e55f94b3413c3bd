"""Performance and chattering metrics of one run (an :class:`~anat_control.analysis.trace.Trace`).

Every metric is per joint and JSON-ready: python floats in lists, ``None`` where a value is
undefined (never converged, no sliding variable, ...). All times are measured from the first
sample ``t[0]``, so a run rebuilt from a bag (whose clock does not start at 0) gives the same
numbers as the simulator.

Samples may be non-uniform in time (driver jitter): averages are time-weighted (trapezoid rule)
and the spectrum is taken after resampling onto a uniform grid.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..json_values import finite_or_none, to_json
from .trace import Trace

# Per-joint keys of :func:`compute`, in table order, with the short headers of format_table.
PER_JOINT_COLUMNS = {
    'rms_after': 'rms|e|',
    'max_after': 'max|e|',
    'convergence_time_s': 't_conv',
    'torque_tv_per_s': 'TV(tau)/s',
    'hf_power_share': 'hf_share',
    'peak_torque': 'max|tau|',
    'reaching_time_s': 't_reach',
    'reaching_bound_s': 'bound(20)',
    's0': '|S(0)|',
}


def compute(trace: Trace, settle_time: float = 5.0, band: float = 1e-2,
            hf_cutoff_hz: float = 10.0, switching_gain=None) -> dict:
    """Compute the tracking, chattering and reaching metrics of one run.

    Parameters
    ----------
    trace : Trace
        The run. ``S`` may be all-NaN (laws without a second order surface).
    settle_time : float
        Start of the steady-state window, in seconds from ``t[0]``.
    band : float
        Convergence band on ``|ε|`` (rad).
    hf_cutoff_hz : float
        Frequency above which torque power counts as chattering.
    switching_gain : array-like or float, optional
        The switching gains ``K_i`` of eq. (10), one per joint (a scalar is broadcast).
        Needed only for ``reaching_bound_s``.

    Returns
    -------
    dict
        Per-joint lists under the keys of :data:`PER_JOINT_COLUMNS`:

        - ``rms_after``, ``max_after``: RMS and max of ``|ε|`` over ``t ≥ settle_time``;
        - ``convergence_time_s``: first sample time after which ``|ε| < band`` until the end,
          ``None`` if the last sample is outside the band;
        - ``torque_tv_per_s``: total variation ``Σ|τ_{k+1} − τ_k|`` over the steady-state
          window divided by its duration;
        - ``hf_power_share``: share of the power of the mean-removed steady-state torque above
          ``hf_cutoff_hz`` (``None`` for a constant torque);
        - ``peak_torque``: max ``|τ|`` over the whole run;
        - ``reaching_time_s``: first sample at which ``S_i`` changes sign or is exactly 0;
        - ``reaching_bound_s``: the finite reaching time bound of eq. (20) with ``δ_i = 0``,
          ``|S_i(0)| / K_i``;
        - ``s0``: ``|S_i(0)|``.

        Plus the scalars ``settle_time_s``, ``band_rad``, ``hf_cutoff_hz``, ``n_samples``,
        ``duration_s``, the list ``joint_names`` and ``settings`` (``trace.settings``).

    Raises
    ------
    ValueError
        If fewer than two samples lie at or after ``settle_time``.
    """
    t = np.asarray(trace.t, dtype=float) - float(trace.t[0])
    tau = np.asarray(trace.tau, dtype=float)
    tracking = tracking_metrics(t, trace.eps, tau, settle_time)  # checks the window's length
    after = t >= settle_time
    abs_eps = np.abs(trace.eps)
    n = trace.n_joints
    t_after = t[after]

    result = {
        'rms_after': [finite_or_none(v) for v in tracking['rms_after']],
        'max_after': [finite_or_none(v) for v in tracking['max_after']],
        'convergence_time_s': [_convergence_time(t, abs_eps[:, i], band) for i in range(n)],
        'torque_tv_per_s': [finite_or_none(v) for v in tracking['torque_tv_per_s']],
        'hf_power_share': [_hf_power_share(t_after, tau[after, i], hf_cutoff_hz)
                           for i in range(n)],
        'peak_torque': [finite_or_none(v) for v in tracking['peak_torque']],
    }
    result.update(_reaching(t, np.asarray(trace.S, dtype=float), switching_gain))
    result.update({
        'settle_time_s': float(settle_time),
        'band_rad': float(band),
        'hf_cutoff_hz': float(hf_cutoff_hz),
        'n_samples': len(trace),
        'duration_s': float(t[-1]),
        # samples missing (Trace.gaps): the metrics above are over the samples there are
        'gaps': [{'from_s': start, 'to_s': end, 'length_s': end - start}
                 for _, start, end in trace.gaps()],
        'joint_names': list(trace.joint_names),
        'settings': trace.settings,
    })
    return result


def tracking_metrics(t, eps, tau, settle_time: float = 5.0) -> dict[str, np.ndarray]:
    """RMS and max of |ε| and the torque's total variation per second over t ≥ settle_time,
    and the peak |τ| over the whole run: one array per joint each (the definitions of
    :func:`compute`, which these four of its keys are, and of
    :class:`anat_control.sim.montecarlo.RunMetrics`).

    Parameters
    ----------
    t : array (K,)
        Sample times (s); the window is ``t − t[0] ≥ settle_time``.
    eps, tau : arrays (K, n)
        Tracking error and torque per sample.
    settle_time : float
        Start of the window (s from ``t[0]``).

    Returns
    -------
    dict
        ``rms_after``, ``max_after``, ``torque_tv_per_s``, ``peak_torque``: arrays (n,), NaN
        where a sample is NaN (``peak_torque`` ignores NaN samples).

    Raises
    ------
    ValueError
        If fewer than two samples lie in the window.

    Notes
    -----
    The sums run sample after sample (a cumulative sum, not numpy's pairwise sum), the order
    in which the compiled Monte-Carlo loop accumulates them, so that both give the same bits.
    The mean square is time-weighted (trapezoid rule), so jittered sampling does not bias it.
    """
    t = np.asarray(t, dtype=float)
    t = t - t[0]
    after = t >= settle_time
    if np.count_nonzero(after) < 2:
        raise ValueError(
            f'trace too short for metrics: it lasts {t[-1]:.3g} s and needs at least two '
            f'samples at or after settle_time={settle_time:g} s')
    eps, tau = np.asarray(eps, dtype=float), np.asarray(tau, dtype=float)
    t_after = t[after]
    window = t_after[-1] - t_after[0]
    e2 = np.abs(eps[after]) ** 2
    area = np.cumsum(0.5 * (e2[1:] + e2[:-1]) * np.diff(t_after)[:, None], axis=0)[-1]
    variation = np.cumsum(np.abs(np.diff(tau[after], axis=0)), axis=0)[-1]
    return {'rms_after': np.sqrt(area / window),
            'max_after': np.max(np.abs(eps[after]), axis=0),
            'torque_tv_per_s': variation / window,
            'peak_torque': np.nanmax(np.abs(tau), axis=0)}


def _convergence_time(t: np.ndarray, abs_eps: np.ndarray, band: float) -> float | None:
    outside = np.flatnonzero(~(abs_eps < band))  # NaN counts as outside
    if outside.size == 0:
        return float(t[0])
    last_out = outside[-1]
    return None if last_out == t.size - 1 else float(t[last_out + 1])


def _hf_power_share(t: np.ndarray, tau: np.ndarray, cutoff_hz: float) -> float | None:
    # The FFT needs a uniform grid: resample at the median period, which jitter barely moves.
    dt = float(np.median(np.diff(t)))
    grid = t[0] + dt * np.arange(int(np.floor((t[-1] - t[0]) / dt + 1e-9)) + 1)
    x = np.interp(grid, t, tau)
    x = x - x.mean()
    # A Hann window keeps the leakage of the large, slow tracking torque (not periodic in the
    # window) from being counted as chattering; a ratio of powers does not need its scaling.
    power = np.abs(np.fft.rfft(x * np.hanning(x.size))) ** 2
    freqs = np.fft.rfftfreq(x.size, dt)
    total = power.sum()
    if not total > 0:
        return None
    return float(power[freqs > cutoff_hz].sum() / total)


def _reaching(t: np.ndarray, S: np.ndarray, switching_gain) -> dict:
    """Reaching time of each S_i, |S_i(0)| and the bound of eq. (20) with δ_i = 0."""
    n = S.shape[1]
    gains = None if switching_gain is None else np.broadcast_to(
        np.asarray(switching_gain, dtype=float), (n,))
    times, bounds, s0 = [], [], []
    for i in range(n):
        column = S[:, i]
        if not np.isfinite(column[0]):
            times.append(None)
            bounds.append(None)
            s0.append(None)
            continue
        finite = np.isfinite(column)
        signs = np.sign(column[finite])
        # Reached at the first exact zero or the first sample whose sign differs from S(0).
        hits = np.flatnonzero((signs == 0) | (signs != signs[0]))
        times.append(float(t[finite][hits[0]]) if hits.size else None)
        s0.append(float(abs(column[0])))
        bounds.append(None if gains is None else finite_or_none(abs(column[0]) / gains[i]))
    return {'reaching_time_s': times, 'reaching_bound_s': bounds, 's0': s0}


#: The unit of each column of :func:`format_table` (a second header line).
COLUMN_UNITS = {
    'rms_after': 'rad', 'max_after': 'rad', 'convergence_time_s': 's',
    'torque_tv_per_s': 'N·m/s', 'hf_power_share': '1', 'peak_torque': 'N·m',
    'reaching_time_s': 's', 'reaching_bound_s': 's', 's0': 'rad/s²',
}
#: Columns that apply only to a law with a second-order surface S leaving S(0) ≠ 0.
REACHING_COLUMNS = ('reaching_time_s', 'reaching_bound_s')


def format_table(results: dict[str, dict]) -> str:
    """Plain-text table of :func:`compute` results, one row per (law, joint).

    Parameters
    ----------
    results : dict
        ``{law: compute(...)}``.

    Returns
    -------
    str
        Aligned columns under a line of units, numbers as ``1.23e-04``; a blank cell where a
        figure does not apply (no surface S for the law; the reaching time and its bound when
        S starts on the surface, S(0) = 0, as NTSOSM-TDE's zero_s0 start does by design,
        docs/offline.md), ``never`` for a convergence time never reached.
    """
    header = ['law', 'joint', *PER_JOINT_COLUMNS.values()]
    units = ['', '', *(f'[{COLUMN_UNITS[key]}]' for key in PER_JOINT_COLUMNS)]
    rows = []
    for law, metrics in results.items():
        n = len(metrics['rms_after'])
        names = metrics.get('joint_names') or [f'j{i + 1}' for i in range(n)]
        for i in range(n):
            rows.append([law, str(names[i]),
                         *(_cell(metrics, key, i) for key in PER_JOINT_COLUMNS)])
    widths = [max(len(row[c]) for row in [header, units, *rows]) for c in range(len(header))]
    text_columns = 2  # law and joint read better left-aligned, numbers right-aligned
    lines = ['  '.join(cell.ljust(w) if c < text_columns else cell.rjust(w)
                       for c, (cell, w) in enumerate(zip(row, widths, strict=True)))
             for row in [header, units, *rows]]
    lines.insert(2, '  '.join('-' * w for w in widths))
    return '\n'.join(lines)


def _cell(metrics: dict, key: str, joint: int) -> str:
    value = metrics[key][joint]
    if key in REACHING_COLUMNS:
        s0 = metrics['s0'][joint]
        if s0 is None or s0 == 0:  # no surface, or S starts on it: nothing to reach
            return ''
    if value is None:
        return 'never' if key == 'convergence_time_s' else ''
    return f'{value:.2e}'


def write_json(path, results: dict[str, dict], extra: dict | None = None) -> Path:
    """Write ``{law: metrics, **extra}`` as strict JSON.

    Parameters
    ----------
    path : str or Path
        Output file (usually ``metrics.json``).
    results : dict
        ``{law: compute(...)}``; each entry already carries its ``settings``.
    extra : dict, optional
        More top-level entries (scenario, versions, ...); must not reuse a law name.

    Returns
    -------
    Path
        The file written. numpy scalars and arrays become floats and lists, NaN and inf null.
    """
    extra = extra or {}
    clash = set(extra) & set(results)
    if clash:
        raise ValueError(f'extra keys {sorted(clash)} collide with law names')
    path = Path(path)
    with path.open('w') as f:
        json.dump(to_json({**results, **extra}), f, indent=2, allow_nan=False)
        f.write('\n')
    return path

