"""What every reference shares: the check of a vector setting, the paper's amplitudes."""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from ..params import Param

#: The paper's amplitudes (rad) of its three joints (docs/method.md).
PAPER_AMPLITUDE = (0.5, 0.4, 0.3)


def vector(name, value, n=None) -> np.ndarray:
    """``value`` as a finite 1-D array (of n entries when n is given), or a ValueError naming
    the setting."""
    array = np.atleast_1d(np.asarray(value, dtype=float))
    if array.ndim != 1 or (n is not None and array.shape[0] != n):
        raise ValueError(f'{name} must be a list of {n or "joint"} values, got {value!r}')
    if not np.all(np.isfinite(array)):
        raise ValueError(f'{name} must be finite, got {value!r}')
    return array


@dataclass(frozen=True)
class StartGoalMove:
    """The fields and checks of a move from ``start`` to ``goal`` over
    [t_start, t_start + duration] (the quintic and the ramp): ``_start`` and ``_delta`` =
    goal − start as arrays; a subclass gives ``evaluate``."""

    start: tuple = (0.0, 0.0, 0.0)
    goal: tuple = PAPER_AMPLITUDE
    duration: float = 4.0
    t_start: float = 1.0

    def __post_init__(self):
        start = vector('start', self.start)
        goal = vector('goal', self.goal, start.shape[0])
        if not (np.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f'duration must be > 0 s, got {self.duration!r}')
        if not (np.isfinite(self.t_start) and self.t_start >= 0):
            raise ValueError(f't_start must be >= 0 s, got {self.t_start!r}')
        object.__setattr__(self, '_start', start)
        object.__setattr__(self, '_delta', goal - start)

    @property
    def n_joints(self) -> int:
        return self._start.shape[0]


def start_goal_parameters(prefix: str, kind: str, noun: str) -> tuple[Param, ...]:
    """The controller parameters of a :class:`StartGoalMove` kind, ``prefix`` + each field,
    with the defaults of its fields and the bounds ``__post_init__`` checks; ``kind`` and
    ``noun`` word their descriptions ("quintic: duration of the move (s)")."""
    return (
        Param(f'{prefix}start', 'per_joint', 0.0, f'{kind}: start per joint (rad)'),
        Param(f'{prefix}goal', 'per_joint', StartGoalMove.goal,
              f'{kind}: goal per joint (rad); default: 0.5, 0.4, 0.3, then 0'),
        Param(f'{prefix}duration', 'float', StartGoalMove.duration,
              f'{kind}: duration of the {noun} (s)', low=0.0, low_inclusive=False,
              high=math.inf, high_inclusive=False),
        Param(f'{prefix}t_start', 'float', StartGoalMove.t_start,
              f'{kind}: start time of the {noun} (s)', low=0.0, high=math.inf,
              high_inclusive=False),
    )
