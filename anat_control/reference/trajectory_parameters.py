"""The limits and tolerances of ``trajectory`` mode, each defined once as a
:class:`~anat_control.params.Param`, JTC's names where JTC has the setting.

These are the settings in the core's terms (:class:`~anat_control.reference.trajectory.
TrajectorySettings` validates each field by its Param and nothing else): ``-inf`` / ``inf``
are no position limit, a ``start_tolerance`` of ``inf`` is any distance, a tolerance of 0
is not checked. The controller node's parameters are these with the ROS encodings
(:data:`anat_control.configuration.definitions.TRAJECTORY_PARAMETERS`: numbers finite, 0 and
0 for no position limits, a start tolerance of 0 not checked).
"""
from __future__ import annotations

import math

from ..params import Param

INTERPOLATION_METHODS = ('splines', 'none')
_NONNEG = dict(low=0.0)

TRAJECTORY_SETTINGS_PARAMETERS = (
    Param('position_min', 'per_joint', -math.inf,
          'trajectory: lowest position a trajectory point may give, per joint (rad); -inf = '
          'none'),
    Param('position_max', 'per_joint', math.inf,
          'trajectory: highest position a trajectory point may give, per joint (rad); inf = '
          'none'),
    Param('path_tolerance', 'per_joint', 0.0,
          'trajectory: largest |ε| per joint while a trajectory runs, else it is aborted and '
          "the arm holds (rad); JTC's constraints.<joint>.trajectory; 0 = not checked",
          read_only=False, **_NONNEG),
    Param('goal_tolerance', 'per_joint', 0.0,
          'trajectory: largest |ε| per joint at the end for the goal to succeed (rad); '
          "JTC's constraints.<joint>.goal; 0 = not checked", read_only=False, **_NONNEG),
    Param('stopped_velocity_tolerance', 'float', 0.01,
          'trajectory: largest |q̇ − q̇_d| at the end for the goal to succeed (rad/s); '
          "JTC's constraints.stopped_velocity_tolerance; 0 = not checked", read_only=False,
          **_NONNEG),
    Param('goal_time', 'float', 0.0,
          'trajectory: time after the last point to meet the goal tolerances, else the goal '
          "is aborted (s); JTC's constraints.goal_time; 0 = wait without limit",
          read_only=False, **_NONNEG),
    Param('start_tolerance', 'per_joint', 0.01,
          'trajectory: largest distance of a first point at time_from_start 0 from the '
          'desired position, per joint (rad), else the goal is refused (JTC would jump to '
          'it); inf = any', read_only=False, **_NONNEG),
    Param('allow_partial_joints_goal', 'bool', False,
          'trajectory: accept goals that name only some joints (the others hold); as JTC\'s',
          read_only=False),
    Param('allow_nonzero_velocity_at_trajectory_end', 'bool', False,
          'trajectory: accept goals whose last point has a non-zero velocity or acceleration; '
          "as JTC's", read_only=False),
    Param('interpolation_method', 'str', 'splines',
          "trajectory: JTC's: splines (linear, cubic or quintic segments, by what the points "
          "give) or none (each point's values from its time on: steps)",
          choices=INTERPOLATION_METHODS, read_only=False),
    Param('cmd_timeout', 'float', 0.0,
          "trajectory: JTC's: a goal not finished this long after its last point is aborted "
          'and the arm holds (s); must exceed goal_time; 0 = never', read_only=False,
          **_NONNEG),
    Param('continuous_joints', 'str_list', (),
          'trajectory: joints that turn without limit (angles wrap at ±π: goals take the short '
          "way, errors are wrapped); JTC reads them from the URDF"),
)
