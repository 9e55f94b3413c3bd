"""Topic and node names, in one place: the nodes, bringup, the recorder and the analysis use
these.

The node-side names are relative (``joint_states``, ``effort_controller/commands``) or private
(``~/reference``), as a ros2_control driver's are, so that a namespace or a remapping moves
them all; the absolute names are what they resolve to with no namespace and the default node
names, which is what the recorder records and the analysis reads.
"""
from __future__ import annotations

# Node names (the controller's private topics live under its name).
PLANT_NODE = 'plant'
CONTROLLER_NODE = 'anat_controller'
RECORDER_NODE = 'recorder'

# As the nodes create them.
JOINT_STATES = 'joint_states'                  # sensor_msgs/JointState, plant -> controller
EFFORT_COMMANDS = 'effort_controller/commands'  # std_msgs/Float64MultiArray, one per joint
CLOCK = '/clock'                               # rosgraph_msgs/Clock, lockstep plant only
REFERENCE = '~/reference'                      # sensor_msgs/JointState: q_d, q̇_d, q̈_d
SIGNALS = '~/signals'                          # sensor_msgs/JointState: τ, ε, σ, S, Ĥ
# trajectory_msgs/JointTrajectory in, reliable depth 10: the goals (JTC's topic name)
JOINT_TRAJECTORY = '~/joint_trajectory'
# diagnostic_msgs/DiagnosticStatus, reliable volatile depth 100: one per goal outcome
TRAJECTORY_STATUS = '~/trajectory_status'
# control_msgs/JointTrajectoryControllerState (JTC's), per answered state: reference, feedback,
# error, output
CONTROLLER_STATE = '~/controller_state'
# control_msgs/action/FollowJointTrajectory: JTC's action (what MoveIt sends goals to)
FOLLOW_JOINT_TRAJECTORY = '~/follow_joint_trajectory'
# control_msgs/srv/QueryTrajectoryState: the desired state of the running trajectory at a time
QUERY_STATE = '~/query_state'
# std_msgs/String, reliable transient-local depth 1: JSON of the effective settings (latched)
SETTINGS = '~/settings'
# diagnostic_msgs/DiagnosticArray, 1 Hz, from the controller and the plant (ROS's global topic)
DIAGNOSTICS = '/diagnostics'
#: DiagnosticStatus.name of the trajectory outcomes.
TRAJECTORY_STATUS_NAME = f'{CONTROLLER_NODE}/trajectory'


def absolute(topic: str, node: str = CONTROLLER_NODE) -> str:
    """The name ``topic`` resolves to in the root namespace (``~`` = the node ``node``)."""
    if topic.startswith('~/'):
        return f'/{node}/{topic[2:]}'
    return topic if topic.startswith('/') else '/' + topic


JOINT_STATES_TOPIC = absolute(JOINT_STATES)
EFFORT_COMMANDS_TOPIC = absolute(EFFORT_COMMANDS)
CLOCK_TOPIC = CLOCK
REFERENCE_TOPIC = absolute(REFERENCE)
SIGNALS_TOPIC = absolute(SIGNALS)
JOINT_TRAJECTORY_TOPIC = absolute(JOINT_TRAJECTORY)
TRAJECTORY_STATUS_TOPIC = absolute(TRAJECTORY_STATUS)
CONTROLLER_STATE_TOPIC = absolute(CONTROLLER_STATE)
FOLLOW_JOINT_TRAJECTORY_ACTION = absolute(FOLLOW_JOINT_TRAJECTORY)
QUERY_STATE_SERVICE = absolute(QUERY_STATE)
SETTINGS_TOPIC = absolute(SETTINGS)
DIAGNOSTICS_TOPIC = DIAGNOSTICS

# What the controller publishes at every state (bringup waits until the recorder listens to
# all of them; the latched settings reach a recorder that subscribes later too).
CONTROLLER_TOPICS = (EFFORT_COMMANDS_TOPIC, REFERENCE_TOPIC, SIGNALS_TOPIC)
# The recorder's default topic list: everything the analysis needs, /clock, the controller's
# settings (the gains actually used), the outcomes of the trajectories and /diagnostics.
# ~/controller_state repeats ~/reference, ~/signals and the states, so it is not recorded by
# default.
RECORDED_TOPICS = (JOINT_STATES_TOPIC, EFFORT_COMMANDS_TOPIC, CLOCK_TOPIC, REFERENCE_TOPIC,
                   SIGNALS_TOPIC, SETTINGS_TOPIC, TRAJECTORY_STATUS_TOPIC, DIAGNOSTICS_TOPIC)
