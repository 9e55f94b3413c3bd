"""anat_controller: NTSOSM-TDE (default), SMC-TDE, TDC or STA-TDE on every new joint state.

A thin shell on :class:`anat_control.control.core.ControllerCore`, which makes every decision
(stamps, starts and restarts, stale states, timeouts, the reference, trajectory goals and
their outcomes, settings); this node turns messages into plain numbers and the core's answers
into messages. What it does is described in docs/ros.md ("controller"; late, queued and
missing states: "Late, queued and missing states") and in the README ("Driving a real arm");
its parameters are :data:`anat_control.configuration.CONTROLLER_PARAMETERS`
(docs/parameters.md).

A managed (lifecycle) node: *unconfigured* at start; ``configure`` checks the parameters and
makes the core, the topics and the timer; ``activate`` answers states from the next one;
``deactivate`` sends one zero-effort command and stops; ``cleanup``, ``shutdown``.
``autostart: true`` configures and activates at start (a bad parameter then exits with code
2, as every node of the package does).

Subscribes: ``joint_states`` (sensor_msgs/JointState, best effort, so reliable and best-effort
publishers both match; any order, extra joints ignored; ``effort``, when given, is what the
law starts from), ``~/joint_trajectory`` (trajectory_msgs/JointTrajectory, reliable, depth 10:
the goals of ``reference: trajectory``).

Publishes, stamped with the state they answer: ``effort_controller/commands``
(std_msgs/Float64MultiArray, one effort per joint in the order of ``joints``),
``~/reference`` (sensor_msgs/JointState: q_d, q̇_d, q̈_d), ``~/signals`` (sensor_msgs/JointState:
``tau/<joint>``, ``eps/<joint>``, ``sigma/<joint>``, ``S/<joint>``, ``h_hat/<joint>``),
``~/controller_state`` (control_msgs/JointTrajectoryControllerState); when something is
decided, ``~/trajectory_status`` (diagnostic_msgs/DiagnosticStatus, one per goal outcome) and
``~/settings`` (std_msgs/String, latched JSON of ``ControllerCore.settings()``); whatever the
lifecycle state, ``/diagnostics``
(:class:`~anat_control.control.diagnostics.ControllerDiagnostics`).

Serves (from configure on): ``~/follow_joint_trajectory``
(control_msgs/action/FollowJointTrajectory, :mod:`anat_control.nodes.trajectory_action`) and
``~/query_state`` (control_msgs/srv/QueryTrajectoryState).

Run-time parameter changes (``ros2 param set``) of the parameters defined changeable
(``read_only=False``), through :func:`anat_control.configuration.runtime.apply_changes`: each
value is checked by its definition, then all together by the core; a refused value names the
parameter and the old one stays.
"""
from __future__ import annotations

import json
import time

from control_msgs.msg import JointTrajectoryControllerState
from control_msgs.srv import QueryTrajectoryState
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from trajectory_msgs.msg import JointTrajectory

from .. import topics
from ..configuration import (
    CONTROLLER_PARAMETERS,
    NODE_PARAMETERS,
    TRAJECTORY_PARAMETER_NAMES,
    controller_core_options,
    controller_core_reference,
    controller_defaults,
    controller_inertia_model,
    controller_joints,
    controller_law_settings,
    controller_trajectory_settings,
    validate_values,
)
from ..configuration.runtime import apply_changes, check_changeable, group_changes
from ..control.core import NO_GOAL_ID, Command, ControllerCore, RefusalReason, Refused
from ..control.diagnostics import ControllerDiagnostics, unconfigured_report
from ..control.options import OWN_MODES
from ..control.qos import COMMAND_PUBLISHER_QOS
from ..laws import SIGNALS, warm_up
from ..reference.trajectory import (
    GoalStatus,
    Outcome,
    TrajectoryGoal,
    TrajectoryRefused,
)
from .conversions import (
    DIAGNOSTICS_DEPTH,
    STATUS_DEPTH,
    diagnostic_array,
    points_from_message,
    qos_profile,
    stamp_to_ns,
)
from .params import ParameterError, check_unknown_parameters, declare
from .runtime import run, take_waiting, wait_for_acks
from .trajectory_action import TrajectoryAction

CONTROLLER = NODE_PARAMETERS[topics.CONTROLLER_NODE]  # {name: Param}
# Reliable KEEP_LAST histories: 3 s of answers at 1 kHz, so that a recorder stalled for a
# second (this VM pauses up to ~1 s under load) still gets every one once it wakes.
PUBLISHER_DEPTH = 3000
# profile_output: at most this many processing times kept, in an array made at configure (8
# MB), so that a long run's memory does not grow with them
PROFILE_SAMPLES = 1_000_000
STATE_QUEUE_DEPTH = 100  # also the most states taken at once in real time
TRAJECTORY_QUEUE_DEPTH = 10  # JTC's
CHANGED = {'law': 'gains', 'trajectory': 'trajectory settings', 'options': 'options'}  # logs
NS_PER_S = 1_000_000_000
STATUS_LEVEL = {Outcome.ACCEPTED: DiagnosticStatus.OK, Outcome.SUCCEEDED: DiagnosticStatus.OK,
                Outcome.REPLACED: DiagnosticStatus.WARN, Outcome.REFUSED: DiagnosticStatus.ERROR,
                Outcome.ABORTED: DiagnosticStatus.ERROR, Outcome.CANCELED: DiagnosticStatus.WARN}


class ProcessingProfile:
    """Processing times (ns) of the states answered, in a fixed array (``capacity`` 0 = off):
    the first ``capacity`` are kept, nothing is allocated while running. Each sample is the
    wall time, state in -> command published, and the thread's CPU time over the same span:
    on a shared machine the first also counts the time the thread waited for a core, the
    second only the callback's own work."""

    def __init__(self, capacity: int):
        # written through now (np.empty or np.zeros would leave the pages to be mapped as the
        # samples come, and the resident memory would grow with them all the same)
        self._samples = np.full((capacity, 2), -1, dtype=np.int64)
        self.count = 0

    def add(self, elapsed_ns: int, cpu_ns: int) -> None:
        if self.count < self._samples.shape[0]:
            self._samples[self.count] = elapsed_ns, cpu_ns
            self.count += 1

    def microseconds(self) -> np.ndarray:
        """Wall times (µs) of the samples kept."""
        return self._samples[:self.count, 0] / 1e3

    def cpu_microseconds(self) -> np.ndarray:
        """The thread's CPU times (µs) over the same spans."""
        return self._samples[:self.count, 1] / 1e3


def goal_from_message(msg: JointTrajectory) -> TrajectoryGoal:
    """A JointTrajectory as the core's TrajectoryGoal (empty fields = not given).

    Raises
    ------
    TrajectoryRefused
        For what cannot be a goal at all (the core's checks say the rest).
    """
    return TrajectoryGoal(tuple(msg.joint_names), points_from_message(msg),
                          stamp_to_ns(msg.header.stamp))


class ControllerNode(LifecycleNode):
    """The controller as a managed (lifecycle) node; see the module docstring."""

    def __init__(self, **kwargs):
        super().__init__(topics.CONTROLLER_NODE, **kwargs)
        self.core: ControllerCore | None = None
        self._unused_core: tuple[dict, ControllerCore] | None = None
        self._checked = self._declare()   # a bad value: ParameterError now (exit 2)
        warm_up(len(self.joints))  # a first sample that compiles would stall ~1 s
        self._commanding = False   # active: states are answered
        self._entities = []        # what configure made and cleanup destroys
        self._goals: dict[int, tuple[str, int]] = {}  # goal id -> (client id, goal stamp ns)
        self._action: TrajectoryAction | None = None
        self._profile = ProcessingProfile(0)
        self._diagnostics = None
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS,
                                                      DIAGNOSTICS_DEPTH)
        self._diagnostics_started = time.monotonic()
        period = self._checked['diagnostics_period_s']
        if period > 0:
            self.create_timer(period, self._publish_diagnostics)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        if self._checked['autostart']:
            self._autostart()
        else:
            self.get_logger().info(
                'unconfigured: waiting for the lifecycle services (configure, then activate; '
                'or start with -p autostart:=true)')

    @property
    def commanding(self) -> bool:
        """Active: states are answered and goals taken."""
        return self._commanding

    @property
    def answered(self) -> int:
        return 0 if self.core is None else self.core.answered

    def _autostart(self):
        """configure and activate now; a configure that fails is a bad parameter (exit 2)."""
        if self.trigger_configure() != TransitionCallbackReturn.SUCCESS:
            raise ParameterError(self._configure_error or 'configure failed')
        if self.trigger_activate() != TransitionCallbackReturn.SUCCESS:
            raise ParameterError('activate failed')

    # --- parameters ---------------------------------------------------------------------
    def _declare(self) -> dict:
        """Declare every controller parameter and check them all (joints first: the other
        defaults depend on their number)."""
        joints = declare(self, CONTROLLER['joints'])
        try:
            self.joints = tuple(controller_joints(
                validate_values(CONTROLLER, {'joints': joints}, node='controller')))
        except ValueError as error:
            text = str(error)
            raise ParameterError(text if text.startswith('parameter') else
                                 f"parameter 'joints': {text}") from error
        defaults = controller_defaults(len(self.joints))
        for param in CONTROLLER_PARAMETERS:
            if param.name != 'joints':
                declare(self, param, defaults[param.name])
        checked = self._values()
        # every check the core makes too, now; the core is kept for a configure that finds
        # the same values (autostart, or the first configure with no change in between)
        self._unused_core = (checked, self._new_core(checked))
        return checked

    def _values(self) -> dict:
        """The parameters as they are now, checked by their definitions."""
        values = {param.name: self.get_parameter(param.name).value
                  for param in CONTROLLER_PARAMETERS}
        values['joints'] = list(self.joints)
        try:
            return validate_values(CONTROLLER, values, n_joints=len(self.joints),
                                   node='controller')
        except ValueError as error:
            raise ParameterError(str(error)) from error

    def _new_core(self, checked: dict) -> ControllerCore:
        """The core for these checked values (ParameterError for what the core refuses)."""
        n = len(self.joints)
        try:
            mode, reference_settings = controller_core_reference(checked, n)
            inertia_model = controller_inertia_model(checked, self.joints)
            return ControllerCore(
                self.joints, controller_law_settings(checked, n), mode,
                reference_settings=reference_settings,
                trajectory_settings=controller_trajectory_settings(checked, self.joints),
                options=controller_core_options(checked), inertia_model=inertia_model)
        except ValueError as error:
            raise ParameterError(str(error)) from error

    def _build_core(self, checked: dict) -> None:
        """The core (the one built at start if the values are the same) and what goes with
        it: the trajectory values as set, the state QoS, the processing profile."""
        unused, self._unused_core = self._unused_core, None
        self.core = unused[1] if unused is not None and unused[0] == checked else \
            self._new_core(checked)
        self._trajectory_values = {name: checked[name] for name in TRAJECTORY_PARAMETER_NAMES}
        self.state_qos = checked['state_qos']
        self.profile_output = checked['profile_output']
        self._action_monitor_rate = checked['action_monitor_rate']
        self._profile = ProcessingProfile(PROFILE_SAMPLES if self.profile_output else 0)
        self._supervisor_seen = 0      # supervisor events already logged
        self._effort_warned = False

    def _on_set_parameters(self, parameters) -> SetParametersResult:
        """Run-time changes of the changeable parameters (``read_only=False``: the law, the
        trajectory tolerances, the core's options), through
        :func:`~anat_control.configuration.runtime.apply_changes`: each value checked by its
        definition, then all together by the core (a refused change names the parameter and
        changes nothing); the settings are published again. Unconfigured, a value only has
        to pass its definition: configure checks them all together."""
        given = {p.name: p.value for p in parameters}
        try:
            check_changeable(given)
            if not any(group_changes(given)[g] for g in ('law', 'trajectory', 'options')):
                return SetParametersResult(successful=True)  # not the controller's own
            if self.core is None:
                validate_values(CONTROLLER, {k: v for k, v in given.items() if k in CONTROLLER},
                                n_joints=len(self.joints), node='controller')
                return SetParametersResult(successful=True)
            timeout = self.core.state_timeout_s
            self._trajectory_values, applied = apply_changes(
                self.core, self._trajectory_values, given)
        except (ValueError, TypeError) as error:
            self.get_logger().warning(f'parameter change refused: {error}')
            return SetParametersResult(successful=False, reason=str(error))
        for group, values in applied.items():
            self.get_logger().info(f'{CHANGED[group]} changed: {values}')
        if self.core.state_timeout_s != timeout:
            self._restart_timer()
        self._publish_settings()
        return SetParametersResult(successful=True)

    def _publish_settings(self):
        self._settings_pub.publish(String(data=json.dumps(self.core.settings(),
                                                          sort_keys=True)))

    # --- the lifecycle ------------------------------------------------------------------
    def on_configure(self, state) -> TransitionCallbackReturn:
        """The parameters as they are now, checked; the core, the topics and the timer."""
        self._configure_error = None
        try:
            check_unknown_parameters(self, CONTROLLER,
                                     self.get_parameter('strict_parameters').value)
            checked = self._values()
            self._build_core(checked)
        except ParameterError as error:
            self._configure_error = str(error)
            self.get_logger().error(f'configure refused: {error}')
            self.core = None
            return TransitionCallbackReturn.FAILURE
        self._create_entities()
        self._diagnostics = ControllerDiagnostics(self.core, time.monotonic())
        self._publish_settings()
        self.get_logger().info(f'configured: {self.core.law.name} for {list(self.joints)}, '
                               f'reference {self.core.mode}'
                               + (', lockstep' if self.core.lockstep else ''))
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state) -> TransitionCallbackReturn:
        """Answer states from now on: the first one starts the law (bumpless, holding the
        measured pose after a deactivation)."""
        self._commanding = True
        self.get_logger().info(f'active: {self.core.law.name} controlling {list(self.joints)}, '
                               f'reference {self.core.mode}')
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state) -> TransitionCallbackReturn:
        """One zero-effort command (if it was commanding), then no more."""
        self._commanding = False
        stop = self.core.stop('deactivated', zero=True)
        if stop is not None:
            self._command.data = stop.zero_command.tolist()
            self._command_pub.publish(self._command)
            self.publish_statuses()
        self.get_logger().info('inactive: ' + ('sent one zero command, ' if stop else '')
                               + 'commanding no more')
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state) -> TransitionCallbackReturn:
        self._destroy_entities()
        self.get_logger().info('cleaned up: unconfigured')
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state) -> TransitionCallbackReturn:
        if self._commanding:
            self.on_deactivate(state)
        self._destroy_entities()
        return TransitionCallbackReturn.SUCCESS

    def _create_entities(self):
        reliability = (ReliabilityPolicy.RELIABLE if self.state_qos == 'reliable'
                       else ReliabilityPolicy.BEST_EFFORT)
        # A queue of 100: a lockstep run or a stalled process catches up through every state
        # (lockstep) or sees how old the waiting ones are (real time: only the newest is
        # answered, the older ones are the evidence of a gap).
        self._state_sub = self.create_subscription(
            JointState, topics.JOINT_STATES, self._on_state,
            QoSProfile(depth=STATE_QUEUE_DEPTH, reliability=reliability))
        trajectory_sub = self.create_subscription(
            JointTrajectory, topics.JOINT_TRAJECTORY, self._on_trajectory,
            QoSProfile(depth=TRAJECTORY_QUEUE_DEPTH, reliability=ReliabilityPolicy.RELIABLE))
        # Deep histories: a reliable KEEP_LAST writer drops what a slow subscriber (a
        # recorder) has not acknowledged yet.
        self._command_pub = self.create_publisher(Float64MultiArray, topics.EFFORT_COMMANDS,
                                                  qos_profile(COMMAND_PUBLISHER_QOS))
        self._reference_pub = self.create_publisher(JointState, topics.REFERENCE,
                                                    PUBLISHER_DEPTH)
        self._signals_pub = self.create_publisher(JointState, topics.SIGNALS, PUBLISHER_DEPTH)
        self._state_pub = self.create_publisher(JointTrajectoryControllerState,
                                                topics.CONTROLLER_STATE, PUBLISHER_DEPTH)
        query = self.create_service(QueryTrajectoryState, topics.QUERY_STATE,
                                    self._on_query_state)
        self._status_pub = self.create_publisher(
            DiagnosticStatus, topics.TRAJECTORY_STATUS,
            QoSProfile(depth=STATUS_DEPTH, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE))
        self._settings_pub = self.create_publisher(
            String, topics.SETTINGS,
            QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL))
        timer = self._timer = self._new_timer()
        self._action = TrajectoryAction(self, self._action_monitor_rate)
        self._entities = [('subscription', self._state_sub), ('subscription', trajectory_sub),
                          *(('publisher', pub) for pub in self._publishers_of_answers()),
                          ('publisher', self._status_pub), ('publisher', self._settings_pub),
                          ('timer', timer), ('service', query)]
        # The messages of every cycle, built once (publish serialises them at once): a new
        # JointTrajectory of 4 points per state cost more than the law itself.
        self._command = Float64MultiArray()
        self._reference = JointState(name=list(self.joints))
        self._signals = JointState(name=[f'{s}/{j}' for s in SIGNALS for j in self.joints])
        self._state = JointTrajectoryControllerState(joint_names=list(self.joints),
                                                     speed_scaling_factor=1.0)

    def _new_timer(self):
        """The timer of the state timeout: a quarter of it (at most 50 ms), so a stop comes
        at most that late."""
        timeout = self.core.state_timeout_s
        return self.create_timer(min(0.05, timeout / 4) if timeout > 0 else 1.0, self._on_timer)

    def _restart_timer(self):
        """A new state timeout (set at run time): the timer at its period."""
        old, self._timer = self._timer, self._new_timer()
        self._entities = [(kind, self._timer if entity is old else entity)
                          for kind, entity in self._entities]
        self.destroy_timer(old)

    def _publishers_of_answers(self):
        return [self._command_pub, self._reference_pub, self._signals_pub, self._state_pub]

    def _destroy_entities(self):
        if self._entities:  # let subscribers acknowledge what was sent before it goes
            wait_for_acks([e for kind, e in self._entities if kind == 'publisher'], 1.0)
        if self._action is not None:
            self._action.close('the controller was cleaned up')
            self._action = None
        for kind, entity in self._entities:
            getattr(self, f'destroy_{kind}')(entity)
        self._entities = []
        self._commanding = False
        self.core = None
        self._diagnostics = None

    # --- the loop -----------------------------------------------------------------------
    def _on_state(self, msg: JointState):
        if not self._commanding:
            return  # inactive: no command, whatever comes
        started = time.perf_counter_ns(), time.thread_time_ns()
        core = self.core
        if core.lockstep:  # every state, in order: the plant waits for each answer
            messages = (msg,)
            answers = (core.on_state(stamp_to_ns(msg.header.stamp), msg.name, msg.position,
                                     msg.velocity, msg.effort, wall_time_s=time.monotonic()),)
        else:  # real time: the newest of the states waiting, the others refused
            messages = (msg, *take_waiting(self._state_sub, JointState, STATE_QUEUE_DEPTH))
            answers = core.on_states(
                [(stamp_to_ns(m.header.stamp), m.name, m.position, m.velocity, m.effort)
                 for m in messages], wall_time_s=time.monotonic())
        for message, answer in zip(messages, answers, strict=True):
            if isinstance(answer, Refused):
                self._log_refusal(answer)
            else:
                self._answer(message, answer, started)

    def _log_refusal(self, refusal: Refused):
        if refusal.reason is RefusalReason.SUPERSEDED:
            return  # the normal fate of the older states of a batch; counted in diagnostics
        stop = self.core.take_supervisor_stop()
        if stop is not None:  # the supervisor's stop: the configured stop, said once
            if stop.zero_command is not None:
                self._command.data = stop.zero_command.tolist()
                self._command_pub.publish(self._command)
            self.get_logger().error(f'{stop.reason}: stopped commanding; states are refused '
                                    'until a parameter is set or the node is configured again')
            self._publish_settings()
            self.publish_statuses()
            return
        self.get_logger().warning(f'state refused ({self.core.refused} so far): '
                                  f'{refusal.message}', throttle_duration_sec=1.0)

    def _answer(self, msg: JointState, answer: Command, started: tuple[int, int]):
        if answer.start is not None:  # said before the first command of the (re)start
            text = answer.start.describe()
            if answer.start.cause.startswith('restart after: state timeout') or \
                    answer.start.cause.startswith('restart after: deactivated'):
                text = 'states are back: law reset; ' + text
            self.get_logger().info(text)
        self._command.data = answer.tau.tolist()
        self._command_pub.publish(self._command)
        if answer.repeat:  # a re-sent state: the same answer, nothing else
            return
        self._report_supervisor()
        self._profile.add(time.perf_counter_ns() - started[0],
                          time.thread_time_ns() - started[1])
        self._publish_answer(msg.header.stamp, answer)
        self.publish_statuses()

    def _report_supervisor(self):
        """Log what the supervisor changed since the last state and republish the settings
        (which carry its M̄ and events); warn once when tde_torque measured gets no effort."""
        core = self.core
        supervisor = core.law.supervisor
        if supervisor is not None and len(supervisor.events) > self._supervisor_seen:
            for event in supervisor.events[self._supervisor_seen:]:
                self.get_logger().warning(
                    f'supervisor: {core.joints[event.joint]}: {event.what}: M̄ lowered to '
                    f'{event.m_bar:.4g}')
            self._supervisor_seen = len(supervisor.events)
            self._publish_settings()
        if core.effort_missing and not self._effort_warned:
            self._effort_warned = True
            self.get_logger().warning(
                'tde_torque is measured but the joint states carry no usable effort: the TDE '
                'takes the command sent instead (see docs/mismatch.md for what a driver must '
                'report)')

    def _publish_answer(self, stamp, answer: Command):
        q_d, dq_d, ddq_d = answer.q_d.tolist(), answer.dq_d.tolist(), answer.ddq_d.tolist()
        reference = self._reference
        reference.header.stamp = stamp
        reference.position, reference.velocity, reference.effort = q_d, dq_d, ddq_d
        self._reference_pub.publish(reference)
        signals = self._signals
        signals.header.stamp = stamp
        signals.position = np.concatenate([answer.signals[s] for s in SIGNALS]).tolist()
        self._signals_pub.publish(signals)
        # JTC's controller state: reference, feedback, error (reference − feedback), output
        state = self._state
        state.header.stamp = stamp
        wanted, feedback, error, output = state.reference, state.feedback, state.error, \
            state.output
        wanted.positions, wanted.velocities, wanted.accelerations = q_d, dq_d, ddq_d
        feedback.positions, feedback.velocities = answer.q.tolist(), answer.dq.tolist()
        error.positions, error.velocities = answer.error_q.tolist(), answer.error_dq.tolist()
        output.effort = self._command.data
        self._state_pub.publish(state)

    def _on_timer(self):
        if not self._commanding:
            return
        stop = self.core.on_timer(time.monotonic())
        if stop is None:
            return
        if stop.zero_command is not None:
            self._command.data = stop.zero_command.tolist()
            self._command_pub.publish(self._command)
        self.get_logger().warning(
            f'{stop.reason}: stopped commanding'
            + (' after one zero command' if stop.zero_command is not None else '')
            + '; the next state restarts the law'
            + (' holding the measured pose' if self.core.mode in OWN_MODES
               or self.core.resume_after_stop == 'hold' else ''))
        self.publish_statuses()

    # --- diagnostics --------------------------------------------------------------------
    def _publish_diagnostics(self):
        now = time.monotonic()
        # (id, label) of the lifecycle state: rclpy's LifecycleNode keeps it there and has no
        # public getter (its get_state service answers from the same attribute)
        label = self._state_machine.current_state[1]
        if self._diagnostics is None:
            report = unconfigured_report(label, self.joints)
        else:
            report = self._diagnostics.report(now, lifecycle_state=label)
        self._diagnostics_pub.publish(diagnostic_array(report, self.get_clock().now()))

    # --- trajectories -------------------------------------------------------------------
    def _on_trajectory(self, msg: JointTrajectory):
        client_id, goal_stamp_ns = msg.header.frame_id, stamp_to_ns(msg.header.stamp)
        try:
            goal = goal_from_message(msg)
        except TrajectoryRefused as refusal:  # malformed beyond what the core can look at
            self.publish_refusal(str(refusal), client_id, goal_stamp_ns)
            return
        self.submit_goal(goal, client_id, goal_stamp_ns)

    def submit_goal(self, goal: TrajectoryGoal, client_id: str, goal_stamp_ns: int) -> GoalStatus:
        """A goal (of the topic or the action) to the core; its status published."""
        status = self.core.submit_trajectory(goal)
        self._goals[status.goal_id] = (client_id, goal_stamp_ns)
        self.publish_statuses()
        return status

    def publish_refusal(self, reason: str, client_id: str, goal_stamp_ns: int) -> None:
        """A goal refused before the core saw it: a REFUSED status and a log line."""
        now_ns = 0 if self.core is None else self.core.last_stamp_ns or 0
        self._publish_status(GoalStatus(NO_GOAL_ID, Outcome.REFUSED, reason, now_ns),
                             client_id, goal_stamp_ns)

    def _on_query_state(self, request, response):
        """JTC's ~/query_state: the desired state of the running trajectory at
        ``request.time`` (on the state-stamp clock); success false when none runs."""
        follower = None if self.core is None else self.core.follower
        if follower is None or follower.active_goal_id is None:
            response.success = False
            response.message = 'no trajectory is running'
            return response
        q_d, dq_d, ddq_d, _ = follower.desired(stamp_to_ns(request.time))
        response.success, response.message = True, f'goal {follower.active_goal_id}'
        response.name = list(self.joints)
        response.position, response.velocity = q_d.tolist(), dq_d.tolist()
        response.acceleration = ddq_d.tolist()
        return response

    def publish_statuses(self):
        """The core's new goal statuses on ~/trajectory_status; action goals' endings."""
        for status in self.core.drain_statuses():
            client_id, goal_stamp_ns = self._goals.get(status.goal_id, ('', 0))
            if status.final:
                self._goals.pop(status.goal_id, None)
                if self._action is not None:
                    self._action.finish(status)
            self._publish_status(status, client_id, goal_stamp_ns)

    def _publish_status(self, status: GoalStatus, client_id: str, goal_stamp_ns: int):
        outcome, reason = status.outcome.value, status.reason
        message = DiagnosticStatus(
            level=STATUS_LEVEL[status.outcome], name=topics.TRAJECTORY_STATUS_NAME,
            message=f'{outcome}: {reason}', hardware_id=client_id,
            values=[KeyValue(key=key, value=str(value)) for key, value in (
                ('goal_id', status.goal_id), ('outcome', outcome), ('reason', reason),
                ('client_id', client_id), ('goal_stamp_ns', goal_stamp_ns),
                ('stamp_ns', status.stamp_ns))])
        self._status_pub.publish(message)
        who = f'goal {status.goal_id}' + (f' ({client_id})' if client_id else '')
        text = f'{who} {outcome}: {reason}'
        logger = self.get_logger()
        if status.outcome in (Outcome.REFUSED, Outcome.ABORTED):
            logger.warning(text)
        else:
            logger.info(text)

    def close(self):
        """At shutdown: let subscribers acknowledge what was sent; write the profile."""
        core = self.core
        if self._entities:
            wait_for_acks([e for kind, e in self._entities if kind == 'publisher'])
        if core is None:
            self.get_logger().info('shut down unconfigured: no state was answered')
            return
        reasons = ', '.join(f'{reason.name.lower()} {count}'
                            for reason, count in core.refusals.items() if count)
        self.get_logger().info(f'answered {core.answered} states, refused {core.refused}'
                               + (f' ({reasons})' if reasons else ''))
        if self.profile_output:
            with open(self.profile_output, 'w') as handle:
                json.dump({'answered': core.answered, 'refused': core.refused,
                           'processing_us': self._profile.microseconds().tolist(),
                           'processing_cpu_us': self._profile.cpu_microseconds().tolist()},
                          handle)


def main(args=None):
    return run(ControllerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
