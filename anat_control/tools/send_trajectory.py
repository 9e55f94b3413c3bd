"""send_trajectory: give the controller a trajectory and wait for what became of it.

A small client for users without ros2cli::

    send_trajectory --pose 0.6 -0.4 0.5 --time 3          # go to a pose in 3 s
    send_trajectory --pose 0.6 -0.4 --time 3 --joints shoulder elbow   # a partial goal
    send_trajectory --file waypoints.csv                   # or .yaml: play waypoints

It sends one ``control_msgs/action/FollowJointTrajectory`` goal to
``<controller>/follow_joint_trajectory`` (the action of ros2_control's
joint_trajectory_controller, what MoveIt uses) and waits for its result; with ``--topic`` it
publishes a ``trajectory_msgs/JointTrajectory`` on ``<controller>/joint_trajectory`` (JTC's
topic) instead. Either way it also listens on ``<controller>/trajectory_status``
(``diagnostic_msgs/DiagnosticStatus``, one message per decision of the controller) for what
the controller says of *its* goal: the goal's ``header.frame_id`` is a token unique to this
run, which the controller copies into the status's ``hardware_id`` (JTC ignores
``frame_id``; this is the controller's extension). That is how a rejected action goal's
reason is printed (an action has no result for a rejected goal), and how a topic goal's
outcome is known at all.

Joint names: ``--joints``, else the controller's ``joints`` from its latched
``<controller>/settings`` (JSON in a ``std_msgs/String``). Waypoint files: the formats of
:mod:`anat_control.reference.trajectory` (CSV with a ``time_from_start`` column and one
column per joint, or YAML in the message's layout). ``--start-at`` sets ``header.stamp``
in seconds on the clock of the joint-state stamps (0 = start when it arrives).

Exit status: 0 succeeded; 1 aborted, refused (rejected), replaced (preempted) or canceled
(the reason is printed); 2 bad arguments or a bad waypoint file; 3 timeout (no controller,
no settings, or no outcome in time); 130 interrupted (Ctrl-C: an action goal is cancelled,
the arm holds where the reference was; a ``--topic`` goal, once sent, goes on).

The parsing of the arguments into a goal and of a status message into an outcome are plain
functions (no rclpy); :func:`_send` talks to ROS through
:class:`anat_control.nodes.trajectory_client.TrajectoryClient`.
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass, replace
import json
import math
import os
from pathlib import Path
import socket
import sys
import time
import uuid

from .. import topics
from ..reference.trajectory import (
    NS_PER_S,
    Outcome,
    TrajectoryGoal,
    TrajectoryRefused,
    goal_to_pose,
    load_waypoints,
    seconds_to_ns,
)
from .cli import ToolParser

EXIT_SUCCEEDED = 0
EXIT_FAILED = 1       # aborted, refused or replaced
EXIT_BAD_ARGUMENTS = 2
EXIT_TIMEOUT = 3
EXIT_INTERRUPTED = 130  # SIGINT, as shells report it

DEFAULT_CONTROLLER = '/' + topics.CONTROLLER_NODE
# The controller node's private (~/) topics, relative to the node.
TRAJECTORY_TOPIC = topics.JOINT_TRAJECTORY.removeprefix('~/')
ACTION_NAME = topics.FOLLOW_JOINT_TRAJECTORY.removeprefix('~/')
STATUS_TOPIC = topics.TRAJECTORY_STATUS.removeprefix('~/')
SETTINGS_TOPIC = topics.SETTINGS.removeprefix('~/')
# Process start of the controller aside, discovery takes 0.3-3 s on the test machines
# (test/test_nodes_process.py); 15 s leaves room for a loaded machine.
DISCOVERY_TIMEOUT_S = 15.0
# After the last point: time for the goal tolerance to be met (JTC's goal_time is often
# 0 = wait forever, so the client needs a limit of its own).
OUTCOME_MARGIN_S = 10.0


class UsageError(ValueError):
    """Bad arguments or a bad waypoint file (exit status 2); the message says what."""


# --- arguments → goal (pure) -----------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    parser = ToolParser(
        'send_trajectory', __doc__.splitlines()[0],
        epilog='Exit status: 0 succeeded, 1 aborted/refused/replaced, 2 bad arguments, '
               '3 timeout.')
    what = parser.add_mutually_exclusive_group(required=True)
    what.add_argument('--pose', nargs='+', type=float, metavar='Q',
                      help='target positions (rad), one per joint of --joints (or of the '
                           "controller's joints)")
    what.add_argument('--file', type=Path, metavar='WAYPOINTS',
                      help='waypoints from a .csv, .yaml or .yml file')
    parser.add_argument('--time', type=float, metavar='T',
                        help='with --pose: seconds to reach the pose (required)')
    parser.add_argument('--joints', nargs='+', metavar='NAME',
                        help="with --pose: the joints' names (default: the controller's "
                             'joints, from its settings topic); commas also separate')
    parser.add_argument('--start-at', type=float, default=0.0, metavar='SECONDS',
                        help='header.stamp: start time (s) on the clock of the joint-state '
                             'stamps; 0 = start when it arrives (default)')
    parser.add_argument('--controller', default=DEFAULT_CONTROLLER, metavar='NODE',
                        help=f'the controller node (default {DEFAULT_CONTROLLER})')
    parser.add_argument('--topic', action='store_true',
                        help='publish on <controller>/joint_trajectory instead of sending a '
                             'FollowJointTrajectory action goal')
    parser.add_argument('--timeout', type=float, metavar='SECONDS',
                        help=f'give up after this long in all (default: {DISCOVERY_TIMEOUT_S:g} '
                             f's + the time until the last point + {OUTCOME_MARGIN_S:g} s)')
    return parser


def controller_topics(controller: str) -> dict[str, str]:
    """The client's topics under the controller node ``controller`` (``/ns/name``)."""
    name = controller.strip()
    if not name or name.strip('/') == '' or any(c.isspace() for c in name):
        raise UsageError(f'--controller must name a node, like {DEFAULT_CONTROLLER}, got '
                         f'{controller!r}')
    name = '/' + name.strip('/')
    return {'trajectory': f'{name}/{TRAJECTORY_TOPIC}', 'status': f'{name}/{STATUS_TOPIC}',
            'settings': f'{name}/{SETTINGS_TOPIC}', 'action': f'{name}/{ACTION_NAME}',
            'node': name}


def split_names(values) -> tuple:
    """``['a', 'b,c']`` → ``('a', 'b', 'c')``: names given with spaces or commas."""
    return tuple(part.strip() for value in values for part in value.split(',')
                 if part.strip())


def needs_controller_joints(options: argparse.Namespace) -> bool:
    """Whether the goal's joint names must come from the controller's settings."""
    return options.pose is not None and not options.joints


def check_options(options: argparse.Namespace) -> None:
    """Refuse combinations argparse cannot express (raises :class:`UsageError`)."""
    if options.pose is not None and options.time is None:
        raise UsageError('--pose needs --time (seconds to reach the pose)')
    if options.file is not None and options.time is not None:
        raise UsageError('--time goes with --pose; a waypoint file has its own times')
    if options.file is not None and options.joints:
        raise UsageError('--joints goes with --pose; a waypoint file names its joints')
    if not (math.isfinite(options.start_at) and options.start_at >= 0):
        raise UsageError(f'--start-at must be >= 0 s (0 = now), got {options.start_at!r}')
    if options.timeout is not None and not (math.isfinite(options.timeout)
                                            and options.timeout > 0):
        raise UsageError(f'--timeout must be > 0 s, got {options.timeout!r}')
    controller_topics(options.controller)


def goal_from_options(options: argparse.Namespace, controller_joints=None) -> TrajectoryGoal:
    """The goal the arguments ask for.

    Parameters
    ----------
    options : argparse.Namespace
        From :func:`build_parser`.
    controller_joints : sequence of str, optional
        The controller's joints (from its settings); used for ``--pose`` without ``--joints``.

    Raises
    ------
    UsageError
        Bad combinations, a pose of the wrong length, a bad time, a bad waypoint file.
        Whether the controller takes the goal (its joints, limits) is the controller's call:
        the client sends it and reports the refusal with the controller's reason.
    """
    check_options(options)
    start_ns = seconds_to_ns(options.start_at)
    try:
        if options.file is not None:
            goal = load_waypoints(options.file)
            return replace(goal, start_time_ns=start_ns)
        if options.joints:
            names = split_names(options.joints)
        elif controller_joints is not None:
            names = tuple(controller_joints)
        else:
            raise UsageError('--pose without --joints needs the controller\'s joint names')
        if len(options.pose) != len(names):
            raise UsageError(f'--pose gives {len(options.pose)} positions for the '
                             f'{len(names)} joints {list(names)}')
        return goal_to_pose(names, options.pose, options.time, start_ns)
    except OSError as error:
        raise UsageError(f'cannot read {options.file}: {error.strerror or error}') from None
    except ValueError as error:  # TrajectoryRefused too: what is wrong with the goal
        if isinstance(error, UsageError):
            raise
        raise UsageError(str(error)) from None


def joints_from_settings(text: str) -> tuple:
    """The ``joints`` of the controller's settings JSON."""
    try:
        settings = json.loads(text)
    except json.JSONDecodeError as error:
        raise ValueError(f'the controller settings are not JSON: {error}') from None
    joints = settings.get('joints') if isinstance(settings, dict) else None
    if not (isinstance(joints, list) and joints and all(isinstance(j, str) for j in joints)):
        raise ValueError(f'the controller settings have no list of joint names: {joints!r}')
    return tuple(joints)


def goal_end_s(goal: TrajectoryGoal, now_ns: int) -> float:
    """Seconds from ``now_ns`` until the goal's last point (start now when the stamp is 0 or
    past). ``now_ns`` should be on the stamps' clock; the client only has its own."""
    start_in = max(0, goal.start_time_ns - now_ns) / NS_PER_S if goal.start_time_ns else 0.0
    return start_in + goal.points[-1].time_from_start


def default_timeout(goal: TrajectoryGoal, now_ns: int) -> float:
    """Discovery, the time until the last point, and a margin for the goal tolerance."""
    return DISCOVERY_TIMEOUT_S + goal_end_s(goal, now_ns) + OUTCOME_MARGIN_S


def make_token() -> str:
    """A goal token nobody else uses: host, process and a random part."""
    return f'send_trajectory/{socket.gethostname()}/{os.getpid()}/{uuid.uuid4().hex[:12]}'


def trajectory_message(goal: TrajectoryGoal, token: str):
    """The ``JointTrajectory`` of ``goal``, ``header.frame_id`` = ``token`` (no rclpy)."""
    from builtin_interfaces.msg import Duration, Time
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    message = JointTrajectory()
    sec, nanosec = divmod(goal.start_time_ns, NS_PER_S)
    message.header.stamp = Time(sec=sec, nanosec=nanosec)
    message.header.frame_id = token
    message.joint_names = list(goal.joint_names)
    for point in goal.points:
        sec, nanosec = divmod(seconds_to_ns(point.time_from_start), NS_PER_S)
        message.points.append(JointTrajectoryPoint(
            positions=list(point.positions), velocities=list(point.velocities or ()),
            accelerations=list(point.accelerations or ()),
            time_from_start=Duration(sec=sec, nanosec=nanosec)))
    return message


# --- status message → outcome (pure) ---------------------------------------------------------
@dataclass(frozen=True)
class GoalOutcome:
    """A decision of the controller about one goal, from its status message."""

    outcome: Outcome
    reason: str
    goal_id: str = ''

    @property
    def final(self) -> bool:
        return self.outcome is not Outcome.ACCEPTED

    @property
    def exit_code(self) -> int:
        return EXIT_SUCCEEDED if self.outcome is Outcome.SUCCEEDED else EXIT_FAILED

    def __str__(self) -> str:
        goal = f' (goal {self.goal_id})' if self.goal_id else ''
        reason = self.reason
        return f'{self.outcome.value}{goal}' + (f': {reason}' if reason else '')


def status_outcome(status, token: str) -> GoalOutcome | None:
    """The outcome a ``DiagnosticStatus`` reports for the goal of ``token``, or ``None`` when
    it is about another goal.

    The ``values`` (``outcome``, ``reason``, ``goal_id``) are read first; a status without
    them falls back on ``message`` = ``'<outcome>: <reason>'``.

    Raises
    ------
    ValueError
        For a status of this goal whose outcome is not one the controller gives.
    """
    if status.hardware_id != token:
        return None
    values = {item.key: item.value for item in status.values}
    outcome_text = values.get('outcome')
    reason = values.get('reason')
    if outcome_text is None:
        outcome_text, _, rest = status.message.partition(':')
        reason = rest.strip() if reason is None else reason
    try:
        outcome = Outcome(outcome_text.strip())
    except ValueError:
        raise ValueError(f'status for this goal with an unknown outcome {outcome_text!r} '
                         f'(message {status.message!r})') from None
    return GoalOutcome(outcome, (reason or '').strip(), values.get('goal_id', ''))


# action status (action_msgs/GoalStatus) -> what became of the goal
_ACTION_OUTCOMES = {4: Outcome.SUCCEEDED, 5: Outcome.CANCELED, 6: Outcome.ABORTED}
_ERROR_NAMES = {0: 'SUCCESSFUL', -1: 'INVALID_GOAL', -2: 'INVALID_JOINTS',
                -3: 'OLD_HEADER_TIMESTAMP', -4: 'PATH_TOLERANCE_VIOLATED',
                -5: 'GOAL_TOLERANCE_VIOLATED'}


def action_outcome(status: int, error_code: int, error_string: str) -> GoalOutcome:
    """What an action result says: the goal's final status decides (as MoveIt judges a
    goal), the error code and string are the reason."""
    outcome = _ACTION_OUTCOMES.get(int(status), Outcome.ABORTED)
    code = _ERROR_NAMES.get(int(error_code), str(error_code))
    reason = error_string if outcome is Outcome.SUCCEEDED else f'{code}: {error_string}'
    return GoalOutcome(outcome, reason)


def action_goal(goal: TrajectoryGoal, token: str):
    """The FollowJointTrajectory goal of ``goal``: its trajectory, no tolerances of its own
    (the controller's apply, as for a goal from MoveIt)."""
    from control_msgs.action import FollowJointTrajectory

    return FollowJointTrajectory.Goal(trajectory=trajectory_message(goal, token))


# --- ROS (through anat_control.nodes.trajectory_client) --------------------------------------
def _send(options: argparse.Namespace, goal: TrajectoryGoal | None, started: float) -> int:
    from ..nodes.trajectory_client import TrajectoryClient

    names = controller_topics(options.controller)
    token = make_token()
    client = TrajectoryClient(names)
    try:
        timeout = options.timeout
        if goal is None:  # the joint names come from the controller's latched settings
            deadline = started + (timeout or DISCOVERY_TIMEOUT_S)
            settings = client.latched_settings(deadline)
            if settings is None:
                print(f'send_trajectory: no settings on {names["settings"]} within '
                      f'{deadline - started:.1f} s: is the controller running? (or give '
                      '--joints)', file=sys.stderr)
                return EXIT_TIMEOUT
            try:
                goal = goal_from_options(options, joints_from_settings(settings))
            except ValueError as error:
                print(f'send_trajectory: {error}', file=sys.stderr)
                return EXIT_BAD_ARGUMENTS
        if timeout is None:
            timeout = default_timeout(goal, time.time_ns())
        deadline = started + timeout

        outcomes = []
        if not options.topic:
            return _send_action(client, names, goal, token, outcomes, timeout, deadline)
        if not client.connect(outcomes_printer(outcomes, token), deadline):
            print(f'send_trajectory: no controller on {names["trajectory"]} and '
                  f'{names["status"]} within {timeout:.1f} s', file=sys.stderr)
            return EXIT_TIMEOUT
        client.send(trajectory_message(goal, token))
        print(f'sent {len(goal.points)} point(s) for {list(goal.joint_names)} to '
              f'{names["trajectory"]} (token {token})', flush=True)
        if not client.wait(lambda: any(o.final for o in outcomes), deadline):
            state = 'accepted, not finished' if outcomes else 'no answer'
            print(f'send_trajectory: timeout after {timeout:.1f} s ({state})', file=sys.stderr)
            return EXIT_TIMEOUT
        return next(o for o in outcomes if o.final).exit_code
    except KeyboardInterrupt:
        print('send_trajectory: interrupted; the goal, if sent, is still the controller\'s',
              file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        client.close()


def outcomes_printer(outcomes: list, token: str):
    """A status callback that prints and keeps (in ``outcomes``) this goal's outcomes."""
    def on_status(status):
        try:
            outcome = status_outcome(status, token)
        except ValueError as error:
            print(f'send_trajectory: {error}', file=sys.stderr)
            return
        if outcome is not None:
            print(str(outcome), flush=True)
            outcomes.append(outcome)
    return on_status


def _send_action(client, names, goal, token, outcomes, timeout, deadline) -> int:
    """Send the goal as a FollowJointTrajectory action goal and wait for its result."""
    if not client.connect(outcomes_printer(outcomes, token), deadline, action=True):
        print(f'send_trajectory: no action server {names["action"]} (or no '
              f'{names["status"]}) within {timeout:.1f} s', file=sys.stderr)
        return EXIT_TIMEOUT
    handle = client.send_goal(action_goal(goal, token), deadline)
    if handle is None:
        print(f'send_trajectory: no answer to the goal within {timeout:.1f} s',
              file=sys.stderr)
        return EXIT_TIMEOUT
    if not handle.accepted:  # the reason comes on the status topic
        client.wait(lambda: any(o.final for o in outcomes), min(deadline,
                                                                time.monotonic() + 2.0))
        if not outcomes:
            print('refused (rejected by the controller; no reason heard)', flush=True)
        return EXIT_FAILED
    print(f'sent {len(goal.points)} point(s) for {list(goal.joint_names)} to '
          f'{names["action"]} (token {token})', flush=True)
    try:
        result = client.result(handle, deadline)
    except KeyboardInterrupt:
        grace = time.monotonic() + 5.0
        client.cancel(handle, grace)
        result = client.result(handle, grace)
        print('send_trajectory: interrupted; the goal was '
              + ('cancelled' if result is not None and result.status == 5 else
                 'asked to cancel'), file=sys.stderr)
        return EXIT_INTERRUPTED
    if result is None:
        print(f'send_trajectory: timeout after {timeout:.1f} s (accepted, not finished)',
              file=sys.stderr)
        return EXIT_TIMEOUT
    outcome = action_outcome(result.status, result.result.error_code,
                             result.result.error_string)
    print(f'result: {outcome}', flush=True)
    return outcome.exit_code


def main(argv=None) -> int:
    started = time.monotonic()
    try:
        options = build_parser().parse_args(argv)
    except SystemExit as exit_:  # argparse: --help (0) or a usage error (2)
        return exit_.code if isinstance(exit_.code, int) else EXIT_BAD_ARGUMENTS
    try:
        check_options(options)
        goal = None if needs_controller_joints(options) else goal_from_options(options)
    except (UsageError, TrajectoryRefused) as error:
        print(f'send_trajectory: {error}', file=sys.stderr)
        return EXIT_BAD_ARGUMENTS
    return _send(options, goal, started)


if __name__ == '__main__':
    sys.exit(main())
