"""Figures: every expected PNG is written, is a real image, and no figure stays open."""
from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pytest

from anat_control.analysis import figures
from anat_control.analysis.trace import Trace

pytestmark = pytest.mark.unit

PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'
GAINS = {'lam1': [5.0, 5.0, 5.0], 'lam2': 2.0, 'alpha': 0.25, 'beta': 0.4}


def synthetic_run(law: str, duration=8.0, dt=0.01, settings=None, n_joints=3) -> Trace:
    """An n-joint run converging like e^{-2t}, with a chattering torque for smc."""
    t = np.arange(int(round(duration / dt)) + 1) * dt
    amplitude = np.resize([0.5, 0.4, 0.3], n_joints)
    q_d = amplitude * np.sin(t)[:, None]
    dq_d = amplitude * np.cos(t)[:, None]
    eps0 = np.resize([0.15, -0.1, 0.1], n_joints)
    eps = eps0 * np.exp(-2 * t)[:, None]
    deps = -2 * eps
    tau = 2.0 * np.sin(t)[:, None] + np.resize([0.0, 3.0, 1.0], n_joints)
    nan = np.full_like(q_d, np.nan)
    sigma, S = nan, nan
    if law == 'smc':
        tau = tau + 0.3 * np.sign(np.sin(2 * np.pi * 40 * t))[:, None]
        sigma = deps + 5 * eps
    if law == 'ntsosm':
        sigma = deps + 5 * eps
        S = np.exp(-3 * t)[:, None] * eps0
    return Trace(t=t, q=q_d + eps, dq=dq_d + deps, q_d=q_d, dq_d=dq_d, tau=tau, sigma=sigma,
                 S=S, h_hat=nan, joint_names=[f'joint{i + 1}' for i in range(n_joints)], law=law,
                 settings=settings or {})


def assert_png(path):
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE, path
    assert len(data) > 10_000, f'{path} is suspiciously small ({len(data)} bytes)'


@pytest.fixture(scope='module')
def three_laws(tmp_path_factory):
    """One write_all of three laws' runs, shared by the tests that read what it wrote: the
    directory, the paths returned and what each saved figure held (:func:`_record_saved`)."""
    out = tmp_path_factory.mktemp('figs')
    with pytest.MonkeyPatch.context() as monkeypatch:
        saved = _record_saved(monkeypatch)
        traces = {law: synthetic_run(law) for law in ('ntsosm', 'smc', 'tdc')}
        paths = figures.write_all(traces, out, gains=GAINS, context='anat3, scenario paper')
    return {'traces': traces, 'out': out, 'paths': paths, 'saved': saved,
            'open_after': plt.get_fignums()}


@pytest.mark.slow
def test_write_all_writes_every_figure_and_closes_them(three_laws):
    traces, out, paths = three_laws['traces'], three_laws['out'], three_laws['paths']
    expected = {f'{law}_{kind}.png' for law in traces for kind in ('tracking', 'error', 'torque')}
    expected |= {'ntsosm_sliding.png', 'ntsosm_phase.png', 'comparison.png'}
    assert {p.name for p in paths} == expected
    assert sorted(p.name for p in out.iterdir()) == sorted(expected)
    for path in paths:
        assert_png(path)
    assert three_laws['open_after'] == []


@pytest.mark.parametrize('n_joints', [1, 7])  # one panel; the Panda's seven
@pytest.mark.slow
def test_any_number_of_joints_gets_one_panel_each(tmp_path, n_joints):
    traces = {law: synthetic_run(law, n_joints=n_joints) for law in ('ntsosm', 'smc')}
    paths = figures.write_all(traces, tmp_path, gains={**GAINS, 'lam1': 5.0})
    for path in paths:
        assert_png(path)
    # Every joint's name labels its own panel, however the panels are laid out.
    for kind in ('tracking', 'torque'):
        with figures._joint_panels(tmp_path / f'probe_{kind}.png', n_joints, 'probe') as panels:
            assert len(panels) == n_joints
            assert len({id(ax) for ax in panels}) == n_joints
    assert plt.get_fignums() == []


@pytest.mark.slow
def test_single_law_takes_phase_gains_from_settings_and_has_no_comparison(tmp_path):
    traces = {'ntsosm': synthetic_run('ntsosm', settings={'gains': {**GAINS, 'K': 2.0}})}
    names = {p.name for p in figures.write_all(traces, tmp_path)}
    assert names == {'ntsosm_tracking.png', 'ntsosm_error.png', 'ntsosm_torque.png',
                     'ntsosm_sliding.png', 'ntsosm_phase.png'}
    assert plt.get_fignums() == []


@pytest.mark.slow
def test_phase_plane_is_skipped_without_gains_and_rejects_incomplete_gains(tmp_path):
    traces = {'ntsosm': synthetic_run('ntsosm')}
    assert 'ntsosm_phase.png' not in {p.name for p in figures.write_all(traces, tmp_path)}
    with pytest.raises(KeyError, match='beta'):
        figures.write_all(traces, tmp_path, gains={'lam1': 5, 'lam2': 2, 'alpha': 0.25})
    assert plt.get_fignums() == []


@pytest.mark.slow
def test_plot_sliding_skips_a_law_without_sliding_variables(tmp_path):
    path = tmp_path / 'tdc_sliding.png'
    assert figures.plot_sliding(synthetic_run('tdc'), path) is None
    assert not path.exists()
    assert_png(figures.plot_sliding(synthetic_run('smc'), tmp_path / 'smc_sliding.png'))
    assert plt.get_fignums() == []


@pytest.mark.slow
def test_short_run_without_steady_state_still_plots(tmp_path):
    assert_png(figures.plot_error(synthetic_run('ntsosm', duration=3.0), tmp_path / 'e.png'))
    assert plt.get_fignums() == []


@pytest.mark.slow
def test_figure_is_closed_when_saving_fails(tmp_path):
    with pytest.raises(FileNotFoundError):
        figures.plot_torque(synthetic_run('smc'), tmp_path / 'missing_dir' / 'torque.png')
    assert plt.get_fignums() == []


def test_surface_velocity_is_the_scalar_form_of_eq_4():
    eps = np.array([-0.2, -0.01, 0.0, 0.04])
    alpha, beta, lam1, lam2, t = 0.25, 0.4, 5.0, 2.0, 1.5
    expected = -lam1 * eps - lam2 * np.exp(-beta * t) * np.sign(eps) * np.sqrt(np.abs(eps))
    got = figures.surface_velocity(eps, t, lam1, lam2, alpha, beta)
    np.testing.assert_allclose(got, expected)
    # Far in time the terminal term has decayed: the surface is the linear one.
    np.testing.assert_allclose(figures.surface_velocity(eps, 100.0, lam1, lam2, alpha, beta),
                               -lam1 * eps, atol=1e-12)


def drop_samples(trace: Trace, start_s: float, end_s: float) -> Trace:
    """The trace without its samples in [start_s, end_s): what a cut link leaves in a bag."""
    keep = (trace.t < start_s) | (trace.t >= end_s)
    fields = ('t', 'q', 'dq', 'q_d', 'dq_d', 'tau', 'sigma', 'S', 'h_hat')
    return Trace(**{name: getattr(trace, name)[keep] for name in fields},
                 joint_names=trace.joint_names, law=trace.law, settings=trace.settings)


@pytest.mark.slow
def test_a_gap_in_the_samples_is_listed_and_drawn_as_a_gap(tmp_path):
    from anat_control.analysis import metrics

    whole = synthetic_run('ntsosm')
    assert whole.gaps() == []
    cut = drop_samples(whole, 3.0, 4.0)
    [(k, start, end)] = cut.gaps()
    assert cut.t[k] == start and start == pytest.approx(2.99) and end == pytest.approx(4.0)
    found = metrics.compute(cut)['gaps']
    assert found == [{'from_s': start, 'to_s': end, 'length_s': end - start}]
    # the line stops at the gap: a NaN after its first sample, nothing interpolated
    t, values = figures._broken(cut, cut.t, cut.tau[:, 0])
    assert np.isnan(t[k + 1]) and np.isnan(values[k + 1]) and t.size == cut.t.size + 1
    np.testing.assert_array_equal(values[k + 2:], cut.tau[k + 1:, 0])
    assert_png(figures.plot_torque(cut, tmp_path / 'torque.png'))
    assert_png(figures.plot_tracking(cut, tmp_path / 'tracking.png'))
    assert plt.get_fignums() == []


def _record_saved(monkeypatch) -> list[dict]:
    """What each figure saved holds: its title, its axes' labels and legends."""
    import matplotlib.figure

    saved = []
    original = matplotlib.figure.Figure.savefig

    def savefig(fig, path, *args, **kwargs):
        axes = [ax for ax in fig.axes if ax.get_visible()]
        saved.append({
            'path': str(path), 'title': fig._suptitle.get_text() if fig._suptitle else '',
            'figure_legends': len(fig.legends),
            'axes': [{'y': ax.get_ylabel(), 'x': ax.get_xlabel(), 'title': ax.get_title(),
                      'legend': ax.get_legend() is not None,
                      'xlim': ax.get_xlim()} for ax in axes]})
        return original(fig, path, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, 'savefig', savefig)
    return saved


@pytest.mark.slow
def test_figures_say_arm_law_and_scenario_with_units_and_legends_outside(three_laws):
    saved = three_laws['saved']
    assert len(saved) == 12
    for figure in saved:
        name = figure['path'].rsplit('/', 1)[-1]
        assert 'anat3, scenario paper' in figure['title'], name
        if not name.startswith('comparison'):
            law = name.split('_')[0]
            assert figures.LAW_LABELS[law] in figure['title'], name
        for ax in figure['axes']:
            # a unit on every y axis: "(rad)", "(N·m)", "(rad/s)", "(rad/s²)"
            assert ax['y'].endswith(')') and '(' in ax['y'], (name, ax['y'])
            assert not ax['legend'], f'{name}: a legend inside a panel'
        assert any(ax['x'] for ax in figure['axes']), name
        if name.endswith(('tracking.png', 'phase.png', 'comparison.png')):
            assert figure['figure_legends'] == 1, name
    # a zoom of the transient beside the whole run
    tracking = next(f for f in saved if f['path'].endswith('ntsosm_tracking.png'))
    assert tracking['axes'][1]['xlim'][1] <= figures.TRANSIENT_S + 1e-9
    assert 'first' in tracking['axes'][1]['title']


@pytest.mark.slow
def test_the_chattering_law_is_drawn_under_the_others_and_translucent(tmp_path, monkeypatch):
    import matplotlib.axes

    lines = []
    original = matplotlib.axes.Axes.plot

    def plot(ax, *args, **kwargs):
        lines.append(kwargs)
        return original(ax, *args, **kwargs)

    monkeypatch.setattr(matplotlib.axes.Axes, 'plot', plot)
    traces = {law: synthetic_run(law) for law in ('ntsosm', 'smc', 'tdc')}
    figures.plot_comparison(traces, tmp_path / 'comparison.png')
    smc = [k for k in lines if k['label'].startswith('SMC-TDE')]
    others = [k for k in lines if not k['label'].startswith('SMC-TDE')]
    assert smc and all(k['alpha'] < 0.5 for k in smc)
    assert max(k['zorder'] for k in smc) < min(k['zorder'] for k in others)


@pytest.mark.slow
def test_lab_figures_have_titles_and_labelled_colour_bars(tmp_path, monkeypatch):
    from anat_control.tuning import report, robustness
    from anat_control.tuning.engine import Engine

    saved = _record_saved(monkeypatch)
    history = [{'cost': c, 'stage': s} for c, s in ((5.0, 'start'), (2.0, 'stage 1'),
                                                     (1.5, 'stage 1'), (3e3, 'stage 2'))]
    report.search_figure(history, 1e3, tmp_path / 'search.png', title='panda: tuning search')
    search = saved[-1]
    assert 'panda' in search['axes'][0]['title'] and 'cost' in search['axes'][0]['title']
    result = robustness.robustness_maps('anat3', robustness.Budget(
        name='tiny', axes={'payload': (0.0, 1.0), 'friction': (0.0, 1.0),
                           'noise': (0.0, 1.0), 'rate': (100.0, 200.0)},
        duration=5.5, chunk=4), engine=Engine('serial'), laws=('tdc',))
    robustness.write_results(result, tmp_path / 'maps')
    maps = [f for f in saved if 'robustness' in f['path']]
    assert len(maps) == 4
    for figure in maps:
        assert 'anat3' in figure['title'] and 'robustness map' in figure['title']
        colour_bar = figure['axes'][-1]  # the colour bar's own axes
        assert colour_bar['y'], f'{figure["path"]}: the colour bar has no label'
