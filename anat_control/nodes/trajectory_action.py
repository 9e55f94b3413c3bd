"""``~/follow_joint_trajectory``: the controller's control_msgs/FollowJointTrajectory action.

What MoveIt's ``moveit_simple_controller_manager`` (and any JTC client) talks to. A thin
shell, like the node: the goal is converted into the same
:class:`~anat_control.reference.trajectory.TrajectoryGoal` a ``~/joint_trajectory`` message
becomes (with the goal's tolerances), the controller node submits it to its core (accepted
or rejected at once, with the reason logged and on ``~/trajectory_status``), and the outcome
the follower decides later comes back here through the node's statuses
(:func:`~anat_control.control.action_results.action_result` says what it is for the client).

Nothing here waits in a callback, and no task waits in the executor: an accepted goal is
only *executed* (rclpy's ``execute``, which runs the execute callback) once the follower has
decided its outcome, in the callback that decided it; the execute callback then sets the
final state and returns the result at once. (A coroutine awaiting the outcome instead keeps
rclpy's EventsExecutor busy: the controller's CPU went from 7 % to 67 % of a core while a
goal ran, and states queued up.) So a running goal's status is ACCEPTED, not EXECUTING, until
it ends. Feedback (header, joint_names, desired, actual, error of the last answered state)
goes out from a timer at ``action_monitor_rate``.
"""
from __future__ import annotations

from control_msgs.action import FollowJointTrajectory
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from trajectory_msgs.msg import JointTrajectoryPoint

from .. import topics
from ..control.action_results import INVALID_GOAL, ActionResult, action_result
from ..reference.trajectory import GoalStatus, TrajectoryGoal, TrajectoryRefused
from .conversions import points_from_message, stamp_to_ns

NS_PER_S = 1_000_000_000


def goal_from_action(goal: FollowJointTrajectory.Goal, points) -> TrajectoryGoal:
    """A FollowJointTrajectory goal as the core's TrajectoryGoal.

    ``points`` are the trajectory's points already converted (the node's conversion of a
    JointTrajectory). Tolerances: position (and, for the goal, velocity) per joint;
    ``goal_time_tolerance`` in s.

    Raises
    ------
    TrajectoryRefused
        For a multi-DOF trajectory (not supported) and malformed tolerances.
    """
    if goal.multi_dof_trajectory.joint_names or goal.multi_dof_trajectory.points:
        raise TrajectoryRefused('multi-DOF trajectories are not supported (the goal has '
                                'multi_dof_trajectory joints or points)')
    return TrajectoryGoal(
        tuple(goal.trajectory.joint_names), points, stamp_to_ns(goal.trajectory.header.stamp),
        path_tolerance=tuple((t.name, t.position) for t in goal.path_tolerance),
        goal_tolerance=tuple((t.name, t.position, t.velocity) for t in goal.goal_tolerance),
        goal_time_tolerance=stamp_to_ns(goal.goal_time_tolerance) / NS_PER_S)


class TrajectoryAction:
    """The action server of a controller node, and its goals' handles.

    Parameters
    ----------
    node : ControllerNode
        Gives ``commanding``, ``core``, ``joints``, ``submit_goal(goal, client_id, stamp_ns)``
        (the core's status, its ACCEPTED/REFUSED published), ``publish_refusal(reason,
        client_id, stamp_ns)`` and ``publish_statuses()``.
    monitor_rate_hz : float
        Feedback rate.
    """

    def __init__(self, node, monitor_rate_hz: float):
        self._node = node
        self._submitted: dict[int, int] = {}    # id(goal message) -> core goal id
        self._handles: dict[int, object] = {}   # core goal id -> ServerGoalHandle, running
        self._endings: dict[int, ActionResult] = {}  # id(handle) -> its ending, executing
        self._early: dict[int, ActionResult] = {}  # endings decided before the handle came
        self._server = ActionServer(
            node, FollowJointTrajectory, topics.FOLLOW_JOINT_TRAJECTORY,
            execute_callback=self._execute, goal_callback=self._on_goal,
            handle_accepted_callback=self._on_accepted, cancel_callback=self._on_cancel)
        self._timer = node.create_timer(1.0 / monitor_rate_hz, self._publish_feedback)
        self._feedback = FollowJointTrajectory.Feedback(joint_names=list(node.joints))

    # --- goals ------------------------------------------------------------------------
    def _on_goal(self, goal) -> GoalResponse:
        node = self._node
        client_id = goal.trajectory.header.frame_id
        stamp_ns = stamp_to_ns(goal.trajectory.header.stamp)
        if not node.commanding:
            node.publish_refusal('the controller is not active', client_id, stamp_ns)
            return GoalResponse.REJECT
        try:
            trajectory_goal = goal_from_action(goal, points_from_message(goal.trajectory))
        except TrajectoryRefused as refusal:
            node.publish_refusal(str(refusal), client_id, stamp_ns)
            return GoalResponse.REJECT
        status = node.submit_goal(trajectory_goal, client_id, stamp_ns)
        if status.final:
            return GoalResponse.REJECT
        self._submitted[id(goal)] = status.goal_id
        return GoalResponse.ACCEPT

    def _on_accepted(self, handle) -> None:
        goal_id = self._submitted.pop(id(handle.request))
        self._handles[goal_id] = handle
        early = self._early.pop(goal_id, None)
        if early is not None:
            self._end(goal_id, early)

    def _execute(self, handle):
        """Called by ``handle.execute()`` from :meth:`_end`: the ending is known."""
        ending = self._endings.pop(id(handle))
        if ending.state == 'succeeded':
            handle.succeed()
        elif ending.state == 'canceled' and handle.is_cancel_requested:
            handle.canceled()
        else:
            handle.abort()
        return FollowJointTrajectory.Result(error_code=ending.error_code,
                                            error_string=ending.error_string)

    def _on_cancel(self, handle) -> CancelResponse:
        goal_id = next((g for g, h in self._handles.items() if h is handle), None)
        if goal_id is None or self._node.core.cancel_trajectory(goal_id) is None:
            return CancelResponse.REJECT
        # rclpy moves the goal to CANCELING once this returns; the CANCELED status the core
        # queued ends it at the next answered state (publish_statuses)
        return CancelResponse.ACCEPT

    def finish(self, status: GoalStatus) -> None:
        """A final status of a goal: if it is one of the action's, its ending."""
        ending = action_result(status)
        if ending is None:
            return
        goal_id = status.goal_id
        if goal_id in self._handles:
            self._end(goal_id, ending)
        elif goal_id in self._submitted.values():
            self._early[goal_id] = ending

    def _end(self, goal_id: int, ending: ActionResult) -> None:
        handle = self._handles.pop(goal_id)
        self._endings[id(handle)] = ending
        handle.execute()

    # --- feedback ---------------------------------------------------------------------
    def _publish_feedback(self) -> None:
        core = self._node.core
        if core is None or core.follower is None:
            return
        handle = self._handles.get(core.follower.active_goal_id)
        command = core.last_command
        if handle is None or command is None or not handle.is_active:
            return
        feedback = self._feedback
        feedback.header.stamp.sec, feedback.header.stamp.nanosec = divmod(command.stamp_ns,
                                                                         NS_PER_S)
        feedback.desired = JointTrajectoryPoint(positions=command.q_d.tolist(),
                                                velocities=command.dq_d.tolist(),
                                                accelerations=command.ddq_d.tolist())
        feedback.actual = JointTrajectoryPoint(positions=command.q.tolist(),
                                               velocities=command.dq.tolist())
        feedback.error = JointTrajectoryPoint(positions=command.error_q.tolist(),
                                              velocities=command.error_dq.tolist())
        handle.publish_feedback(feedback)

    def close(self, reason: str) -> None:
        """End every goal still open (aborted, INVALID_GOAL, ``reason``) and the server."""
        for goal_id in list(self._handles):
            self._end(goal_id, ActionResult('aborted', INVALID_GOAL, reason))
        self._node.destroy_timer(self._timer)
        self._server.destroy()
