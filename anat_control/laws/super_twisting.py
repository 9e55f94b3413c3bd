"""STA-TDE: the super-twisting sliding mode (Levant) on the TDE of the other laws, a baseline.

The continuous law, on the linear surface ``s = ε̇ + λ ε`` of each joint:

    v = q̈_d − λ ε̇ − k1 |s|^½ sign(s) + w,        ẇ = −k2 sign(s),     w(0) = 0.

With the TDE of eq. (15) and a TDE error δ (an acceleration: (H − Ĥ)/m̄, as in eq. 19) the
surface obeys ``ṡ = −k1 |s|^½ sign(s) + w + δ``: the super-twisting algorithm, whose integral
term w takes over −δ, so s and ṡ reach 0 in finite time for any |δ̇| ≤ L if the gains are
large enough for L. The switching acts on ẇ only, so v (and τ) is continuous, as with
NTSOSM-TDE; unlike NTSOSM-TDE the surface is linear and there is no terminal term.

Discrete time (docs/robustness.md §2.1), at sample k with the measured step h_k,
explicitly (every term from the sample's own measurement, nothing solved for):

    s_k = ε̇_k + λ ε_k
    w_k = w_(k−1) − k2 h_k sign(s_k),        w_0 = 0   (h_0 = 0)
    v_k = q̈_d,k − λ ε̇_k − k1 |s_k|^½ sign(s_k) + w_k

i.e. the integral of the sign by the rectangle ending at t_k, the rule NTSOSM-TDE uses for Φ
(docs/method.md §4.2). w is this law's ``STATE`` row: staged in ``OUT`` and committed by
:func:`tde.step_row` only when the sample's torque is finite, so a refused sample leaves it
untouched. The law reports s as σ; it has no S (NaN).

Defaults (``sta_k1 = 1.5 √L``, ``sta_k2 = 1.1 L`` with L = 2 rad/s³): Levant's setting for a
perturbation whose derivative is bounded by L (Levant 1998, 2003; proven stable by Seeber and
Horn 2017), with L taken as the paper's own bound on the TDE error, K = 2 of eq. (19): the
bound δ on |ΔḢ_i|/m̄_ii that NTSOSM-TDE's switching gain must exceed is the L of this law, so
both laws are tuned for the same TDE error. λ = 5 as SMC-TDE's; M̄ is the shared one. On
ANAT-3 at 100 Hz a sweep of L over 0.5-128 (docs/robustness.md §2.1) gives L = 2 the best
tracking under the ``robust`` perturbations and nearly the smoothest torque.
"""
from __future__ import annotations

import math

import numba

from ..params import Param
from . import tde
from .layout import extend

NAME = 'sta'

#: The bound L (rad/s³) on the derivative of the TDE error that the default gains are for: the
#: paper's K = 2 of eq. (19), the bound NTSOSM-TDE's switching gain is tuned for.
DEFAULT_PERTURBATION_RATE = 2.0


def levant_gains(perturbation_rate: float) -> tuple[float, float]:
    """Levant's super-twisting gains ``(k1, k2) = (1.5 √L, 1.1 L)`` for |δ̇| ≤ L (rad/s³).

    A common sufficient setting (Levant 1998, 2003), proven stable by Seeber and Horn (2017).
    """
    rate = float(perturbation_rate)
    if not (math.isfinite(rate) and rate > 0):
        raise ValueError(f'perturbation_rate must be a finite number > 0, '
                         f'got {perturbation_rate!r}')
    return 1.5 * math.sqrt(rate), 1.1 * rate


_K1, _K2 = levant_gains(DEFAULT_PERTURBATION_RATE)

#: Settings of this law (per-joint gains).
PARAMETERS = (
    Param('sta_lambda', 'per_joint', 5.0, 'λ of the surface s = ε̇ + λε of STA-TDE (1/s)',
          low=0.0, low_inclusive=False, high=math.inf, high_inclusive=False, read_only=False),
    Param('sta_k1', 'per_joint', _K1,
          'k1 of STA-TDE, the gain of |s|^½ sign(s) (rad^½/s^(3/2)); default 1.5√L, L = 2 rad/s³',
          low=0.0, low_inclusive=False, high=math.inf, high_inclusive=False, read_only=False),
    Param('sta_k2', 'per_joint', _K2,
          'k2 of STA-TDE, the rate of its integral term, ẇ = −k2 sign(s) (rad/s³); '
          'default 1.1 L, L = 2 rad/s³',
          low=0.0, low_inclusive=False, high=math.inf, high_inclusive=False, read_only=False),
)

GAINS = extend('StaGains', tde.GAINS, 'sta_lambda', 'sta_k1', 'sta_k2')
SCALARS = tde.SCALARS
# w_(k−1), the integral term
STATE = extend('StaState', tde.STATE, 'w')
OUT = extend('StaOut', tde.OUT, 'next_w')


@numba.njit  # not cached alone: compiled into the cached step_row, keyed by the layouts
def command(k, h, elapsed, gains, scalars, state, q, dq, q_d, dq_d, ddq_d, out):
    """v_k, σ = s_k (S is NaN) and the next w of the sample (see the module docstring)."""
    for j in range(q.shape[0]):
        e = q[j] - q_d[j]
        ed = dq[j] - dq_d[j]
        lam = gains[GAINS.sta_lambda, j]
        s = ed + lam * e
        sign_s = tde.sign(s)
        # h = 0 at the first sample, so w_0 = 0 without a branch (the state rows start at 0)
        w = (state[STATE.w, j] if k > 0 else 0.0) - gains[GAINS.sta_k2, j] * h * sign_s
        out[OUT.v, j] = ddq_d[j] - lam * ed - gains[GAINS.sta_k1, j] * math.sqrt(abs(s)) \
            * sign_s + w
        out[OUT.sigma, j] = s
        out[OUT.S, j] = math.nan
        out[OUT.next_w, j] = w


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
