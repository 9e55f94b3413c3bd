"""A FollowJointTrajectory goal's own tolerances, cancel, and what the action client is told.

Pure logic (the follower and :mod:`anat_control.control.action_results`), no ROS.
"""
from __future__ import annotations

import numpy as np
import pytest
from test_trajectory import J3, MS, Q0, T0, S, cubic_goal, held, off, run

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
