"""The sinusoid of docs/method.md: q_d,i = offset_i + A_i sin(ωt) (the paper's scenario)."""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from ...params import Param
from ..base import PAPER_AMPLITUDE, vector

NAME = 'sinusoid'
PREFIX = 'reference_'
_POSITIVE = dict(low=0.0, low_inclusive=False, high=math.inf, high_inclusive=False)
PARAMETERS = (
    Param('reference_amplitude', 'per_joint', PAPER_AMPLITUDE,
          'sinusoid: amplitude A per joint (rad); default: the paper\'s 0.5, 0.4, 0.3 on '
          'the first three joints, 0 on the others'),
    Param('reference_omega', 'float', 1.0, 'sinusoid: ω (rad/s)', **_POSITIVE),
    Param('reference_offset', 'per_joint', 0.0,
          'sinusoid: offset per joint (rad): q_d = offset + A sin(ωt)'),
)


@dataclass(frozen=True)
class Sinusoid:
    """q_d(t) = offset + A sin(ω t), per joint."""

    amplitude: tuple = PAPER_AMPLITUDE
    omega: float = 1.0
    offset: tuple | None = None

    def __post_init__(self):
        amplitude = vector('amplitude', self.amplitude)
        offset = np.zeros_like(amplitude) if self.offset is None else \
            vector('offset', self.offset, amplitude.shape[0])
        if not (np.isfinite(self.omega) and self.omega > 0):
            raise ValueError(f'omega must be > 0 rad/s, got {self.omega!r}')
        object.__setattr__(self, '_a', amplitude)
        object.__setattr__(self, '_offset', offset)

    @property
    def n_joints(self) -> int:
        return self._a.shape[0]

    @property
    def period(self) -> float:
        """One period 2π/ω (s): the path the tuning looks at (``tuning.search``)."""
        return 2 * math.pi / float(self.omega)

    def evaluate(self, t: float):
        """Return (q_d, q̇_d, q̈_d, q_d⁽³⁾) at time t (s), each of shape (n,)."""
        w = self.omega
        s, c = np.sin(w * t), np.cos(w * t)
        a = self._a
        return self._offset + a * s, a * (w * c), a * (-w * w * s), a * (-w**3 * c)


CLASS = Sinusoid
