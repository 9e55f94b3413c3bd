"""Joint trajectories with the semantics of ros2_control's joint_trajectory_controller (JTC).

Pure logic: plain numbers in, no rclpy and no message types. The node turns a
``trajectory_msgs/JointTrajectory`` into a :class:`TrajectoryGoal` (``joint_names``,
``points`` of ``(time_from_start_s, positions, velocities | None, accelerations | None)`` with
an empty list meaning "not given", ``header.stamp`` as ``start_time_ns``), hands it to a
:class:`TrajectoryFollower`, and asks the follower each control cycle for q_d, q̇_d, q̈_d and
q_d⁽³⁾ (from which the law forms ε, ε̇, ε̈ of the surface, eq. (4)) and for the goals that
finished.

The package follows ros2_controllers' split of the same ground (``trajectory.hpp``,
``tolerances.hpp``, ``trajectory_operations.hpp``), one module per job:

- :mod:`.goal`: the goal as plain data and its checks (:func:`check_goal` of its form,
  :func:`controller_index` of its joints and partial goals, :func:`check_points` against the
  limits);
- :mod:`.tolerances`: the controller's settings, a goal's tolerances (:func:`goal_limits`),
  angle wrapping;
- :mod:`.spline`: sampling, splines through knots and the points held as given;
- :mod:`.follower`: the follower's state machine (partial goals, timing, tolerance checks);
- :mod:`.waypoints`: a waypoint goal as the controller follows it, offline;
- :mod:`.files`: CSV and YAML waypoint files.

Every public name is importable from here, as from the single module this package was.
"""
from .files import (
    ACCELERATION_SUFFIX,
    TIME_COLUMN,
    VELOCITY_SUFFIX,
    load_waypoints,
    parse_waypoints_csv,
    parse_waypoints_yaml,
)
from .follower import FollowerSample, GoalStatus, Outcome, TrajectoryFollower
from .goal import (
    CAUSE_GOAL,
    CAUSE_JOINTS,
    CAUSE_OLD_STAMP,
    CAUSE_PATH,
    NONZERO_AT_END,
    NS_PER_S,
    TrajectoryGoal,
    TrajectoryPoint,
    TrajectoryRefused,
    check_goal,
    check_points,
    controller_index,
    goal_to_pose,
    seconds_to_ns,
)
from .spline import HeldPoints, SplineTrajectory
from .tolerances import (
    INTERPOLATION_METHODS,
    TrajectorySettings,
    goal_limits,
    near,
    wrap_angle,
)
from .waypoints import FollowedWaypoints, waypoints_reference

__all__ = [
    'ACCELERATION_SUFFIX', 'CAUSE_GOAL', 'CAUSE_JOINTS', 'CAUSE_OLD_STAMP', 'CAUSE_PATH',
    'INTERPOLATION_METHODS', 'NONZERO_AT_END', 'NS_PER_S', 'TIME_COLUMN', 'VELOCITY_SUFFIX',
    'FollowedWaypoints', 'FollowerSample', 'GoalStatus', 'HeldPoints', 'Outcome',
    'SplineTrajectory', 'TrajectoryFollower', 'TrajectoryGoal', 'TrajectoryPoint',
    'TrajectoryRefused', 'TrajectorySettings', 'check_goal', 'check_points', 'controller_index',
    'goal_limits', 'goal_to_pose', 'load_waypoints',
    'near', 'parse_waypoints_csv', 'parse_waypoints_yaml', 'seconds_to_ns', 'waypoints_reference',
    'wrap_angle',
]
