"""A waypoint goal as the controller's ``trajectory`` mode follows it, for offline runs.

No controller parameters (the controller gets its goals over ROS, in its ``trajectory``
mode): a :class:`~anat_control.sim.scenario.Scenario` holds it as ``{'kind': 'waypoints',
...}`` (:func:`anat_control.reference.trajectory.waypoints_reference`).
"""
from __future__ import annotations

from ..trajectory import FollowedWaypoints

NAME = 'waypoints'
PREFIX = None
PARAMETERS = ()
CLASS = FollowedWaypoints
