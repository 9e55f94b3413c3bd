"""The band of stable TDE gains when the torque acts d samples late (docs/delay.md).

docs/hold.md §2 closes the sampled loop of one TDE mode at ε = 0: the plant ``m q̈ = τ``
held over a period h, the time delay estimate of eq. (15) ``Ĥ_k = T_k − m̄ a_k`` with
``a_k = (q̇_k − q̇_{k−1}) / h``, the torque of eq. (18) ``τ_k = Ĥ_k + m̄ v_k``, and near ε = 0
the PD law ``v_k = −k_d ε̇ − k_p ε`` (``k_d = c + λ3``, ``k_p = c λ3``). r = m̄/m is the TDE
gain (an eigenvalue of M⁻¹M̄). Here the torque computed at sample k acts over
``[t_{k+d}, t_{k+d+1}]``, so ``a_k = τ_{k−1−d} / m``, and the four choices of T_k and of
the state v is computed from are:

* ``commanded`` (A, the paper's eq. (15), the law's ``tde_torque: commanded``):
  ``T_k = τ_{k−1}``;
* ``delayed`` (B, ``tde_torque: delayed``, or ``measured`` with a driver that reports the
  applied torque): ``T_k = τ_{k−1−d}``, the torque that acted over the last period;
* ``predicted`` (C, analysed, not implemented): as B, and v_k from the state predicted at
  ``t_{k+d}`` by running the model ``m̄ q̈ = τ_j − Ĥ_k`` over the d commands still to act,
  from the measured state;
* ``held_acceleration`` (C′, B with the law's ``delay_compensation: predict``): as B, and v_k
  from the measured state carried forward over ``L = d h`` with the TDE's own acceleration
  estimate a_k held: ``ε̂ = ε_k + ε̇_k L + a_k L²/2``, ``ε̂̇ = ε̇_k + a_k L`` (the reference is
  carried forward by its own derivatives, so at a hold it stays).

With u = τ/m (an acceleration) and κ = k_d L + k_p L²/2, A, B and C′ have the
characteristic polynomials

    A:  (z^{d+1} − z^d + r)(z − 1)²   + r z [k_d h (z − 1) + k_p h² (z + 1)/2]
    B:  (z^{d+1} − 1 + r)(z − 1)²     + r z [k_d h (z − 1) + k_p h² (z + 1)/2]
    C′: (z^{d+1} − 1 + r + r κ)(z − 1)² + r z [(k_d + k_p L) h (z − 1) + k_p h² (z + 1)/2]

which are docs/hold.md's for d = 0. C has no short polynomial; :func:`loop_matrix` builds
the transition matrix of all four from the recursion itself, in the state
``(ε_k, ε̇_k, u_{k−1}, …, u_{k−1−d})``. C′'s a_k, the difference of the last two measured
velocities over h, needs no state of its own: with the torque held over each period and the
velocities measured at the samples, ``ε̇_k − ε̇_{k−1} = h u_{k−1−d}`` exactly, which the state
holds (the tests simulate C′ from the velocities and find the matrix's rates).

Pure numpy; no ROS.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

VARIANTS = ('commanded', 'delayed', 'predicted', 'held_acceleration')
#: The variant each of the law's option pairs (tde_torque, delay_compensation) realises
#: (anat_control.laws.tde); ``measured`` is ``delayed`` when the driver reports the torque
#: that acted, as the package's plant does.
LAW_VARIANTS = {('commanded', 'none'): 'commanded', ('delayed', 'none'): 'delayed',
                ('measured', 'none'): 'delayed', ('delayed', 'predict'): 'held_acceleration',
                ('measured', 'predict'): 'held_acceleration'}

# The grid stable_band scans: r from R_MIN to R_MAX, log-spaced (the low end can be 1e-3 at
# 1 kHz; no variant is stable beyond 2 with the PD law of docs/hold.md, the grid goes past it
# to see a second piece if there were one).
R_MIN, R_MAX, GRID = 1e-4, 4.0, 3000


def _check(r: float, period: float, kd: float, kp: float, delay_samples: int,
           variant: str) -> None:
    if not (math.isfinite(r) and r > 0 and math.isfinite(period) and period > 0):
        raise ValueError(f'r and period must be finite and > 0, got r={r!r}, '
                         f'period={period!r}')
    if not (math.isfinite(kd) and kd >= 0 and math.isfinite(kp) and kp >= 0):
        raise ValueError(f'kd and kp must be finite and >= 0, got kd={kd!r}, kp={kp!r}')
    if not (isinstance(delay_samples, (int, np.integer)) and delay_samples >= 0):
        raise ValueError(f'delay_samples must be an integer >= 0, got {delay_samples!r}')
    if variant not in VARIANTS:
        raise ValueError(f'variant must be one of {list(VARIANTS)}, got {variant!r}')


def law_variant(tde_torque: str, delay_compensation: str = 'none') -> str:
    """The variant of :data:`VARIANTS` the law's options realise (:data:`LAW_VARIANTS`).

    Raises
    ------
    ValueError
        For ``commanded`` with ``predict`` (not analysed here: the prediction is meant to go
        with the torque that acted) or an unknown option.
    """
    try:
        return LAW_VARIANTS[(tde_torque, delay_compensation)]
    except KeyError:
        raise ValueError(f'no variant for tde_torque={tde_torque!r} with delay_compensation='
                         f'{delay_compensation!r}; analysed: {sorted(LAW_VARIANTS)}') from None


def loop_matrix(r: float, period: float, kd: float, kp: float, delay_samples: int = 0,
                variant: str = 'commanded') -> np.ndarray:
    """The transition matrix of one TDE mode with an actuation delay of d samples.

    Parameters
    ----------
    r : float
        The TDE gain m̄/m (an eigenvalue of M(q)⁻¹M̄), > 0.
    period : float
        The sample period h (s), > 0.
    kd, kp : float
        The PD gains of v near ε = 0 (docs/hold.md §2.1: ``k_d = c + λ3``, ``k_p = c λ3``).
    delay_samples : int
        d: the torque computed at sample k acts over ``[t_{k+d}, t_{k+d+1}]``.
    variant : str
        One of :data:`VARIANTS` (module docstring).

    Returns
    -------
    ndarray (d + 3, d + 3)
        A with ``x_{k+1} = A x_k``, ``x_k = (ε_k, ε̇_k, u_{k−1}, …, u_{k−1−d})``, u = τ/m.
        For d = 0 every variant gives :func:`anat_control.tuning.rule.tde_loop_matrix`.
    """
    _check(r, period, kd, kp, delay_samples, variant)
    d, h = int(delay_samples), float(period)
    size = d + 3
    basis = np.eye(size)
    eps, deps = basis[0], basis[1]
    past = basis[2:]                      # past[i] = u_{k−1−i}, i = 0 … d
    accel = past[d]                       # a_k: what acted over the last period, τ_{k−1−d}/m
    fed_back = past[0] if variant == 'commanded' else past[d]   # T_k / m
    h_hat = fed_back - r * accel          # Ĥ_k / m, eq. (15)
    if variant == 'held_acceleration' and d > 0:
        lead = d * h                      # L: the state at t_{k+d}, a_k held over it
        position = eps + lead * deps + 0.5 * lead * lead * accel
        velocity = deps + lead * accel
    elif variant == 'predicted':
        position, velocity = eps.copy(), deps.copy()
        for i in range(d - 1, -1, -1):    # u_{k−d}, …, u_{k−1}: the commands still to act
            predicted = (past[i] - h_hat) / r          # (τ_j − Ĥ_k) / m̄, in units of 1/m
            position = position + h * velocity + 0.5 * h * h * predicted
            velocity = velocity + h * predicted
    else:
        position, velocity = eps, deps
    command = h_hat + r * (-kd * velocity - kp * position)      # u_k, eq. (18)
    acting = command if d == 0 else past[d - 1]                 # over [t_k, t_{k+1}]
    rows = [eps + h * deps + 0.5 * h * h * acting, deps + h * acting, command, *past[:d]]
    return np.array(rows)


def loop_radius(r: float, period: float, kd: float, kp: float, delay_samples: int = 0,
                variant: str = 'commanded') -> float:
    """Spectral radius of :func:`loop_matrix`: the mode is stable iff it is < 1, and its
    error shrinks (or grows) by about this factor per sample."""
    matrix = loop_matrix(r, period, kd, kp, delay_samples, variant)
    return float(np.max(np.abs(np.linalg.eigvals(matrix))))


def characteristic_polynomial(r: float, period: float, kd: float, kp: float,
                              delay_samples: int = 0, variant: str = 'commanded') -> np.ndarray:
    """Coefficients (highest power first) of the closed loop's polynomial in z.

    ``commanded``, ``delayed`` and ``held_acceleration`` in closed form (module docstring;
    docs/delay.md §2); ``predicted`` as the characteristic polynomial of :func:`loop_matrix`.
    """
    _check(r, period, kd, kp, delay_samples, variant)
    d, h = int(delay_samples), float(period)
    if variant == 'predicted':
        return np.real(np.poly(loop_matrix(r, period, kd, kp, d, variant)))
    tde = np.zeros(d + 2)                 # z^{d+1} − z^d + r,  z^{d+1} − 1 + r (+ r κ)
    tde[0] = 1.0
    if variant == 'commanded':
        tde[1] -= 1.0
        tde[-1] += r
    else:
        tde[-1] += r - 1.0
    if variant == 'held_acceleration':
        # v_k = −k_d ε̂̇ − k_p ε̂ with ε̂, ε̂̇ carried over L by a_k = u_{k−1−d}: its a_k part
        # joins the TDE factor (r κ), its ε̇_k L part adds k_p L to k_d
        lead = d * h
        tde[-1] += r * (kd * lead + 0.5 * kp * lead * lead)
        kd = kd + kp * lead
    outer = r * np.polymul([1.0, 0.0], np.polyadd(kd * h * np.array([1.0, -1.0]),
                                                  0.5 * kp * h * h * np.array([1.0, 1.0])))
    return np.polyadd(np.polymul(tde, [1.0, -2.0, 1.0]), outer)


def pure_tde_limit(delay_samples: int, variant: str = 'commanded') -> float:
    """The largest stable r of the TDE alone (v = 0): ``u_k = T_k − r u_{k−1−d}``.

    ``commanded``: the roots of ``z^{d+1} − z^d + r`` stay inside the unit circle for
    ``0 < r < 2 sin(π / (2 (2d + 1)))`` (a root crosses it at ``z = e^{iπ/(2d+1)}``): 2 at
    d = 0, 1 at d = 1, 0.618 at d = 2. ``delayed``, ``predicted`` and ``held_acceleration``
    (whose prediction acts only through v): ``z^{d+1} = 1 − r``, stable for ``0 < r < 2``
    whatever d.
    """
    _check(1.0, 1.0, 0.0, 0.0, delay_samples, variant)
    if variant == 'commanded':
        return 2.0 * math.sin(math.pi / (2.0 * (2 * int(delay_samples) + 1)))
    return 2.0


def stable_intervals(period: float, kd: float, kp: float, delay_samples: int = 0,
                     variant: str = 'commanded', grid: int = GRID,
                     r_range: tuple[float, float] = (R_MIN, R_MAX)) -> list[tuple[float, float]]:
    """Every interval of r in ``r_range`` where :func:`loop_radius` < 1.

    A log grid of ``grid`` points, each edge refined by bisection to 1e-12 relative. An edge at
    the end of ``r_range`` is that end (the set may go on past it).
    """
    rs = np.geomspace(r_range[0], r_range[1], int(grid))

    def stable(r: float) -> bool:
        return loop_radius(r, period, kd, kp, delay_samples, variant) < 1.0

    ok = np.array([stable(r) for r in rs])

    def refine(inside: float, outside: float) -> float:
        while abs(outside - inside) > 1e-12 * inside:
            mid = 0.5 * (inside + outside)
            if stable(mid):
                inside = mid
            else:
                outside = mid
        return inside

    pieces = []
    starts = np.flatnonzero(ok & ~np.r_[False, ok[:-1]])
    ends = np.flatnonzero(ok & ~np.r_[ok[1:], False])
    for first, last in zip(starts, ends, strict=True):
        low = rs[first] if first == 0 else refine(rs[first], rs[first - 1])
        high = rs[last] if last == len(rs) - 1 else refine(rs[last], rs[last + 1])
        pieces.append((float(low), float(high)))
    return pieces


class Band(NamedTuple):
    """The stable interval of r (NaN, NaN when there is none)."""

    low: float
    high: float


def stable_band(period: float, lambda1: float, lambda3: float, c: float | None = None,
                delay_samples: int = 0, variant: str = 'commanded',
                grid: int = GRID) -> Band:
    """The interval of TDE gains r = m̄/m for which the delayed loop is stable at ε = 0.

    Parameters
    ----------
    period : float
        The sample period h (s).
    lambda1, lambda3 : float
        λ1 of eq. (4) and λ3 of eq. (9) (1/s).
    c : float, optional
        The surface's local gain at ε = 0, λ1 plus the terminal term's (at most λ1 +
        ``terminal_gain_limit``, docs/hold.md §5); default λ1 (the terminal term faded or
        bounded to nothing). Then ``k_d = c + λ3``, ``k_p = c λ3``.
    delay_samples : int
        d, the actuation delay in whole samples.
    variant : str
        One of :data:`VARIANTS`.
    grid : int
        Points of the log grid of r in ``(1e-4, 4)`` scanned before the bisection.

    Returns
    -------
    Band
        ``(low, high)``; for d = 0 it is ``stable_tde_gains(c λ3, c + λ3, h)`` of
        :mod:`anat_control.tuning.rule` (docs/hold.md §2.1), for every variant.

    Raises
    ------
    ValueError
        If the stable set is not one interval (it names the pieces): no case of docs/delay.md
        is, and a band would then hide a gap.
    """
    for name, value in (('lambda1', lambda1), ('lambda3', lambda3)):
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f'{name} must be a finite number > 0, got {value!r}')
    c = float(lambda1 if c is None else c)
    if not (math.isfinite(c) and c > 0):
        raise ValueError(f'c must be a finite number > 0, got {c!r}')
    pieces = stable_intervals(period, c + lambda3, c * lambda3, delay_samples, variant, grid)
    if not pieces:
        return Band(math.nan, math.nan)
    if len(pieces) > 1:
        raise ValueError(f'the stable set of r is not an interval for h={period}, c={c}, '
                         f'd={delay_samples}, {variant}: {pieces}')
    return Band(*pieces[0])


def _checked_gains(lambda1: float, lambda3: float, tde_gain_range) -> tuple[float, float]:
    """λ1, λ3 > 0 and the range (low, high) of TDE gains with 0 < low <= high, or an error."""
    for name, value in (('lambda1', lambda1), ('lambda3', lambda3)):
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f'{name} must be a finite number > 0, got {value!r}')
    low, high = (float(r) for r in tde_gain_range)
    if not (0.0 < low <= high):
        raise ValueError(f'tde_gain_range must be (low, high) with 0 < low <= high, got '
                         f'{tuple(tde_gain_range)!r}')
    return low, high


def terminal_gain_bound(lambda1: float, lambda3: float, period: float,
                        tde_gain_range: tuple[float, float], delay_samples: int = 0,
                        variant: str = 'commanded') -> float:
    """The largest ``terminal_gain_limit`` G keeping every TDE gain of a range stable, with delay.

    :func:`anat_control.laws.ntsosm.terminal_gain_bound` (docs/hold.md §6) for d samples of
    delay: the largest G such that both ends of ``tde_gain_range`` have a loop radius < 1 at
    ``c = λ1 + G`` (the stable set being one interval, the whole range is then stable; the
    band narrows as c grows, so the bound is found by bisection on c).

    Returns
    -------
    float
        The bound on G (1/s), to 1e-9 relative; 0 if even c = λ1 leaves an end unstable.
    """
    low, high = _checked_gains(lambda1, lambda3, tde_gain_range)

    def stable(c: float) -> bool:
        return all(loop_radius(r, period, c + lambda3, c * lambda3, delay_samples, variant) < 1
                   for r in (low, high))

    if not stable(lambda1):
        return 0.0
    inside, outside = lambda1, 2.0 * lambda1
    while stable(outside):
        inside, outside = outside, 2.0 * outside
        if outside > 1e9:
            return math.inf
    while outside - inside > 1e-9 * inside:
        mid = 0.5 * (inside + outside)
        if stable(mid):
            inside = mid
        else:
            outside = mid
    return inside - lambda1


class ScaledBound(NamedTuple):
    """:func:`scaled_gain_bound`: the largest G, and the M̄ factor that fits the band there."""

    gain_bound: float
    scale: float


def scaled_gain_bound(lambda1: float, lambda3: float, period: float,
                      tde_gain_range: tuple[float, float], delay_samples: int = 0,
                      variant: str = 'commanded', gain_cap: float | None = None,
                      points: int = 48, refine_steps: int = 12) -> ScaledBound:
    """The largest ``terminal_gain_limit`` G for which *some* common factor on M̄ keeps a
    range of TDE gains stable for every c from λ1 to λ1 + G.

    A constant M̄ fixes the spread ``r_hi / r_lo`` of its TDE gains over the workspace; a
    factor f on M̄ moves the range to ``(f r_lo, f r_hi)``. :func:`terminal_gain_bound` keeps
    f = 1; here f is free. While the terminal term fades, c goes from λ1 + G down to λ1, so
    the range must fit the intersection of the bands over ``[λ1, λ1 + G]``, which is scanned
    on ``points`` values of G log-spaced up to ``gain_cap``, the first one too narrow refined
    by ``refine_steps`` bisections (a band computed on a 600-point grid of r).

    Parameters
    ----------
    gain_cap : float, optional
        The largest G looked at (1/s); default 1/h, where c h ≈ 1 and the sampled loop is no
        longer a discretisation of the surface.

    Returns
    -------
    ScaledBound
        ``(gain_bound, scale)``: G (1/s; 0 if even c = λ1 is too narrow; ``gain_cap`` if the
        range fits up to it) and the factor f that puts ``r_lo`` on the intersection's low
        end at that G (NaN when G = 0 and no factor fits).
    """
    low, high = _checked_gains(lambda1, lambda3, tde_gain_range)
    cap = 1.0 / period if gain_cap is None else float(gain_cap)
    spread = high / low

    def band(gain: float) -> tuple[float, float]:
        edges = stable_band(period, lambda1, lambda3, c=lambda1 + gain,
                            delay_samples=delay_samples, variant=variant, grid=600)
        return (math.inf, 0.0) if math.isnan(edges.low) else edges

    def wide(edges: tuple[float, float]) -> bool:
        return edges[1] > spread * edges[0]

    def meet(a, b):
        return max(a[0], b[0]), min(a[1], b[1])

    common = band(0.0)
    if not wide(common):
        return ScaledBound(0.0, math.nan)
    inside = 0.0
    for gain in np.geomspace(1e-3 * cap, cap, int(points)):
        narrower = meet(common, band(float(gain)))
        if not wide(narrower):
            outside = float(gain)
            break
        common, inside = narrower, float(gain)
    else:
        return ScaledBound(cap, common[0] / low)
    for _ in range(int(refine_steps)):
        mid = 0.5 * (inside + outside)
        narrower = meet(common, band(mid))
        if wide(narrower):
            common, inside = narrower, mid
        else:
            outside = mid
    return ScaledBound(inside, common[0] / low)
