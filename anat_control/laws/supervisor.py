"""A supervisor of the TDE loop: it lowers a joint's M̄ before the loop leaves its band.

The sampled TDE loop of one joint is stable only while its TDE gain r, the eigenvalue of
M⁻¹M̄ it sees, lies in a band (about 0.04 to 1.7 at 100 Hz with the paper's gains, less
with an actuation delay: docs/hold.md, docs/delay.md). An arm that is not its model (no
rotor inertia where the file assumed some, lighter wrists) puts r above the band, and the
loop then oscillates near the sample rate with growing amplitude until the torque is pinned
at its limits.

The supervisor measures r on the arm itself. Over one period the torque that acted, T_k, and
the acceleration it produced, a_k, obey ``M a_k + H = T_k``; ``H`` (gravity, Coriolis,
friction) is smooth, so its second difference over three samples is negligible beside that
of an oscillation, and ``Δ²a_k / Δ²T_k`` is the inverse of the joint's effective inertia.
Wherever ``|Δ²T_k|`` is large enough to be more than noise (``supervisor_torque_step``,
a share of the effort limit), ``r̂ = M̄ Δ²a_k / Δ²T_k``. When r̂ exceeds
``supervisor_gain_high`` the joint's M̄ is set at once to what makes r̂ equal
``supervisor_gain_target`` (never below ``supervisor_min_scale`` times the configured M̄).
Smooth tracking and holding still give no such samples, so on an arm that matches its model
the supervisor changes nothing and the law's arithmetic is the paper's.

A torque held at its effort limit for ``supervisor_pinned_s`` halves that joint's M̄. When
M̄ is already at its floor and the loop still shows either sign, the supervisor asks for a
stop (:attr:`Supervisor.stop_reason`); the controller then stops as configured, the offline
loop ends the run. Every change is kept in :attr:`Supervisor.events` (time, joint, what,
the new M̄) for the log, ``~/settings`` and ``/diagnostics``.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from ..params import Param

MODES = ('off', 'adapt')
M_BAR_SOURCES = ('constant', 'model')

#: M̄ at run time: where it comes from at each sample, then how the supervisor lowers it.
PARAMETERS = (
    Param('m_bar_source', 'str', 'constant',
          'constant (m_bar, the paper) or model: M̄(q) = m_bar_model_scale · diag(M(q)) of '
          'the arm model at each sample (the controller\'s model_file or robot_description)',
          choices=M_BAR_SOURCES, read_only=False),
    Param('m_bar_model_scale', 'float', 0.5,
          's of m_bar_source model: the TDE gain M⁻¹M̄ on an arm that is its model',
          low=0.0, low_inclusive=False, high=2.0, high_inclusive=False, read_only=False),

    Param('supervisor', 'str', 'off',
          'off, or adapt: lower a joint\'s M̄ when its measured TDE gain r leaves the band, '
          'stop when that is not enough (docs/robustness.md)', choices=MODES, read_only=False),
    Param('supervisor_gain_high', 'float', 1.5,
          'measured TDE gain r = M̄ Δ²a/Δ²τ above which M̄ is lowered', low=0.0,
          low_inclusive=False, high=4.0, read_only=False),
    Param('supervisor_gain_target', 'float', 0.4,
          'the TDE gain r a lowered M̄ is set to give', low=0.0, low_inclusive=False,
          high=2.0, read_only=False),
    Param('supervisor_min_scale', 'float', 0.001,
          'smallest factor the supervisor may put on the configured M̄', low=0.0,
          low_inclusive=False, high=1.0, read_only=False),
    Param('supervisor_torque_step', 'float', 0.01,
          'smallest |Δ²τ| that measures r, as a share of the effort limit (of 10 N·m when '
          'a joint has none)', low=0.0, low_inclusive=False, high=1.0, read_only=False),
    Param('supervisor_pinned_s', 'float', 0.2,
          'a torque at its effort limit this long halves that joint\'s M̄ (s)', low=0.0,
          low_inclusive=False, high=math.inf, high_inclusive=False, read_only=False),
)

#: The torque scale of a joint without an effort limit (N·m), for supervisor_torque_step.
UNLIMITED_TORQUE_SCALE = 10.0


@dataclass(frozen=True)
class Event:
    """One action of the supervisor: at law time ``t`` (s), on joint index ``joint``."""

    t: float
    joint: int
    what: str
    m_bar: float

    def to_dict(self, joints=None) -> dict:
        return {'t': self.t, 'joint': self.joint if joints is None else joints[self.joint],
                'what': self.what, 'm_bar': self.m_bar}


class Supervisor:
    """Measures each joint's TDE gain and lowers its M̄ (module docstring).

    Parameters
    ----------
    settings : LawSettings
        Reads the ``supervisor*`` settings, ``m_bar`` and ``effort_limits``.
    n_joints : int
    """

    def __init__(self, settings, n_joints: int):
        self.n_joints = int(n_joints)
        self.events: list[Event] = []
        self.configure(settings)
        self.reset()

    def configure(self, settings) -> None:
        """Adopt new settings; a new configured M̄ puts every scale back to 1."""
        n = self.n_joints
        self.enabled = settings.supervisor == 'adapt'
        self.gain_high = float(settings.supervisor_gain_high)
        self.gain_target = float(settings.supervisor_gain_target)
        self.min_scale = float(settings.supervisor_min_scale)
        self.pinned_s = float(settings.supervisor_pinned_s)
        limits = np.broadcast_to(np.asarray(settings.effort_limits, dtype=float), (n,))
        self.limits = limits.copy()
        self.threshold = settings.supervisor_torque_step * np.where(
            np.isfinite(limits), limits, UNLIMITED_TORQUE_SCALE)
        self.configured = np.broadcast_to(np.asarray(settings.m_bar, dtype=float), (n,)).copy()
        self.m_bar = self.configured.copy()

    def reset(self) -> None:
        """Forget the past samples (a restart of the law) and a stop; the lowered M̄ and the
        events are kept."""
        n = self.n_joints
        self._torque = np.full((2, n), math.nan)   # T_{k−1}, T_{k−2}
        self._accel = np.full((2, n), math.nan)    # a_{k−1}, a_{k−2}
        self._pinned_since = np.full(n, math.nan)
        self.stop_reason: str | None = None
        self.measured_gain = np.full(n, math.nan)  # the last r̂ per joint

    @property
    def scale(self) -> np.ndarray:
        """The factor on the configured M̄ per joint (1 = unchanged)."""
        return self.m_bar / self.configured

    def apply_to(self, m_bar) -> np.ndarray:
        """``m_bar`` (a nominal M̄, e.g. taken from a model at this pose) times :attr:`scale`."""
        return np.asarray(m_bar, dtype=float) * self.scale

    def observe(self, t: float, acted, accel, tau_sent) -> bool:
        """Take one sample; return whether M̄ changed (then :attr:`m_bar` is the new one).

        Parameters
        ----------
        t : float
            The law's time (s).
        acted : (n,) array
            T_k, the torque taken to have acted over the last period (eq. (15)'s τ).
        accel : (n,) array
            a_k, the acceleration measured over that period (rad/s²).
        tau_sent : (n,) array
            The command sent at the previous sample (for the pinned check).
        """
        if not self.enabled or self.stop_reason is not None:
            return False
        changed = False
        d2_torque = acted - 2.0 * self._torque[0] + self._torque[1]
        d2_accel = accel - 2.0 * self._accel[0] + self._accel[1]
        measured = np.flatnonzero(np.abs(d2_torque) > self.threshold)
        gains = self.m_bar[measured] * d2_accel[measured] / d2_torque[measured]
        self.measured_gain[measured] = gains
        if measured.size and np.max(gains) > self.gain_high:
            # Only the joint of the highest gain is changed at a sample: an oscillating joint
            # shakes the others through the off-diagonal inertia, so their Δ²a are not their
            # own; they are judged again once the source has been settled.
            j = int(measured[np.argmax(gains)])
            gain = float(np.max(gains))
            floor = self.min_scale * self.configured[j]
            if self.m_bar[j] <= floor:
                self.stop_reason = (f'joint {j}: TDE gain {gain:.3g} above '
                                    f'{self.gain_high:g} at the smallest M̄ ({floor:.3g})')
                return changed
            self.m_bar[j] = max(self.m_bar[j] * self.gain_target / gain, floor)
            self.events.append(Event(t, j, f'TDE gain {gain:.3g} > {self.gain_high:g}',
                                     float(self.m_bar[j])))
            changed = True
        pinned = np.abs(tau_sent) >= self.limits
        self._pinned_since[~pinned] = math.nan
        start = pinned & np.isnan(self._pinned_since)
        self._pinned_since[start] = t
        for j in np.flatnonzero(pinned & (t - self._pinned_since >= self.pinned_s)):
            floor = self.min_scale * self.configured[j]
            if self.m_bar[j] <= floor:
                self.stop_reason = (f'joint {j}: torque at its limit for {self.pinned_s:g} s '
                                    f'at the smallest M̄ ({floor:.3g})')
                return changed
            self.m_bar[j] = max(0.5 * self.m_bar[j], floor)
            self._pinned_since[j] = t
            self.events.append(Event(t, int(j), f'torque at its limit for {self.pinned_s:g} s',
                                     float(self.m_bar[j])))
            changed = True
        self._torque[1] = self._torque[0]
        self._torque[0] = acted
        self._accel[1] = self._accel[0]
        self._accel[0] = accel
        return changed
