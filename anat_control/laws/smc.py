"""SMC-TDE (Kali et al. 2015): first order sliding mode with TDE, the comparison law.

``v_k = q̈_d − λ ε̇ − K sign(s)`` with the surface ``s = ε̇ + λ ε`` (reported as σ; this law
has no S); docs/method.md §6. The TDE part (eqs. 15-18, 28, limits) is
:mod:`anat_control.laws.tde`.
"""
from __future__ import annotations

import math

import numba

from ..params import Param
from . import tde
from .layout import extend

NAME = 'smc'

#: Settings of this law (per-joint gains).
PARAMETERS = (
    Param('smc_lambda', 'per_joint', 5.0, 'λ of SMC-TDE (1/s)', low=0.0, low_inclusive=False,
          high=math.inf, high_inclusive=False, read_only=False),
    Param('smc_switching_gain', 'per_joint', 2.0, 'K of SMC-TDE (rad/s²)', low=0.0,
          low_inclusive=False, high=math.inf, high_inclusive=False, read_only=False),
)

GAINS = extend('SmcGains', tde.GAINS, 'smc_lambda', 'smc_switching_gain')
SCALARS = tde.SCALARS
STATE = tde.STATE
OUT = tde.OUT


@numba.njit  # not cached alone: compiled into the cached step_row, keyed by the layouts
def command(k, h, elapsed, gains, scalars, state, q, dq, q_d, dq_d, ddq_d, out):
    """v_k and σ = s of the sample; S is NaN."""
    for j in range(q.shape[0]):
        e = q[j] - q_d[j]
        ed = dq[j] - dq_d[j]
        lam = gains[GAINS.smc_lambda, j]
        sigma = ed + lam * e
        out[OUT.v, j] = ddq_d[j] - lam * ed - gains[GAINS.smc_switching_gain, j] * tde.sign(sigma)
        out[OUT.sigma, j] = sigma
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
