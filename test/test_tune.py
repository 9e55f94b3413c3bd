"""The tune tool: a small search end to end (reproducible, a file that checks), its cost and
search pieces, and the rule study against an independent computation from the mass matrix.

Budgets are small (a few dozen closed-loop runs, the engine in this process); the full
budget's study is the tool's own run (docs/tuning.md, "The tune tool").
"""
from __future__ import annotations

import json
import math

import mujoco
import numpy as np
import pytest
import yaml

from anat_control.arms import load_arm
from anat_control.configuration import (
    check_parameter_file,
    load_parameter_file,
    offline_run,
)
from anat_control.sim.montecarlo import RunMetrics
from anat_control.sim.simulate import simulate
from anat_control.tools import tune
from anat_control.tuning import report, sample_configurations
from anat_control.tuning import search as searching

pytestmark = pytest.mark.unit

ARM3 = yaml.safe_load(tune.arm_file('anat3').read_text())
SMALL = ['--budget', 'small', '--scheduler', 'serial', '--rule-samples', '100']
TUNED_KEYS = ('m_bar', 'lambda1', 'lambda2', 'lambda3', 'switching_gain', 'alpha', 'beta',
              'terminal_gain_limit')


def run_tune(out, *options) -> dict:
    assert tune.main([*options, *SMALL, '--out', str(out)]) == 0
    return json.loads((out / 'report.json').read_text())


# --- end to end -------------------------------------------------------------------------------
@pytest.mark.slow
def test_small_tune_is_reproducible_and_writes_a_file_the_checker_and_the_nodes_accept(
        tmp_path):
    first = run_tune(tmp_path / 'a', '--arm', 'anat3', '--seed', '4')
    again = run_tune(tmp_path / 'b', '--arm', 'anat3', '--seed', '4')
    # The same seed: the same candidates, in the same order, with the same costs.
    assert first['search']['evaluations'] == again['search']['evaluations']
    assert first['validation']['sets'] == again['validation']['sets']
    runs = len(first['search']['evaluations']) * first['search_runs']
    assert 12 <= runs <= 60, f'{runs} runs: not a small budget'
    written = load_parameter_file(tmp_path / 'a' / 'params.yaml')
    assert written == load_parameter_file(tmp_path / 'b' / 'params.yaml')

    # The file passes the checker and keeps every key of the arm's file but the tuned ones.
    nodes = check_parameter_file(tmp_path / 'a' / 'params.yaml')
    source = check_parameter_file(first['source'])
    assert set(nodes) == set(source)
    for node in source:
        for key, value in source[node].items():
            if node != 'anat_controller' or key not in TUNED_KEYS:
                assert nodes[node][key] == value, (node, key)
    controller = nodes['anat_controller']
    best = first['search']['best']
    assert controller['m_bar'] == best['candidate']['m_bar']
    for key in searching.GAIN_NAMES:
        assert controller[key] == best['candidate'][key]
    assert controller['terminal_gain_limit'] == best['terminal_gain_limit']
    assert controller['law'] == 'ntsosm'

    # What the nodes build from it is what was evaluated: the offline run of the file gives
    # the best candidate's law settings.
    scenario, settings = offline_run(tmp_path / 'a' / 'params.yaml')
    assert list(settings.m_bar) == best['candidate']['m_bar']
    assert float(np.max(settings.lambda3)) == best['candidate']['lambda3']
    assert first['file_check']['worst_rms'] < 2e-3

    # The report says what it compared; the tuned gains are no worse than the start on the
    # search set (the start is one of the candidates).
    assert set(first['gain_sets']) == {'tuned', "paper's", 'start', 'file'}
    assert best['cost'] <= first['search']['start']['cost']
    text = (tmp_path / 'a' / 'report.md').read_text()
    for figure in first['figures'].values():
        assert (tmp_path / 'a' / figure).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
        assert figure in text


@pytest.mark.slow
def test_quintic_reference_is_written_to_the_file(tmp_path):
    result = run_tune(tmp_path, '--arm', 'anat3', '--reference', 'quintic', '--seed', '1')
    assert result['reference']['kind'] == 'quintic'
    controller = check_parameter_file(tmp_path / 'params.yaml')['anat_controller']
    assert controller['reference'] == 'quintic'
    scenario, _ = offline_run(tmp_path / 'params.yaml')
    assert scenario.reference['kind'] == 'quintic'
    assert scenario.reference['start'] == controller['move_start']


@pytest.mark.slow
def test_a_waypoint_file_is_tuned_on_as_the_controller_would_follow_it(tmp_path):
    """``--reference FILE.csv`` (the send_trajectory format): the runs follow the waypoints
    from the start pose, last past the last point, and the file is written for trajectory
    mode; the offline run of the written file on those waypoints is the one reported."""
    joints = ARM3['anat_controller']['ros__parameters']['joints']
    q0 = np.asarray(offline_run(tune.arm_file('anat3'))[0].q0)
    rows = ['time_from_start,' + ','.join(joints) + ','
            + ','.join(f'{j}/velocity' for j in joints)]
    for t, delta in ((2.0, 0.3), (6.0, -0.2)):
        rows.append(f'{t},' + ','.join(f'{q + delta:.4f}' for q in q0) + ',' + ','.join(
            '0' for _ in joints))
    waypoints = tmp_path / 'move.csv'
    waypoints.write_text('\n'.join(rows) + '\n')
    result = run_tune(tmp_path / 'out', '--arm', 'anat3', '--reference', str(waypoints),
                      '--seed', '2')
    reference = result['reference']
    assert reference['kind'] == 'waypoints' and reference['joint_names'] == joints
    assert reference['start'] == list(q0) and reference['t_start'] == tune.WAYPOINTS_T_START_S
    assert result['duration_s'] >= tune.WAYPOINTS_T_START_S + 6.0 + tune.WAYPOINTS_TAIL_S
    controller = check_parameter_file(tmp_path / 'out' / 'params.yaml')['anat_controller']
    assert controller['reference'] == 'trajectory'
    # The written file, run offline on the waypoints, is what the report says of it, and it
    # tracked the move (the small budget's gains).
    scenario, settings = offline_run(tmp_path / 'out' / 'params.yaml',
                                     reference=result['reference'])
    trace = simulate(scenario.replace(duration=result['duration_s']), settings)
    after = trace.t >= result['settle_time_s']
    rms = np.sqrt(np.mean(trace.eps[after] ** 2, axis=0))
    assert float(rms.max()) == result['file_check']['worst_rms']
    assert result['file_check']['worst_rms'] < 1e-2


def test_a_waypoint_file_the_controller_would_refuse_exits_2_saying_why(tmp_path, capsys):
    waypoints = tmp_path / 'stranger.csv'
    waypoints.write_text('time_from_start,joint1,elbow\n1.0,0.1,0.2\n')
    with pytest.raises(SystemExit) as exit_info:
        tune.main(['--arm', 'anat3', '--reference', str(waypoints), *SMALL,
                   '--out', str(tmp_path / 'out')])
    assert exit_info.value.code == 2
    assert "['elbow'] are not controlled" in capsys.readouterr().err


@pytest.mark.parametrize('options, message', [
    (['--arm', 'no_such_arm'], 'no_such_arm'),
    (['--arm', 'anat3', '--reference', 'missing.yaml'], 'missing.yaml'),
    (['--arm', 'anat3', '--duration', '4'], 'settling time'),
])
def test_bad_arguments_exit_2_naming_what_is_wrong(tmp_path, capsys, options, message):
    with pytest.raises(SystemExit) as exit_info:
        tune.main([*options, *SMALL, '--out', str(tmp_path)])
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err


# --- cost and search pieces -------------------------------------------------------------------
def metrics(rms, tv, peak, finite=None) -> RunMetrics:
    rms, tv, peak = (np.atleast_2d(np.asarray(v, dtype=float)) for v in (rms, tv, peak))
    finite = np.ones(len(rms), dtype=bool) if finite is None else np.asarray(finite)
    return RunMetrics(rms_after=rms, max_abs_after=rms, tv_per_s=tv, peak_torque=peak,
                      finite=finite, settle_time_s=5.0)


def small_problem(aggregate='worst'):
    scenario, base = offline_run(tune.arm_file('anat3'))
    return searching.make_problem(
        scenario, base.replace(effort_limits=[10.0, 20.0, math.inf]),
        [searching.RunSpec()], searching.CostSettings(aggregate=aggregate))


@pytest.mark.slow
def test_cost_is_the_stated_sum_and_a_reached_limit_or_a_divergence_is_infeasible():
    problem = small_problem()
    problem = searching.replace(problem, torque_scale=np.array([10.0, 20.0, 5.0]))
    run = metrics([[1e-3, 4e-3, 2e-3]], [[1.0, 2.0, 5.0]], [[5.0, 10.0, 100.0]])
    costs, infeasible = searching.run_costs(run, problem)
    expected = 4e-3 / 2e-3 + (0.1 + 0.1 + 1.0) / 3 + max(0.5, 0.5) ** 4
    assert costs[0] == pytest.approx(expected)
    assert not infeasible[0]
    assert searching.aggregate_cost(run, problem) == pytest.approx(expected)
    # peak at the limit of joint 2: infeasible; a divergent run: infeasible.
    two = metrics([[1e-3] * 3] * 2, [[0.0] * 3] * 2, [[5.0, 20.0, 1.0], [1.0, 1.0, 1.0]],
                  finite=[True, False])
    costs, infeasible = searching.run_costs(two, problem)
    assert infeasible.tolist() == [True, True]
    assert searching.aggregate_cost(two, problem) >= searching.INFEASIBLE + 2
    assert searching.passes(two, problem).tolist() == [False, False]
    # worst against mean over the runs.
    pair = metrics([[1e-3, 0, 0], [3e-3, 0, 0]], [[0.0] * 3] * 2, [[0.0] * 3] * 2)
    assert searching.aggregate_cost(pair, problem) == pytest.approx(1.5)
    assert searching.aggregate_cost(pair, small_problem('mean')) == pytest.approx(1.0)


def test_latin_hypercube_has_one_point_per_stratum_and_follows_its_seed():
    low, high = np.array([0.0, -1.0]), np.array([1.0, 3.0])
    points = searching.latin_hypercube(8, low, high, np.random.default_rng(3))
    strata = np.floor((points - low) / (high - low) * 8).astype(int)
    for column in strata.T:
        assert sorted(column.tolist()) == list(range(8))
    again = searching.latin_hypercube(8, low, high, np.random.default_rng(3))
    other = searching.latin_hypercube(8, low, high, np.random.default_rng(4))
    assert np.array_equal(points, again) and not np.array_equal(points, other)


def test_nelder_mead_finds_the_minimum_of_a_quadratic_within_its_budget():
    calls = []

    def bowl(x):
        calls.append(x)
        return float(np.sum((x - np.array([1.0, -2.0, 0.5])) ** 2 * np.array([1, 4, 9])))

    best, value = searching.nelder_mead(bowl, np.zeros(3), np.full(3, 0.5), 200, 1e-12)
    assert len(calls) <= 200
    np.testing.assert_allclose(best, [1.0, -2.0, 0.5], atol=1e-3)
    assert value < 1e-5


def test_coordinates_round_trip_and_stay_in_their_box():
    shape = np.array([0.5, 0.2, 0.05])
    coordinates = searching.Coordinates(shape, (0.1, 0.6))
    start = searching.Candidate(m_bar=tuple(0.3 * shape * [1.0, 1.25, 0.8]),
                                **searching.PAPER_GAINS)
    back = coordinates.candidate(coordinates.of(start))
    np.testing.assert_allclose(back.m_bar, start.m_bar, rtol=2e-3)
    assert back.gains() == pytest.approx(start.gains(), rel=2e-3)
    far = coordinates.candidate(np.full(len(coordinates.low), 50.0))
    assert far.alpha < 0.5 and far.lambda1 <= searching.GAIN_BOUNDS['lambda1'][1]


# --- the rule against an independent computation -------------------------------------------
def mass_by_inverse_dynamics(arm, q) -> np.ndarray:
    """M(q) column by column from MuJoCo's inverse dynamics at zero velocity: τ(q̈ = e_j) −
    τ(q̈ = 0) (the inverse dynamics is affine in q̈), not from mj_fullM as the arm does."""
    model = arm.model
    data = mujoco.MjData(model)
    data.qpos[:] = q

    def torque(acceleration):
        data.qvel[:] = 0.0
        data.qacc[:] = acceleration
        mujoco.mj_inverse(model, data)
        return data.qfrc_inverse.copy()

    n = len(q)
    bias = torque(np.zeros(n))
    return np.stack([torque(np.eye(n)[j]) - bias for j in range(n)], axis=1)


def two_norm(matrix: np.ndarray) -> float:
    """‖A‖₂ as the square root of the largest eigenvalue of AᵀA (not an SVD)."""
    return math.sqrt(float(np.linalg.eigvalsh(matrix.T @ matrix)[-1]))


@pytest.mark.slow
def test_rule_study_agrees_with_an_independent_computation_from_the_mass_matrix():
    arm = load_arm('panda')
    scenario, settings = offline_run(tune.arm_file('panda'))
    path = searching.reference_path(scenario, 8)
    shape = np.diag(arm.mass_matrix(searching.middle_pose(path)))
    m_bar = np.asarray(settings.m_bar, dtype=float)
    band = report.band_of(5.0, 30.0, scenario.control_period)
    # The file's M̄ breaks the rule over the joint limits (docs/tuning.md §4), the paper's
    # 0.15 I meets it: its per-joint intervals are checked below.
    paper = np.full(len(m_bar), 0.15)
    study = report.workspace_rule(arm, {'file': m_bar, 'paper': paper}, path, shape,
                                  {'file': band, 'paper': band}, samples=150, seed=7,
                                  joint_ranges_of=['paper'])
    entry = study['m_bar']['file']
    configurations = np.vstack([path, sample_configurations(arm.position_limits, 150, 7)])
    masses = np.stack([mass_by_inverse_dynamics(arm, q) for q in configurations])
    n = len(m_bar)
    norms = np.array([two_norm(np.eye(n) - np.linalg.inv(m) @ np.diag(m_bar)) for m in masses])
    np.testing.assert_allclose(entry['norms'], norms, rtol=1e-9)
    assert entry['max_norm'] == pytest.approx(norms.max(), rel=1e-9)
    assert entry['quantiles']['0.5'] == pytest.approx(np.quantile(norms, 0.5), rel=1e-9)
    assert entry['along_reference'] == pytest.approx(norms[:len(path)].max(), rel=1e-9)
    # Eigenvalues of M⁻¹M̄ along the reference, from the non-symmetric product.
    gains = np.concatenate([np.linalg.eigvals(np.linalg.inv(m) @ np.diag(m_bar)).real
                            for m in masses[:len(path)]])
    assert entry['tde_gain_range_along_reference'] == pytest.approx(
        [gains.min(), gains.max()], rel=1e-9)
    # The per-joint interval: the worst norm is below 1 just inside it, at or above 1 just
    # outside (the rule's boundary), computed with the independent norm.
    def worst(d):
        return max(two_norm(np.eye(n) - np.linalg.inv(m) @ np.diag(d)) for m in masses)

    assert study['m_bar']['paper']['max_norm'] < 1.0
    checked = 0
    for j, (low, high) in enumerate(study['m_bar']['paper']['joint_ranges']):
        if low is None:
            d = paper.copy()
            for value in np.geomspace(1e-3, 10.0, 9) * shape[j]:
                d[j] = value
                assert worst(d) >= 1.0 - 1e-9, f'joint {j}: an admissible value was missed'
            continue
        d = paper.copy()
        assert low < d[j] < high
        d[j] = 0.5 * (low + high)
        assert worst(d) < 1.0
        d[j] = high * (1 + 1e-3)
        assert worst(d) >= 1.0
        if low > 0:
            d[j] = low * (1 - 1e-3)
            assert worst(d) >= 1.0
        checked += 1
    assert checked == n


@pytest.mark.slow
def test_evaluation_does_not_depend_on_how_the_runs_are_cut_into_engine_tasks():
    # What makes the result the same whatever the number of workers: the runs of a
    # candidate are cut into tasks by the worker count, and each run depends on its spec only.
    scenario, base = offline_run(tune.arm_file('anat3'))
    scenario = scenario.replace(duration=6.0)
    _, specs = searching.tuning_set(scenario, 3, 3, seed=5, named=False)
    problem = searching.make_problem(scenario, base, specs)
    settings = [searching.law_settings(problem, searching.start_candidate(problem))]
    with searching.Engine('serial') as engine:
        whole = searching.evaluate_settings(engine, scenario, settings, specs, 5.0)[0]
        single = searching.evaluate_settings(engine, scenario, settings, specs, 5.0,
                                             chunk_size=1)[0]
    for name in ('rms_after', 'tv_per_s', 'peak_torque', 'finite'):
        assert np.array_equal(getattr(whole, name), getattr(single, name)), name
