"""The goal and the checks of its form (reference.trajectory.goal): check_goal, goal_to_pose."""

import pytest
from trajectory_helpers import J3, Z3

from anat_control.reference.trajectory import (
    TrajectoryGoal,
    TrajectoryPoint,
    TrajectoryRefused,
    check_goal,
    goal_to_pose,
)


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
