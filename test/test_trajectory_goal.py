"""The goal and its checks (reference.trajectory.goal): check_goal of its form,
controller_index of its joints (partial goals), check_points against the limits, goal_to_pose."""

import pytest
from support.trajectory_helpers import J3, Z3

from anat_control.reference.trajectory import (
    CAUSE_JOINTS,
    TrajectoryGoal,
    TrajectoryPoint,
    TrajectoryRefused,
    TrajectorySettings,
    check_goal,
    check_points,
    controller_index,
    goal_to_pose,
)

pytestmark = pytest.mark.unit


def test_check_goal_alone_refuses_what_is_malformed_whatever_the_controller():
    check_goal(TrajectoryGoal(('a',), [(0.5, [1.0])]))
    with pytest.raises(TrajectoryRefused, match='strictly increase'):
        check_goal(TrajectoryGoal(('a',), [(0.5, [1.0]), (0.5, [2.0])]))
    with pytest.raises(TrajectoryRefused, match='list of numbers'):
        TrajectoryPoint(1.0, ['x'])
    with pytest.raises(TrajectoryRefused, match='integer number of nanoseconds'):
        TrajectoryGoal(('a',), [(1.0, [0.0])], 1.5)


def test_goal_to_pose_refuses_what_it_cannot_do():
    with pytest.raises(TrajectoryRefused, match='duration must be > 0'):
        goal_to_pose(J3, Z3, 0.0)
    with pytest.raises(TrajectoryRefused, match='2 positions for 3 joints'):
        goal_to_pose(J3, [0.0, 0.0], 1.0)


def test_a_goal_maps_to_the_controller_by_name_and_partial_goals_need_the_setting():
    settings = TrajectorySettings(J3)
    goal = TrajectoryGoal(('j3', 'j1', 'j2'), [(1.0, Z3)])
    assert controller_index(goal, settings).tolist() == [2, 0, 1]
    with pytest.raises(TrajectoryRefused, match=r"\['jX'\] are not controlled") as refused:
        controller_index(TrajectoryGoal(('j1', 'jX'), [(1.0, [0.0, 0.0])]), settings)
    assert refused.value.cause == CAUSE_JOINTS
    partial = TrajectoryGoal(('j2',), [(1.0, [0.0])])
    with pytest.raises(TrajectoryRefused, match=r"leaves out joint\(s\) \['j1', 'j3'\]"):
        controller_index(partial, settings)
    allowed = TrajectorySettings(J3, allow_partial_joints_goal=True)
    assert controller_index(partial, allowed).tolist() == [1]


def test_points_are_checked_against_the_limits_and_the_end_at_rest():
    settings = TrajectorySettings(J3, position_min=-1.0, position_max=[1.0, 2.0, 1.0])
    inside = TrajectoryGoal(('j2', 'j1'), [(1.0, [1.5, 0.5], [0.0, 0.0])])
    check_points(inside, settings, controller_index(inside, TrajectorySettings(
        J3, allow_partial_joints_goal=True)))
    outside = TrajectoryGoal(J3, [(1.0, [0.0, 2.5, 0.0])])
    with pytest.raises(TrajectoryRefused, match='2.5 rad of joint j2 is outside its limits'):
        check_points(outside, settings, controller_index(outside, settings))
    moving = TrajectoryGoal(J3, [(1.0, Z3, [0.0, 0.0, 0.3])])
    with pytest.raises(TrajectoryRefused, match='joint j3 a velocity of 0.3'):
        check_points(moving, settings, controller_index(moving, settings))
    check_points(moving, TrajectorySettings(J3, allow_nonzero_velocity_at_trajectory_end=True),
                 controller_index(moving, settings))
