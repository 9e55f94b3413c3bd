"""What a FollowJointTrajectory client is told about a goal, decided without rclpy.

The follower decides every outcome (:class:`~anat_control.reference.trajectory.GoalStatus`);
this module says what each one is for the action, with the codes of control_msgs'
``FollowJointTrajectory.Result`` (plain ints here, the node puts them in the message), as
joint_trajectory_controller (JTC) reports them:

========================  =============  ==============================================
outcome (cause)           goal state     ``error_code``
========================  =============  ==============================================
succeeded                 succeeded      ``SUCCESSFUL``
canceled                  canceled       ``SUCCESSFUL``
replaced (preempted)      aborted        ``INVALID_GOAL``, error_string "preempted: …"
aborted (path tolerance)  aborted        ``PATH_TOLERANCE_VIOLATED``
aborted (goal tolerance)  aborted        ``GOAL_TOLERANCE_VIOLATED``
aborted (anything else)   aborted        ``INVALID_GOAL`` (a stop, a deactivation, …)
refused                   (rejected)     ``INVALID_JOINTS``, ``OLD_HEADER_TIMESTAMP`` or
                                         ``INVALID_GOAL``: only logged and on
                                         ``~/trajectory_status``, a rejected goal has no
                                         result
========================  =============  ==============================================
"""
from __future__ import annotations

from dataclasses import dataclass

from ..reference.trajectory import (
    CAUSE_GOAL,
    CAUSE_JOINTS,
    CAUSE_OLD_STAMP,
    CAUSE_PATH,
    GoalStatus,
    Outcome,
)

# control_msgs/action/FollowJointTrajectory Result constants (Jazzy)
SUCCESSFUL = 0
INVALID_GOAL = -1
INVALID_JOINTS = -2
OLD_HEADER_TIMESTAMP = -3
PATH_TOLERANCE_VIOLATED = -4
GOAL_TOLERANCE_VIOLATED = -5

_CODE_OF_CAUSE = {CAUSE_PATH: PATH_TOLERANCE_VIOLATED, CAUSE_GOAL: GOAL_TOLERANCE_VIOLATED,
                  CAUSE_JOINTS: INVALID_JOINTS, CAUSE_OLD_STAMP: OLD_HEADER_TIMESTAMP}


@dataclass(frozen=True)
class ActionResult:
    """How a goal ends for its action client.

    Attributes
    ----------
    state : ``'succeeded'``, ``'aborted'``, ``'canceled'`` or ``'rejected'``
    error_code : int
        A ``FollowJointTrajectory.Result`` constant.
    error_string : str
    """

    state: str
    error_code: int
    error_string: str


def action_result(status: GoalStatus) -> ActionResult | None:
    """The action's ending of a final status; None for ``ACCEPTED`` (not an ending)."""
    outcome = status.outcome
    if outcome is Outcome.ACCEPTED:
        return None
    if outcome is Outcome.SUCCEEDED:
        return ActionResult('succeeded', SUCCESSFUL, status.reason)
    if outcome is Outcome.CANCELED:
        return ActionResult('canceled', SUCCESSFUL, status.reason)
    if outcome is Outcome.REPLACED:
        return ActionResult('aborted', INVALID_GOAL, f'preempted: {status.reason}')
    code = _CODE_OF_CAUSE.get(status.cause, INVALID_GOAL)
    return ActionResult('rejected' if outcome is Outcome.REFUSED else 'aborted', code,
                        status.reason)
