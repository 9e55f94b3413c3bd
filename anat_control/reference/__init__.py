"""Desired joint trajectories: q_d, q̇_d, q̈_d and q_d⁽³⁾ at any time.

The kinds of reference are found by name in :mod:`.registry`, one module each in
:mod:`.kinds`: ``sinusoid`` (:class:`Sinusoid`, the default of docs/method.md:
q_d,i = A_i sin(ωt)), ``quintic`` (:class:`QuinticMove`, a rest-to-rest move whose velocity
and acceleration are zero at both ends) and ``waypoints`` (``FollowedWaypoints``: a waypoint
goal as the controller follows it, for offline runs such as ``tune --reference FILE.csv``).
``Hold`` keeps one pose (the controller's ``hold`` mode: q_d = the measured pose,
q̇_d = q̈_d = 0). Trajectories received as ``trajectory_msgs/JointTrajectory`` (splines through
waypoints, with the semantics of ros2_control's joint_trajectory_controller) are in
:mod:`.trajectory`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import PAPER_AMPLITUDE, vector
from .kinds.quintic import QuinticMove
from .kinds.sinusoid import Sinusoid

__all__ = ['PAPER_AMPLITUDE', 'Hold', 'QuinticMove', 'Sinusoid', 'make_reference']


@dataclass(frozen=True)
class Hold:
    """q_d(t) = position for every t, q̇_d = q̈_d = q_d⁽³⁾ = 0: the arm holds a pose.

    The ``hold`` mode builds it from the measured position at the first state and after every
    restart, so the error starts at zero and the arm does not move until it gets a trajectory.
    """

    position: tuple

    def __post_init__(self):
        # a copy: the caller's array (a measured state) may be reused for the next message
        position = vector('position', self.position).copy()
        object.__setattr__(self, '_q', position)
        object.__setattr__(self, '_zero', np.zeros_like(position))

    @property
    def n_joints(self) -> int:
        return self._q.shape[0]

    def evaluate(self, t: float):
        """Return (q_d, q̇_d, q̈_d, q_d⁽³⁾) at time t (s), each of shape (n,); t is ignored."""
        zero = self._zero
        return self._q.copy(), zero.copy(), zero.copy(), zero.copy()


def make_reference(kind: str, **settings):
    """Build a reference by kind (a name of :data:`.registry.KINDS`) from keyword settings."""
    from .registry import make_reference as make  # the registry imports .trajectory

    return make(kind, **settings)
