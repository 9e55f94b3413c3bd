"""A FollowJointTrajectory goal's own tolerances, cancel, and what the action client is told.

Pure logic (the follower and :mod:`anat_control.control.action_results`), no ROS.
"""
from __future__ import annotations

import numpy as np
import pytest
from support.trajectory_helpers import J3, MS, Q0, T0, S, cubic_goal, held, off, run

from anat_control.control import action_results
from anat_control.control.action_results import action_result
from anat_control.reference.trajectory import (
    CAUSE_GOAL,
    CAUSE_JOINTS,
    CAUSE_OLD_STAMP,
    CAUSE_PATH,
    GoalStatus,
    Outcome,
    TrajectoryGoal,
    TrajectoryRefused,
)

pytestmark = pytest.mark.unit


def with_tolerances(**tolerances) -> TrajectoryGoal:
    goal = cubic_goal()
    return TrajectoryGoal(goal.joint_names, goal.points, **tolerances)


def test_a_goal_path_tolerance_overrides_the_setting_for_its_joint_only():
    follower = held(path_tolerance=0.05)
    follower.submit(with_tolerances(path_tolerance=(('j2', 0.01),)), T0)
    _, statuses = run(follower, T0, T0 + 2 * S, offset=off(1, 0.02, T0 + S))
    assert [(s.outcome, s.cause) for s in statuses] == [(Outcome.ABORTED, CAUSE_PATH)]
    assert 'joint j2' in statuses[0].reason and '> 0.01 rad' in statuses[0].reason
    # j1 keeps the setting 0.05: 0.02 off is within it
    follower = held(path_tolerance=0.05)
    follower.submit(with_tolerances(path_tolerance=(('j2', 0.01),)), T0)
    _, statuses = run(follower, T0, T0 + 5 * S, offset=off(0, 0.02, T0 + S))
    assert [s.outcome for s in statuses] == [Outcome.SUCCEEDED]


def test_zero_keeps_the_setting_and_negative_removes_the_limit():
    follower = held(path_tolerance=0.01)
    follower.submit(with_tolerances(path_tolerance=(('j1', 0.0), ('j2', -1.0))), T0)
    _, statuses = run(follower, T0, T0 + 5 * S, offset=off(1, 0.5, T0 + S))
    assert [s.outcome for s in statuses] == [Outcome.SUCCEEDED]  # j2 unchecked
    follower = held(path_tolerance=0.01)
    follower.submit(with_tolerances(path_tolerance=(('j1', 0.0),)), T0)
    _, statuses = run(follower, T0, T0 + 2 * S, offset=off(0, 0.02, T0 + S))
    assert [s.outcome for s in statuses] == [Outcome.ABORTED]  # j1 keeps 0.01


def test_goal_tolerance_and_goal_time_of_the_goal():
    follower = held(goal_tolerance=0.1, goal_time=0.0)
    follower.submit(with_tolerances(goal_tolerance=(('j3', 0.01, 0.0),),
                                    goal_time_tolerance=0.5), T0)
    _, statuses = run(follower, T0, T0 + 5 * S, offset=off(2, 0.05, T0 + 2 * S))
    assert [(s.outcome, s.cause) for s in statuses] == [(Outcome.ABORTED, CAUSE_GOAL)]
    assert statuses[0].stamp_ns == T0 + 3510 * MS and 'goal_time 0.5 s' in statuses[0].reason
    # a negative goal_time_tolerance waits without limit even when the setting has one
    follower = held(goal_tolerance=0.01, goal_time=0.5)
    follower.submit(with_tolerances(goal_time_tolerance=-1.0), T0)
    _, statuses = run(follower, T0, T0 + 6 * S, offset=off(2, 0.05, T0 + 2 * S))
    assert statuses == []
    # the goal's velocity tolerance replaces stopped_velocity_tolerance for its joint
    follower = held(stopped_velocity_tolerance=0.01, goal_time=0.5)
    follower.submit(with_tolerances(goal_tolerance=(('j1', 0.0, 0.5),)), T0)
    _, statuses = run(follower, T0, T0 + 5 * S,
                      velocity=lambda stamp: np.array([0.2, 0.0, 0.0]))
    assert [s.outcome for s in statuses] == [Outcome.SUCCEEDED]


@pytest.mark.parametrize('tolerances, reason', [
    (dict(path_tolerance=(('gripper', 0.1),)), "names joint(s) ['gripper']"),
    (dict(goal_tolerance=(('j1', float('nan'), 0.0),)), 'not finite'),
    (dict(goal_tolerance=(('j1', 0.1),)), 'entries are (joint name, position, velocity)'),
    (dict(goal_time_tolerance=float('inf')), 'goal_time_tolerance'),
])
def test_bad_tolerances_refuse_the_goal(tolerances, reason):
    follower = held()
    try:
        status = follower.submit(with_tolerances(**tolerances), T0)
    except TrajectoryRefused as refusal:  # malformed before the follower sees it
        assert reason in str(refusal)
        return
    assert status.outcome is Outcome.REFUSED and reason in status.reason, status


def test_refusals_say_their_cause():
    follower = held()
    unknown = follower.submit(TrajectoryGoal(('gripper',), [(1.0, [0.1])]), T0)
    assert unknown.cause == CAUSE_JOINTS
    partial = follower.submit(TrajectoryGoal(('j1',), [(1.0, [0.1])]), T0)
    assert partial.cause == CAUSE_JOINTS
    old = follower.submit(TrajectoryGoal(J3, [(1.0, Q0)], T0 - 2 * S), T0)
    assert old.cause == CAUSE_OLD_STAMP


def test_cancel_holds_the_desired_position_of_the_cancel_at_rest():
    follower = held()
    goal_id = follower.submit(cubic_goal(), T0).goal_id
    samples, _ = run(follower, T0, T0 + 1500 * MS)
    q_d = samples[-1][1].q_d
    (status,) = follower.cancel(goal_id)
    assert status.outcome is Outcome.CANCELED and status.stamp_ns == T0 + 1500 * MS
    later, statuses = run(follower, T0 + 1510 * MS, T0 + 3 * S)
    assert statuses == []
    for _, sample in later:
        np.testing.assert_array_equal(sample.q_d, q_d)
        assert not sample.dq_d.any() and sample.goal_id is None
    assert follower.cancel(goal_id) == ()  # already ended


def test_cancel_of_a_waiting_goal_drops_it():
    follower = held()
    goal_id = follower.submit(cubic_goal(T0 + S), T0).goal_id
    (status,) = follower.cancel(goal_id)
    assert status.outcome is Outcome.CANCELED and 'before it started' in status.reason
    _, statuses = run(follower, T0, T0 + 5 * S)
    assert statuses == [] and follower.active_goal_id is None


@pytest.mark.parametrize('outcome, cause, state, code', [
    (Outcome.SUCCEEDED, '', 'succeeded', action_results.SUCCESSFUL),
    (Outcome.CANCELED, '', 'canceled', action_results.SUCCESSFUL),
    (Outcome.REPLACED, '', 'aborted', action_results.INVALID_GOAL),
    (Outcome.ABORTED, CAUSE_PATH, 'aborted', action_results.PATH_TOLERANCE_VIOLATED),
    (Outcome.ABORTED, CAUSE_GOAL, 'aborted', action_results.GOAL_TOLERANCE_VIOLATED),
    (Outcome.ABORTED, '', 'aborted', action_results.INVALID_GOAL),
    (Outcome.REFUSED, CAUSE_JOINTS, 'rejected', action_results.INVALID_JOINTS),
    (Outcome.REFUSED, CAUSE_OLD_STAMP, 'rejected', action_results.OLD_HEADER_TIMESTAMP),
    (Outcome.REFUSED, '', 'rejected', action_results.INVALID_GOAL),
])
def test_what_the_action_client_is_told(outcome, cause, state, code):
    result = action_result(GoalStatus(7, outcome, 'why', T0, cause))
    assert (result.state, result.error_code) == (state, code)
    assert result.error_string == ('preempted: why' if outcome is Outcome.REPLACED else 'why')
    assert action_result(GoalStatus(7, Outcome.ACCEPTED, '', T0)) is None


def test_the_codes_are_control_msgs_own():
    control_msgs = pytest.importorskip('control_msgs.action')
    result = control_msgs.FollowJointTrajectory.Result
    for name in ('SUCCESSFUL', 'INVALID_GOAL', 'INVALID_JOINTS', 'OLD_HEADER_TIMESTAMP',
                 'PATH_TOLERANCE_VIOLATED', 'GOAL_TOLERANCE_VIOLATED'):
        assert getattr(action_results, name) == getattr(result, name), name


# --- JTC's parameters: interpolation_method, cmd_timeout, continuous joints ---------------------
def test_interpolation_none_holds_each_point_from_its_time_on():
    follower = held(interpolation_method='none')
    follower.submit(cubic_goal(), T0)
    samples, statuses = run(follower, T0, T0 + 4 * S)
    by_time = {(stamp - T0) / S: sample for stamp, sample in samples}
    np.testing.assert_array_equal(by_time[0.5].q_d, Q0)           # the start until 1 s
    np.testing.assert_array_equal(by_time[1.0].q_d, [0.5] * 3)    # then point 1 as given
    np.testing.assert_array_equal(by_time[1.0].dq_d, [0.4] * 3)
    np.testing.assert_array_equal(by_time[2.5].q_d, [0.2] * 3)
    np.testing.assert_array_equal(by_time[3.5].q_d, [-0.1] * 3)
    assert not by_time[3.5].dq_d.any()
    assert [s.outcome for s in statuses] == [Outcome.SUCCEEDED]


def test_cmd_timeout_ends_a_goal_that_never_meets_its_tolerance():
    follower = held(goal_tolerance=0.01, goal_time=0.0, cmd_timeout=1.0)
    follower.submit(cubic_goal(), T0)
    _, statuses = run(follower, T0, T0 + 6 * S, offset=off(2, 0.05, T0 + 2 * S))
    assert [(s.outcome, s.cause) for s in statuses] == [(Outcome.ABORTED, CAUSE_GOAL)]
    assert statuses[0].stamp_ns == T0 + 4010 * MS and 'cmd_timeout' in statuses[0].reason
    with pytest.raises(ValueError, match='longer than goal_time'):
        held(goal_time=2.0, cmd_timeout=1.0)


def test_a_continuous_joint_takes_the_short_way_and_its_error_is_wrapped():
    q0 = np.array([0.1, -0.2, 3.0])
    follower = held(q0=q0, continuous_joints=('j3',), path_tolerance=0.05)
    follower.submit(TrajectoryGoal(J3, [(1.0, (0.1, -0.2, -3.0))]), T0)
    samples, _ = run(follower, T0, T0 + 500 * MS)
    # -3.0 is 0.28 rad ahead across π, not 6 rad back
    end = follower.desired(T0 + S)[0]
    assert end[2] == pytest.approx(-3.0 + 2 * np.pi)
    assert all(3.0 <= s.q_d[2] <= end[2] + 1e-12 for _, s in samples)
    # the driver reports the angle wrapped into [-π, π): no path violation
    _, statuses = run(follower, T0 + 510 * MS, T0 + 2 * S,
                      offset=lambda stamp: np.array([0.0, 0.0, -2 * np.pi]))
    assert [s.outcome for s in statuses] == [Outcome.SUCCEEDED]
    with pytest.raises(ValueError, match='not among the joints'):
        held(continuous_joints=('wrist',))


@pytest.mark.slow
def test_the_core_gives_the_law_the_wrapped_error_of_a_continuous_joint():
    from test_controller_core import EFFORT, state

    from anat_control.control import ControllerCore
    from anat_control.reference.trajectory import TrajectorySettings

    near_pi = np.array([0.6, -0.4, np.pi - 0.001])
    cores = {}
    for continuous in ((), ('j3',)):
        core = ControllerCore(J3, reference='trajectory', trajectory_settings=TrajectorySettings(
            J3, continuous_joints=continuous))
        state(core, 0, q=near_pi, effort=EFFORT)
        # the driver wraps the angle: just past π it reports -π + 0.001
        cores[continuous] = state(core, 1, q=near_pi + [0.0, 0.0, 0.002 - 2 * np.pi])
    wrapped, raw = cores[('j3',)], cores[()]
    assert abs(wrapped.error_q[2]) == pytest.approx(0.002)
    assert abs(raw.error_q[2]) > 6.0  # without it, a 2π error
    assert np.all(np.isfinite(wrapped.tau))
