"""Splines through knots (reference.trajectory.spline), as JTC's test_trajectory.cpp:
sampled at chosen times, known polynomials, bad knots refused."""
import math

import numpy as np
import pytest

from anat_control.reference.trajectory import (
    SplineTrajectory,
)

pytestmark = pytest.mark.unit


# --- the spline ----------------------------------------------------------------------------
def test_cubic_is_the_polynomial_through_its_ends():
    # JTC's interpolation_pos_vel case: x³ − 2x from (0, −2) at 1 s to (4, 10) at 3 s
    spline = SplineTrajectory([(1.0, [0.0], [-2.0], None), (3.0, [4.0], [10.0], [0.0])])
    assert spline.degrees == (3,)
    q, dq, ddq, dddq = spline.evaluate(1.0 + math.sqrt(2.0))
    np.testing.assert_allclose([q[0], dq[0], ddq[0], dddq[0]], [0.0, 4.0, 6 * math.sqrt(2), 6.0],
                               atol=1e-12)
    q, dq, ddq, _ = spline.evaluate(1.0)
    np.testing.assert_allclose([q[0], dq[0], ddq[0]], [0.0, -2.0, 0.0], atol=1e-12)


def test_quintic_is_the_polynomial_through_its_ends():
    # JTC's interpolation_pos_vel_accel case: x(x−1)(x−2)(x−3)(x−4) from x = 0 (1 s) to 2 (3 s)
    spline = SplineTrajectory([(1.0, [0.0], [24.0], [-100.0]), (3.0, [0.0], [4.0], [0.0])])
    assert spline.degrees == (5,)
    q, dq, ddq, dddq = spline.evaluate(2.0)
    np.testing.assert_allclose([q[0], dq[0], ddq[0], dddq[0]], [0.0, -6.0, 10.0, 30.0],
                               atol=1e-10)


def random_knots(rng, n, m, order):
    times = np.cumsum(rng.uniform(0.3, 1.5, m)) - 0.2
    return [(t, rng.uniform(-1, 1, n), rng.uniform(-1, 1, n) if order > 1 else None,
             rng.uniform(-2, 2, n) if order > 2 else None) for t in times]


@pytest.mark.parametrize('order,continuous', [(2, 2), (3, 3)])
def test_splines_pass_through_points_and_join_smoothly(order, continuous):
    rng = np.random.default_rng(order)
    knots = random_knots(rng, 3, 5, order)
    spline = SplineTrajectory(knots)
    assert spline.degrees == ((3,) if order == 2 else (5,)) * 4
    h = 1e-7
    for t, q, dq, ddq in knots[:-1]:
        at = spline.evaluate(t)
        np.testing.assert_allclose(at[0], q, atol=1e-12)
        np.testing.assert_allclose(at[1], dq, atol=1e-12)
        if ddq is not None:
            np.testing.assert_allclose(at[2], ddq, atol=1e-12)
    for t, q, dq, _ in knots[1:-1]:  # interior joins, from the left and from the right
        left, right = spline.evaluate(t - h), spline.evaluate(t + h)
        for derivative in range(continuous):
            # over 2h the value may change by 2h times its derivative, no more
            slope = max(np.abs(left[derivative + 1]).max(), np.abs(right[derivative + 1]).max())
            np.testing.assert_allclose(left[derivative], right[derivative], rtol=0,
                                       atol=2.5 * h * slope + 1e-12)
        np.testing.assert_allclose(left[0], q, atol=1e-5)
        np.testing.assert_allclose(left[1], dq, atol=1e-4)
    # the last knot is reached exactly, then held at rest
    t, q = knots[-1][0], knots[-1][1]
    for after in (t, t + 0.01, t + 100.0):
        q_d, dq_d, ddq_d, dddq_d = spline.evaluate(after)
        np.testing.assert_allclose(q_d, q, atol=1e-12)
        assert not dq_d.any() and not ddq_d.any() and not dddq_d.any()


@pytest.mark.parametrize('order', [1, 2, 3])
def test_spline_derivatives_match_finite_differences(order):
    rng = np.random.default_rng(10 + order)
    knots = random_knots(rng, 2, 4, order)
    spline = SplineTrajectory(knots)
    h = 1e-6
    times = spline.knot_times
    for t in np.linspace(times[0], times[-1], 41)[1:-1]:
        if np.min(np.abs(times - t)) < 10 * h:
            continue  # a linear spline's velocity steps at the knots
        below, value, above = spline.evaluate(t - h), spline.evaluate(t), spline.evaluate(t + h)
        for derivative in range(3):
            fd = (above[derivative] - below[derivative]) / (2 * h)
            np.testing.assert_allclose(value[derivative + 1], fd, atol=1e-5 * (1 + abs(fd).max()))


def test_positions_only_is_linear_with_zero_acceleration():
    spline = SplineTrajectory([(0.0, [0.0, 1.0]), (1.0, [1.0, 1.0]), (3.0, [3.0, 0.0])])
    assert spline.degrees == (1, 1)
    q, dq, ddq, dddq = spline.evaluate(0.5)
    np.testing.assert_allclose(q, [0.5, 1.0])
    np.testing.assert_allclose(dq, [1.0, 0.0])
    assert not ddq.any() and not dddq.any()
    q, dq, ddq, _ = spline.evaluate(2.0)
    np.testing.assert_allclose(q, [2.0, 0.5])
    np.testing.assert_allclose(dq, [1.0, -0.5])
    assert not ddq.any()


def test_mixed_points_take_the_lower_degree():
    spline = SplineTrajectory([(0.0, [0.0], [0.0], [0.0]), (1.0, [1.0], [0.0]),
                               (2.0, [2.0], [0.0], [0.0]), (3.0, [3.0], [0.0], [0.0])])
    assert spline.degrees == (3, 3, 5)


def test_spline_refuses_bad_knots():
    with pytest.raises(ValueError, match='strictly increase'):
        SplineTrajectory([(0.0, [0.0]), (0.0, [1.0])])
    with pytest.raises(ValueError, match='accelerations needs velocities'):
        SplineTrajectory([(0.0, [0.0], None, [0.0]), (1.0, [1.0])])
    with pytest.raises(ValueError, match='same number'):
        SplineTrajectory([(0.0, [0.0]), (1.0, [1.0, 2.0])])
