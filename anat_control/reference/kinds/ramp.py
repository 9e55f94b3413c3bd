"""A ramp: from ``start`` to ``goal`` at constant velocity, then held (a reference kind).

The velocity steps at both ends (the acceleration there is a Dirac the reference does not
give: q̈_d = 0 everywhere), so the error of a tracking law jumps at the corners: the classic
test of how a law meets a velocity step, next to the quintic's smooth move.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..base import StartGoalMove, start_goal_parameters

NAME = 'ramp'
PREFIX = 'ramp_'
PARAMETERS = start_goal_parameters(PREFIX, NAME, 'ramp')


@dataclass(frozen=True)
class Ramp(StartGoalMove):
    """q_d = start + (goal − start) clip((t − t_start)/duration, 0, 1), per joint."""

    def evaluate(self, t: float):
        """Return (q_d, q̇_d, q̈_d, q_d⁽³⁾) at time t (s), each of shape (n,)."""
        tau = (t - self.t_start) / self.duration
        moving = 0.0 < tau < 1.0
        d = self._delta
        zero = np.zeros_like(d)
        velocity = d / self.duration if moving else zero
        return self._start + d * min(max(tau, 0.0), 1.0), velocity, zero, zero.copy()


CLASS = Ramp


def move(start, goal) -> dict:
    """The settings of a ramp from ``start`` to ``goal`` (``tune --reference ramp``)."""
    return {'start': [float(v) for v in start], 'goal': [float(v) for v in goal],
            'duration': 3.0, 't_start': 1.0}
