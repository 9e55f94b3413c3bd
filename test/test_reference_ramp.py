"""The ramp reference kind (reference/kinds/ramp.py): its values, and that the registry line
alone makes it a controller mode with its parameters, an offline reference and a tune move."""
import numpy as np
import pytest

from anat_control import topics
from anat_control.configuration import (
    NODE_PARAMETERS,
    controller_core_reference,
    controller_reference,
    controller_reference_settings,
)
from anat_control.control.core import Command, ControllerCore
from anat_control.control.options import MODES
from anat_control.laws import LawSettings
from anat_control.reference import make_reference
from anat_control.reference.kinds.ramp import Ramp
from anat_control.sim.scenario import get_scenario
from anat_control.sim.simulate import simulate
from anat_control.tools.tune import reference_values

pytestmark = pytest.mark.unit

J3 = ('joint1', 'joint2', 'joint3')
START, GOAL = np.array([0.1, -0.2, 0.0]), np.array([0.5, 0.2, -0.3])


def test_the_ramp_goes_from_start_to_goal_at_constant_velocity_then_holds():
    ramp = Ramp(start=START, goal=GOAL, duration=2.0, t_start=1.0)
    for t in (0.0, 0.5, 1.0):
        q, dq, ddq, dddq = ramp.evaluate(t)
        np.testing.assert_array_equal(q, START)
        assert not dq.any() and not ddq.any() and not dddq.any()
    for t in (1.2, 2.0, 2.9):
        q, dq, ddq, _ = ramp.evaluate(t)
        np.testing.assert_allclose(q, START + (GOAL - START) * (t - 1.0) / 2.0)
        np.testing.assert_allclose(dq, (GOAL - START) / 2.0)
        assert not ddq.any()
        h = 1e-6   # the velocity is the derivative of the position inside the ramp
        np.testing.assert_allclose((ramp.evaluate(t + h)[0] - ramp.evaluate(t - h)[0]) / (2 * h),
                                   dq, atol=1e-8)
    for t in (3.0, 10.0):
        q, dq, _, _ = ramp.evaluate(t)
        np.testing.assert_allclose(q, GOAL)
        assert not dq.any()


@pytest.mark.parametrize('settings,name', [({'duration': 0.0}, 'duration'),
                                           ({'t_start': -1.0}, 't_start'),
                                           ({'start': [0, 0], 'goal': [1, 1, 1]}, 'goal'),
                                           ({'goal': [0.1, np.nan, 0.2]}, 'goal')])
def test_bad_ramp_settings_are_refused_by_name(settings, name):
    with pytest.raises(ValueError, match=name):
        make_reference('ramp', **settings)


def test_the_registry_line_makes_it_a_controller_mode_with_its_parameters():
    controller = NODE_PARAMETERS[topics.CONTROLLER_NODE]
    assert 'ramp' in MODES and 'ramp' in controller['reference'].choices
    assert {'ramp_start', 'ramp_goal', 'ramp_duration', 'ramp_t_start'} <= set(controller)
    values = {'reference': 'ramp', 'ramp_goal': list(GOAL), 'ramp_duration': 2.0}
    settings = controller_reference_settings(values, 3)
    assert settings == {'kind': 'ramp', 'start': [0.0] * 3, 'goal': list(GOAL),
                        'duration': 2.0, 't_start': 1.0}
    assert isinstance(controller_reference(values, 3), Ramp)
    mode, core_settings = controller_core_reference(values, 3)
    core = ControllerCore(J3, LawSettings(), mode, reference_settings=core_settings)
    for t in (0.0, 1.5, 2.0):
        command = core.on_state(10**9 + int(t * 1e9), list(J3), [0.0] * 3, [0.0] * 3,
                                wall_time_s=t)
        assert isinstance(command, Command), command
        np.testing.assert_allclose(command.q_d, GOAL * min(max(t - 1.0, 0.0) / 2.0, 1.0))
    assert core.settings()['reference']['mode'] == 'ramp'


@pytest.mark.slow
def test_it_runs_offline_and_tune_builds_a_move_of_it():
    scenario = get_scenario('paper', duration=6.0).replace(
        q0=(0.0, 0.0, 0.0), reference={'kind': 'ramp', 'start': [0.0] * 3,
                                        'goal': [0.3, 0.2, 0.1], 'duration': 2.0})
    trace = simulate(scenario, LawSettings())
    assert np.all(np.isfinite(trace.tau))
    assert np.max(np.abs(trace.q[-1] - [0.3, 0.2, 0.1])) < 0.01   # held at the goal
    controller = {'reference_offset': [0.0, 0.1, 0.0], 'reference_amplitude': 0.2}
    limits = np.array([[-np.inf, np.inf], [-np.inf, 0.25], [-np.inf, np.inf]])
    values = reference_values('ramp', controller, limits, 3)
    assert values == {'reference': 'ramp', 'ramp_start': [0.0, 0.1, 0.0],
                      'ramp_goal': [0.2, 0.2, 0.2], 'ramp_duration': 3.0, 'ramp_t_start': 1.0}
