"""The offline closed loop: the paper's claims on ANAT-3, reproducibility, CLI (the
Monte-Carlo runs, many plants at once: test_montecarlo)."""
import json

import numpy as np
import pytest

from anat_control.analysis import metrics
from anat_control.arms import SHIPPED_MODELS
from anat_control.laws import LawSettings
from anat_control.sim.scenario import get_scenario
from anat_control.sim.simulate import simulate
from anat_control.tools.simulate import main

pytestmark = pytest.mark.unit


@pytest.fixture(scope='module')
def paper_metrics():
    scenario = get_scenario('paper')
    return {law: metrics.compute(simulate(scenario, LawSettings(law=law)))
            for law in ('ntsosm', 'smc')}


@pytest.mark.slow
def test_ntsosm_tracks_to_a_milliradian_on_paper(paper_metrics):
    assert max(paper_metrics['ntsosm']['rms_after']) <= 1e-3


def test_ntsosm_is_chattering_free_next_to_smc(paper_metrics):
    """Similar tracking, no chattering (Section 4.3): TV ≤ SMC's / 5 on every joint."""
    ours, smc = paper_metrics['ntsosm'], paper_metrics['smc']
    for j in range(3):
        assert ours['torque_tv_per_s'][j] <= smc['torque_tv_per_s'][j] / 5
        assert ours['hf_power_share'][j] < smc['hf_power_share'][j]
    assert np.mean(ours['rms_after']) <= np.mean(smc['rms_after'])


@pytest.mark.parametrize('rate_hz', [50.0, 200.0])
@pytest.mark.slow
def test_other_rates_still_track(rate_hz):
    """method.md: eq. (31)'s 100 Hz term aliases to 0 at exactly 100 Hz; other rates must work."""
    trace = simulate(get_scenario('paper', duration=10.0, control_period=1 / rate_hz))
    assert max(metrics.compute(trace)['rms_after']) < 5e-3


@pytest.mark.slow
def test_robust_scenario_is_reproducible_and_tracks():
    scenario = get_scenario('robust', duration=8.0)
    first, second = simulate(scenario), simulate(scenario)
    np.testing.assert_array_equal(first.q, second.q)
    np.testing.assert_array_equal(first.t, second.t)
    assert np.ptp(np.diff(first.t)) > 1e-4  # the jitter is there
    assert max(metrics.compute(first)['rms_after']) < 2e-3
    other = simulate(scenario.replace(seed=5))
    assert not np.array_equal(first.q, other.q)


@pytest.mark.slow
def test_command_line_writes_metrics_and_figures(tmp_path, capsys):
    assert main(['--scenario', 'paper', '--law', 'all', '--duration', '6',
                 '--out', str(tmp_path)]) == 0
    table = capsys.readouterr().out
    assert 'ntsosm' in table and 'tdc' in table
    data = json.loads((tmp_path / 'metrics.json').read_text())
    for law in ('ntsosm', 'smc', 'tdc'):
        for key in ('rms_after', 'max_after', 'convergence_time_s', 'torque_tv_per_s',
                    'hf_power_share', 'peak_torque'):
            assert len(data[law][key]) == 3
        assert data[law]['settings']['scenario']['duration'] == 6.0
    assert (tmp_path / 'ntsosm_torque.png').stat().st_size > 10_000
    assert (tmp_path / 'comparison.png').exists()


def test_command_line_refuses_a_bad_rate(capsys):
    with pytest.raises(SystemExit):
        main(['--rate', '-5'])
    assert '--rate' in capsys.readouterr().err


@pytest.mark.parametrize('arm', list(SHIPPED_MODELS))
@pytest.mark.slow
def test_real_arm_files_track_and_stay_smooth_offline(arm):
    """Issue 6's bar for the shipped arm files (offline; the lockstep ROS run equals this
    run, test_nodes_process): NTSOSM-TDE's RMS |ε| after 5 s ≤ 2e-3 rad and its torque TV
    per second ≤ 1/3 of SMC-TDE's, on every joint, torques within the effort limits."""
    from anat_control.configuration import arm_file, offline_run

    scenario, settings = offline_run(arm_file(arm))
    ours = metrics.compute(simulate(scenario, settings.replace(law='ntsosm')))
    smc = metrics.compute(simulate(scenario, settings.replace(law='smc')))
    limits = np.asarray(settings.effort_limits, dtype=float)
    assert len(ours['rms_after']) == len(limits) and np.all(np.isfinite(limits))
    for j, name in enumerate(ours['joint_names']):
        assert ours['rms_after'][j] <= 2e-3, name
        assert ours['torque_tv_per_s'][j] <= smc['torque_tv_per_s'][j] / 3, name
        assert ours['peak_torque'][j] <= limits[j] + 1e-9, name


@pytest.mark.slow
def test_command_line_runs_a_shipped_arm_and_a_users_urdf(tmp_path, capsys):
    from test_mujoco_arm import two_link_urdf

    assert main(['--arm', 'panda', '--law', 'ntsosm', '--duration', '6', '--no-figures',
                 '--out', str(tmp_path / 'panda')]) == 0
    assert not sorted((tmp_path / 'panda').glob('*.png'))  # the metrics only
    data = json.loads((tmp_path / 'panda' / 'metrics.json').read_text())
    assert data['arm'] == 'panda' and len(data['ntsosm']['rms_after']) == 7
    urdf = tmp_path / 'mine.urdf'
    urdf.write_text(two_link_urdf())
    # A user's own model with the first-run parameters (M̄ from the model) tracks.
    assert main(['--arm', str(urdf), '--law', 'ntsosm', '--duration', '8',
                 '--out', str(tmp_path / 'mine')]) == 0
    data = json.loads((tmp_path / 'mine' / 'metrics.json').read_text())
    assert data['ntsosm']['joint_names'] == ['shoulder', 'elbow']
    assert max(data['ntsosm']['rms_after']) < 2e-3
    with pytest.raises(SystemExit):
        main(['--arm', str(tmp_path / 'missing.urdf')])
    assert 'does not exist' in capsys.readouterr().err


@pytest.mark.parametrize('arm', ['anat3', 'ur5e'])
@pytest.mark.slow
def test_a_braked_plant_stops_where_it_is_and_moves_again_from_rest(arm):
    """Plant.brake (the plant node's on_command_timeout: brake): the velocity drops to zero,
    the pose stays, and the next advance starts from rest there."""
    from anat_control.sim.plant import Plant

    scenario = get_scenario('paper').replace(arm=arm, q0=(0.3,) * (3 if arm == 'anat3' else 6),
                                             disturbance_scale=0.0)
    plant = Plant(scenario)
    plant.advance(np.zeros(plant.n_joints), 200_000_000)  # falling under gravity
    assert np.abs(plant.dq).max() > 1e-3
    pose = plant.q.copy()
    plant.brake()
    np.testing.assert_array_equal(plant.q, pose)
    np.testing.assert_array_equal(plant.dq, 0.0)
    np.testing.assert_array_equal(plant.applied, 0.0)
    plant.advance(np.asarray(plant.arm.gravity(pose)), 1_000_000)  # held by G(q) for 1 ms
    assert np.abs(plant.q - pose).max() < 1e-4
