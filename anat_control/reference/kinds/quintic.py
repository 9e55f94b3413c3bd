"""A rest-to-rest point-to-point move: zero velocity and acceleration at both ends."""
from __future__ import annotations

from dataclasses import dataclass

from ..base import StartGoalMove, start_goal_parameters

NAME = 'quintic'
PREFIX = 'move_'
PARAMETERS = start_goal_parameters(PREFIX, NAME, 'move')
#: The move ``tune --reference quintic`` makes across the file's sinusoid (s).
MOVE_DURATION_S = 3.0
MOVE_T_START_S = 1.0


@dataclass(frozen=True)
class QuinticMove(StartGoalMove):
    """Rest-to-rest move from ``start`` to ``goal`` over [t_start, t_start + duration].

    q_d = start + (goal − start) p(τ), τ = (t − t_start)/duration, with the quintic
    p(τ) = 10τ³ − 15τ⁴ + 6τ⁵, which has zero velocity and acceleration at both ends. Before
    the move q_d holds ``start``, after it ``goal``.
    """

    def evaluate(self, t: float):
        """Return (q_d, q̇_d, q̈_d, q_d⁽³⁾) at time t (s), each of shape (n,)."""
        T = self.duration
        tau = min(max((t - self.t_start) / T, 0.0), 1.0)
        p = tau**3 * (10 - 15 * tau + 6 * tau**2)
        dp = 30 * tau**2 * (1 - tau) ** 2 / T
        ddp = 60 * tau * (1 - tau) * (1 - 2 * tau) / T**2
        dddp = 60 * (1 - 6 * tau + 6 * tau**2) / T**3 if 0.0 < tau < 1.0 else 0.0
        d = self._delta
        return self._start + d * p, d * dp, d * ddp, d * dddp


CLASS = QuinticMove


def move(start, goal) -> dict:
    """The settings of a move from ``start`` to ``goal`` (``tune --reference quintic``)."""
    return {'start': [float(v) for v in start], 'goal': [float(v) for v in goal],
            'duration': MOVE_DURATION_S, 't_start': MOVE_T_START_S}
