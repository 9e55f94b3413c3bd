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
Wherever ``|Δ²T_k|`` is large enough to be more than noise (``supervisor_accel_step``
times M̄), ``r̂ = M̄ Δ²a_k / Δ²T_k``. When r̂ exceeds
``supervisor_gain_high`` the joint's M̄ is set at once to what makes r̂ equal
``supervisor_gain_target`` (never below ``supervisor_min_scale`` times the configured M̄).
Smooth tracking and holding still give no such samples, so on an arm that matches its model
the supervisor changes nothing and the law's arithmetic is the paper's.

An arm much lighter than its model (no rotor inertia where the file assumed some) can put
r far above the band, where the first samples already throw a joint before any gain can be
measured. The soft start (``supervisor_start_scale`` < 1) starts the law with a small share of
M̄, safe on such an arm, and raises it geometrically over ``supervisor_ramp_s``; a joint
whose gain is found too high on the way stops there (its cap), the others reach their M̄.

A torque held at its effort limit for ``supervisor_pinned_s`` halves that joint's M̄. When
M̄ is already at its floor and the loop still shows either sign, or a torque stays at its
limit ``supervisor_pinned_stop_s`` in a row whatever M̄ was put, the supervisor asks for a
stop (:attr:`Supervisor.stop_reason`); the controller then stops as configured, the offline
loop ends the run. Every change is kept in :attr:`Supervisor.events` (time, joint, what,
the new M̄) for the log, ``~/settings`` and ``/diagnostics``.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numba
import numpy as np

from ..params import Param
from .tde import MAX_DELAY_SAMPLES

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
    Param('supervisor_gain_target', 'float', 1.0,
          'the TDE gain r a lowered M̄ is set to give', low=0.0, low_inclusive=False,
          high=2.0, read_only=False),
    Param('supervisor_min_scale', 'float', 0.001,
          'smallest factor the supervisor may put on the configured M̄', low=0.0,
          low_inclusive=False, high=1.0, read_only=False),
    Param('supervisor_accel_step', 'float', 2.0,
          'smallest |Δ²τ| / M̄ that measures r (rad/s²): well above what sensor noise gives, '
          'far below a growing oscillation', low=0.0, low_inclusive=False, high=math.inf,
          high_inclusive=False, read_only=False),
    Param('supervisor_pinned_s', 'float', 0.2,
          'a torque at its effort limit this long halves that joint\'s M̄ (s)', low=0.0,
          low_inclusive=False, high=math.inf, high_inclusive=False, read_only=False),
    Param('supervisor_pinned_stop_s', 'float', 1.0,
          'a torque at its effort limit this long in a row, whatever M̄ the supervisor put, '
          'stops the arm (s)', low=0.0, low_inclusive=False, high=math.inf,
          high_inclusive=False, read_only=False),
    Param('supervisor_start_scale', 'float', 1.0,
          'soft start: the share of M̄ the law starts with, rising geometrically to all of it '
          'over supervisor_ramp_s, each joint stopping where its gain was found too high; '
          '1 = none', low=0.0, low_inclusive=False, high=1.0, read_only=False),
    Param('supervisor_ramp_s', 'float', 1.0, 'soft start: how long the rise takes (s)',
          low=0.0, low_inclusive=False, high=math.inf, high_inclusive=False,
          read_only=False),
)

#: A joint whose share in a mode is below this (relative to the leading joint's) is not
#: lowered with it.
MIN_SHARE = 0.25
#: The period (s) from which on the soft start starts with the whole M̄ (see _ramp).
SLOW_PERIOD_S = 0.01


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
        self.pinned_stop_s = float(settings.supervisor_pinned_stop_s)
        limits = np.broadcast_to(np.asarray(settings.effort_limits, dtype=float), (n,))
        self.limits = limits.copy()
        self.accel_step = float(settings.supervisor_accel_step)
        self.configured = np.broadcast_to(np.asarray(settings.m_bar, dtype=float), (n,)).copy()
        self.start_scale = float(settings.supervisor_start_scale)
        self.ramp_s = float(settings.supervisor_ramp_s)
        # The most M̄ each joint may have: the leading joint of a mode found too high stays
        # where it was put; the others of the mode are lowered by a factor (_lowered) and go
        # on rising with the soft start.
        self.cap = self.configured.copy()
        self._lowered = np.ones(n)
        self._ramp_from: float | None = None  # law time the soft start began
        self.m_bar = self.configured * self.start_scale

    def reset(self) -> None:
        """Forget the past samples (a restart of the law) and a stop; the lowered M̄ and the
        events are kept."""
        n = self.n_joints
        self._torque = np.full((2, n), math.nan)   # T_{k−1}, T_{k−2}
        self._accel = np.full((2, n), math.nan)    # a_{k−1}, a_{k−2}
        self._pinned_since = np.full(n, math.nan)  # since when, or since its M̄ was halved
        self._pinned_first = np.full(n, math.nan)  # since when, in a row
        self.stop_reason: str | None = None  # 'joint <index>: why'
        self.stop_joint: int | None = None  # that index
        self.measured_gain = np.full(n, math.nan)  # the last r̂, times each joint's share
        # The last RING samples' (Δ²τ, its weight Σ Δ²τ²/M̄, r̂), r̂ NaN where too weak to
        # measure; _ring_index = (next slot, samples held)
        self._ring_torque = np.zeros((RING, n))
        self._ring_weight = np.zeros(RING)
        self._ring_gain = np.full(RING, math.nan)
        self._ring_index = np.zeros(2, dtype=np.int64)
        self._pinned_event = np.zeros(n, dtype=np.bool_)
        self._info = np.zeros(INFO_SIZE)
        self.delay = 0  # the actuation delay in samples, set by the law (TdeLaw)

    @property
    def scale(self) -> np.ndarray:
        """The factor on the configured M̄ per joint (1 = unchanged)."""
        return self.m_bar / self.configured

    def apply_to(self, m_bar) -> np.ndarray:
        """``m_bar`` (a nominal M̄, e.g. taken from a model at this pose) times :attr:`scale`."""
        return np.asarray(m_bar, dtype=float) * self.scale

    def observe(self, t: float, period: float, acted, accel, tau_sent) -> bool:
        """Take one sample; return whether M̄ changed (then :attr:`m_bar` is the new one).

        The arithmetic is :func:`_observe` (compiled: it runs at every sample, at 1 kHz in a
        node); this records what it did.

        Parameters
        ----------
        t : float
            The law's time (s).
        period : float
            The step to this sample (s).
        acted : (n,) array
            T_k, the torque taken to have acted over the last period (eq. (15)'s τ).
        accel : (n,) array
            a_k, the acceleration measured over that period (rad/s²).
        tau_sent : (n,) array
            The command sent at the previous sample (for the pinned check).
        """
        if not self.enabled or self.stop_reason is not None:
            return False
        if self._ramp_from is None:
            # the soft start begins at the first sample; never below (period / 10 ms)³ of M̄:
            # the low end of the band rises with the period (about h λ1, docs/hold.md), so at
            # 100 Hz the whole M̄ is needed from the start, at 1 kHz 0.1 % would do
            self._ramp_from = float(t)
            self._start = min(1.0, max(self.start_scale, (period / SLOW_PERIOD_S) ** 3))
        settings = np.array([self.gain_high, self.gain_target, self.min_scale,
                             self.accel_step, self.pinned_s, self.start_scale, self.ramp_s,
                             self._ramp_from, self._start, self.pinned_stop_s])
        code = _observe(float(t), settings, int(self.delay),
                        np.asarray(acted, dtype=float), np.asarray(accel, dtype=float),
                        np.asarray(tau_sent, dtype=float), self._torque, self._accel,
                        self._pinned_since, self._pinned_first, self.m_bar,
                        self.configured, self.cap, self._lowered, self.limits,
                        self.measured_gain, self._ring_torque, self._ring_weight,
                        self._ring_gain, self._ring_index, self._pinned_event, self._info)
        info = self._info
        lead = int(info[INFO_LEAD])
        if code & LOWERED:
            self.events.append(Event(float(t), lead, f'TDE gain {info[INFO_GAIN]:.3g} > '
                                     f'{self.gain_high:g} (share {info[INFO_SHARE]:.2f})',
                                     float(self.m_bar[lead])))
        if code & STOP_MODE:
            self.stop_joint = lead
            self.stop_reason = (f'joint {lead}: TDE gain {info[INFO_GAIN]:.3g} above '
                                f'{self.gain_high:g} at the smallest M̄ '
                                f'({info[INFO_FLOOR]:.3g})')
        for j in np.flatnonzero(self._pinned_event):
            self.events.append(Event(float(t), int(j), f'torque at its limit for '
                                     f'{self.pinned_s:g} s', float(self.m_bar[j])))
        if code & STOP_PINNED:
            joint = self.stop_joint = int(info[INFO_PINNED])
            self.stop_reason = (f'joint {joint}: torque at its limit for {self.pinned_s:g} s '
                                f'at the smallest M̄ ({info[INFO_FLOOR]:.3g})')
        if code & STOP_HELD:
            joint = self.stop_joint = int(info[INFO_PINNED])
            self.stop_reason = (f'joint {joint}: torque at its limit for '
                                f'{self.pinned_stop_s:g} s in a row')
        return bool(code & CHANGED)


# --- the compiled sample ------------------------------------------------------------------
#: Samples of (Δ²τ, weight, r̂) kept: enough to look d + 1 back for the largest delay.
RING = MAX_DELAY_SAMPLES + 2
#: Bits of _observe's result.
CHANGED, LOWERED, STOP_MODE, STOP_PINNED, STOP_HELD = 1, 2, 4, 8, 16


#: Slots of _observe's info array: the lowered mode's leading joint, its measured gain and
#: share, the floor M̄ of a stop, the joint of a pinned stop.
INFO_LEAD, INFO_GAIN, INFO_SHARE, INFO_FLOOR, INFO_PINNED = range(5)
INFO_SIZE = 5


@numba.njit(cache=True)
def _observe(t, settings, delay, acted, accel, tau_sent, torque, accel_hist, pinned_since,
             pinned_first, m_bar, configured, cap, lowered, limits, measured_gain, ring_torque,
             ring_weight, ring_gain, ring_index, pinned_event, info):
    """One sample of the supervisor (Supervisor.observe): the soft start, the judgement of
    the mode the torques move in, the pinned check; updates the arrays in place and returns
    the bits CHANGED, LOWERED, STOP_MODE, STOP_PINNED, STOP_HELD (details in ``info``).

    The mode: the TDE loop of all joints is that of M⁻¹M̄, whose eigenvalues are those of
    the symmetric M̄^½M⁻¹M̄^½. With x = M̄⁻¹Δ²τ (the commanded change of acceleration) and
    Δ²a = M⁻¹Δ²τ, its Rayleigh quotient along the observed direction is

        r̂ = Σ Δ²τ_j Δ²a_j / Σ Δ²τ_j² / M̄_j,

    the eigenvalue when one mode dominates (as a growing one soon does); joint j's share in
    it (its participation, the relative sensitivity of r to M̄_j) is
    p_j = (Δ²τ_j² / M̄_j) / Σ (Δ²τ_i² / M̄_i). On one joint, r̂ = M̄ Δ²a / Δ²τ.
    """
    gain_high, gain_target, min_scale, accel_step, pinned_s = settings[0:5]
    start_scale, ramp_s, ramp_from, start, pinned_stop_s = settings[5:10]
    n = m_bar.size
    code = 0
    pinned_event[:] = False
    if start_scale < 1.0:  # the soft start: start · M̄ rising geometrically to M̄
        share_of_ramp = min((t - ramp_from) / ramp_s, 1.0)
        for j in range(n):
            value = min(configured[j] * start ** (1.0 - share_of_ramp) * lowered[j], cap[j])
            if value != m_bar[j]:
                code |= CHANGED
            m_bar[j] = value
    d2_torque = acted - 2.0 * torque[0] + torque[1]
    d2_accel = accel - 2.0 * accel_hist[0] + accel_hist[1]
    weight = d2_torque ** 2 / m_bar
    total = 0.0
    strong = False
    for j in range(n):
        total += weight[j]
        # strong: a joint's commanded change of acceleration Δ²τ/M̄ above accel_step (the
        # TDE passes the measured acceleration's noise on as M̄ times it: the same share of
        # noise at any M̄, also while the soft start raises it)
        if abs(d2_torque[j]) > accel_step * m_bar[j]:
            strong = True
    strong = strong and total > 0.0
    gain = math.nan
    if strong:
        dot = 0.0
        for j in range(n):
            dot += d2_torque[j] * d2_accel[j]
        gain = dot / total
        for j in range(n):
            measured_gain[j] = gain * weight[j] / total  # what each joint contributes
    # A TDE mode above its band flips sign every d + 1 samples and grows (d the actuation
    # delay: its poles are near the (d+1)-th roots of 1 − r < −1): it counts when the samples
    # d + 1 apart both measure it above the band, with Δ²τ opposed and growing. Smooth
    # motion and noise give single samples of any ratio, and the shake left by a mode whose
    # M̄ was just lowered decays; neither counts.
    slot = ring_index[0]
    ring_torque[slot] = d2_torque
    ring_weight[slot] = total
    ring_gain[slot] = gain  # NaN: too weak to measure
    ring_index[0] = (slot + 1) % RING
    ring_index[1] = min(ring_index[1] + 1, RING)
    held = ring_index[1]
    lag = min(delay, held - 1)
    if strong and held >= 2 + lag:
        back = (slot - 1 - lag) % RING
        opposed = 0.0
        for j in range(n):
            opposed += d2_torque[j] * ring_torque[back, j]
        if gain > gain_high and ring_gain[back] > gain_high and opposed < 0.0 \
                and total > ring_weight[back]:
            factor = gain_target / gain
            lead = 0
            for j in range(n):
                if weight[j] > weight[lead]:
                    lead = j
            info[INFO_LEAD] = lead
            info[INFO_GAIN] = gain
            info[INFO_SHARE] = weight[lead] / total
            floor_lead = min_scale * configured[lead]
            if m_bar[lead] <= floor_lead:
                info[INFO_FLOOR] = floor_lead
                return code | STOP_MODE
            # each joint by its share (the leading one by the whole factor): to first order r
            # falls by factor^(Σp²/max p), and a mode still too high is found again
            for j in range(n):
                exponent = weight[j] / weight[lead]
                if exponent < MIN_SHARE:
                    exponent = 0.0  # not in this mode: left as it is
                value = max(m_bar[j] * factor ** exponent, min_scale * configured[j])
                lowered[j] *= value / m_bar[j]
                m_bar[j] = value
            cap[lead] = min(cap[lead], m_bar[lead])
            ring_index[1] = 0  # judged afresh at the new M̄
            code |= CHANGED | LOWERED
    for j in range(n):
        pinned = abs(tau_sent[j]) >= limits[j]
        if not pinned:
            pinned_since[j] = math.nan
            pinned_first[j] = math.nan
            continue
        if math.isnan(pinned_since[j]):
            pinned_since[j] = t
        if math.isnan(pinned_first[j]):
            pinned_first[j] = t
        if t - pinned_first[j] >= pinned_stop_s:  # halving M̄ did not free it: stop
            info[INFO_PINNED] = j
            return code | STOP_HELD
        if t - pinned_since[j] >= pinned_s:
            floor = min_scale * configured[j]
            if m_bar[j] <= floor:
                info[INFO_FLOOR] = floor
                info[INFO_PINNED] = j
                return code | STOP_PINNED
            m_bar[j] = max(0.5 * m_bar[j], floor)
            cap[j] = m_bar[j]
            pinned_since[j] = t
            pinned_event[j] = True
            code |= CHANGED
    torque[1] = torque[0]
    torque[0] = acted
    accel_hist[1] = accel_hist[0]
    accel_hist[0] = accel
    return code
