"""Run-time parameter changes (configuration.runtime): every changeable parameter of the
controller's table is applied to a running core, a read-only one is refused, and the node's
on-set-parameters callback goes through the same path."""
import math

import numpy as np
import pytest

from anat_control import topics
from anat_control.configuration import (
    NODE_PARAMETERS,
    controller_defaults,
    controller_law_settings,
    controller_trajectory_settings,
)
from anat_control.configuration.conversions import controller_core_options
from anat_control.configuration.definitions import (
    CONTROLLER_CHANGEABLE,
    TRAJECTORY_PARAMETER_NAMES,
)
from anat_control.configuration.runtime import GROUPS, UNAPPLIED, apply_changes
from anat_control.control.core import Command, ControllerCore

pytestmark = pytest.mark.unit

CONTROLLER = NODE_PARAMETERS[topics.CONTROLLER_NODE]
JOINTS = ('joint1', 'joint2', 'joint3')
Q0 = np.array([0.1, -0.2, 0.3])
MS = 1_000_000


def running_core():
    """A core made from the parameters' defaults, as the node makes it, in trajectory mode
    (so that the tolerances are in use), after 10 states."""
    values = {**controller_defaults(len(JOINTS)), 'joints': list(JOINTS),
              'reference': 'trajectory'}
    core = ControllerCore(JOINTS, controller_law_settings(values, 3), 'trajectory',
                          trajectory_settings=controller_trajectory_settings(values, JOINTS),
                          options=controller_core_options(values))
    for k in range(10):
        assert isinstance(step(core, k), Command)
    trajectory = {name: values[name] for name in TRAJECTORY_PARAMETER_NAMES}
    return core, trajectory


def step(core, k):
    return core.on_state(10**9 + k * 10 * MS, list(JOINTS), list(Q0), [0.0] * 3, [0.0] * 3,
                         wall_time_s=k * 0.01)


def another_value(param):
    """A valid value of ``param`` other than its default."""
    if param.type == 'bool':
        return not param.default
    if param.type == 'str':
        return next(c for c in param.choices if c != param.default)
    default = param.default if np.ndim(param.default) == 0 else param.default[0]
    value = default + 1 if param.type == 'int' else default * 1.5 + 0.1
    if param.high is not None and not value < param.high:   # at the top: go down
        low = param.low if param.low is not None else default - 2
        value = (default + low) / 2 if param.type == 'float' else default - 1
    return value


def effective(settings, name):
    """The value of a parameter in the core's settings()."""
    for group in ('law', 'trajectory'):
        if name in settings[group]:
            return settings[group][name]
    return settings[name]


@pytest.mark.slow
def test_every_changeable_parameter_is_applied_by_one_of_the_settings():
    assert UNAPPLIED == ()
    taken = {name for names in GROUPS.values() for name in names}
    assert set(CONTROLLER_CHANGEABLE) <= taken
    # and what the core takes at run time is what the table says may change
    core, _ = running_core()
    for name in GROUPS['options']:
        if CONTROLLER[name].read_only:
            with pytest.raises(ValueError, match='cannot change'):
                core.configure(**{name: another_value(CONTROLLER[name])})


#: Changeable parameters the core refuses in this set-up, and the reason it gives.
REFUSED = {'m_bar_source': "needs the arm's model"}   # the core here has no arm model


@pytest.mark.parametrize('name', CONTROLLER_CHANGEABLE)
@pytest.mark.slow
def test_each_changeable_parameter_changes_on_a_running_core(name):
    param = CONTROLLER[name]
    core, trajectory = running_core()
    before = effective(core.settings(), name)
    value = another_value(param)
    if name in REFUSED:   # refused with its reason, and nothing changed
        settings = core.settings()
        with pytest.raises(ValueError, match=REFUSED[name]):
            apply_changes(core, trajectory, {name: value})
        assert core.settings() == settings
        return
    merged, applied = apply_changes(core, trajectory, {name: value})
    after = effective(core.settings(), name)
    assert after != before, f'{name}: {before} -> {after}'
    expected = value
    if name == 'law':
        assert core.law.name == value
    elif param.type == 'per_joint':
        assert after == [pytest.approx(value)] * 3
    else:
        assert after == pytest.approx(expected) if isinstance(value, float) else after == value
    group = next(g for g, names in GROUPS.items() if name in names)
    assert applied == {group: {name: param.validate(value, 3)}}
    if group == 'trajectory':
        assert merged[name] == param.validate(value, 3)
    answer = step(core, 10)                  # and the core goes on answering states
    assert isinstance(answer, Command) and np.all(np.isfinite(answer.tau))


def test_a_read_only_parameter_or_a_bad_value_is_refused_and_nothing_changes():
    core, trajectory = running_core()
    before = core.settings()
    for given, words in (({'reference': 'sinusoid'}, 'read only'),
                         ({'joints': ['a', 'b', 'c']}, 'read only'),
                         ({'lambda1': 9.0, 'state_timeout_s': -1.0}, 'state_timeout_s'),
                         ({'goal_time': 2.0, 'cmd_timeout': 1.0}, 'cmd_timeout')):
        with pytest.raises(ValueError, match=words):
            apply_changes(core, trajectory, given)
        assert core.settings() == before
    assert core.state_timeout_s == 0.5 and not math.isnan(core.max_state_age_s)


def test_the_node_applies_changes_through_the_same_path():
    pytest.importorskip('rclpy')
    from anat_control.nodes.controller import ControllerNode

    names = ControllerNode._on_set_parameters.__code__.co_names
    assert 'apply_changes' in names and 'check_changeable' in names
