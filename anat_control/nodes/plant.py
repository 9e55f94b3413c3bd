"""plant: a simulated arm (ANAT-3, UR5e, Panda or a URDF/MJCF file) behind the interface of
a real arm's driver.

Publishes ``joint_states`` (sensor_msgs/JointState: name, position, velocity, effort;
stamp = the plant's time) at ``rate_hz`` and takes effort commands on
``effort_controller/commands`` (std_msgs/Float64MultiArray, one value per joint in the order
of ``joints``), as a ros2_control arm with a forward effort controller does. The arm is the
``arm`` parameter; ``joints`` (default: the model's joint names) names its joints, in the
model's order. The effort published is the torque the arm applies: the command clamped to
the arm's effort limits, as a real driver reports it (not the eq. (31) disturbance). While
the brakes hold the arm (``start_on_first_command``, real time, before the first command) it
is the holding torque, the model's gravity torque G(q) at the braked pose, as the joint
torque sensors of a real arm held still report the load they carry (a controller starting
bumplessly from the measured effort then starts with gravity compensated).

Parameters: :data:`anat_control.configuration.PLANT_PARAMETERS` (docs/parameters.md); the
ones marked preset default to the ``scenario`` preset's values.

Two clocks:

* ``realtime``: a wall timer; a command is applied from the moment it arrives (zero-order
  hold) and integrated by :class:`anat_control.sim.plant.Plant` (the arm model's own
  integrator: RK4 for ANAT-3, MuJoCo's for a model file). Until the first
  command arrives the arm is held still, as brakes would ("start_on_first_command"), and
  its states repeat the first one's stamp: the plant's time starts at the first command.
* ``lockstep``: publishes ``/clock`` and state k, waits for the command answering it, then
  advances one period. It runs as fast as the loop allows and repeats exactly, giving the
  same trajectory as the offline simulator.

A command timeout (``command_timeout_s``, 0 = off) makes the plant apply zero torque
(``on_command_timeout: zero_torque``, the default: the arm falls, the worst case for the
controller's resume) or brake (``brake``: the arm stops where it is and is held, reporting its
holding torque, as a real driver's brakes do, until the next command releases it), and say so
once (in lockstep it only says so: time does not advance without an answer); it says so again
when commands come back.

Commands, as a driver should take them (docs/network.md, "Commands and QoS"): in real time the
subscription is best effort, KEEP_LAST 1 (:data:`anat_control.control.qos.COMMAND_SUBSCRIPTION_QOS`:
never a command repaired late by DDS, of those waiting only the newest), and a command older
than ``command_max_age_s`` by its DDS source timestamp (against the running estimate of the
two clocks' offset, :class:`~anat_control.control.stamp_clock.AgeLimit`) is refused: the one
delivered after a cut link, which the controller sent before it. In lockstep the
subscription is reliable (every answer matters; none can be late) and no age is checked.

``/diagnostics`` (diagnostic_msgs/DiagnosticArray, every ``diagnostics_period_s``): one
status ``anat_plant`` (:class:`~anat_control.control.diagnostics.PlantDiagnostics`): states
published and commands received per second, commands refused (malformed, late), command
timeouts, the age of the last command, the plant time and the torque applied per joint.
"""
from __future__ import annotations

import math
import time

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from .. import topics
from ..configuration import (
    NODE_PARAMETERS,
    PLANT_PARAMETERS,
    plant_defaults,
    plant_joint_names,
    plant_publish_order,
    plant_scenario,
    validate_values,
)
from ..control.diagnostics import PlantCounters, PlantDiagnostics
from ..control.qos import COMMAND_SUBSCRIPTION_QOS
from ..control.stamp_clock import AgeLimit
from ..sim.plant import Plant, SampleClock
from .conversions import DIAGNOSTICS_DEPTH, diagnostic_array, qos_profile
from .params import ParameterError, check_unknown_parameters, declare
from .runtime import run, wait_for_acks

RESEND_AFTER_S = 0.5  # lockstep: re-publish an unanswered state (a lost message)
PUBLISHER_DEPTH = 1000  # reliable KEEP_LAST drops what a slow subscriber has not acked
HISTORY_S = 3.0  # ... so keep at least this much of the state stream (a stalled recorder)
PLANT = NODE_PARAMETERS[topics.PLANT_NODE]  # {name: Param}


class PlantNode(Node):
    def __init__(self, **kwargs):
        super().__init__(topics.PLANT_NODE, **kwargs)
        self.done = False
        self._declare()
        n = self.plant.n_joints
        reliability = (ReliabilityPolicy.BEST_EFFORT if self.qos_reliability == 'best_effort'
                       else ReliabilityPolicy.RELIABLE)
        self._state_pub = self.create_publisher(
            JointState, topics.JOINT_STATES,
            QoSProfile(depth=max(PUBLISHER_DEPTH, math.ceil(HISTORY_S * self.rate_hz)),
                       reliability=reliability))
        self._age_limit = (AgeLimit(self.command_max_age_s)
                           if self.clock_mode == 'realtime' and self.command_max_age_s > 0
                           else None)
        # The message info (source timestamp) of each command, for the age limit: a callback
        # of two arguments, which rclpy 7.1.6's EventsExecutor cannot call (nodes.runtime).
        self.needs_single_threaded_executor = self._age_limit is not None
        if self.clock_mode == 'lockstep':
            command_qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        else:
            command_qos = qos_profile(COMMAND_SUBSCRIPTION_QOS)
        self.create_subscription(
            Float64MultiArray, topics.EFFORT_COMMANDS,
            self._on_command if self._age_limit is not None else self._on_command_only,
            command_qos)
        self._commands_received = self._late = self._command_timeouts = 0
        self._diagnostics = PlantDiagnostics(time.monotonic(), hardware_id=self.arm_name)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS,
                                                      DIAGNOSTICS_DEPTH)
        if self.diagnostics_period_s > 0:
            self.create_timer(self.diagnostics_period_s, self._publish_diagnostics)
        self._command = np.zeros(n)
        # monotonic time of the last command accepted, None before the first (the command
        # timeout counts from it; the diagnostics report it)
        self._last_command_local_s: float | None = None
        self._timed_out = False
        self._rejected = 0
        self.states_published = 0
        if self.clock_mode == 'lockstep':
            self._clock_pub = self.create_publisher(Clock, topics.CLOCK, PUBLISHER_DEPTH)
            self._waiting = False
            self._sent_wall = self._resent_wall = 0.0
            self._duplicates_due = 0  # answers to re-sent states that may still arrive
            self.create_timer(0.05, self._lockstep_watchdog)
        else:
            self._integrated_ns = None  # plant time is integrated up to this wall time
            self._holding_torque = None  # the braked arm's reported effort
            # The held start (start_on_first_command): every state before the first command
            # carries the first one's stamp, and the stamps go on from it when the brakes
            # release, so the plant's time (and the controller's, which is the stamps') starts
            # at the first command, however long the first command takes to arrive (a
            # repeated stamp is answered with the same command, it does not run the law on).
            self._held_stamp_ns: int | None = None
            self._stamp_offset_ns = 0  # wall time - state stamp: the held start's length
            self._tick_timer = self.create_timer(1.0 / self.rate_hz, self._on_tick)
        self.get_logger().info(
            f'{self.arm_name} plant ({self.scenario_name}): {self.clock_mode} at '
            f'{self.rate_hz:g} Hz, publishing {self._names}')

    # --- parameters ---------------------------------------------------------------------
    def _declare(self):
        """Declare every plant parameter; build the Plant (params -> scenario -> core)."""
        try:
            first = validate_values(PLANT, {name: declare(self, PLANT[name])
                                            for name in ('scenario', 'arm')}, node='plant')
            # The preset and the arm give the other defaults (and the joint names).
            defaults = plant_defaults(first['scenario'], first['arm'])
        except ValueError as error:
            raise ParameterError(str(error)) from error
        values = dict(first)
        for param in PLANT_PARAMETERS:
            if param.name not in values:
                values[param.name] = declare(self, param, defaults[param.name])
        try:
            checked = validate_values(PLANT, values, n_joints=len(defaults['joints']),
                                      node='plant')
            scenario = plant_scenario(checked)
            self._joints = plant_joint_names(checked)
            self._names = plant_publish_order(checked, self._joints)
        except ValueError as error:
            raise ParameterError(str(error)) from error
        check_unknown_parameters(self, PLANT, checked['strict_parameters'])
        for name in ('rate_hz', 'command_timeout_s', 'duration_s', 'start_on_first_command',
                     'start_subscribers', 'start_clock_subscribers', 'qos_reliability',
                     'command_max_age_s', 'diagnostics_period_s', 'on_command_timeout'):
            setattr(self, name, checked[name])
        self.clock_mode = checked['clock']
        if scenario.delay_samples and self.clock_mode != 'lockstep':
            # In real time the delay is what the link and the host add; a delay in samples
            # is defined only where a sample is a step of the plant.
            raise ParameterError(f"parameter 'actuation_delay_samples' "
                                 f'({scenario.delay_samples}) needs clock lockstep; in real '
                                 'time the actuation delay is the real one')
        self.scenario_name = checked['scenario']
        self.arm_name = checked['arm']
        self._joint_slots = np.array([self._names.index(j) for j in self._joints])
        # A first step or holding torque that compiles (numba for ANAT-3: ~0.7 s for G(q)
        # with an empty cache, a clean clone's first run) would stall the loop between the
        # first state and the second: take both on a copy of the plant.
        warm = Plant(scenario)
        warm.arm.gravity(warm.q)
        warm.advance(np.zeros(len(self._joints)), scenario.period_ns)
        self.plant = Plant(scenario)
        self._sample_clock = SampleClock(scenario)

    # --- messages -----------------------------------------------------------------------
    def _publish_state(self, stamp_ns: int):
        q, dq = self.plant.measure()
        msg = JointState()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
        msg.name = self._names
        position = np.zeros(len(self._names))
        velocity = np.zeros(len(self._names))
        effort = np.zeros(len(self._names))
        position[self._joint_slots] = q
        velocity[self._joint_slots] = dq
        effort[self._joint_slots] = self._measured_effort()
        msg.position, msg.velocity, msg.effort = position.tolist(), velocity.tolist(), \
            effort.tolist()
        self._state_pub.publish(msg)
        self.states_published += 1
        return msg

    def _measured_effort(self) -> np.ndarray:
        """The joint effort a driver reports: the torque applied, or, while braked, the
        holding torque G(q) (the arm does not move then, so G at the braked pose)."""
        if self.clock_mode == 'realtime' and self._integrated_ns is None:
            if self._holding_torque is None:
                self._holding_torque = np.asarray(self.plant.arm.gravity(self.plant.q),
                                                  dtype=float)
            return self._holding_torque
        return self.plant.applied

    def _on_command_only(self, msg: Float64MultiArray):
        self._on_command(msg, None)

    def _on_command(self, msg: Float64MultiArray, info):
        """A command and its DDS message info (source timestamp)."""
        self._commands_received += 1
        if self._age_limit is not None and \
                not self._age_limit.accept(info['source_timestamp'], time.monotonic()):
            self._late += 1
            self.get_logger().warning(
                f'command refused ({self._late} late so far): '
                f'{self._age_limit.last_age_s:.3g} s old (command_max_age_s = '
                f'{self.command_max_age_s:g}), sent before a gap in the link',
                throttle_duration_sec=1.0)
            return
        data = np.asarray(msg.data, dtype=float)
        if data.shape != (len(self._joints),) or not np.all(np.isfinite(data)):
            self._rejected += 1
            self.get_logger().warning(
                f'command refused ({self._rejected} so far): need {len(self._joints)} finite '
                f'efforts in the order {self._joints}, got {list(msg.data)}',
                throttle_duration_sec=1.0)
            return
        self._last_command_local_s = time.monotonic()
        if self._timed_out:
            self._timed_out = False
            self.get_logger().info('commands are back: applying them again')
        if self.clock_mode == 'lockstep':
            if self._is_duplicate_answer(data):
                return
            if self._waiting:
                self._step_lockstep(data)
            return
        now_ns = self.get_clock().now().nanoseconds
        if self._integrated_ns is None:
            self._integrated_ns = now_ns  # brakes released
            if self._held_stamp_ns is not None:  # the held start ends: stamps run from here
                self._stamp_offset_ns = now_ns - self._held_stamp_ns
                self._held_stamp_ns = None
                # the first step one whole period, as offline (not the rest of a period)
                self._tick_timer.reset()
        else:
            self._integrate_to(now_ns)  # the old torque acted until this moment
        self._command = data

    # --- realtime -----------------------------------------------------------------------
    def _integrate_to(self, now_ns: int):
        dt = now_ns - self._integrated_ns
        if dt > 0:
            self.plant.advance(self._command, dt)
            self._integrated_ns = now_ns

    def _listened_to(self) -> bool:
        return self._state_pub.get_subscription_count() >= self.start_subscribers and (
            self.clock_mode != 'lockstep'
            or self._clock_pub.get_subscription_count() >= self.start_clock_subscribers)

    def _on_tick(self):
        if self.states_published == 0 and not self._listened_to():
            return
        now_ns = self.get_clock().now().nanoseconds
        if self._integrated_ns is None and not self.start_on_first_command and \
                self._last_command_local_s is None:
            self._integrated_ns = now_ns  # no brakes at the start (braked later: a command)
        if self.command_timeout_s > 0 and self._last_command_local_s is not None and \
                not self._timed_out and \
                time.monotonic() - self._last_command_local_s > self.command_timeout_s:
            if self._integrated_ns is not None:
                self._integrate_to(now_ns)
            self._command = np.zeros(len(self._joints))
            self._timed_out = True
            self._command_timeouts += 1
            if self.on_command_timeout == 'brake':
                # as before the first command: held still, the holding torque reported, the
                # brakes released by the next command
                self.plant.brake()
                self._integrated_ns = self._holding_torque = None
                action = 'braking (the arm is held where it is until the next command)'
            else:
                action = 'applying zero torque'
            self.get_logger().warning(f'no command for {self.command_timeout_s:g} s: {action}')
        if self._integrated_ns is not None:
            self._integrate_to(now_ns)
        stamp_ns = now_ns - self._stamp_offset_ns
        if self._integrated_ns is None and self._last_command_local_s is None:
            if self._held_stamp_ns is None:
                self._held_stamp_ns = stamp_ns
            stamp_ns = self._held_stamp_ns
        self._publish_state(stamp_ns)
        self._check_duration()

    def _check_duration(self):
        if self.duration_s > 0 and self.plant.time >= self.duration_s - 1e-9 and not self.done:
            self.get_logger().info(f'reached duration_s = {self.duration_s:g} s of plant time '
                                   f'after {self.states_published} states: stopping')
            self.done = True

    # --- lockstep -----------------------------------------------------------------------
    def _publish_lockstep(self):
        stamp = self.plant.time_ns
        self._last_clock = Clock()
        self._last_clock.clock.sec, self._last_clock.clock.nanosec = divmod(stamp,
                                                                           1_000_000_000)
        self._last_state = self._publish_state(stamp)  # first: the loop waits on it
        self._clock_pub.publish(self._last_clock)
        self._waiting = True
        self._sent_wall = self._resent_wall = time.monotonic()

    def _is_duplicate_answer(self, command) -> bool:
        """A re-sent state is answered again with the very same command: drop that copy.

        Float64MultiArray has no stamp, so answers are paired with states by order; a copy
        taken for the next state's answer would shift every later pairing by one.
        """
        if self._duplicates_due > 0 and np.array_equal(command, self.plant.applied):
            self._duplicates_due -= 1
            return True
        return False

    def _step_lockstep(self, torque):
        self._waiting = False
        self.plant.advance(torque, self._sample_clock.next_period_ns())
        self._check_duration()
        if not self.done:
            self._publish_lockstep()

    def _lockstep_watchdog(self):
        if self.done:
            return
        if self.states_published == 0:
            # Start once a controller listens and commands: a state sent earlier is lost.
            if self._listened_to() and self.count_publishers(topics.EFFORT_COMMANDS) > 0:
                self._publish_lockstep()
            return
        if not self._waiting:
            return
        now = time.monotonic()
        if self.command_timeout_s > 0 and now - self._sent_wall > self.command_timeout_s \
                and not self._timed_out:
            # Lockstep never advances without an answer: stepping on would pair every later
            # answer with the wrong state.
            self._timed_out = True
            self._command_timeouts += 1
            self.get_logger().warning(
                f'no command for {self.command_timeout_s:g} s: lockstep waits (plant time '
                f'{self.plant.time:.3f} s does not advance without an answer)')
        if now - self._resent_wall > RESEND_AFTER_S:
            # The very same messages: a controller that answered already answers again
            # (that copy is then dropped), and the noise stream is not advanced.
            self._clock_pub.publish(self._last_clock)
            self._state_pub.publish(self._last_state)
            self._resent_wall = now
            self._duplicates_due += 1

    # --- diagnostics --------------------------------------------------------------------
    def _publish_diagnostics(self):
        counters = PlantCounters(
            joints=self._joints, states_published=self.states_published,
            commands_received=self._commands_received,
            commands_refused=self._rejected + self._late,
            command_timeouts=self._command_timeouts, timed_out=self._timed_out,
            applied=self._measured_effort(), last_command_local_s=self._last_command_local_s,
            clock=self.clock_mode, plant_time_s=self.plant.time,
            extra={'commands refused late': self._late,
                   'commands refused malformed': self._rejected})
        report = self._diagnostics.report(counters, time.monotonic())
        self._diagnostics_pub.publish(diagnostic_array(report, self.get_clock().now()))

    def close(self):
        """Give subscribers (a recorder) a moment to acknowledge the last states sent."""
        wait_for_acks([self._state_pub]
                      + ([self._clock_pub] if self.clock_mode == 'lockstep' else []))


def main(args=None):
    return run(PlantNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
