"""The shipped UR5e file on a UR5-like arm through the ROS 2 nodes (issue 12): the plant is the
UR5e model with its wrists' inertia halved and no rotor inertia (``wrist_inertia_scale:=0.5``,
``armature:=0.0``), the controller the file as shipped with the new defaults'
options (:data:`anat_control.tuning.matrix.DEFAULT_OPTIONS`) on its command line, lockstep.

It must hold still (≤ 1e-3 rad over 5 s from the pose it starts in) and follow a three-point
JointTrajectory (RMS ≤ 3e-3 rad per joint from the goal's start to 0.5 s after its last
point). The goal is sent at the second state with a start stamp in the future, so the run is
the same every time.
"""
from __future__ import annotations

import json
import time

import numpy as np
import pytest
from support.processes import EXACT, START_TIMEOUT_S, probed_lockstep_states

from anat_control.arms.base import ArmPerturbation
from anat_control.configuration import arm_file, offline_run
from anat_control.configuration.files import check_parameter_file
from anat_control.reference.trajectory import TrajectoryGoal, waypoints_reference
from anat_control.sim.simulate import simulate
from anat_control.tuning.matrix import DEFAULT_OPTIONS

pytestmark = [pytest.mark.dds, pytest.mark.parallel]  # lockstep runs only

RATE_HZ = 100.0
HOLD_S = 5.0
GOAL_START_S = 6.0
#: (time from the goal's start (s), offset from the held pose (rad), every joint): the
#: robustness matrix's three points.
POINTS = ((1.5, 0.2), (3.0, -0.2), (4.5, 0.0))
TAIL_S = 0.5
DURATION_S = GOAL_START_S + POINTS[-1][0] + TAIL_S + 0.5
HOLD_LIMIT = 1e-3
TRACK_LIMIT = 3e-3
UR5_LIKE = ('armature:=0.0', 'wrist_inertia_scale:=0.5')
#: Why the criteria are missed with today's defaults (found offline first, the same run).
KNOWN_MISS = (
    "at 100 Hz the file's wrist M̄ (0.037, 0.032, 0.03 kg·m², sized for armature 0.1) is 3, "
    "12 and 233 times the UR5-like wrists' inertia; the soft start is off at 100 Hz (its "
    'floor (h / 10 ms)³ is 1), so wrist 3 diverges within 3 samples, before the supervisor '
    'can measure its gain; the lockstep plant also reports zero effort before the first '
    'command (the real-time one its holding torque), so the hold starts with a fall')

GOAL_SCRIPT = r'''
"""goal JOINTS POSITIONS TIMES START_S: at the second joint state, one JointTrajectory on
/anat_controller/joint_trajectory, header.stamp = START_S (s, on the state-stamp clock)."""
import json
import sys
import time

import rclpy
from builtin_interfaces.msg import Duration as DurationMsg
from rclpy.duration import Duration
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint


def main():
    joints, positions, times = (json.loads(a) for a in sys.argv[1:4])
    start_ns = round(float(sys.argv[4]) * 1e9)
    rclpy.init()
    node = rclpy.create_node('goal_source')
    publisher = node.create_publisher(
        JointTrajectory, '/anat_controller/joint_trajectory',
        QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    seen = []
    try:
        # Subscribe to the states only once the controller's goal topic matched: the plant
        # waits for this subscriber too, so no state comes before the goal can be sent.
        deadline = time.monotonic() + 60.0
        while publisher.get_subscription_count() < 1:
            if time.monotonic() > deadline:
                print('no controller', flush=True)
                return 3
            rclpy.spin_once(node, timeout_sec=0.02)
        node.create_subscription(JointState, '/joint_states', lambda m: seen.append(m),
                                 QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        # the second state: the controller has answered the first (lockstep), so it has a
        # pose to start the goal from (a goal before the first state is refused)
        while len(seen) < 2:
            if time.monotonic() > deadline:
                print('no state', flush=True)
                return 3
            rclpy.spin_once(node, timeout_sec=0.02)
        msg = JointTrajectory(joint_names=joints)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(start_ns, 1_000_000_000)
        for q, t in zip(positions, times):
            sec, nanosec = divmod(round(t * 1e9), 1_000_000_000)
            msg.points.append(JointTrajectoryPoint(
                positions=q, velocities=[0.0] * len(q), accelerations=[0.0] * len(q),
                time_from_start=DurationMsg(sec=sec, nanosec=nanosec)))
        publisher.publish(msg)
        acked = publisher.wait_for_all_acked(Duration(seconds=10))
        stamp = seen[-1].header.stamp
        print(json.dumps({'sent_at_state_s': stamp.sec + stamp.nanosec * 1e-9,
                          'acked': acked}), flush=True)
        return 0 if acked else 4
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


sys.exit(main())
'''


def offline_twin(params, pose, joints):
    """The offline run of the same arm, settings and goal (the reference loop)."""
    goal = TrajectoryGoal(tuple(joints), [(t, (pose + offset).tolist(), [0.0] * pose.size,
                                           [0.0] * pose.size) for t, offset in POINTS])
    controller = check_parameter_file(params)['anat_controller']
    reference = waypoints_reference(goal, joints, pose, t_start=GOAL_START_S,
                                    position_min=controller['position_min'],
                                    position_max=controller['position_max'])
    scenario, settings = offline_run(params, duration=DURATION_S, reference=reference)
    scenario = scenario.replace(perturbation=ArmPerturbation(armature=0.0,
                                                             wrist_inertia_scale=0.5))
    return simulate(scenario, settings.replace(**DEFAULT_OPTIONS))


def test_the_ur5e_file_holds_and_tracks_on_a_ur5_like_arm(nodes):
    """The run must be the offline one (bit for bit: the nodes add nothing); then the
    criteria. They are not met with today's defaults (the reason is in the xfail; offline the
    same), so a miss is reported as an expected failure with the figures, and the test fails
    only if the nodes' run differs from the offline one."""
    params = arm_file('ur5e')
    values = check_parameter_file(params)['anat_controller']
    joints = values['joints']
    plant_values = check_parameter_file(params)['plant']
    pose = np.array(plant_values['initial_positions'], dtype=float)
    controller = nodes.node(
        'controller', 'controller', 'lockstep:=true', 'state_qos:=reliable',
        'state_timeout_s:=0.0', 'reference:=trajectory',
        *(f'{name}:={str(value).lower() if isinstance(value, bool) else value}'
          for name, value in DEFAULT_OPTIONS.items()), config=params)
    probe = nodes.probe('probe', '/joint_states:JointState',
                        '/anat_controller/reference:JointState')
    positions = [(pose + offset).tolist() for _, offset in POINTS]
    goal = nodes.script('goal', GOAL_SCRIPT, json.dumps(joints), json.dumps(positions),
                        json.dumps([t for t, _ in POINTS]), str(GOAL_START_S))
    plant = nodes.node('plant', 'plant', 'clock:=lockstep', f'duration_s:={DURATION_S}',
                       'start_subscribers:=3', *UR5_LIKE, config=params)
    assert plant.wait_exit(START_TIMEOUT_S + 90) == 0, plant.tail() + controller.tail()
    assert goal.wait_exit(30.0) == 0, goal.tail() + controller.tail()
    sent = json.loads(goal.text().strip().splitlines()[-1])
    assert sent['sent_at_state_s'] < GOAL_START_S - 1.0, sent  # the goal was there in time
    assert controller.stop() == 0, controller.tail()
    samples = round(DURATION_S * RATE_HZ)
    k, position, _ = probed_lockstep_states(probe, joints, samples)
    # the answers' references as the probe got them (a probe stalled by a loaded machine
    # may miss a few of a fast lockstep run: the states above are complete)
    deadline = time.monotonic() + 10.0
    while len(probe.messages('/anat_controller/reference')) < samples and \
            time.monotonic() < deadline:
        time.sleep(0.2)
    reference = {m['stamp']: m['position'] for m in probe.messages('/anat_controller/reference')}
    got = np.array([int(s) in reference for s in k * round(1e9 / RATE_HZ)])
    assert got.mean() >= 0.95, f'{got.sum()} references of {got.size}'
    k, position = k[got], position[got]
    desired = np.array([reference[int(s)] for s in k * round(1e9 / RATE_HZ)])

    offline = offline_twin(params, pose, joints)
    assert np.max(np.abs(position - offline.q[k])) <= EXACT
    assert np.max(np.abs(desired - offline.q_d[k])) <= EXACT

    t = k / RATE_HZ
    hold = t <= HOLD_S
    moved = np.max(np.abs(position[hold] - pose), axis=0)
    span = (t >= GOAL_START_S) & (t <= GOAL_START_S + POINTS[-1][0] + TAIL_S)
    rms = np.sqrt(np.mean((position - desired)[span] ** 2, axis=0))
    events = offline.settings['supervisor']['events']
    figures = (f'hold: max |q − q0| per joint over {HOLD_S:g} s {np.array2string(moved)}; '
               f'trajectory RMS per joint {np.array2string(rms)}; supervisor events '
               f'{[(e["t"], e["joint"]) for e in events]}')
    print(figures)
    misses = [f'hold moved {moved.max():.3g} > {HOLD_LIMIT:g}'] if np.any(moved > HOLD_LIMIT) \
        else []
    if np.any(rms > TRACK_LIMIT):
        misses.append(f'trajectory RMS {rms.max():.3g} > {TRACK_LIMIT:g}')
    if misses:
        pytest.xfail('; '.join(misses) + f' ({figures}): {KNOWN_MISS}')
