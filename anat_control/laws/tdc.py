"""TDC (Youcef-Toumi and Ito 1990): time delay control with a PD error dynamics.

``v_k = q̈_d − K_d ε̇ − K_p ε`` (no sliding variables: σ and S are NaN); docs/method.md §6.
The TDE part (eqs. 15-18, 28, limits) is :mod:`anat_control.laws.tde`.
"""
from __future__ import annotations

import math

import numba

from ..params import Param
from . import tde
from .layout import extend

NAME = 'tdc'

#: Settings of this law (per-joint gains; default: critically damped at 5 rad/s).
PARAMETERS = (
    Param('tdc_kp', 'per_joint', 25.0, 'K_p of TDC (1/s²)', low=0.0, high=math.inf,
          high_inclusive=False, read_only=False),
    Param('tdc_kd', 'per_joint', 10.0, 'K_d of TDC (1/s)', low=0.0, high=math.inf,
          high_inclusive=False, read_only=False),
)

GAINS = extend('TdcGains', tde.GAINS, 'tdc_kp', 'tdc_kd')
SCALARS = tde.SCALARS
STATE = tde.STATE
OUT = tde.OUT


@numba.njit  # not cached alone: compiled into the cached step_row, keyed by the layouts
def command(k, h, elapsed, gains, scalars, state, q, dq, q_d, dq_d, ddq_d, out):
    """v_k of the sample; σ and S are NaN."""
    for j in range(q.shape[0]):
        e = q[j] - q_d[j]
        ed = dq[j] - dq_d[j]
        out[OUT.v, j] = ddq_d[j] - gains[GAINS.tdc_kd, j] * ed - gains[GAINS.tdc_kp, j] * e
        out[OUT.sigma, j] = math.nan
        out[OUT.S, j] = math.nan


def _kernels(stamp: int):
    """This law's cached kernels: :func:`tde.step_row` and :func:`tde.step_batch` with
    :func:`command` compiled in; ``stamp`` (:func:`tde.source_stamp`) keys numba's cache."""
    @numba.njit(cache=True)
    def step_row(gains, scalars, state, clock, t, q, dq, q_d, dq_d, ddq_d, out):
        return tde.step_row(command, stamp, gains, scalars, state, clock, t, q, dq, q_d, dq_d,
                            ddq_d, out)

    @numba.njit(cache=True)
    def step_batch(gains, scalars, state, clock, t, q, dq, q_d, dq_d, ddq_d, out, status):
        tde.step_batch(command, stamp, gains, scalars, state, clock, t, q, dq, q_d, dq_d,
                       ddq_d, out, status)

    return step_row, step_batch


step_row, step_batch = _kernels(tde.source_stamp(__file__))
