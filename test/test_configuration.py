"""Parameter definitions, parameter files and their conversions (no ROS processes here).

The definitions are the one source of the nodes' parameters; these tests hold the files of
``config/``, the docs table and the conversions to them.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from support.user_arm import TWO_LINK_URDF
import yaml

from anat_control.arms import ARM_NAMES
from anat_control.configuration import (
    CONTROLLER_PARAMETERS,
    NODE_PARAMETERS,
    PLANT_PARAMETERS,
    PRESET_PARAMETERS,
    ParameterFileError,
    arm_file,
    check_parameter_file,
    controller_core_reference,
    controller_defaults,
    controller_law_settings,
    controller_reference_settings,
    controller_trajectory_settings,
    law_values,
    load_parameter_file,
    offline_run,
    plant_defaults,
    plant_joint_names,
    plant_scenario,
)
from anat_control.configuration.__main__ import main as configuration_main
from anat_control.configuration.docs import markdown
from anat_control.laws import LAW_PARAMETERS, LawSettings
from anat_control.sim.scenario import fit_perturbation, get_scenario
from anat_control.sim.simulate import simulate

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / 'config'
ARM_FILES = sorted((CONFIG / 'arms').glob('*.yaml'))
ARMS = ARM_NAMES  # the shipped arms (arms.registry)
# What an arm's file must give of its own (the rest are defaults or preset values).
ARM_CONTROLLER_KEYS = {'joints', 'm_bar', 'effort_limits', 'lambda1', 'lambda2', 'lambda3',
                       'switching_gain', 'reference'}



def write_params(path: Path, nodes: dict) -> Path:
    path.write_text(yaml.safe_dump({node: {'ros__parameters': values}
                                    for node, values in nodes.items()}))
    return path


# --- definitions <-> files --------------------------------------------------------------------
def test_every_arm_has_a_file_and_anat_yaml_is_the_anat3_file():
    assert [p.stem for p in ARM_FILES] == sorted(ARMS)
    for arm in ARMS:
        assert arm_file(arm).resolve() == (CONFIG / 'arms' / f'{arm}.yaml').resolve()
    legacy = CONFIG / 'anat.yaml'
    assert legacy.is_symlink() and not Path(legacy.readlink()).is_absolute()
    assert legacy.resolve() == (CONFIG / 'arms' / 'anat3.yaml').resolve()


@pytest.mark.parametrize('path', [*ARM_FILES, CONFIG / 'anat.yaml'], ids=lambda p: p.name)
@pytest.mark.slow
def test_every_parameter_file_is_known_to_the_definitions_and_valid(path):
    nodes = check_parameter_file(path)  # every node, key and value; then built together
    assert set(nodes) == set(NODE_PARAMETERS)


@pytest.mark.parametrize('path', ARM_FILES, ids=lambda p: p.stem)
def test_arm_files_hold_what_the_nodes_need_and_leave_presets_to_the_scenario(path):
    nodes = load_parameter_file(path)
    plant, controller = nodes['plant'], nodes['anat_controller']
    own = {p.name for p in PLANT_PARAMETERS} - set(PRESET_PARAMETERS)
    assert own - set(plant) == set(), f'{path.name}: plant lacks {own - set(plant)}'
    missing = ARM_CONTROLLER_KEYS - set(controller)
    assert not missing, f'{path.name}: controller lacks {missing}'
    # The presets' perturbations and noise are the scenario's: never in an arm file.
    for name in ('payload_mass', 'viscous_friction', 'coulomb_friction', 'noise_q_std',
                 'noise_dq_std', 'jitter_std', 'seed', 'rate_hz'):
        assert name not in plant, f'{path.name} sets the preset-driven {name!r}'
    assert plant['arm'] == path.stem
    assert controller['joints'] == plant['joints'] == plant_joint_names(plant)


def _per_joint(value, n):
    return np.broadcast_to(np.asarray(value, dtype=float), (n,))


def test_the_anat3_file_holds_the_definitions_defaults():
    # The file is the documented default configuration: a value that differs from the
    # definition's default is a drift between the two.
    nodes = load_parameter_file(CONFIG / 'arms' / 'anat3.yaml')
    plant_default = plant_defaults('paper', 'anat3')
    for name, value in nodes['plant'].items():
        assert value == plant_default[name] or list(value) == list(plant_default[name]), name
    controller_default = controller_defaults(3)
    controller_default['effort_limits'] = 0.0  # the ROS encoding of "none"
    # The one deliberate difference: the file runs the paper's sinusoid (bringup and the
    # default scenario), the controller's default is hold (a real arm waits for a task).
    assert controller_default['reference'] == 'hold'
    assert nodes['anat_controller']['reference'] == 'sinusoid'
    controller_default['reference'] = 'sinusoid'
    # And effort limits, on in every shipped arm file (issue 8: a resume after a cut link
    # must not exceed 3x the normal torque; docs/arms.md says how they were chosen).
    np.testing.assert_array_equal(nodes['anat_controller']['effort_limits'], [10.0, 25.0, 10.0])
    controller_default['effort_limits'] = nodes['anat_controller']['effort_limits']
    for name, value in nodes['anat_controller'].items():
        default = controller_default[name]
        if CONTROLLER_PARAMETERS[[p.name for p in CONTROLLER_PARAMETERS].index(name)].type \
                == 'per_joint':
            np.testing.assert_array_equal(_per_joint(value, 3), _per_joint(default, 3), name)
        else:
            assert value == (list(default) if isinstance(default, tuple) else default), name
    assert nodes['recorder']['topics'] == list(NODE_PARAMETERS['recorder']['topics'].default)


def test_the_docs_table_is_up_to_date(capsys):
    committed = (ROOT / 'docs' / 'parameters.md').read_text()
    assert committed == markdown(), 'run: python -m anat_control.configuration --markdown ' \
        '> docs/parameters.md'
    assert configuration_main(['--markdown']) == 0
    assert capsys.readouterr().out == committed
    for params in (PLANT_PARAMETERS, CONTROLLER_PARAMETERS):
        for param in params:
            assert f'| `{param.name}` |' in committed, param.name


def test_every_law_setting_is_a_controller_parameter_changeable_at_run_time():
    controller = NODE_PARAMETERS['anat_controller']
    for param in LAW_PARAMETERS:
        assert param.name in controller and not controller[param.name].read_only, param.name
    assert set(LawSettings.__dataclass_fields__) == {p.name for p in LAW_PARAMETERS}


# --- file errors name the file, the node and the parameter ------------------------------------
@pytest.mark.parametrize(('nodes', 'words'), [
    ({'plant': {'payload_mas': 0.5}}, ['plant', 'payload_mas', "did you mean 'payload_mass'"]),
    ({'anat_controller': {'alpha': 0.7}}, ['anat_controller', 'alpha']),
    ({'anat_controller': {'lambda1': [5.0, 5.0]}}, ['anat_controller', 'lambda1', '3']),
    ({'anat_controller': {'effort_limits': -1.0}}, ['anat_controller', 'effort_limits']),
    ({'plant': {'arm': 'ur5e', 'initial_positions': [0.1, 0.2, 0.3]}},
     ['plant', 'initial_positions', '6']),
    ({'plant': {'arm': 'no_such_arm.urdf'}}, ['plant', 'arm', 'does not exist']),
    ({'plant': {'joints': ['a', 'b']}}, ['plant', 'joints', '3']),
    ({'plant': {'rate_hz': 100}}, ['plant', 'rate_hz', '100.0']),  # ROS 2 refuses an int
    ({'anat_controller': {'m_bar': [1, 0.5, 0.2]}}, ['anat_controller', 'm_bar', 'one type']),
    ({'plant': {'initial_positions': [0, 0, 0]}}, ['plant', 'initial_positions', '0.0']),
    ({'planet': {'arm': 'anat3'}}, ['planet', "none of this package's nodes",
                                    "did you mean 'plant'"]),
    ({'plant': {'joints': ['a', 'b', 'c']}, 'anat_controller': {'joints': ['joint1', 'a',
                                                                            'b']}},
     ['anat_controller', 'joints', 'joint1']),
])
def test_a_bad_file_is_refused_naming_file_node_and_parameter(tmp_path, nodes, words):
    path = write_params(tmp_path / 'bad.yaml', nodes)
    with pytest.raises(ParameterFileError) as error:
        check_parameter_file(path)
    text = str(error.value)
    assert text.startswith(str(path)), text
    for word in words:
        assert word in text, (word, text)
    assert configuration_main(['--check', str(path)]) == 1


# --- the standard forms of a parameter file, and every problem at once ------------------------
STANDARD_FORMS = {
    'plain': 'plant:\n  ros__parameters:\n    rate_hz: 100.0\n'
             'anat_controller:\n  ros__parameters:\n    lambda2: 2.0\n',
    'wildcard': '/**:\n  ros__parameters:\n    use_sim_time: false\n    rate_hz: 100.0\n'
                '/anat_controller:\n  ros__parameters:\n    lambda2: 2.0\n',
    'namespaced': '/arm1/plant:\n  ros__parameters:\n    rate_hz: 100.0\n'
                  '/arm1/anat_controller:\n  ros__parameters:\n    lambda2: 2.0\n',
}


@pytest.mark.parametrize('form', sorted(STANDARD_FORMS))
def test_the_standard_forms_of_a_parameter_file_are_read_as_ros_2_applies_them(tmp_path,
                                                                                 form):
    path = tmp_path / f'{form}.yaml'
    path.write_text(STANDARD_FORMS[form])
    nodes = check_parameter_file(path)
    assert nodes['plant']['rate_hz'] == 100.0
    assert nodes['anat_controller']['lambda2'] == 2.0
    # a wildcard's parameter goes to the nodes that know it, not to the others
    assert 'rate_hz' not in nodes['anat_controller']
    assert configuration_main(['--check', str(path)]) == 0


def test_a_bad_file_reports_every_problem_at_once_with_a_close_match(tmp_path, capsys):
    path = tmp_path / 'bad.yaml'
    path.write_text('/**:\n  ros__parameters:\n    rate_hzz: 100.0\n'
                    '/arm1/anat_controller:\n  ros__parameters:\n    lamda2: 2.0\n'
                    '    law: ntsosmm\n    state_timeout_s: 1\n'
                    'anat_controler:\n  ros__parameters:\n    law: ntsosm\n'
                    'plant:\n  ros__parameters:\n    rate_hz: -3.0\n')
    with pytest.raises(ParameterFileError) as error:
        check_parameter_file(path)
    problems = error.value.problems
    expected = [("'rate_hzz'", "'rate_hz'"), ("'lamda2'", "did you mean 'lambda2'"),
                ("'law'", 'ntsosmm'), ("'state_timeout_s'", '1.0'),
                ("'anat_controler'", "did you mean 'anat_controller'"), ("'rate_hz'", '-3')]
    assert len(problems) == len(expected), problems
    for problem, words in zip(problems, expected, strict=True):
        assert problem.startswith(str(path)), problem
        assert all(word in problem for word in words), (words, problem)
    assert configuration_main(['--check', str(path)]) == 1
    printed = capsys.readouterr().err.splitlines()
    assert printed == [f'error: {problem}' for problem in problems]


# --- the effort limit: 0 = none in ROS, inf in the law, converted once -----------------------
def test_effort_limit_zero_means_none_and_becomes_inf_in_the_law():
    settings = controller_law_settings({'effort_limits': 0.0}, 3)
    assert settings.effort_limits == math.inf
    settings = controller_law_settings({'effort_limits': [150.0, 0.0, 28.0]}, 3)
    assert settings.effort_limits == [150.0, math.inf, 28.0]
    assert controller_law_settings({}, 3).effort_limits == math.inf  # the default: none
    assert law_values({'effort_limits': 0}, 3) == {'effort_limits': math.inf}
    # inf is the law's encoding, not a ROS value; negative limits are refused.
    for bad in (math.inf, -1.0, [1.0, math.nan, 1.0]):
        with pytest.raises(ValueError, match='effort_limits'):
            controller_law_settings({'effort_limits': bad}, 3)
    with pytest.raises(ValueError, match='effort_limits'):
        LawSettings(effort_limits=0.0).arrays(3)  # the law itself refuses 0: one encoding


def test_a_yaml_alias_is_refused_as_ros_2_refuses_it(tmp_path):
    joints = ['a', 'b', 'c']
    path = write_params(tmp_path / 'alias.yaml', {'plant': {'joints': joints},
                                                  'anat_controller': {'joints': joints}})
    assert '*' in path.read_text()  # safe_dump wrote the second list as an alias
    with pytest.raises(ParameterFileError, match='alias'):
        check_parameter_file(path)


def test_a_per_joint_value_may_be_a_whole_number(tmp_path):
    # Per-joint parameters are dynamically typed in ROS: `m_bar: 1` and `[1, 2, 3]` work.
    path = write_params(tmp_path / 'ints.yaml', {'anat_controller': {
        'm_bar': 1, 'lambda1': [4, 5, 6]}})
    values = check_parameter_file(path)['anat_controller']
    assert controller_law_settings(values, 3).lambda1 == [4.0, 5.0, 6.0]


def test_a_per_joint_value_given_as_one_number_applies_to_every_joint():
    settings = controller_law_settings({'m_bar': 0.1, 'lambda3': [30.0] * 7}, 7)
    gains, _ = settings.arrays(7)
    assert settings.m_bar == 0.1
    reference = controller_reference_settings(
        {'reference_amplitude': 0.3, 'reference_offset': [0.0, -0.785, 0.0, -2.356, 0.0,
                                                          1.571, 0.785]}, 7)
    assert reference['amplitude'] == [0.3] * 7
    # The paper's default amplitudes on the first three joints, zero on the others.
    assert controller_reference_settings({}, 5)['amplitude'] == [0.5, 0.4, 0.3, 0.0, 0.0]
    assert plant_scenario({'viscous_friction': 0.2}).perturbation.viscous_friction == 0.2


# --- presets and files compose ----------------------------------------------------------------
@pytest.mark.parametrize('scenario', ['paper', 'robust', 'quintic', 'fast'])
@pytest.mark.slow
def test_the_anat3_file_with_a_scenario_is_exactly_that_preset(scenario):
    plant = load_parameter_file(CONFIG / 'anat.yaml')['plant']
    built = plant_scenario({**plant, 'scenario': scenario})
    assert built == get_scenario(scenario), (built, get_scenario(scenario))


@pytest.mark.parametrize('arm', ['ur5e', 'panda'])
def test_a_real_arm_file_with_robust_takes_the_robust_perturbations_on_its_joints(arm):
    plant = load_parameter_file(arm_file(arm))['plant']
    n = len(plant['joints'])
    robust, paper = get_scenario('robust'), plant_scenario(plant)
    built = plant_scenario({**plant, 'scenario': 'robust'})
    assert built.perturbation == fit_perturbation(robust.perturbation, n)
    assert len(built.perturbation.viscous_friction) == n
    for name in ('noise_q_std', 'noise_dq_std', 'jitter_std', 'seed'):
        assert getattr(built, name) == getattr(robust, name), name
    assert built.disturbance_scale == paper.disturbance_scale == 0.0  # the file's own
    assert built.q0 == paper.q0 == tuple(plant['initial_positions'])
    assert paper.perturbation.payload_mass == 0.0 and paper.noise_q_std == 0.0


def test_an_explicit_value_overrides_the_preset():
    plant = load_parameter_file(CONFIG / 'anat.yaml')['plant']
    built = plant_scenario({**plant, 'scenario': 'robust', 'payload_mass': 0.0,
                            'noise_q_std': 0.0, 'rate_hz': 200.0})
    assert built.perturbation.payload_mass == 0.0 and built.noise_q_std == 0.0
    assert built.control_period == 1.0 / 200.0
    assert built.perturbation.viscous_friction == (0.4, 0.3, 0.2)  # not given: the preset's


def test_offline_run_of_the_anat3_file_is_the_paper_run():
    scenario, settings = offline_run(CONFIG / 'anat.yaml', duration=1.0)
    limits = LawSettings().replace(effort_limits=[10.0, 25.0, 10.0])  # the file's
    for ours, default in zip(settings.arrays(3), limits.arrays(3), strict=True):
        np.testing.assert_array_equal(ours, default)
    # the limits are above the paper run's torques (6.3, 19.4, 3.4 N·m at most): the run
    # is the paper's, bit for bit
    ours = simulate(scenario, settings)
    paper = simulate(get_scenario('paper', duration=1.0))
    for name in ('t', 'q', 'dq', 'tau', 'q_d'):
        np.testing.assert_array_equal(getattr(ours, name), getattr(paper, name), name)


def test_a_users_urdf_gives_its_joint_names_and_runs_offline(tmp_path):
    urdf = tmp_path / 'two_link.urdf'
    urdf.write_text(TWO_LINK_URDF)
    defaults = plant_defaults('paper', str(urdf))
    assert defaults['joints'] == ['shoulder', 'elbow']
    assert defaults['initial_positions'] == [0.0, 0.0]  # presets' poses are ANAT-3's
    params = write_params(tmp_path / 'two_link.yaml', {
        'plant': {'arm': str(urdf), 'disturbance_scale': 0.0,
                  'initial_positions': [0.3, 0.5]},
        'anat_controller': {'joints': ['shoulder', 'elbow'], 'm_bar': [0.08, 0.008],
                            'reference': 'sinusoid', 'reference_offset': [0.2, 0.4],
                            'reference_amplitude': 0.2}})
    scenario, settings = offline_run(params, scenario='robust', duration=2.0)
    assert scenario.perturbation.viscous_friction == (0.4, 0.3)
    trace = simulate(scenario, settings)
    assert trace.joint_names == ['shoulder', 'elbow']
    assert np.all(np.isfinite(trace.q)) and trace.q.shape == (scenario.steps + 1, 2)


# --- bringup: the arm's file, checked before anything starts ---------------------------------
def bringup_args(*argv):
    """bringup's resolved arguments and node command lines (nothing is started)."""
    import argparse

    from anat_control.tools import bringup

    parser = argparse.ArgumentParser()
    args = argparse.Namespace(arm=None, config=None, scenario=None, rate=None,
                              law='ntsosm', lockstep=True, duration=1.0,
                              out=Path('/nonexistent/run'))
    for key, value in zip(argv[::2], argv[1::2], strict=True):
        setattr(args, key, value)
    args.arm_given = args.arm is not None
    args.arm = args.arm or 'anat3'
    bringup.resolve(args, parser)
    run = bringup.Bringup(args)
    return args, {node: run.command(node) for node in bringup.NODES}


def test_bringup_picks_the_arm_file_and_passes_only_what_it_overrides():
    args, commands = bringup_args('arm', 'panda')
    assert args.config == (CONFIG / 'arms' / 'panda.yaml').resolve()
    assert args.rate == 100.0 and args.scenario == 'paper' and args.arm == 'panda'
    plant = ' '.join(commands['plant'])
    assert f'--params-file {args.config}' in plant and 'arm:=panda' in plant
    assert 'scenario:=' not in plant and 'rate_hz:=' not in plant  # the file's
    args, commands = bringup_args('scenario', 'robust', 'rate', 200.0)
    plant = ' '.join(commands['plant'])
    assert 'scenario:=robust' in plant and 'rate_hz:=200.0' in plant
    assert args.config == (CONFIG / 'arms' / 'anat3.yaml').resolve()


def test_bringup_quintic_on_anat3_gives_the_controller_the_presets_move():
    _, commands = bringup_args('scenario', 'quintic')
    controller = commands['controller']
    assert 'reference:=quintic' in controller
    assert 'move_goal:=[0.8, -0.5, 0.6]' in controller
    _, commands = bringup_args('arm', 'ur5e', 'scenario', 'quintic')
    assert not any(c.startswith('reference:=') for c in commands['controller'])


def test_bringup_on_a_model_file_and_a_bad_file(tmp_path, capsys):
    from anat_control.tools.bringup import main

    urdf = tmp_path / 'two_link.urdf'
    urdf.write_text(TWO_LINK_URDF)
    # No --config: the defaults on the model's joints, written into OUT for the record.
    args, commands = bringup_args('arm', str(urdf), 'out', tmp_path / 'first')
    assert args.config == tmp_path / 'first' / 'params.yaml'
    nodes = check_parameter_file(args.config)
    assert nodes['anat_controller']['joints'] == ['shoulder', 'elbow']
    assert f'arm:={urdf}' in commands['plant']
    scenario = plant_scenario(nodes['plant'])
    assert scenario.disturbance_scale == 0.0 and scenario.q0 == (0.0, 0.0)
    # A bad file: refused before anything starts, naming file, node and parameter.
    bad = write_params(tmp_path / 'bad.yaml', {'anat_controller': {'m_bar': -1.0}})
    with pytest.raises(SystemExit) as exit_:
        main(['--config', str(bad), '--out', str(tmp_path / 'run')])
    error = capsys.readouterr().err
    assert exit_.value.code == 2
    assert str(bad) in error and 'm_bar' in error and 'anat_controller' in error
    # A file of one's own for the model: --arm gives the plant the model.
    own = write_params(tmp_path / 'own.yaml', {
        'plant': {'initial_positions': [0.3, 0.5]},
        'anat_controller': {'joints': ['shoulder', 'elbow'], 'm_bar': [0.08, 0.008]}})
    args, commands = bringup_args('arm', str(urdf), 'config', own)
    assert f'arm:={urdf}' in commands['plant'] and args.arm == str(urdf)


# --- trajectory mode: limits and tolerances ---------------------------------------------------
def test_position_limits_zero_and_zero_mean_none_and_a_bad_pair_names_the_joint():
    joints = ['a', 'b', 'c']
    settings = controller_trajectory_settings({}, joints)  # the defaults: no limits
    assert settings.position_min == (-math.inf,) * 3 and settings.position_max == (math.inf,) * 3
    settings = controller_trajectory_settings(
        {'position_min': [-1.0, 0.0, 0.0], 'position_max': [1.0, 0.0, 0.5]}, joints)
    assert settings.position_min == (-1.0, -math.inf, 0.0)  # 0 is a limit unless both are 0
    assert settings.position_max == (1.0, math.inf, 0.5)
    for low, high in (([0.5, 0.0, 0.0], [0.5, 0.0, 0.0]), ([1.0, 0.0, 0.0], [-1.0, 0.0, 0.0])):
        with pytest.raises(ValueError, match='position_min.*joint a'):
            controller_trajectory_settings({'position_min': low, 'position_max': high}, joints)
    with pytest.raises(ValueError, match='position_max'):
        controller_trajectory_settings({'position_max': math.inf}, joints)  # 0 and 0 = none


def test_tolerances_zero_means_not_checked_and_they_change_at_run_time():
    settings = controller_trajectory_settings(
        {'path_tolerance': [0.1, 0.0, 0.2], 'goal_tolerance': 0.01, 'start_tolerance': 0.0,
         'goal_time': 0.5, 'stopped_velocity_tolerance': 0.0,
         'allow_partial_joints_goal': True}, ['a', 'b', 'c'])
    assert settings.path_tolerance == (0.1, 0.0, 0.2)  # 0 is the core's "not checked" too
    assert settings.goal_tolerance == (0.01,) * 3
    assert settings.start_tolerance == (math.inf,) * 3  # not checked: any distance
    assert settings.goal_time == 0.5 and settings.stopped_velocity_tolerance == 0.0
    assert settings.allow_partial_joints_goal
    assert controller_trajectory_settings({}, ['a']).start_tolerance == (0.01,)
    with pytest.raises(ValueError, match='path_tolerance'):
        controller_trajectory_settings({'path_tolerance': -0.1}, ['a'])
    controller = NODE_PARAMETERS['anat_controller']
    for name in ('path_tolerance', 'goal_tolerance', 'stopped_velocity_tolerance', 'goal_time',
                 'start_tolerance'):
        assert not controller[name].read_only, name
    for name in ('position_min', 'position_max', 'reference', 'joints'):
        assert controller[name].read_only, name


@pytest.mark.parametrize('arm', ARMS)
def test_arm_files_give_the_position_limits_of_their_model(arm):
    from anat_control.arms import load_arm

    nodes = load_parameter_file(arm_file(arm))
    controller = nodes['anat_controller']
    settings = controller_trajectory_settings(controller, controller['joints'])
    limits = load_arm(arm).position_limits
    if arm == 'anat3':  # the closed-form model has no joint limits
        assert np.all(np.isinf(limits))
    np.testing.assert_allclose(settings.position_min, limits[:, 0], rtol=0, atol=1e-8)
    np.testing.assert_allclose(settings.position_max, limits[:, 1], rtol=0, atol=1e-8)
    # bringup and the default scenario keep the sinusoid
    assert controller['reference'] == 'sinusoid'
    assert controller_core_reference(controller, len(controller['joints']))[0] == 'sinusoid'


def test_the_default_reference_is_hold_and_offline_runs_refuse_it(tmp_path):
    assert controller_core_reference({}, 3) == ('hold', None)
    assert controller_core_reference({'reference': 'trajectory'}, 3) == ('trajectory', None)
    mode, settings = controller_core_reference({'reference': 'quintic'}, 3)
    assert mode == 'quintic' and settings['duration'] == 4.0 and 'kind' not in settings
    path = write_params(tmp_path / 'hold.yaml', {'anat_controller': {'reference': 'hold'}})
    check_parameter_file(path)  # a valid file for the nodes
    with pytest.raises(ParameterFileError, match="'reference' is 'hold'"):
        offline_run(path)
    bad = write_params(tmp_path / 'bad.yaml', {'anat_controller': {
        'position_min': [1.0, 0.0, 0.0], 'position_max': [0.5, 0.0, 0.0]}})
    with pytest.raises(ParameterFileError, match='anat_controller.*position_min'):
        check_parameter_file(bad)
