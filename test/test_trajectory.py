"""Trajectories with joint_trajectory_controller semantics, on synthetic stamps.

As JTC's test_trajectory.cpp: splines sampled at chosen times, known polynomials, refusals;
plus the follower: start, replacement, partial goals, timing and tolerances.
"""
import math

import numpy as np
import pytest

from anat_control.reference import Hold
from anat_control.reference.trajectory import (
    FollowerSample,
    Outcome,
    SplineTrajectory,
    TrajectoryFollower,
    TrajectoryGoal,
    TrajectoryPoint,
    TrajectoryRefused,
    TrajectorySettings,
    check_goal,
    goal_to_pose,
    load_waypoints,
    parse_waypoints_csv,
    parse_waypoints_yaml,
)

pytestmark = pytest.mark.unit

S = 1_000_000_000                      # ns per s
MS = 1_000_000
T0 = 1_765_000_000 * S + 123_456_789   # a wall-clock-like stamp: int ns, far from 0
J3 = ('j1', 'j2', 'j3')
Q0 = np.array([0.1, -0.2, 0.3])


def held(joints=J3, q0=None, **settings) -> TrajectoryFollower:
    follower = TrajectoryFollower(TrajectorySettings(joints, **settings))
    follower.hold(Q0 if q0 is None else q0, T0)
    return follower


def run(follower, start_ns, stop_ns, step_ns=10 * MS, offset=None, velocity=None):
    """Samples from start to stop (inclusive); measured q = q_d + offset, q̇ = q̇_d or given."""
    samples, statuses = [], []
    for stamp in range(start_ns, stop_ns + 1, step_ns):
        q_d, dq_d = follower.desired(stamp)[:2]  # a perfect arm, unless offset
        q = q_d + (0.0 if offset is None else offset(stamp))
        dq = dq_d if velocity is None else velocity(stamp)
        sample = follower.update(stamp, q, dq)
        samples.append((stamp, sample))
        statuses += sample.statuses
    return samples, statuses


def cubic_goal(start_ns=0, names=J3):
    n = len(names)
    points = [(1.0, [0.5] * n, [0.4] * n), (2.0, [0.2] * n, [-0.3] * n),
              (3.0, [-0.1] * n, [0.0] * n)]
    return TrajectoryGoal(names, points, start_ns)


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


# --- refusals ------------------------------------------------------------------------------
Z3 = [0.0, 0.0, 0.0]
REFUSALS = [
    ('no joint names', TrajectoryGoal((), [(1.0, ())]), {}, 'names no joints'),
    ('no points', TrajectoryGoal(J3, []), {}, 'no points'),
    ('unknown joint', TrajectoryGoal(('j1', 'j2', 'jX'), [(1.0, Z3)]), {},
     "['jX'] are not controlled"),
    ('partial', TrajectoryGoal(('j1', 'j2'), [(1.0, [0.0, 0.0])]), {},
     "leaves out joint(s) ['j3']"),
    ('duplicate', TrajectoryGoal(('j1', 'j2', 'j3', 'j1'), [(1.0, Z3 + [0.0])]), {},
     "['j1'] appear more than once"),
    ('positions length', TrajectoryGoal(J3, [(1.0, Z3), (2.0, [0.0, 0.0])]), {},
     'point 1: 2 positions for 3 joint'),
    ('velocities length', TrajectoryGoal(J3, [(1.0, Z3, [0.0, 0.0])]), {},
     'point 0: 2 velocities'),
    ('accelerations length', TrajectoryGoal(J3, [(1.0, Z3, Z3, Z3 + [0.0])]), {},
     'point 0: 4 accelerations'),
    ('accelerations alone', TrajectoryGoal(J3, [(1.0, Z3, None, Z3)]), {},
     'accelerations but no velocities'),
    ('NaN position', TrajectoryGoal(J3, [(1.0, [0.0, math.nan, 0.0])]), {},
     "positions of joint(s) ['j2'] are not finite"),
    ('inf velocity', TrajectoryGoal(J3, [(1.0, Z3, [0.0, 0.0, math.inf]), (2.0, Z3, Z3)]), {},
     "velocities of joint(s) ['j3'] are not finite"),
    ('NaN time', TrajectoryGoal(J3, [(math.nan, Z3)]), {}, 'time_from_start is nan'),
    ('negative time', TrajectoryGoal(J3, [(-0.5, Z3), (1.0, Z3)]), {}, 'negative'),
    ('equal times', TrajectoryGoal(J3, [(1.0, Z3), (1.0, Z3)]), {}, 'strictly increase'),
    ('decreasing times', TrajectoryGoal(J3, [(2.0, Z3), (1.0, Z3)]), {}, 'strictly increase'),
    ('above the limit', TrajectoryGoal(J3, [(1.0, Z3), (2.0, [0.0, 1.5, 0.0])]),
     {'position_max': 1.0}, 'point 1: position 1.5 rad of joint j2 is outside its limits'),
    ('below the limit', TrajectoryGoal(J3, [(1.0, [0.0, 0.0, -2.0])]),
     {'position_min': [-3.0, -3.0, -1.0]}, 'joint j3 is outside its limits [-1, inf]'),
    ('final velocity', TrajectoryGoal(J3, [(1.0, Z3, Z3), (2.0, Z3, [0.0, 0.1, 0.0])]), {},
     'the last point gives joint j2 a velocity of 0.1'),
    ('final acceleration', TrajectoryGoal(J3, [(1.0, Z3, Z3, [0.0, 0.0, 0.2])]), {},
     'joint j3 an acceleration of 0.2'),
    ('already ended', TrajectoryGoal(J3, [(1.0, Z3)], T0 - 5 * S), {}, 'already ended'),
    ('ended as it arrives', TrajectoryGoal(J3, [(1.0, Z3)], T0 - S), {}, 'already ended'),
    ('first point at 0 far away', TrajectoryGoal(J3, [(0.0, [0.1, -0.2, 0.4]), (1.0, Z3)]), {},
     ('joint j3: |q − q_d| = 0.09', 'rad > 0.01 rad (start_tolerance)')),
    ('negative stamp', TrajectoryGoal(J3, [(1.0, Z3)], -5), {}, 'negative'),
    ('effort', TrajectoryGoal(J3, [(1.0, Z3, None, None, [1.0, 2.0, 3.0])]), {},
     'point 0 gives efforts'),
]


@pytest.mark.parametrize('case,goal,settings,reason', REFUSALS, ids=[r[0] for r in REFUSALS])
@pytest.mark.slow
def test_refused_with_its_reason_and_nothing_changes(case, goal, settings, reason):
    follower, twin = held(**settings), held(**settings)
    for f in (follower, twin):  # a running goal and a waiting one, to be left alone
        assert f.submit(cubic_goal(), T0).outcome is Outcome.ACCEPTED
        f.update(T0 + 10 * MS, f.desired(T0 + 10 * MS)[0])
        assert f.submit(cubic_goal(T0 + 2 * S), T0 + 10 * MS).outcome is Outcome.ACCEPTED
    before = (follower.reference, follower.active_goal_id, follower.pending_goal_id)
    status = follower.submit(goal, T0 + 10 * MS)
    assert status.outcome is Outcome.REFUSED and status.final
    for part in (reason,) if isinstance(reason, str) else reason:
        assert part in status.reason, status.reason
    assert (follower.reference, follower.active_goal_id, follower.pending_goal_id) == before
    mine, theirs = run(follower, T0 + 20 * MS, T0 + 6 * S), run(twin, T0 + 20 * MS, T0 + 6 * S)
    for (_, a), (_, b) in zip(mine[0], theirs[0], strict=True):
        np.testing.assert_array_equal(a.q_d, b.q_d)
    assert [s.outcome for s in mine[1]] == [s.outcome for s in theirs[1]]


def test_check_goal_alone_refuses_what_is_malformed_whatever_the_controller():
    check_goal(TrajectoryGoal(('a',), [(0.5, [1.0])]))
    with pytest.raises(TrajectoryRefused, match='strictly increase'):
        check_goal(TrajectoryGoal(('a',), [(0.5, [1.0]), (0.5, [2.0])]))
    with pytest.raises(TrajectoryRefused, match='list of numbers'):
        TrajectoryPoint(1.0, ['x'])
    with pytest.raises(TrajectoryRefused, match='integer number of nanoseconds'):
        TrajectoryGoal(('a',), [(1.0, [0.0])], 1.5)


def test_before_the_first_state_goals_are_refused_and_update_says_why():
    follower = TrajectoryFollower(TrajectorySettings(J3))
    status = follower.submit(cubic_goal(), T0)
    assert status.outcome is Outcome.REFUSED and 'no joint state' in status.reason
    with pytest.raises(RuntimeError, match='hold'):
        follower.update(T0, Q0)


def test_what_parameters_allow_is_accepted():
    follower = held(allow_nonzero_velocity_at_trajectory_end=True)
    goal = TrajectoryGoal(J3, [(1.0, Z3, [0.0, 0.1, 0.0])])
    assert follower.submit(goal, T0).outcome is Outcome.ACCEPTED
    samples, _ = run(follower, T0, T0 + 2 * S)
    q_d, dq_d, _, _ = samples[-1][1].reference()
    np.testing.assert_allclose(q_d, Z3, atol=1e-12)
    assert not dq_d.any()  # after the end the last position is held, at rest
    follower = held(allow_partial_joints_goal=True)
    assert follower.submit(TrajectoryGoal(('j2',), [(1.0, [0.0])]), T0).outcome \
        is Outcome.ACCEPTED


# --- the follower --------------------------------------------------------------------------
def test_hold_keeps_the_pose_at_rest():
    follower = held()
    assert isinstance(follower.reference, Hold)
    samples, statuses = run(follower, T0, T0 + S)
    assert not statuses
    for _, sample in samples:
        assert isinstance(sample, FollowerSample) and sample.goal_id is None
        np.testing.assert_array_equal(sample.q_d, Q0)
        assert not sample.dq_d.any() and not sample.ddq_d.any() and not sample.dddq_d.any()


def test_a_trajectory_starts_from_the_current_desired_state():
    follower = held()
    status = follower.submit(cubic_goal(), T0)
    assert status.outcome is Outcome.ACCEPTED
    sample = follower.update(T0, Q0)  # the first sample is at the start time itself
    assert sample.goal_id == status.goal_id
    np.testing.assert_array_equal(sample.q_d, Q0)
    np.testing.assert_allclose(sample.dq_d, 0.0, atol=1e-15)
    samples, _ = run(follower, T0 + MS, T0 + 20 * MS, step_ns=MS)
    q_d = np.array([sample.q_d for _, sample in samples])
    steps = np.abs(np.diff(q_d, axis=0)).max(axis=1)
    assert np.abs(samples[0][1].q_d - Q0).max() <= max(steps) * 1.01
    # and it passes through its points at their times
    for offset, q in ((1.0, 0.5), (2.0, 0.2), (3.0, -0.1)):
        np.testing.assert_allclose(follower.desired(T0 + int(offset * S))[0], q, atol=1e-12)


def test_stamp_zero_starts_when_it_arrives_a_future_stamp_then():
    now = T0 + 300 * MS
    follower = held()
    follower.submit(cubic_goal(), now)
    np.testing.assert_allclose(follower.update(now + S, Q0).q_d, 0.5, atol=1e-12)
    follower = held()
    start = T0 + 2 * S
    status = follower.submit(cubic_goal(start), T0)
    assert follower.pending_goal_id == status.goal_id and follower.active_goal_id is None
    samples, _ = run(follower, T0, start - MS, step_ns=50 * MS)
    for _, sample in samples:  # until its start the pose is held
        np.testing.assert_array_equal(sample.q_d, Q0)
        assert sample.goal_id is None
    assert follower.update(start, Q0).goal_id == status.goal_id
    np.testing.assert_allclose(follower.desired(start + S)[0], 0.5, atol=1e-12)
    np.testing.assert_allclose(follower.desired(start + 3 * S)[0], -0.1, atol=1e-12)


def test_a_start_in_the_past_goes_from_now_to_the_next_point_ahead():
    follower = held()
    goal = TrajectoryGoal(J3, [(0.25, [9.0] * 3, Z3), (1.0, [0.5] * 3, Z3), (2.0, Z3, Z3)],
                          T0 - S // 2)
    status = follower.submit(goal, T0)
    assert status.outcome is Outcome.ACCEPTED and '2 point(s) ahead' in status.reason
    samples, _ = run(follower, T0, T0 + 2 * S, step_ns=5 * MS)
    np.testing.assert_array_equal(samples[0][1].q_d, Q0)  # no jump into the segment under way
    peak = max(np.abs(s.q_d).max() for _, s in samples)
    assert peak < 1.0  # the point at 9 rad, already past, was dropped
    np.testing.assert_allclose(follower.desired(T0 + S // 2)[0], 0.5, atol=1e-12)
    np.testing.assert_allclose(follower.desired(T0 + 3 * S // 2)[0], 0.0, atol=1e-12)


def test_a_first_point_at_the_start_time_near_the_pose_starts_from_the_pose():
    follower = held()
    near = Q0 + [0.005, -0.005, 0.0]
    goal = TrajectoryGoal(J3, [(0.0, near, Z3), (1.0, Z3, Z3)])
    assert follower.submit(goal, T0).outcome is Outcome.ACCEPTED
    np.testing.assert_array_equal(follower.update(T0, Q0).q_d, Q0)  # not `near`: no jump
    np.testing.assert_allclose(follower.desired(T0 + S)[0], Z3, atol=1e-12)


@pytest.mark.parametrize('with_accelerations', [False, True])
def test_replacing_mid_way_keeps_q_d_continuous(with_accelerations):
    follower = held()
    first = follower.submit(cubic_goal(), T0)
    step = 10 * MS
    samples, statuses = run(follower, T0, T0 + 1500 * MS, step_ns=step)
    assert not statuses
    switch = T0 + 1500 * MS
    a_at_switch = follower.desired(switch)
    points = [(1.0, [-0.4, 0.0, 0.6], [0.0] * 3, [0.0] * 3 if with_accelerations else None)]
    second = follower.submit(TrajectoryGoal(J3, points), switch)
    assert second.outcome is Outcome.ACCEPTED
    more, statuses = run(follower, switch + step, switch + 2 * S, step_ns=step)
    replaced = [s for s in statuses if s.goal_id == first.goal_id]
    assert [s.outcome for s in replaced] == [Outcome.REPLACED]
    assert f'by goal {second.goal_id}' in replaced[0].reason
    assert replaced[0].stamp_ns == switch
    # the new spline starts from the old one's state at the switch ...
    spline = follower.reference
    np.testing.assert_array_equal(spline.evaluate(0.0)[0], a_at_switch[0])
    np.testing.assert_allclose(spline.evaluate(0.0)[1], a_at_switch[1], atol=1e-15)
    if with_accelerations:
        np.testing.assert_allclose(spline.evaluate(0.0)[2], a_at_switch[2], atol=1e-12)
    # ... so the step across it is no larger than the splines' own steps
    q = np.array([s.q_d for _, s in samples + more])
    dq = np.array([s.dq_d for _, s in samples + more])
    k = len(samples)  # the first sample after the switch
    steps = np.abs(np.diff(q, axis=0)).max(axis=1)
    assert steps[k - 1] <= 1.01 * np.delete(steps, k - 1).max()
    velocity_steps = np.abs(np.diff(dq, axis=0)).max(axis=1)
    assert velocity_steps[k - 1] <= 1.01 * np.delete(velocity_steps, k - 1).max()


def test_the_end_is_held_and_the_goal_succeeds_once():
    follower = held()
    goal_id = follower.submit(cubic_goal(), T0).goal_id
    samples, statuses = run(follower, T0, T0 + 8 * S, step_ns=20 * MS)
    assert [(s.goal_id, s.outcome) for s in statuses] == [(goal_id, Outcome.SUCCEEDED)]
    assert statuses[0].stamp_ns == T0 + 3 * S  # the first sample at the last point's time
    for stamp, sample in samples:
        if stamp >= T0 + 3 * S:
            np.testing.assert_allclose(sample.q_d, -0.1, atol=1e-12)
            assert not sample.dq_d.any() and not sample.ddq_d.any()
            assert sample.goal_id is None


def test_partial_goals_hold_the_other_joints():
    follower = held(allow_partial_joints_goal=True)
    follower.submit(TrajectoryGoal(('j2',), [(1.0, [0.7], [0.0]), (2.0, [0.0], [0.0])]), T0)
    samples, statuses = run(follower, T0, T0 + 3 * S)
    for _, sample in samples:
        assert sample.q_d[0] == Q0[0] and sample.q_d[2] == Q0[2]
        assert sample.dq_d[0] == 0 and sample.dq_d[2] == 0
    np.testing.assert_allclose(follower.desired(T0 + S)[0][1], 0.7, atol=1e-12)
    assert [s.outcome for s in statuses] == [Outcome.SUCCEEDED]


def test_a_partial_goal_mid_motion_brings_the_others_to_rest_smoothly():
    follower = held(allow_partial_joints_goal=True)
    follower.submit(cubic_goal(), T0)
    samples, _ = run(follower, T0, T0 + 1200 * MS)
    switch = T0 + 1200 * MS
    moving = follower.desired(switch)
    assert np.abs(moving[1]).min() > 0.05
    follower.submit(TrajectoryGoal(('j3',), [(1.0, [0.0], [0.0])]), switch)
    more, _ = run(follower, switch + 10 * MS, switch + 2 * S)
    q = np.array([s.q_d for _, s in samples + more])
    steps = np.abs(np.diff(q, axis=0)).max(axis=1)
    assert steps[len(samples) - 1] <= 1.01 * np.delete(steps, len(samples) - 1).max()
    end = follower.desired(switch + S)  # j1, j2 back at their position of the switch, at rest
    np.testing.assert_allclose(end[0][:2], moving[0][:2], atol=1e-12)
    np.testing.assert_allclose(end[0][2], 0.0, atol=1e-12)


def test_a_newer_waiting_goal_replaces_a_waiting_one():
    follower = held()
    first = follower.submit(cubic_goal(T0 + 5 * S), T0)
    second = follower.submit(cubic_goal(T0 + 2 * S), T0)
    assert follower.pending_goal_id == second.goal_id
    sample = follower.update(T0 + MS, Q0)
    assert [(s.goal_id, s.outcome) for s in sample.statuses] == [(first.goal_id,
                                                                  Outcome.REPLACED)]
    _, statuses = run(follower, T0 + 2 * MS, T0 + 10 * S, step_ns=50 * MS)
    assert [(s.goal_id, s.outcome) for s in statuses] == [(second.goal_id, Outcome.SUCCEEDED)]


def test_hold_aborts_the_running_goal_and_drops_the_waiting_one():
    follower = held()
    running = follower.submit(cubic_goal(), T0)
    run(follower, T0, T0 + S)
    waiting = follower.submit(cubic_goal(T0 + 5 * S), T0 + S)
    measured = np.array([0.3, 0.2, 0.1])
    statuses = follower.hold(measured, T0 + S + 10 * MS, reason='state timeout')
    assert {(s.goal_id, s.outcome) for s in statuses} == {(running.goal_id, Outcome.ABORTED),
                                                          (waiting.goal_id, Outcome.ABORTED)}
    assert all('state timeout' in s.reason for s in statuses)
    assert follower.active_goal_id is None and follower.pending_goal_id is None
    measured[:] = 9.0  # the follower kept its own copy of the pose
    samples, statuses = run(follower, T0 + 2 * S, T0 + 7 * S, step_ns=100 * MS)
    assert not statuses
    np.testing.assert_array_equal(samples[-1][1].q_d, [0.3, 0.2, 0.1])


def test_stamps_may_start_again_lower_after_a_restart():
    follower = held()
    follower.submit(cubic_goal(), T0)
    run(follower, T0, T0 + S)
    follower.hold(Q0, 5 * S, reason='driver restarted')
    status = follower.submit(cubic_goal(), 5 * S)
    assert status.outcome is Outcome.ACCEPTED
    np.testing.assert_array_equal(follower.update(5 * S, Q0).q_d, Q0)
    np.testing.assert_allclose(follower.desired(6 * S)[0], 0.5, atol=1e-12)


# --- tolerances ----------------------------------------------------------------------------
def off(joint, amount, after_ns=0):
    def offset(stamp):
        e = np.zeros(3)
        if stamp >= after_ns:
            e[joint] = amount
        return e
    return offset


def test_a_path_tolerance_violation_aborts_names_the_joint_and_holds_the_measured_pose():
    follower = held(path_tolerance=[0.05, 0.01, 0.05])
    goal_id = follower.submit(cubic_goal(), T0).goal_id
    samples, statuses = run(follower, T0, T0 + 2 * S, offset=off(1, 0.02, T0 + S))
    assert [(s.goal_id, s.outcome) for s in statuses] == [(goal_id, Outcome.ABORTED)]
    reason = statuses[0].reason
    assert 'path tolerance violated on joint j2' in reason and '0.02 rad > 0.01 rad' in reason
    assert statuses[0].stamp_ns == T0 + S
    stamp, at_abort = next((t, s) for t, s in samples if s.statuses)
    measured = follower.reference.evaluate(0.0)[0]
    np.testing.assert_array_equal(at_abort.q_d, measured)  # hold the measured position
    assert not at_abort.dq_d.any() and at_abort.goal_id is None
    expected = SplineTrajectory([(0.0, Q0, Z3, Z3), (1.0, [0.5] * 3, [0.4] * 3),
                                 (2.0, [0.2] * 3, [-0.3] * 3)]).evaluate(1.0)[0]
    np.testing.assert_allclose(measured, expected + [0.0, 0.02, 0.0], atol=1e-12)


def test_a_zero_tolerance_is_not_checked():
    follower = held(path_tolerance=0.0, goal_tolerance=0.0, stopped_velocity_tolerance=0.0,
                    goal_time=0.5)
    follower.submit(cubic_goal(), T0)
    _, statuses = run(follower, T0, T0 + 5 * S, offset=off(0, 0.5),
                      velocity=lambda stamp: np.full(3, 2.0))
    assert [s.outcome for s in statuses] == [Outcome.SUCCEEDED]


def test_the_path_is_not_checked_before_the_start_nor_after_the_end():
    follower = held(path_tolerance=0.01)
    follower.submit(cubic_goal(T0 + S), T0)
    _, statuses = run(follower, T0, T0 + S - MS, offset=off(0, 0.5))
    assert not statuses
    _, statuses = run(follower, T0 + S, T0 + 5 * S, offset=off(0, 0.5, T0 + 4 * S))
    assert [s.outcome for s in statuses] == [Outcome.SUCCEEDED]


def test_the_first_sample_is_checked_even_past_the_end():
    follower = held(path_tolerance=0.01)
    follower.submit(TrajectoryGoal(J3, [(0.001, Q0, Z3)]), T0)
    status = follower.update(T0 + 10 * MS, Q0 + [0.0, 0.0, 0.03]).statuses
    assert [s.outcome for s in status] == [Outcome.ABORTED] and 'joint j3' in status[0].reason


def test_the_goal_must_be_reached_within_goal_time():
    follower = held(goal_tolerance=0.01, goal_time=0.5)
    follower.submit(cubic_goal(), T0)
    samples, statuses = run(follower, T0, T0 + 5 * S, offset=off(2, 0.05, T0 + 2 * S))
    assert [s.outcome for s in statuses] == [Outcome.ABORTED]
    assert statuses[0].stamp_ns == T0 + 3510 * MS  # the first sample more than 0.5 s late
    reason = statuses[0].reason
    assert 'within goal_time 0.5 s' in reason and 'joint j3: |ε| = 0.05 rad > 0.01 rad' in reason
    # reached late but within goal_time: success
    follower = held(goal_tolerance=0.01, goal_time=0.5)
    follower.submit(cubic_goal(), T0)
    _, statuses = run(follower, T0, T0 + 5 * S,
                      offset=lambda t: np.full(3, 0.05 if t < T0 + 3300 * MS else 0.0))
    assert [(s.outcome, s.stamp_ns) for s in statuses] == [(Outcome.SUCCEEDED, T0 + 3300 * MS)]


def test_with_goal_time_zero_the_goal_waits_until_it_is_reached():
    follower = held(goal_tolerance=0.01, goal_time=0.0)
    follower.submit(cubic_goal(), T0)
    _, statuses = run(follower, T0, T0 + 30 * S, step_ns=50 * MS,
                      offset=lambda t: np.full(3, 0.05 if t < T0 + 20 * S else 0.0))
    assert [(s.outcome, s.stamp_ns) for s in statuses] == [(Outcome.SUCCEEDED, T0 + 20 * S)]


def test_the_arm_must_have_stopped():
    follower = held(goal_time=1.0)  # stopped_velocity_tolerance: JTC's default 0.01 rad/s
    follower.submit(cubic_goal(), T0)
    _, statuses = run(follower, T0, T0 + 6 * S,
                      velocity=lambda t: np.array([0.0, 0.05, 0.0]) if t >= T0 + 3 * S else
                      follower.desired(t)[1])
    assert [s.outcome for s in statuses] == [Outcome.ABORTED]
    assert 'joint j2: |q̇ − q̇_d| = 0.05 rad/s > 0.01 rad/s' in statuses[0].reason
    follower = held()
    follower.submit(cubic_goal(), T0)
    _, statuses = run(follower, T0, T0 + 6 * S,
                      velocity=lambda t: np.full(3, 0.05 if t < T0 + 4 * S else 0.005))
    assert [(s.outcome, s.stamp_ns) for s in statuses] == [(Outcome.SUCCEEDED, T0 + 4 * S)]


def test_tolerances_changed_at_run_time_apply_from_the_next_sample():
    follower = held()
    follower.submit(cubic_goal(), T0)
    _, statuses = run(follower, T0, T0 + S, offset=off(0, 0.02))
    assert not statuses  # not checked yet
    follower.configure(TrajectorySettings(J3, path_tolerance=0.01))
    status = follower.update(T0 + S + 10 * MS, follower.desired(T0 + S + 10 * MS)[0] + 0.02)
    assert [s.outcome for s in status.statuses] == [Outcome.ABORTED]
    with pytest.raises(ValueError, match='joints cannot change'):
        follower.configure(TrajectorySettings(('j1', 'j2')))


def test_an_abort_drops_the_goal_waiting_to_start():
    follower = held(path_tolerance=0.01)
    follower.submit(cubic_goal(), T0)
    follower.update(T0, Q0)  # it starts (one goal waits at a time: it must start first)
    waiting = follower.submit(cubic_goal(T0 + 10 * S), T0)
    _, statuses = run(follower, T0, T0 + 12 * S, step_ns=50 * MS, offset=off(0, 0.02, T0 + S))
    assert [s.outcome for s in statuses] == [Outcome.ABORTED, Outcome.ABORTED]
    assert statuses[1].goal_id == waiting.goal_id and 'dropped' in statuses[1].reason
    assert follower.active_goal_id is None and isinstance(follower.reference, Hold)


# --- any number of joints -------------------------------------------------------------------
@pytest.mark.parametrize('n', [1, 3, 7])
def test_go_to_a_pose_with_any_number_of_joints(n):
    names = tuple(f'joint_{i}' for i in range(n))
    rng = np.random.default_rng(n)
    start, target = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)
    follower = TrajectoryFollower(TrajectorySettings(
        names, position_min=-2.0, position_max=2.0, path_tolerance=1e-3, goal_tolerance=1e-3))
    follower.hold(start, T0)
    # the driver's order differs from the controller's: goals map by name
    order = rng.permutation(n)
    goal = goal_to_pose([names[i] for i in order], target[order], 2.0)
    assert follower.submit(goal, T0).outcome is Outcome.ACCEPTED
    samples, statuses = run(follower, T0, T0 + 3 * S)
    assert [s.outcome for s in statuses] == [Outcome.SUCCEEDED]
    np.testing.assert_allclose(follower.desired(T0 + 2 * S)[0], target, atol=1e-12)
    assert follower.reference.degrees == (5,)  # rest to rest, quintic
    np.testing.assert_allclose(follower.desired(T0 + S)[0], (start + target) / 2, atol=1e-12)
    for _, sample in samples[:1] + samples[-1:]:
        np.testing.assert_allclose(sample.dq_d, 0.0, atol=1e-12)
        np.testing.assert_allclose(sample.ddq_d, 0.0, atol=1e-12)


def test_goal_to_pose_refuses_what_it_cannot_do():
    with pytest.raises(TrajectoryRefused, match='duration must be > 0'):
        goal_to_pose(J3, Z3, 0.0)
    with pytest.raises(TrajectoryRefused, match='2 positions for 3 joints'):
        goal_to_pose(J3, [0.0, 0.0], 1.0)


def test_settings_say_what_is_wrong():
    with pytest.raises(ValueError, match='position_max must be one number or 3'):
        TrajectorySettings(J3, position_max=[1.0, 2.0])
    with pytest.raises(ValueError, match=r"position_min > position_max for joint\(s\) \['j2'\]"):
        TrajectorySettings(J3, position_min=[0.0, 1.0, 0.0], position_max=[1.0, 0.5, 1.0])
    with pytest.raises(ValueError, match='path_tolerance must be >= 0'):
        TrajectorySettings(J3, path_tolerance=-0.1)
    with pytest.raises(ValueError, match='goal_time must be >= 0'):
        TrajectorySettings(J3, goal_time=math.nan)
    with pytest.raises(ValueError, match='distinct'):
        TrajectorySettings(('a', 'a'))


# --- waypoint files -------------------------------------------------------------------------
CSV = """# a comment, then the header
time_from_start, shoulder, elbow, shoulder/velocity, elbow/velocity
1.0, 0.5, -0.2, 0.1, 0.0

3.0, 0.0, 0.4, 0.0, 0.0
"""

YAML = """
joint_names: [shoulder, elbow]
points:
  - {time_from_start: 1.0, positions: [0.5, -0.2], velocities: [0.1, 0.0]}
  - {time_from_start: 3.0, positions: [0.0, 0.4], velocities: [0.0, 0.0]}
"""


def test_csv_and_yaml_give_the_same_goal(tmp_path):
    from_csv, from_yaml = parse_waypoints_csv(CSV), parse_waypoints_yaml(YAML)
    assert from_csv == from_yaml
    assert from_csv.joint_names == ('shoulder', 'elbow') and from_csv.start_time_ns == 0
    assert from_csv.points[0] == TrajectoryPoint(1.0, (0.5, -0.2), (0.1, 0.0))
    assert from_csv.points[1].accelerations is None
    (tmp_path / 'w.csv').write_text(CSV)
    (tmp_path / 'w.yml').write_text(YAML)
    assert load_waypoints(tmp_path / 'w.csv') == load_waypoints(tmp_path / 'w.yml') == from_csv
    follower = TrajectoryFollower(TrajectorySettings(('elbow', 'shoulder')))
    follower.hold([0.0, 0.0], T0)
    assert follower.submit(from_csv, T0).outcome is Outcome.ACCEPTED
    np.testing.assert_allclose(follower.update(T0 + 3 * S, [0.0, 0.0]).q_d, [0.4, 0.0])


def test_positions_only_csv():
    goal = parse_waypoints_csv('time_from_start,a\n0.5,1\n1.5,2\n')
    assert goal.points == (TrajectoryPoint(0.5, (1.0,)), TrajectoryPoint(1.5, (2.0,)))


@pytest.mark.parametrize('text,message', [
    ('a,b\n1,2\n', "no 'time_from_start' column"),
    ('time_from_start,a,b,a/velocity\n1,2,3,4\n', 'velocity columns for some joints only'),
    ('time_from_start,a,b/velocity\n1,2,3\n', "joint(s) ['b'] that have no position column"),
    ('time_from_start,a\n1,2\n2,x\n', "line 3, column 'a': 'x' is not a number"),
    ('time_from_start,a\n1,2,3\n', 'line 2: 3 values for 2 columns'),
    ('time_from_start,a\n2,0\n1,0\n', 'strictly increase'),
    ('time_from_start,a,a\n1,2,3\n', 'distinct'),
    ('', 'no header'),
])
def test_bad_csv_is_refused_with_where(text, message):
    with pytest.raises(ValueError) as error:
        parse_waypoints_csv(text, 'moves.csv')
    assert message in str(error.value) and 'moves.csv' in str(error.value)


@pytest.mark.parametrize('text,message', [
    ('joint_names: [a]\n', 'exactly joint_names and points'),
    ('joint_names: [a]\npoints: [{positions: [1]}]\n', 'point 0 must be a mapping'),
    ('joint_names: [a]\npoints: [{time_from_start: 1, positions: [1], speed: [0]}]\n',
     'point 0 must be a mapping'),
    ('joint_names: [a]\npoints: [{time_from_start: 1, positions: [1, 2]}]\n',
     '2 positions for 1 joint'),
    ('joint_names: [a]\npoints: [{time_from_start: 1, positions: [x]}]\n', 'list of numbers'),
    ('joint_names: [a\n', 'not valid YAML'),
])
def test_bad_yaml_is_refused_with_where(text, message):
    with pytest.raises(ValueError) as error:
        parse_waypoints_yaml(text, 'moves.yaml')
    assert message in str(error.value) and 'moves.yaml' in str(error.value)


def test_other_files_are_refused(tmp_path):
    with pytest.raises(ValueError, match='.csv, .yaml or .yml'):
        load_waypoints(tmp_path / 'moves.txt')
