"""The robustness lab on a tiny budget: every cell run, written, drawn and reproducible."""
import json

import numpy as np
import pytest

from anat_control.analysis import metrics
from anat_control.laws import LawSettings
from anat_control.laws.computed_torque import ComputedTorqueSettings
from anat_control.sim.montecarlo import scenario_of
from anat_control.sim.scenario import get_scenario
from anat_control.sim.simulate import simulate
from anat_control.tools import robustness as cli
from anat_control.tuning.engine import Engine
from anat_control.tuning.robustness import (
    LAB_LAWS,
    Budget,
    cell_spec,
    grid,
    plot_map,
    robustness_maps,
    simulate_computed_torque,
    write_results,
)

pytestmark = pytest.mark.unit

TINY = Budget('tiny', {'payload': (0.0, 1.0), 'friction': (0.0, 2.0), 'noise': (0.0, 2.0),
                       'rate': (100.0, 200.0)}, duration=6.0, chunk=3)


@pytest.fixture(scope='module')
def tiny_result():
    return robustness_maps('anat3', TINY, engine=Engine('serial'))


@pytest.mark.slow
def test_a_2x2_map_runs_every_cell_of_every_law(tiny_result):
    result = tiny_result
    assert list(result['laws']) == list(LAB_LAWS)
    assert result['runs'] == len(result['cells']) == 2 * len(LAB_LAWS) * 4
    for cell in result['cells']:
        assert cell['finite'] and len(cell['rms_after']) == 3
        assert cell['rms_after_worst'] == max(cell['rms_after']) > 0
        assert cell['tv_per_s_worst'] == max(cell['tv_per_s']) > 0
    # the law the paper proposes tracks within 1e-3 rad where the paper's claim is made,
    # and the baselines sit where docs/robustness.md says they do
    xs, ys, rms = grid(result, 'payload_friction', 'ntsosm', 'rms')
    assert (xs, ys) == ([0.0, 1.0], [0.0, 2.0]) and rms[0, 0] < 1e-3
    assert grid(result, 'payload_friction', 'ct', 'rms')[2][0, 0] > 10 * rms[0, 0]
    assert grid(result, 'payload_friction', 'smc', 'tv')[2][0, 0] > \
        5 * grid(result, 'payload_friction', 'ntsosm', 'tv')[2][0, 0]


@pytest.mark.slow
def test_a_cell_is_the_run_the_simulator_gives_for_its_spec(tiny_result):
    scenario = get_scenario('paper', duration=TINY.duration)
    cells = {(c['map'], c['law'], c.get('rate'), c.get('noise'), c.get('payload'),
              c.get('friction')): c for c in tiny_result['cells']}
    # rate 200 Hz, noise 2 × the robust preset's: the second cell of the second map
    spec = cell_spec(scenario, {'rate': 200.0, 'noise': 2.0}, seed=1000 + 3)
    assert spec.control_period == 1 / 200 and spec.noise_q_std == 2e-4
    for law in ('sta', 'ct'):
        run = scenario_of(scenario, spec)
        trace = simulate_computed_torque(run, ComputedTorqueSettings(model_error=0.1)) \
            if law == 'ct' else simulate(run, LawSettings(law=law))
        expected = metrics.compute(trace)
        cell = cells['rate_noise', law, 200.0, 2.0, None, None]
        assert cell['seed'] == spec.seed
        np.testing.assert_allclose(cell['rms_after'], expected['rms_after'], rtol=1e-9)
        np.testing.assert_allclose(cell['tv_per_s'], expected['torque_tv_per_s'], rtol=1e-9)


@pytest.mark.slow
def test_the_lab_is_reproducible_whatever_the_chunking(tiny_result):
    again = robustness_maps('anat3', Budget(**{**TINY.__dict__, 'chunk': 1}),
                            laws=('ntsosm', 'ct'))
    mine = [c for c in tiny_result['cells'] if c['law'] in ('ntsosm', 'ct')]
    assert json.dumps(again['cells']) == json.dumps(mine)


@pytest.mark.slow
def test_json_and_figures_are_written(tiny_result, tmp_path):
    written = write_results(tiny_result, tmp_path)
    data = json.loads(written['json'].read_text())
    assert data['cells'] == json.loads(json.dumps(tiny_result['cells']))
    assert data['settings']['computed_torque']['model_error'] == 0.1
    assert data['settings']['law_settings']['effort_limits'] is None  # inf: JSON has none
    figures = [path for key, path in written.items() if key != 'json']
    assert len(figures) == 4
    for path in figures:
        assert path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and path.stat().st_size > 5000


@pytest.mark.slow
def test_a_divergent_cell_is_a_result_drawn_as_a_cross(tiny_result, tmp_path):
    result = json.loads(json.dumps(tiny_result))
    cell = next(c for c in result['cells'] if c['law'] == 'tdc')
    cell.update(finite=False, rms_after_worst=None, tv_per_s_worst=None)
    assert np.isnan(grid(result, cell['map'], 'tdc', 'rms')[2]).any()
    path = plot_map(result, cell['map'], 'rms', tmp_path / 'diverged.png')
    assert path.read_bytes()[:4] == b'\x89PNG'


@pytest.mark.parametrize('axes, message', [
    ({'payload': (0.0,), 'friction': (0.0,), 'noise': (0.0,)}, 'rate'),
    ({'payload': (-1.0,), 'friction': (0.0,), 'noise': (0.0,), 'rate': (100.0,)}, 'payload'),
    ({'payload': (0.0,), 'friction': (0.0,), 'noise': (0.0,), 'rate': (0.0,)}, 'rate'),
])
def test_a_bad_budget_is_refused_naming_the_axis(axes, message):
    with pytest.raises(ValueError, match=message):
        Budget('bad', axes)


def test_an_unknown_law_is_refused():
    with pytest.raises(ValueError, match='pid'):
        robustness_maps('anat3', TINY, laws=('pid',))


@pytest.mark.slow
def test_the_command_line_writes_the_maps(tmp_path, capsys):
    assert cli.main(['--arm', 'anat3', '--out', str(tmp_path), '--scheduler', 'serial',
                     '--laws', 'sta', '--budget', 'small']) == 0
    out = capsys.readouterr().out
    assert 'STA-TDE' in out and (tmp_path / 'robustness_anat3.json').is_file()
    assert len(list(tmp_path.glob('robustness_anat3_*.png'))) == 4
    with pytest.raises(SystemExit) as refused:  # one line, exit 2 (test_cli.py)
        cli.main(['--arm', 'no_such_arm', '--out', str(tmp_path), '--scheduler', 'serial'])
    assert refused.value.code == 2
