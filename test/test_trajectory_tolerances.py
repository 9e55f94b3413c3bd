"""Tolerances (reference.trajectory.tolerances) as the follower checks them, and the
settings' own checks."""
import math

import numpy as np
import pytest
from support.trajectory_helpers import J3, MS, Q0, T0, Z3, S, cubic_goal, held, off, run

from anat_control.reference import Hold
from anat_control.reference.trajectory import (
    CAUSE_JOINTS,
    Outcome,
    SplineTrajectory,
    TrajectoryGoal,
    TrajectoryRefused,
    TrajectorySettings,
    goal_limits,
)
from anat_control.reference.trajectory_parameters import TRAJECTORY_SETTINGS_PARAMETERS

pytestmark = pytest.mark.unit


# --- tolerances ----------------------------------------------------------------------------
def test_a_path_tolerance_violation_aborts_names_the_joint_and_holds_the_measured_pose():
    follower = held(path_tolerance=[0.05, 0.01, 0.05])
    goal_id = follower.submit(cubic_goal(), T0).goal_id
    samples, statuses = run(follower, T0, T0 + 2 * S, offset=off(1, 0.02, T0 + S))
    assert [(s.goal_id, s.outcome) for s in statuses] == [(goal_id, Outcome.ABORTED)]
    reason = statuses[0].reason
    assert 'path tolerance violated on joint j2' in reason and '0.02 rad > 0.01 rad' in reason
    assert statuses[0].stamp_ns == T0 + S
    stamp, at_abort = next((t, s) for t, s in samples if s.statuses)
    measured = follower.reference.evaluate(0.0)[0]
    np.testing.assert_array_equal(at_abort.q_d, measured)  # hold the measured position
    assert not at_abort.dq_d.any() and at_abort.goal_id is None
    expected = SplineTrajectory([(0.0, Q0, Z3, Z3), (1.0, [0.5] * 3, [0.4] * 3),
                                 (2.0, [0.2] * 3, [-0.3] * 3)]).evaluate(1.0)[0]
    np.testing.assert_allclose(measured, expected + [0.0, 0.02, 0.0], atol=1e-12)


def test_a_zero_tolerance_is_not_checked():
    follower = held(path_tolerance=0.0, goal_tolerance=0.0, stopped_velocity_tolerance=0.0,
                    goal_time=0.5)
    follower.submit(cubic_goal(), T0)
    _, statuses = run(follower, T0, T0 + 5 * S, offset=off(0, 0.5),
                      velocity=lambda stamp: np.full(3, 2.0))
    assert [s.outcome for s in statuses] == [Outcome.SUCCEEDED]


def test_the_path_is_not_checked_before_the_start_nor_after_the_end():
    follower = held(path_tolerance=0.01)
    follower.submit(cubic_goal(T0 + S), T0)
    _, statuses = run(follower, T0, T0 + S - MS, offset=off(0, 0.5))
    assert not statuses
    _, statuses = run(follower, T0 + S, T0 + 5 * S, offset=off(0, 0.5, T0 + 4 * S))
    assert [s.outcome for s in statuses] == [Outcome.SUCCEEDED]


def test_the_first_sample_is_checked_even_past_the_end():
    follower = held(path_tolerance=0.01)
    follower.submit(TrajectoryGoal(J3, [(0.001, Q0, Z3)]), T0)
    status = follower.update(T0 + 10 * MS, Q0 + [0.0, 0.0, 0.03]).statuses
    assert [s.outcome for s in status] == [Outcome.ABORTED] and 'joint j3' in status[0].reason


@pytest.mark.slow
def test_the_goal_must_be_reached_within_goal_time():
    follower = held(goal_tolerance=0.01, goal_time=0.5)
    follower.submit(cubic_goal(), T0)
    samples, statuses = run(follower, T0, T0 + 5 * S, offset=off(2, 0.05, T0 + 2 * S))
    assert [s.outcome for s in statuses] == [Outcome.ABORTED]
    assert statuses[0].stamp_ns == T0 + 3510 * MS  # the first sample more than 0.5 s late
    reason = statuses[0].reason
    assert 'within goal_time 0.5 s' in reason and 'joint j3: |ε| = 0.05 rad > 0.01 rad' in reason
    # reached late but within goal_time: success
    follower = held(goal_tolerance=0.01, goal_time=0.5)
    follower.submit(cubic_goal(), T0)
    _, statuses = run(follower, T0, T0 + 5 * S,
                      offset=lambda t: np.full(3, 0.05 if t < T0 + 3300 * MS else 0.0))
    assert [(s.outcome, s.stamp_ns) for s in statuses] == [(Outcome.SUCCEEDED, T0 + 3300 * MS)]


def test_with_goal_time_zero_the_goal_waits_until_it_is_reached():
    follower = held(goal_tolerance=0.01, goal_time=0.0)
    follower.submit(cubic_goal(), T0)
    _, statuses = run(follower, T0, T0 + 30 * S, step_ns=50 * MS,
                      offset=lambda t: np.full(3, 0.05 if t < T0 + 20 * S else 0.0))
    assert [(s.outcome, s.stamp_ns) for s in statuses] == [(Outcome.SUCCEEDED, T0 + 20 * S)]


@pytest.mark.slow
def test_the_arm_must_have_stopped():
    follower = held(goal_time=1.0)  # stopped_velocity_tolerance: JTC's default 0.01 rad/s
    follower.submit(cubic_goal(), T0)
    _, statuses = run(follower, T0, T0 + 6 * S,
                      velocity=lambda t: np.array([0.0, 0.05, 0.0]) if t >= T0 + 3 * S else
                      follower.desired(t)[1])
    assert [s.outcome for s in statuses] == [Outcome.ABORTED]
    assert 'joint j2: |q̇ − q̇_d| = 0.05 rad/s > 0.01 rad/s' in statuses[0].reason
    follower = held()
    follower.submit(cubic_goal(), T0)
    _, statuses = run(follower, T0, T0 + 6 * S,
                      velocity=lambda t: np.full(3, 0.05 if t < T0 + 4 * S else 0.005))
    assert [(s.outcome, s.stamp_ns) for s in statuses] == [(Outcome.SUCCEEDED, T0 + 4 * S)]


def test_tolerances_changed_at_run_time_apply_from_the_next_sample():
    follower = held()
    follower.submit(cubic_goal(), T0)
    _, statuses = run(follower, T0, T0 + S, offset=off(0, 0.02))
    assert not statuses  # not checked yet
    follower.configure(TrajectorySettings(J3, path_tolerance=0.01))
    status = follower.update(T0 + S + 10 * MS, follower.desired(T0 + S + 10 * MS)[0] + 0.02)
    assert [s.outcome for s in status.statuses] == [Outcome.ABORTED]
    with pytest.raises(ValueError, match='joints cannot change'):
        follower.configure(TrajectorySettings(('j1', 'j2')))


def test_an_abort_drops_the_goal_waiting_to_start():
    follower = held(path_tolerance=0.01)
    follower.submit(cubic_goal(), T0)
    follower.update(T0, Q0)  # it starts (one goal waits at a time: it must start first)
    waiting = follower.submit(cubic_goal(T0 + 10 * S), T0)
    _, statuses = run(follower, T0, T0 + 12 * S, step_ns=50 * MS, offset=off(0, 0.02, T0 + S))
    assert [s.outcome for s in statuses] == [Outcome.ABORTED, Outcome.ABORTED]
    assert statuses[1].goal_id == waiting.goal_id and 'dropped' in statuses[1].reason
    assert follower.active_goal_id is None and isinstance(follower.reference, Hold)


def test_settings_say_what_is_wrong():
    with pytest.raises(ValueError, match="'position_max' must be one number or a list of 3"):
        TrajectorySettings(J3, position_max=[1.0, 2.0])
    with pytest.raises(ValueError, match=r"position_min > position_max for joint\(s\) \['j2'\]"):
        TrajectorySettings(J3, position_min=[0.0, 1.0, 0.0], position_max=[1.0, 0.5, 1.0])
    with pytest.raises(ValueError, match="'path_tolerance' must be >= 0"):
        TrajectorySettings(J3, path_tolerance=-0.1)
    with pytest.raises(ValueError, match="'goal_time' must be a number, got NaN"):
        TrajectorySettings(J3, goal_time=math.nan)
    with pytest.raises(ValueError, match='distinct'):
        TrajectorySettings(('a', 'a'))


def test_the_settings_defaults_are_their_parameters_defaults():
    """TrajectorySettings validates each field by its Param (reference.trajectory_parameters):
    the class's defaults are the Params' (one default per setting)."""
    settings = TrajectorySettings(J3)
    for param in TRAJECTORY_SETTINGS_PARAMETERS:
        value = getattr(settings, param.name)
        expected = param.default
        if param.type == 'per_joint':
            expected = (float(param.default),) * 3
        elif param.type == 'str_list':
            expected = tuple(param.default)
        assert value == expected, param.name


def test_a_goals_tolerances_override_the_settings_in_controller_order():
    """control_msgs' meaning: 0 keeps the setting (NaN here), a negative value checks nothing
    (0 here); goal_time_tolerance 0 keeps the setting (None)."""
    goal = TrajectoryGoal(J3, [(1.0, Z3)], path_tolerance=[('j3', 0.2), ('j1', 0.0)],
                          goal_tolerance=[('j2', -1.0, 0.05)], goal_time_tolerance=2.0)
    limits = goal_limits(goal, TrajectorySettings(J3))
    np.testing.assert_array_equal(limits.path, [math.nan, math.nan, 0.2])
    np.testing.assert_array_equal(limits.goal, [math.nan, 0.0, math.nan])
    np.testing.assert_array_equal(limits.stopped, [math.nan, 0.05, math.nan])
    assert limits.goal_time == 2.0
    assert goal_limits(TrajectoryGoal(J3, [(1.0, Z3)]), TrajectorySettings(J3)).goal_time is None
    unknown = r"path_tolerance names joint\(s\) \['jX'\]"
    with pytest.raises(TrajectoryRefused, match=unknown) as refused:
        goal_limits(TrajectoryGoal(J3, [(1.0, Z3)], path_tolerance=[('jX', 0.1)]),
                    TrajectorySettings(J3))
    assert refused.value.cause == CAUSE_JOINTS
