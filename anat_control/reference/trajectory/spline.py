"""Sampling a trajectory: splines through knots, and the points held as given.

Sampling (JTC's spline interpolation). The first knot is the desired state (q_d, q̇_d, q̈_d) at
the start time, so q_d is continuous when a trajectory starts or replaces another. Each
segment's degree follows what both of its end points give: positions only → linear,
positions and velocities → cubic Hermite, and accelerations → quintic. In a linear segment
q̈_d = q_d⁽³⁾ = 0 (the velocity steps at the waypoints, why JTC discourages it); in a cubic one
q_d⁽³⁾ is the constant third derivative; at a knot the segment that starts there is used.
After the last point its position is held with q̇_d = q̈_d = q_d⁽³⁾ = 0 (JTC keeps the last
point's velocity in its output; a held pose has none).
"""
from __future__ import annotations

import math

import numpy as np


# --- the spline ----------------------------------------------------------------------------
def _segment_coefficients(T, p0, v0, a0, p1, v1, a1, degree) -> np.ndarray:
    """Coefficients c_0..c_5 of q(τ) = Σ c_k τ^k on every segment at once.

    Linear through the positions; cubic Hermite matching positions and velocities at both
    ends; quintic matching positions, velocities and accelerations (the textbook polynomials
    JTC's ``interpolate_between_points`` also uses). ``T`` is (m, 1), the end values (m, n),
    ``degree`` (m,); the result is (m, 6, n).
    """
    dp = p1 - p0
    c = np.zeros((p0.shape[0], 6, p0.shape[1]))
    c[:, 0] = p0
    linear, cubic, quintic = degree == 1, degree == 3, degree == 5
    c[linear, 1] = (dp / T)[linear]
    c[cubic, 1] = v0[cubic]
    c[cubic, 2] = ((3.0 * dp - (2.0 * v0 + v1) * T) / T**2)[cubic]
    c[cubic, 3] = ((-2.0 * dp + (v0 + v1) * T) / T**3)[cubic]
    c[quintic, 1] = v0[quintic]
    c[quintic, 2] = 0.5 * a0[quintic]
    c[quintic, 3] = ((20.0 * dp - (8.0 * v1 + 12.0 * v0) * T - (3.0 * a0 - a1) * T**2)
                     / (2.0 * T**3))[quintic]
    c[quintic, 4] = ((-30.0 * dp + (14.0 * v1 + 16.0 * v0) * T + (3.0 * a0 - 2.0 * a1) * T**2)
                     / (2.0 * T**4))[quintic]
    c[quintic, 5] = ((12.0 * dp - 6.0 * (v1 + v0) * T + (a1 - a0) * T**2)
                     / (2.0 * T**5))[quintic]
    return c


# d^r/dτ^r of τ^k is FALLING[r, k] τ^(k−r) (0 for k < r), r = 0..3; POWER_OF[r, k] picks
# τ^max(k−r, 0) out of the powers τ^max(j, 0), j = −3..5.
_FALLING = np.array([[math.perm(k, r) for k in range(6)] for r in range(4)], dtype=float)
_EXPONENTS = np.arange(-3, 6).clip(0).astype(float)
_POWER_OF = np.array([[k - r + 3 for k in range(6)] for r in range(4)])


class SplineTrajectory:
    """q_d(t) through knots by linear, cubic or quintic segments; t in s from the first knot.

    Parameters
    ----------
    knots : sequence of (t, q, q̇ | None, q̈ | None)
        Strictly increasing times (s); ``q`` one value per joint; ``q̇`` and ``q̈`` ``None``
        when not given (``q̈`` needs ``q̇``). A segment is linear unless both of its knots give
        velocities (cubic), or velocities and accelerations (quintic).

    Before the first knot its position is held, after the last knot the last position, both
    with zero velocity, acceleration and jerk. :meth:`from_arrays` takes the same as arrays.
    """

    def __init__(self, knots):
        knots = list(knots)
        if not knots:
            raise ValueError('a spline needs at least one knot')
        try:
            times = np.array([float(k[0]) for k in knots])
            positions = np.array([k[1] for k in knots], dtype=float)
        except ValueError:
            raise ValueError('every knot needs a time and the same number of positions') \
                from None
        if positions.ndim != 2 or positions.shape[1] == 0:
            raise ValueError('every knot needs the same number (>= 1) of positions')
        n = positions.shape[1]

        def optional(column):
            given = np.array([len(k) > column and k[column] is not None for k in knots])
            values = np.zeros_like(positions)
            for row in np.flatnonzero(given):
                value = np.asarray(knots[row][column], dtype=float)
                if value.shape != (n,):
                    raise ValueError(f'a knot velocity or acceleration needs {n} values, got '
                                     f'{knots[row][column]!r}')
                values[row] = value
            return values, given

        velocities, has_velocity = optional(2)
        accelerations, has_acceleration = optional(3)
        self._build(times, positions, velocities, has_velocity, accelerations, has_acceleration)

    @classmethod
    def from_arrays(cls, times, positions, velocities, has_velocity, accelerations,
                    has_acceleration) -> SplineTrajectory:
        """The spline of knots given as arrays: times (m,), values (m, n), ``has_*`` (m,)
        saying which knots give velocities / accelerations (other rows are ignored)."""
        spline = cls.__new__(cls)
        spline._build(np.asarray(times, dtype=float), np.asarray(positions, dtype=float),
                      np.asarray(velocities, dtype=float), np.asarray(has_velocity, dtype=bool),
                      np.asarray(accelerations, dtype=float),
                      np.asarray(has_acceleration, dtype=bool))
        return spline

    def _build(self, times, positions, velocities, has_velocity, accelerations,
               has_acceleration):
        m = times.shape[0]
        if m == 0 or positions.ndim != 2 or positions.shape[0] != m or positions.shape[1] == 0:
            raise ValueError('a spline needs at least one knot, each with the same number '
                             '(>= 1) of positions')
        if not np.all(np.isfinite(times)) or np.any(np.diff(times) <= 0):
            raise ValueError(f'knot times must be finite and strictly increase, got {times}')
        if (has_acceleration & ~has_velocity).any():
            raise ValueError('a knot with accelerations needs velocities')
        velocities = np.where(has_velocity[:, None], velocities, 0.0)
        accelerations = np.where(has_acceleration[:, None], accelerations, 0.0)
        if not (np.isfinite(positions).all() and np.isfinite(velocities).all()
                and np.isfinite(accelerations).all()):
            raise ValueError('knot values must be finite')
        cubic = has_velocity[:-1] & has_velocity[1:]
        quintic = cubic & has_acceleration[:-1] & has_acceleration[1:]
        degrees = np.where(quintic, 5, np.where(cubic, 3, 1))
        self._times = times.copy()
        self._degrees = tuple(int(d) for d in degrees)
        self._coefficients = _segment_coefficients(
            np.diff(times)[:, None], positions[:-1], velocities[:-1], accelerations[:-1],
            positions[1:], velocities[1:], accelerations[1:], degrees)
        self._first, self._last = positions[0].copy(), positions[-1].copy()
        self._zero = np.zeros(positions.shape[1])

    @property
    def n_joints(self) -> int:
        return self._zero.shape[0]

    @property
    def knot_times(self) -> np.ndarray:
        """The knot times (s), a copy."""
        return self._times.copy()

    @property
    def degrees(self) -> tuple:
        """The polynomial degree of each segment: 1 linear, 3 cubic, 5 quintic."""
        return self._degrees

    @property
    def duration(self) -> float:
        """Time from the first knot to the last (s)."""
        return float(self._times[-1] - self._times[0])

    def evaluate(self, t: float):
        """Return (q_d, q̇_d, q̈_d, q_d⁽³⁾) at time t (s), each of shape (n,)."""
        times = self._times
        if t < times[0] or not self._degrees:
            return self._first.copy(), self._zero.copy(), self._zero.copy(), self._zero.copy()
        if t >= times[-1]:
            return self._last.copy(), self._zero.copy(), self._zero.copy(), self._zero.copy()
        k = int(np.searchsorted(times, t, side='right')) - 1
        powers = (t - times[k]) ** _EXPONENTS
        # row r = Σ_k FALLING[r, k] c_k τ^(k−r): q_d, q̇_d, q̈_d, q_d⁽³⁾
        values = (_FALLING * powers[_POWER_OF]) @ self._coefficients[k]
        return values[0], values[1], values[2], values[3]


class HeldPoints:
    """interpolation_method ``none`` (JTC's): the first knot's state until the next knot's
    time, then each knot's positions, velocities and accelerations as given, held until the
    next one (no interpolation, no derivative deduced)."""

    def __init__(self, times, positions, velocities, accelerations):
        self._times = np.asarray(times, dtype=float)
        self._p, self._v, self._a = (np.asarray(x, dtype=float) for x in
                                     (positions, velocities, accelerations))

    @property
    def n_joints(self) -> int:
        return self._p.shape[1]

    def evaluate(self, t: float):
        k = max(int(np.searchsorted(self._times, t, side='right')) - 1, 0)
        if k == len(self._times) - 1:  # after the last point: held at rest, as the splines
            zero = np.zeros(self.n_joints)
            return self._p[k].copy(), zero, zero.copy(), zero.copy()
        return (self._p[k].copy(), self._v[k].copy(), self._a[k].copy(),
                np.zeros(self.n_joints))
