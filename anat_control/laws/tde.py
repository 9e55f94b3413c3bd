"""The time delay estimation (TDE) part every law shares: eqs. (15)-(18) and (28).

As discretised in docs/method.md §4.3-4.8.

A law only chooses the commanded acceleration v_k; this module turns it into the torque

* ``Ĥ_k = τ_{k−1} − M̄ a_k`` (eq. 15), with the acceleration estimate a_k taken, by
  ``accel_estimate``, over the interval in which τ_{k−1} acted (``velocity``, the default:
  ``(q̇_k − q̇_{k−1}) / h_k``), one interval earlier as eq. (17) is printed (``eq17``), or from
  positions as eq. (16) is printed, for non-uniform steps (``eq16``);
* ``τ_k = Ĥ_k + M̄ v_k`` (eq. 18); at the first sample there is no TDE term:
  ``τ_0 = τ_init + M̄ v_0``;
* optionally the low-pass of eq. (28), ``τ_k ← (γh τ_k + τ_{k−1}) / (1 + γh)``;
* the effort limits ``|τ_k| ≤ limit`` (inf = none). The torque sent is the one fed back as
  τ_{k−1} (unless the caller reports another with ``TdeLaw.applied``).

A sample is committed or refused as a whole: a non-finite input, a time not after the
previous sample, or a non-finite torque returns a status code and leaves the state as it was.

:func:`step_row` (one arm, arrays (n,)) and :func:`step_batch` (B arms, arrays (B, n)) take
the law's ``command`` kernel as their first argument; each law module compiles them, with its
command, into its own cached kernels, so the simulator, the Monte-Carlo batch and the
controller node run the very same arithmetic for any number of joints.

Kernel arrays (rows named by the layouts below, a law's own rows after these):

* gains (G, n): per-joint gains, :data:`GAINS` then the law's;
* scalars (S,): scalar settings, :data:`SCALARS` then the law's;
* state (X, n): what is kept from sample to sample, :data:`STATE` then the law's;
* clock (5,): :data:`CLOCK`, samples seen and the times of the last ones;
* out (O, n): :data:`OUT`, the signals of the sample, then the law's next state, staged there
  so that a refused sample leaves ``state`` untouched.
"""
from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numba
import numpy as np

from ..params import Param
from .layout import rows

ACCEL_ESTIMATES = ('velocity', 'eq17', 'eq16')
#: What eq. (15) takes as the torque that acted over the last period (docs/delay.md).
TDE_TORQUES = ('commanded', 'delayed', 'measured')
DELAY_COMPENSATIONS = ('none', 'predict')
#: The largest command_delay_samples: the kernel keeps this many past commands.
MAX_DELAY_SAMPLES = 3

#: The settings of the TDE part, shared by every law.
PARAMETERS = (
    Param('m_bar', 'per_joint', 0.15, 'diagonal of M̄ (eq. 2), all laws (kg·m²)',
          low=0.0, low_inclusive=False, high=math.inf, high_inclusive=False, read_only=False),
    Param('effort_limits', 'per_joint', math.inf,
          '|τ| bound per joint (N·m), inf = none; the clamped torque is fed back',
          low=0.0, low_inclusive=False, read_only=False),
    Param('tau_init', 'per_joint', 0.0,
          'torque of the first sample before the TDE starts, τ_init (N·m)',
          low=-math.inf, low_inclusive=False, high=math.inf, high_inclusive=False,
          read_only=False),
    Param('lowpass_gamma', 'float', 0.0, 'γ of the low-pass of eq. (28) (1/s); 0 = off',
          low=0.0, high=math.inf, high_inclusive=False, read_only=False),
    Param('accel_estimate', 'str', 'velocity',
          'acceleration estimate of eq. (15): velocity (default), eq17 or eq16 as printed',
          choices=ACCEL_ESTIMATES, read_only=False),
    Param('tde_torque', 'str', 'commanded',
          'τ of eq. (15), the torque taken to have acted over the last period: commanded '
          '(τ_{k−1}, the paper), delayed (the command sent command_delay_samples earlier) or '
          'measured (the effort the driver reports); docs/delay.md',
          choices=TDE_TORQUES, read_only=False),
    Param('command_delay_samples', 'int', 0,
          'actuation delay d in whole samples: a command acts d samples after the state it '
          'answers; used by tde_torque delayed and by delay_compensation predict',
          low=0, high=MAX_DELAY_SAMPLES, read_only=False),
    Param('estimate_delay', 'bool', False,
          'with tde_torque measured: take as command_delay_samples the lag at which the '
          'commands sent best match the effort the driver reports (the prediction then needs '
          'no delay set); docs/delay.md', read_only=False),
    Param('delay_compensation', 'str', 'none',
          'none, or predict: the law acts on the state predicted at the time its command '
          'will act (command_delay_samples later, the last acceleration held); docs/delay.md',
          choices=DELAY_COMPENSATIONS, read_only=False),
)

GAINS = rows('TdeGains', 'm_bar', 'effort_limits', 'tau_init')
SCALARS = rows('TdeScalars', 'lowpass_gamma', 'accel_estimate', 'tde_torque',
               'command_delay_samples', 'estimate_delay', 'delay_compensation')
# q̇_{k−1}, q̇_{k−2}, q_{k−1}, q_{k−2}, q_{k−3}, τ_{k−1} (fed back: the command or what
# TdeLaw.applied reported), then the commands as sent, τ_{k−1} … τ_{k−1−MAX_DELAY_SAMPLES}
STATE = rows('TdeState', 'dq1', 'dq2', 'q1', 'q2', 'q3', 'tau', 'sent1', 'sent2', 'sent3',
             'sent4')
# samples seen, t_{k−1}, t_0, h_{k−1}, h_{k−2}
CLOCK = rows('TdeClock', 'count', 't_prev', 't_zero', 'h1', 'h2')
# The signals (τ, ε, σ, S, Ĥ) and the commanded acceleration v_k of the law.
OUT = rows('TdeOut', 'tau', 'eps', 'sigma', 'S', 'h_hat', 'v')
SIGNALS = OUT._fields[:5]

VELOCITY, EQ17, EQ16 = (ACCEL_ESTIMATES.index(name) for name in ACCEL_ESTIMATES)
COMMANDED, DELAYED, MEASURED = (TDE_TORQUES.index(name) for name in TDE_TORQUES)
PREDICT = DELAY_COMPENSATIONS.index('predict')

# Status codes of the kernels.
OK, BAD_INPUT, BAD_STEP, BAD_OUTPUT = 0, 1, 2, 3
STATUS_TEXT = {BAD_INPUT: 'a non-finite input (state or reference)',
               BAD_STEP: 'a sample time not after the previous one',
               BAD_OUTPUT: 'a non-finite torque (the law state was left unchanged)'}

_N_STATE = len(STATE)
_N_OUT = len(OUT)


@numba.njit(cache=True, inline='always')
def sign(x):
    """sign(x) with sign(0) = 0, as eq. (11) uses it."""
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


@numba.njit(inline='always')
def _accel(accel_mode, k, h, h1, h2, state, dq, j):
    """a_k of eq. (15) for joint j, by ``accel_estimate`` (module docstring)."""
    if accel_mode == VELOCITY:  # the interval in which τ_{k−1} acted (default)
        return (dq[j] - state[STATE.dq1, j]) / h
    if accel_mode == EQ17:      # eq. (17) as printed: one interval earlier
        return (state[STATE.dq1, j] - state[STATE.dq2, j]) / h1 if k >= 2 else 0.0
    # eq. (16) as printed, for non-uniform steps
    return 2.0 * ((state[STATE.q1, j] - state[STATE.q2, j]) / h1
                  - (state[STATE.q2, j] - state[STATE.q3, j]) / h2) / (h1 + h2) \
        if k >= 3 else 0.0


@numba.njit(inline='always')
def _acted(tde_mode, delay, state, j):
    """The torque eq. (15) takes as having acted over the last period, by ``tde_torque``:
    τ_{k−1} as fed back (``commanded``; ``measured``: :meth:`TdeLaw.update` wrote the
    reported effort there), or the command sent ``delay`` samples before it (``delayed``)."""
    if tde_mode == DELAYED:
        return state[STATE.sent1 + delay, j]
    return state[STATE.tau, j]


@numba.njit(inline='always')
def step_row(command, stamp, gains, scalars, state, clock, t, q, dq, q_d, dq_d, ddq_d, out):
    """One sample of one arm: fill ``out`` and, if every torque is finite, commit the state.

    ``command(k, h, elapsed, gains, scalars, state, q, dq, q_d, dq_d, ddq_d, out)`` is the
    law's kernel: it writes v_k, σ and S into ``out`` (rows ``v``, ``sigma``, ``S``) and the
    law's next state into its staging rows, and changes nothing else. ``stamp`` is not used
    by the arithmetic: the law's kernels pass their :func:`source_stamp` through here so
    that it is part of numba's cache key.

    With ``delay_compensation`` ``predict`` and a delay d > 0 the law's kernel is given, in
    place of the measured state and the reference at t_k, the state predicted at t_{k+d},
    when the command will act: (q_k, q̇_k) carried forward over d h_k with the acceleration
    a_k of eq. (15) held, and the reference carried forward by its own derivatives
    (docs/delay.md). The TDE itself always uses the measured state.

    Returns :data:`OK` or the status code of the refusal.
    """
    n = q.shape[0]
    for j in range(n):
        if not (math.isfinite(q[j]) and math.isfinite(dq[j]) and math.isfinite(q_d[j])
                and math.isfinite(dq_d[j]) and math.isfinite(ddq_d[j])):
            return BAD_INPUT
    if not math.isfinite(t):
        return BAD_INPUT
    k = clock[CLOCK.count]
    h = t - clock[CLOCK.t_prev] if k > 0 else 0.0
    if k > 0 and not h > 0.0:
        return BAD_STEP
    elapsed = t - clock[CLOCK.t_zero] if k > 0 else 0.0  # t counts from the first sample

    accel_mode = int(scalars[SCALARS.accel_estimate])
    tde_mode = int(scalars[SCALARS.tde_torque])
    delay = int(scalars[SCALARS.command_delay_samples])
    h1, h2 = clock[CLOCK.h1], clock[CLOCK.h2]
    if k > 0 and delay > 0 and scalars[SCALARS.delay_compensation] == PREDICT:
        q_p, dq_p = np.empty(n), np.empty(n)
        q_dp, dq_dp = np.empty(n), np.empty(n)
        lead = delay * h
        for j in range(n):
            # The acceleration of the last period, held over the d periods still to come:
            # the pending commands' own effect would need the arm's inertia, which M̄ is not
            # (it is deliberately below it, docs/tuning.md); extrapolating the measured
            # motion does not need it (docs/delay.md compares the two).
            accel = _accel(accel_mode, k, h, h1, h2, state, dq, j)
            q_p[j] = q[j] + dq[j] * lead + 0.5 * accel * lead * lead
            dq_p[j] = dq[j] + accel * lead
            q_dp[j] = q_d[j] + dq_d[j] * lead + 0.5 * ddq_d[j] * lead * lead
            dq_dp[j] = dq_d[j] + ddq_d[j] * lead
        command(k, h, elapsed + lead, gains, scalars, state, q_p, dq_p, q_dp, dq_dp, ddq_d,
                out)
    else:
        command(k, h, elapsed, gains, scalars, state, q, dq, q_d, dq_d, ddq_d, out)

    gamma_h = scalars[SCALARS.lowpass_gamma] * h
    for j in range(n):
        m_bar = gains[GAINS.m_bar, j]
        v = out[OUT.v, j]
        if k == 0:
            h_hat = math.nan
            raw = gains[GAINS.tau_init, j] + m_bar * v
        else:
            accel = _accel(accel_mode, k, h, h1, h2, state, dq, j)
            h_hat = _acted(tde_mode, delay, state, j) - m_bar * accel       # eq. (15)
            raw = h_hat + m_bar * v                                       # eq. (18)
            if gamma_h > 0.0:                                             # eq. (28)
                raw = (gamma_h * raw + state[STATE.tau, j]) / (1.0 + gamma_h)
        limit = gains[GAINS.effort_limits, j]
        tau = min(max(raw, -limit), limit)
        if not math.isfinite(tau):
            return BAD_OUTPUT
        out[OUT.tau, j] = tau
        out[OUT.eps, j] = q[j] - q_d[j]
        out[OUT.h_hat, j] = h_hat

    for j in range(n):
        state[STATE.q3, j] = state[STATE.q2, j]
        state[STATE.q2, j] = state[STATE.q1, j]
        state[STATE.q1, j] = q[j]
        state[STATE.dq2, j] = state[STATE.dq1, j]
        state[STATE.dq1, j] = dq[j]
        state[STATE.tau, j] = out[OUT.tau, j]
        # The commands as sent; before the first one the arm was under τ_init (the measured
        # effort at a bumpless start), which is what acted while they were in flight.
        for i in range(MAX_DELAY_SAMPLES, 0, -1):
            state[STATE.sent1 + i, j] = state[STATE.sent1 + i - 1, j] if k > 0 \
                else gains[GAINS.tau_init, j]
        state[STATE.sent1, j] = out[OUT.tau, j]
        for row in range(_N_STATE, state.shape[0]):  # the law's rows, staged in out
            state[row, j] = out[row - _N_STATE + _N_OUT, j]
    if k == 0:
        clock[CLOCK.t_zero] = t
    clock[CLOCK.h2] = h1
    clock[CLOCK.h1] = h
    clock[CLOCK.t_prev] = t
    clock[CLOCK.count] = k + 1
    return OK


@numba.njit(inline='always')
def step_batch(command, stamp, gains, scalars, state, clock, t, q, dq, q_d, dq_d, ddq_d, out,
               status):
    """:func:`step_row` for B arms: state (B, X, n), clock (B, 5), out (B, O, n), inputs
    (B, n); one status per arm in ``status`` (B,)."""
    for b in range(q.shape[0]):
        status[b] = step_row(command, stamp, gains, scalars, state[b], clock[b], t, q[b], dq[b],
                             q_d[b], dq_d[b], ddq_d[b], out[b])


def source_stamp(*paths) -> int:
    """A hash of this module's source and of ``paths`` (a law module's file), as an int.

    numba's cache checks only the source file of the cached function itself; a law's cached
    kernel also holds this module's code, so it closes over this stamp, which numba's cache
    key includes: editing either file then compiles afresh instead of loading stale code.
    """
    digest = hashlib.sha256()
    for path in (__file__, Path(__file__).with_name('layout.py'), *paths):
        try:
            digest.update(Path(path).read_bytes())
        except OSError:  # no source shipped: nothing to invalidate against
            digest.update(str(path).encode())
    return int.from_bytes(digest.digest()[:7], 'little')
