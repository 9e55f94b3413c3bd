"""PNG figures of recorded runs, in the style of the paper's Figs. 2 and 4-9.

One panel per joint: a column of panels for up to :data:`ONE_COLUMN_JOINTS` joints, two
columns of shorter panels beyond (a 6- or 7-joint arm stays readable on one page). Every
function writes one file and closes its figure, also when saving fails, so batch runs do not
leak memory. The Agg backend is forced: figures are made on
headless machines and in tests.
"""
from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402  (after use('Agg') on purpose)
import numpy as np  # noqa: E402

from .trace import Trace  # noqa: E402

DPI = 110
STEADY_STATE_S = 5.0  # zoom window of plot_error starts here, as metrics' default settle_time
TRANSIENT_S = 1.5     # the transient zoom: the first seconds, where the error converges
LAW_LABELS = {'ntsosm': 'NTSOSM-TDE', 'smc': 'SMC-TDE', 'tdc': 'TDC', 'sta': 'STA-TDE'}
ONE_COLUMN_JOINTS = 4  # beyond this, panels get shorter and one-panel figures use 2 columns
CHATTER_RATIO = 3.0   # a law whose torque varies this many times more than the calmest one
                      # is drawn translucent, under the others (plot_comparison)
SIGMA_UNIT, S_UNIT = 'rad/s', 'rad/s²'  # σ = ε̇ + λ1 ε + ..., S = σ̇ + λ3 σ


def _row_height(n_rows: int) -> float:
    return 2.2 if n_rows <= ONE_COLUMN_JOINTS else 1.55


def _figure_legend(fig, axes) -> None:
    """One legend for the figure, under its title, outside every panel (each label once)."""
    handles, labels = [], []
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
            if label not in labels:
                handles.append(handle)
                labels.append(label)
    if handles:
        fig.legend(handles, labels, loc='upper center', ncol=_legend_columns(fig, labels),
                   bbox_to_anchor=(0.5, 1.0 - 0.3 / fig.get_size_inches()[1]),
                   fontsize='small', frameon=False)


def _legend_columns(fig, labels) -> int:
    """As many legend entries per row as fit the figure's width (about 14 characters an
    inch at the small font, and the marker's width)."""
    width_chars = 14 * fig.get_size_inches()[0]
    per_entry = max(len(label) for label in labels) + 8
    return max(1, min(len(labels), int(width_chars // per_entry)))


def _legend_rows(fig, axes) -> int:
    labels = list(dict.fromkeys(label for ax in axes
                                for label in ax.get_legend_handles_labels()[1]))
    return -(-len(labels) // _legend_columns(fig, labels)) if labels else 0


def _finish(fig, axes, path, title: str) -> None:
    """Title, the figure legend above the panels, grids; save."""
    for ax in axes:
        ax.grid(True, alpha=0.3)
    rows = _legend_rows(fig, axes)
    fig.suptitle(title, y=0.995)
    _figure_legend(fig, axes)
    height = fig.get_size_inches()[1]
    # tight_layout keeps the title's room itself; the legend under it needs its own rows
    top = 1.0 - 0.22 * rows / height
    fig.tight_layout(rect=(0.0, 0.0, 1.0, top))
    fig.savefig(path, dpi=DPI)


@contextmanager
def _figure(path, n_rows: int, n_cols: int = 1, title: str = '', time_axis: bool = True,
            share_x: bool = True):
    """Yield an (n_rows, n_cols) grid of axes; save it to path and always close it.

    With time_axis, the rows of a column share their x axis (unless ``share_x`` is false:
    columns of different windows) and the bottom row is labelled t. The labelled curves make
    one legend above the panels.
    """
    fig, axes = plt.subplots(n_rows, n_cols, squeeze=False,
                             sharex='col' if time_axis and share_x else False,
                             figsize=(6.0 + 3.5 * (n_cols - 1),
                                      1.3 + _row_height(n_rows) * n_rows))
    try:
        yield axes
        if time_axis:
            for ax in axes[-1]:
                ax.set_xlabel('t (s)')
        _finish(fig, list(axes.flat), path, title)
    finally:
        plt.close(fig)


@contextmanager
def _joint_panels(path, n_joints: int, title: str, zoom: bool = False):
    """Yield one time-axis panel per joint: a column, or two columns for many joints; with
    ``zoom`` each joint gets a second panel beside it, its transient (``(panel, zoom)``)."""
    per_joint = 2 if zoom else 1
    if n_joints <= ONE_COLUMN_JOINTS:
        with _figure(path, n_joints, per_joint, title=title) as axes:
            yield [tuple(row) if zoom else row[0] for row in axes]
        return
    rows = -(-n_joints // 2)
    fig, axes = plt.subplots(rows, 2 * per_joint, squeeze=False, sharex='col',
                             figsize=(11.0 + 5.0 * (per_joint - 1),
                                      1.3 + _row_height(rows) * rows))
    try:
        cells = [(i % rows, (i // rows) * per_joint) for i in range(n_joints)]
        panels = [tuple(axes[r, c + k] for k in range(per_joint)) if zoom else axes[r, c]
                  for r, c in cells]
        yield panels
        for extra in range(n_joints, 2 * rows):  # an odd count leaves one panel empty
            for k in range(per_joint):
                axes[extra % rows, (extra // rows) * per_joint + k].set_visible(False)
        for col in range(2):
            last = min(n_joints, (col + 1) * rows) - 1
            for ax in (panels[last] if zoom else (panels[last],)):
                ax.set_xlabel('t (s)')
                ax.xaxis.set_tick_params(labelbottom=True)
        _finish(fig, [ax for ax in axes.flat if ax.get_visible()], path, title)
    finally:
        plt.close(fig)


def _label(trace: Trace) -> str:
    return LAW_LABELS.get(trace.law, trace.law)


def _title(trace: Trace, what: str, context: str = '') -> str:
    """``NTSOSM-TDE on anat3, scenario paper: joint tracking``: law, arm and scenario."""
    return f'{_label(trace)}{" on " + context if context else ""}: {what}'


def _time(trace: Trace) -> np.ndarray:
    return np.asarray(trace.t, dtype=float)


def _transient(ax, t: np.ndarray, title: bool = True) -> None:
    """The transient zoom: the first TRANSIENT_S of the run (all of a shorter one)."""
    ax.set_xlim(t[0], min(t[-1], t[0] + TRANSIENT_S))
    if title:
        ax.set_title(f'first {TRANSIENT_S:g} s (zoom)', fontsize='small')


def _autoscale_y(ax, t: np.ndarray, values: np.ndarray, lo: float, hi: float) -> None:
    """y limits from the samples inside the x window [lo, hi] (matplotlib uses them all)."""
    inside = (t >= lo) & (t <= hi)
    data = np.asarray(values, dtype=float)[inside]
    data = data[np.isfinite(data)]
    if data.size:
        low, high = float(data.min()), float(data.max())
        pad = 0.05 * (high - low) or 1e-9
        ax.set_ylim(low - pad, high + pad)


def _broken(trace: Trace, t: np.ndarray, values: np.ndarray):
    """``(t, values)`` with a NaN after the first sample of each gap (Trace.gaps): the line
    stops there instead of joining the samples on either side."""
    gaps = [k for k, _, _ in trace.gaps()] if t.shape[0] == len(trace) else []
    if not gaps:
        return t, values
    at = np.asarray(gaps) + 1
    return np.insert(t, at, np.nan), np.insert(np.asarray(values, dtype=float), at, np.nan,
                                               axis=0)


def _shade_gaps(trace: Trace, ax) -> None:
    """Shade the intervals with no sample (a cut link, a stalled node)."""
    for i, (_, start, end) in enumerate(trace.gaps()):
        ax.axvspan(start, end, color='0.85', zorder=0,
                   label='no samples' if i == 0 else None)


def plot_tracking(trace: Trace, path, context: str = '') -> Path:
    """Joint positions q and references q_d against time (paper Figs. 4 and 7), the whole
    run and, beside it, the transient."""
    t = _time(trace)
    with _joint_panels(path, trace.n_joints, _title(trace, 'joint tracking', context),
                       zoom=True) as panels:
        for i, name in enumerate(trace.joint_names):
            for k, ax in enumerate(panels[i]):
                ax.plot(*_broken(trace, t, trace.q_d[:, i]), 'k--', lw=1.2,
                        label='reference $q_d$')
                ax.plot(*_broken(trace, t, trace.q[:, i]), lw=1.2, label='position $q$')
                _shade_gaps(trace, ax)
                ax.set_ylabel(f'{name} (rad)')
                if k == 1:
                    _transient(ax, t, title=i == 0)
                    _autoscale_y(ax, t, np.column_stack([trace.q[:, i], trace.q_d[:, i]]),
                                 t[0], t[0] + TRANSIENT_S)
    return Path(path)


def plot_error(trace: Trace, path, context: str = '') -> Path:
    """Tracking error ε against time: whole run, the transient, and the steady state (paper
    Figs. 5 and 8)."""
    t = _time(trace)
    steady = t >= t[0] + STEADY_STATE_S
    n_cols = 3 if np.count_nonzero(steady) > 1 else 2
    with _figure(path, trace.n_joints, n_cols, title=_title(trace, 'tracking error', context),
                 share_x=False) as axes:
        for i, name in enumerate(trace.joint_names):
            axes[i, 0].plot(*_broken(trace, t, trace.eps[:, i]), lw=1.0)
            _shade_gaps(trace, axes[i, 0])
            axes[i, 0].set_ylabel(f'ε {name} (rad)')
            axes[i, 1].plot(*_broken(trace, t, trace.eps[:, i]), lw=1.0)
            _transient(axes[i, 1], t, title=i == 0)
            _autoscale_y(axes[i, 1], t, trace.eps[:, i], t[0], t[0] + TRANSIENT_S)
            if n_cols == 3:
                axes[i, 2].plot(t[steady], trace.eps[steady, i], lw=1.0)
            for ax in axes[i, 1:]:
                ax.set_ylabel(f'ε {name} (rad)')
        axes[0, 0].set_title('whole run', fontsize='small')
        if n_cols == 3:
            axes[0, 2].set_title(f't ≥ {STEADY_STATE_S:g} s (zoom)', fontsize='small')
    return Path(path)


def plot_torque(trace: Trace, path, context: str = '') -> Path:
    """Control torque τ against time (paper Figs. 6 and 9), the whole run and the transient."""
    t = _time(trace)
    with _joint_panels(path, trace.n_joints, _title(trace, 'control torque', context),
                       zoom=True) as panels:
        for i, name in enumerate(trace.joint_names):
            for k, ax in enumerate(panels[i]):
                ax.plot(*_broken(trace, t, trace.tau[:, i]), lw=0.8)
                _shade_gaps(trace, ax)
                ax.set_ylabel(f'τ {name} (N·m)')
                if k == 1:
                    _transient(ax, t, title=i == 0)
                    _autoscale_y(ax, t, trace.tau[:, i], t[0], t[0] + TRANSIENT_S)
    return Path(path)


def plot_sliding(trace: Trace, path, context: str = '') -> Path | None:
    """Sliding variables σ (eq. 4) and S (eq. 9) against time over the transient, where they
    act (the largest |value| after it is given per panel); None (no file) if both are NaN."""
    curves = [('σ', SIGMA_UNIT, trace.sigma), ('S', S_UNIT, trace.S)]
    curves = [curve for curve in curves if np.isfinite(curve[2]).any()]
    if not curves:
        return None
    t = _time(trace)
    later = t > t[0] + TRANSIENT_S
    with _figure(path, trace.n_joints, len(curves),
                 title=_title(trace, f'sliding variables, first {TRANSIENT_S:g} s', context)
                 ) as axes:
        for col, (symbol, unit, values) in enumerate(curves):
            equation = 4 if symbol == 'σ' else 9
            for i, name in enumerate(trace.joint_names):
                ax = axes[i, col]
                ax.plot(*_broken(trace, t, values[:, i]), lw=0.8)
                ax.axhline(0.0, color='k', lw=0.6)
                ax.set_xlim(t[0], min(t[-1], t[0] + TRANSIENT_S))
                _autoscale_y(ax, t, values[:, i], t[0], t[0] + TRANSIENT_S)
                ax.set_ylabel(f'{symbol} {name} ({unit})')
                note = f'{symbol} (eq. {equation})' if i == 0 else ''
                if later.any():  # the rest of the run, in words (above the panel, not on it)
                    after = np.nanmax(np.abs(values[later, i]))
                    note += (', ' if note else '') + \
                        f'after {TRANSIENT_S:g} s: max |{symbol}| = {after:.2g} {unit}'
                ax.set_title(note, fontsize='x-small')
    return Path(path)


def surface_velocity(eps: np.ndarray, t: float, lam1: float, lam2: float, alpha: float,
                     beta: float) -> np.ndarray:
    """ε̇ on the surface σ = 0 of eq. (4) for one joint: −λ1 ε − λ2 e^{−βt} |ε|^{−2α} ε.

    For a single joint εᵀε = ε², so (εᵀε)^{−α} ε = sign(ε) |ε|^{1−2α}, finite at 0 for α < 1/2.
    """
    with np.errstate(divide='ignore', invalid='ignore'):
        terminal = np.sign(eps) * np.abs(eps) ** (1.0 - 2.0 * alpha)
    return -lam1 * eps - lam2 * np.exp(-beta * t) * terminal


def plot_phase_plane(trace: Trace, path, lam1, lam2, alpha: float, beta: float,
                     later_time: float | None = None, context: str = '') -> Path:
    """Phase plane ε̇ against ε per joint, with the surface σ = 0 (like the paper's Fig. 2).

    Parameters
    ----------
    lam1, lam2 : float or sequence of float
        Diagonals of λ1 and λ2 (a scalar applies to every joint).
    alpha, beta : float
        Exponents of eq. (4).
    later_time : float, optional
        Second time at which the surface is drawn (s from t[0]); default ``1/β``, when the
        terminal term has decayed by e, or the end of the run if that comes first.
    """
    n = trace.n_joints
    lam1 = np.broadcast_to(np.asarray(lam1, dtype=float), (n,))
    lam2 = np.broadcast_to(np.asarray(lam2, dtype=float), (n,))
    duration = float(trace.t[-1] - trace.t[0])
    if later_time is None:
        later_time = min(1.0 / beta, duration) if beta > 0 else duration
    eps, deps = trace.eps, trace.dq - trace.dq_d
    with _figure(path, n, title=_title(trace, 'phase plane', context),
                 time_axis=False) as axes:
        for i, name in enumerate(trace.joint_names):
            ax = axes[i, 0]
            ax.plot(eps[:, i], deps[:, i], lw=1.0, label='trajectory')
            ax.plot(eps[0, i], deps[0, i], 'o', ms=5, label='start')
            reach = 1.1 * max(float(np.nanmax(np.abs(eps[:, i]))), 1e-6)
            grid = np.linspace(-reach, reach, 400)  # even count: never exactly 0
            for when, style in ((0.0, 'k--'), (later_time, 'k:')):
                ax.plot(grid, surface_velocity(grid, when, lam1[i], lam2[i], alpha, beta),
                        style, lw=1.0, label=f'surface σ = 0 at t = {when:.3g} s')
            ax.set_ylabel(f'dε/dt {name} (rad/s)')
            ax.set_xlabel(f'ε {name} (rad)')
    return Path(path)


def plot_comparison(traces: dict[str, Trace], path, context: str = '') -> Path:
    """Tracking error (left) and torque (right) of every law on shared axes, per joint.

    A law whose torque chatters (total variation CHATTER_RATIO times the calmest law's or
    more, SMC-TDE's band) is drawn first, under the others and translucent, so the smooth
    torques stay visible; the others keep their order, earlier ones on top.
    """
    first = next(iter(traces.values()))
    variation = {law: float(np.nansum(np.abs(np.diff(trace.tau, axis=0))))
                 for law, trace in traces.items()}
    calmest = max(min(variation.values()), 1e-12)
    chattering = {law for law, tv in variation.items() if tv >= CHATTER_RATIO * calmest}
    title = f'Control laws compared{" on " + context if context else ""}'
    with _figure(path, first.n_joints, 2, title=title) as axes:
        for rank, (law, trace) in enumerate(traces.items()):
            noisy = law in chattering
            style = {'lw': 0.6 if noisy else 0.9, 'alpha': 0.35 if noisy else 0.9,
                     'zorder': 1 if noisy else 2 + len(traces) - rank,
                     'label': _label(trace) + (' (chattering, translucent)' if noisy else '')}
            t = _time(trace)
            for i in range(first.n_joints):
                axes[i, 0].plot(*_broken(trace, t, trace.eps[:, i]), **style)
                axes[i, 1].plot(*_broken(trace, t, trace.tau[:, i]), **style)
        for i, name in enumerate(first.joint_names):
            axes[i, 0].set_ylabel(f'ε {name} (rad)')
            axes[i, 1].set_ylabel(f'τ {name} (N·m)')
        axes[0, 0].set_title('tracking error', fontsize='small')
        axes[0, 1].set_title('control torque', fontsize='small')
    return Path(path)


PHASE_GAIN_KEYS = ('lam1', 'lam2', 'alpha', 'beta')


def write_all(traces: dict[str, Trace], out_dir, gains: dict | None = None,
              context: str = '') -> list[Path]:
    """Write every figure of every law into out_dir and return the paths written.

    Per law: ``<law>_tracking.png``, ``<law>_error.png``, ``<law>_torque.png``,
    ``<law>_sliding.png`` (when S exists) and, for ``ntsosm`` only, ``<law>_phase.png``
    from the gains ``lam1, lam2, alpha, beta`` of ``gains`` or else
    ``trace.settings['gains']`` (skipped when neither is given). ``comparison.png`` when
    there is more than one law. ``context`` (the arm and the scenario, e.g. ``anat3,
    scenario paper``) goes into every title.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for law, trace in traces.items():
        written.append(plot_tracking(trace, out_dir / f'{law}_tracking.png', context))
        written.append(plot_error(trace, out_dir / f'{law}_error.png', context))
        written.append(plot_torque(trace, out_dir / f'{law}_torque.png', context))
        if np.isfinite(trace.S).any():
            written.append(plot_sliding(trace, out_dir / f'{law}_sliding.png', context))
        surface_gains = gains if gains is not None else trace.settings.get('gains')
        if law == 'ntsosm' and surface_gains is not None:
            missing = [key for key in PHASE_GAIN_KEYS if key not in surface_gains]
            if missing:
                raise KeyError(f'phase plane needs gains {missing}')
            written.append(plot_phase_plane(
                trace, out_dir / f'{law}_phase.png',
                *(surface_gains[key] for key in PHASE_GAIN_KEYS), context=context))
    if len(traces) > 1:
        written.append(plot_comparison(traces, out_dir / 'comparison.png', context))
    return written
