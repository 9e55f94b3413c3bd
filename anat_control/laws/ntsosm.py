"""NTSOSM-TDE: the nonsingular terminal second order sliding mode law with TDE.

The commanded acceleration is ``v_k = ∫u_k = W_k − c − K Φ_k`` (eqs. 4, 7, 9, 13, 14 in
closed form), with

* the surface ``σ = ε̇ + λ1 ε + λ2 g ε``, ``g = e^(−βt) ρ^(−α)``, ``ρ = εᵀε + ρ_min + ρ_h``
  (eq. 4; ρ_min keeps ρ^(−α) finite at ε = 0; the surface couples the joints through εᵀε);
* the sampled boundary layer ``ρ_h = (λ2 e^(−βt) / G)^(1/α)`` of joint j, G its
  ``terminal_gain_limit``: it keeps the local gain of the terminal term, ``λ2 g``, at or below
  G at every error and time, so that the sampled loop stays stable where ε is small
  (docs/hold.md). G = 0 (the default) means no bound, ρ_h = 0: the paper's surface, bit for
  bit;
* ``E = dσ/dt − ε̈ − λ1 ε̇`` as in eq. (7), with dρ_h/dt = −(β/α) ρ_h:
  ``E = g (ε̇ − β (1 − ρ_h/ρ) ε − 2α (εᵀε̇)/ρ ε)`` (ρ_h = 0: eq. (7) as printed);
* ``W = q̈_d − λ1 ε̇ − λ2 E − λ3 σ`` (λ1 ε̇, not λ1 ε: the erratum);
* ``S_k = (σ_k − σ_{k−1}) / h_k + λ3 σ_k`` (eq. 9) and ``Φ_k = Φ_{k−1} + h_k sign(S_k)``,
  ``Φ_0 = 0``: the integral of the switching term K sign(S) (eq. 10);
* the integration constant c: 0 (``zero_s0``, S(0) = 0, the default) or W_0 (``literal``,
  S(0) = −W(0)). At the first sample σ̇ is not measured, so S_0 reports the designed
  S(0) = −c, the value eq. (20) bounds.

As discretised in docs/method.md §2, §4.1, §4.2 and §4.5; the boundary layer and the
bound on G that the sampled loop takes (:func:`terminal_gain_bound`) in docs/hold.md. The TDE
part (eqs. 15-18, 28, limits) is :mod:`anat_control.laws.tde`.
"""
from __future__ import annotations

import math

import numba

from ..params import Param
from . import tde
from .layout import extend

NAME = 'ntsosm'
INTEGRATION_CONSTANTS = ('zero_s0', 'literal')
LITERAL = INTEGRATION_CONSTANTS.index('literal')

#: Settings of this law; per-joint ones are gain rows, the others scalar settings.
PARAMETERS = (
    Param('lambda1', 'per_joint', 5.0, 'λ1 of eq. (4) (1/s)', low=0.0, low_inclusive=False,
          high=math.inf, high_inclusive=False, read_only=False),
    Param('lambda2', 'per_joint', 2.0, 'λ2 of eq. (4)', low=0.0, low_inclusive=False,
          high=math.inf, high_inclusive=False, read_only=False),
    Param('lambda3', 'per_joint', 30.0, 'λ3 of eq. (9) (1/s)', low=0.0, low_inclusive=False,
          high=math.inf, high_inclusive=False, read_only=False),
    Param('switching_gain', 'per_joint', 2.0, 'K of eq. (10), NTSOSM-TDE (rad/s³)', low=0.0,
          low_inclusive=False, high=math.inf, high_inclusive=False, read_only=False),
    Param('terminal_gain_limit', 'per_joint', 0.0,
          'bound G on the local gain λ2 e^(−βt) ρ^(−α) of the terminal term of eq. (4) (1/s), '
          'by a boundary layer; 0 = none (the paper). See docs/hold.md',
          low=0.0, high=math.inf, high_inclusive=False, read_only=False),
    Param('alpha', 'float', 0.25,
          'exponent α of eq. (4); 0 < α < 0.5 keeps (εᵀε)^(−α) ε continuous at 0',
          low=0.0, low_inclusive=False, high=0.5, high_inclusive=False, read_only=False),
    Param('beta', 'float', 0.4, 'decay β of eq. (4) (1/s)', low=0.0, low_inclusive=False,
          high=math.inf, high_inclusive=False, read_only=False),
    Param('integration_constant', 'str', 'zero_s0',
          'zero_s0 (S(0) = 0, default) or literal (S(0) = −W(0))',
          choices=INTEGRATION_CONSTANTS, read_only=False),
    Param('rho_min', 'float', 1e-12, 'floor added to εᵀε so that ρ^(−α) stays finite',
          low=0.0, low_inclusive=False, high=1.0, high_inclusive=False, read_only=False),
)

GAINS = extend('NtsosmGains', tde.GAINS, 'lambda1', 'lambda2', 'lambda3', 'switching_gain',
               'terminal_gain_limit')
SCALARS = extend('NtsosmScalars', tde.SCALARS, 'alpha', 'beta', 'integration_constant',
                 'rho_min')
# σ_{k−1}, Φ_{k−1}, W_0 (kept for the literal integration constant)
STATE = extend('NtsosmState', tde.STATE, 'sigma', 'phi', 'w0')
OUT = extend('NtsosmOut', tde.OUT, 'next_sigma', 'next_phi', 'next_w0')


@numba.njit  # not cached alone: compiled into the cached step_row, keyed by the layouts
def command(k, h, elapsed, gains, scalars, state, q, dq, q_d, dq_d, ddq_d, out):
    """v_k, σ_k, S_k and the next σ, Φ, W_0 of the sample (see the module docstring)."""
    n = q.shape[0]
    alpha, beta = scalars[SCALARS.alpha], scalars[SCALARS.beta]
    # Shared by all joints: εᵀε and εᵀε̇ (the surface of eq. (4) couples the joints).
    ee = 0.0
    eed = 0.0
    for j in range(n):
        e = q[j] - q_d[j]
        ee += e * e
        eed += e * (dq[j] - dq_d[j])
    rho_shared = ee + scalars[SCALARS.rho_min]
    decay = math.exp(-beta * elapsed)
    g_shared = decay * rho_shared ** (-alpha)  # g of every joint without a bound
    literal = scalars[SCALARS.integration_constant] == LITERAL
    for j in range(n):
        e = q[j] - q_d[j]
        ed = dq[j] - dq_d[j]
        lam1, lam2, lam3 = gains[GAINS.lambda1, j], gains[GAINS.lambda2, j], \
            gains[GAINS.lambda3, j]
        # The sampled boundary layer (docs/hold.md): with ρ ≥ ρ_h, λ2 e^(−βt) ρ^(−α) ≤ G, so
        # the terminal term's local gain never exceeds what the sampled loop takes. G = 0 (no
        # bound): ρ_h = 0 and the arithmetic is the paper's, operation for operation.
        limit = gains[GAINS.terminal_gain_limit, j]
        if limit > 0.0:
            rho_h = (lam2 * decay / limit) ** (1.0 / alpha)
            rho = rho_shared + rho_h
            layer_share = rho_h / rho if rho_h < math.inf else 1.0  # ρ_h/ρ: dρ_h/dt in E
            g = decay * rho ** (-alpha)
        else:
            rho, layer_share, g = rho_shared, 0.0, g_shared
        sigma = ed + lam1 * e + lam2 * g * e                              # eq. (4)
        big_e = g * (ed - beta * (1.0 - layer_share) * e
                     - 2.0 * alpha * eed / rho * e)                       # eq. (7)
        w = ddq_d[j] - lam1 * ed - lam2 * big_e - lam3 * sigma
        w0 = w if k == 0 else state[STATE.w0, j]
        c = w0 if literal else 0.0
        if k > 0:
            s_var = (sigma - state[STATE.sigma, j]) / h + lam3 * sigma    # eq. (9)
            phi = state[STATE.phi, j] + h * tde.sign(s_var)
        else:
            # σ̇_0 is not measured; report the designed S(0) = −c, which is what eq. (20)
            # bounds. sign(S_0) is never used: Φ_0 = 0.
            s_var = -c
            phi = 0.0
        out[OUT.v, j] = w - c - gains[GAINS.switching_gain, j] * phi      # ∫u, eq. (14)
        out[OUT.sigma, j] = sigma
        out[OUT.S, j] = s_var
        out[OUT.next_sigma, j] = sigma
        out[OUT.next_phi, j] = phi
        out[OUT.next_w0, j] = w0


def terminal_gain_bound(lambda1: float, lambda3: float, period: float,
                        tde_gain_range: tuple[float, float]) -> float:
    """The largest ``terminal_gain_limit`` G for which the sampled loop is stable at ε = 0.

    Where ε is small the surface of eq. (4) is ``σ ≈ ε̇ + c ε`` with ``c = λ1 + G`` (the
    terminal term's local gain at its bound), and the commanded acceleration is a PD law
    with poles −c and −λ3. Sampled at ``period`` h with the torque held, one TDE mode of gain
    r (an eigenvalue of M⁻¹M̄) is stable iff (the Jury conditions, docs/hold.md §2)

        r (2 + h (c + λ3)) < 4     and     r > x / (1 + x/2),  x = h λ3 c / (c + λ3).

    Parameters
    ----------
    lambda1, lambda3 : float
        λ1 of eq. (4) and λ3 of eq. (9) (1/s), > 0.
    period : float
        The sample period h (s), > 0.
    tde_gain_range : (float, float)
        The smallest and largest eigenvalue of M(q)⁻¹M̄ over the poses of interest (as
        :func:`anat_control.tuning.rule.tde_gains` computes them), 0 < low ≤ high < 2.

    Returns
    -------
    float
        The bound on G (1/s): every G below it keeps every mode in the range stable; 0 if
        even G → 0 (the linear surface, c = λ1) leaves a mode unstable.

    Raises
    ------
    ValueError
        For a gain or period that is not > 0 or a range outside (0, 2) or reversed.
    """
    for name, value in (('lambda1', lambda1), ('lambda3', lambda3), ('period', period)):
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f'{name} must be a finite number > 0, got {value!r}')
    low, high = (float(r) for r in tde_gain_range)
    if not (0.0 < low <= high < 2.0):
        raise ValueError(f'tde_gain_range must be (low, high) with 0 < low <= high < 2, got '
                         f'{tuple(tde_gain_range)!r}')
    h = float(period)
    # r_high (2 + h (c + λ3)) < 4
    c_max = (4.0 / high - 2.0) / h - lambda3
    # r_low > x / (1 + x/2) with x increasing in c towards h λ3: a bound only below that
    x_low = low / (1.0 - low / 2.0)
    if x_low < h * lambda3:
        c_max = min(c_max, lambda3 * x_low / (h * lambda3 - x_low))
    return max(c_max - lambda1, 0.0)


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
