"""Shared by the trajectory tests: synthetic stamps, a held follower and a sampling loop."""

import numpy as np

from anat_control.reference.trajectory import (
    TrajectoryFollower,
    TrajectoryGoal,
    TrajectorySettings,
)

S = 1_000_000_000                      # ns per s
MS = 1_000_000
T0 = 1_765_000_000 * S + 123_456_789   # a wall-clock-like stamp: int ns, far from 0
J3 = ('j1', 'j2', 'j3')
Q0 = np.array([0.1, -0.2, 0.3])
Z3 = [0.0, 0.0, 0.0]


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


def off(joint, amount, after_ns=0):
    def offset(stamp):
        e = np.zeros(3)
        if stamp >= after_ns:
            e[joint] = amount
        return e
    return offset
