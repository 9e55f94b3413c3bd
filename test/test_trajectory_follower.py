"""The follower (reference.trajectory.follower), on synthetic stamps: refusals, start,
replacement, partial goals, timing, any number of joints."""
import math

import numpy as np
import pytest
from support.trajectory_helpers import J3, MS, Q0, T0, Z3, S, cubic_goal, held, run

from anat_control.reference import Hold
from anat_control.reference.trajectory import (
    FollowerSample,
    Outcome,
    TrajectoryFollower,
    TrajectoryGoal,
    TrajectorySettings,
    goal_to_pose,
)

pytestmark = pytest.mark.unit

# --- refusals ------------------------------------------------------------------------------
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
