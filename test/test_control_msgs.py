"""The control_msgs the controller speaks have the type hashes of ROS 2 Jazzy's control_msgs.

A ROS 2 node matches a topic, service or action only with the same type hash (RIHS01: a
SHA-256 of the type's package, name and every field's name and type, nested types included).
The pip venv builds its own control_msgs (scripts/control_msgs.sh, from interfaces/); MoveIt,
rqt or a ROS install speak Jazzy's (control_msgs 5.8.0). Here the Jazzy field lists, written
out below independently of interfaces/control_msgs, are hashed with rosidl's own generator,
and the hashes compared with the ones of the types actually imported: those in the installed
type descriptions and the one a live publisher announces over DDS. A definition in
interfaces/ that drifts from Jazzy's fails here.
"""
from __future__ import annotations

import json
from pathlib import Path
import sys

import pytest

pytest.importorskip('control_msgs')

from rosidl_adapter.action import convert_action_to_idl  # noqa: E402
from rosidl_adapter.msg import convert_msg_to_idl  # noqa: E402
from rosidl_adapter.srv import convert_srv_to_idl  # noqa: E402
from rosidl_generator_type_description import generate_type_hash  # noqa: E402

# Jazzy's control_msgs 5.8.0, fields in order (comments left out: they are not hashed).
JAZZY = {
    'msg/JointTolerance.msg': """
string name
float64 position
float64 velocity
float64 acceleration
""",
    'msg/JointComponentTolerance.msg': """
uint16 X_AXIS=1
uint16 Y_AXIS=2
uint16 Z_AXIS=3
uint16 TRANSLATION=4
uint16 ROTATION=5
string joint_name
uint16 component
float64 position
float64 velocity
float64 acceleration
""",
    'msg/JointTrajectoryControllerState.msg': """
std_msgs/Header header
string[] joint_names
trajectory_msgs/JointTrajectoryPoint reference
trajectory_msgs/JointTrajectoryPoint feedback
trajectory_msgs/JointTrajectoryPoint error
trajectory_msgs/JointTrajectoryPoint output
string[] multi_dof_joint_names
trajectory_msgs/MultiDOFJointTrajectoryPoint multi_dof_reference
trajectory_msgs/MultiDOFJointTrajectoryPoint multi_dof_feedback
trajectory_msgs/MultiDOFJointTrajectoryPoint multi_dof_error
trajectory_msgs/MultiDOFJointTrajectoryPoint multi_dof_output
float64 speed_scaling_factor
""",
    'action/FollowJointTrajectory.action': """
trajectory_msgs/JointTrajectory trajectory
trajectory_msgs/MultiDOFJointTrajectory multi_dof_trajectory
JointTolerance[] path_tolerance
JointComponentTolerance[] component_path_tolerance
JointTolerance[] goal_tolerance
JointComponentTolerance[] component_goal_tolerance
builtin_interfaces/Duration goal_time_tolerance
---
int32 error_code
int32 SUCCESSFUL = 0
int32 INVALID_GOAL = -1
int32 INVALID_JOINTS = -2
int32 OLD_HEADER_TIMESTAMP = -3
int32 PATH_TOLERANCE_VIOLATED = -4
int32 GOAL_TOLERANCE_VIOLATED = -5
string error_string
---
std_msgs/Header header
string[] joint_names
trajectory_msgs/JointTrajectoryPoint desired
trajectory_msgs/JointTrajectoryPoint actual
trajectory_msgs/JointTrajectoryPoint error
string[] multi_dof_joint_names
trajectory_msgs/MultiDOFJointTrajectoryPoint multi_dof_desired
trajectory_msgs/MultiDOFJointTrajectoryPoint multi_dof_actual
trajectory_msgs/MultiDOFJointTrajectoryPoint multi_dof_error
""",
    'srv/QueryTrajectoryState.srv': """
builtin_interfaces/Time time
---
bool success
string message
string[] name
float64[] position
float64[] velocity
float64[] acceleration
""",
}
DEPENDENCIES = ('action_msgs', 'builtin_interfaces', 'geometry_msgs', 'service_msgs',
                'std_msgs', 'trajectory_msgs', 'unique_identifier_msgs')
CONVERT = {'.msg': convert_msg_to_idl, '.srv': convert_srv_to_idl,
           '.action': convert_action_to_idl}


def _share(package: str) -> Path:
    from ament_index_python.packages import get_package_share_directory
    return Path(get_package_share_directory(package))


@pytest.fixture(scope='module')
def jazzy_hashes(tmp_path_factory) -> dict:
    """{type name: RIHS01 hash} of every type (and sub-type) of the Jazzy definitions."""
    root = tmp_path_factory.mktemp('jazzy')
    package = root / 'control_msgs'
    idl_tuples = []
    for relative, text in JAZZY.items():
        source = package / relative
        source.parent.mkdir(parents=True, exist_ok=True)
        source.write_text(text.lstrip())
        idl = CONVERT[source.suffix](package, 'control_msgs', Path(relative),
                                     root / 'idl' / Path(relative).parent)
        idl_tuples.append(f'{root / "idl"}:{Path(idl).relative_to(root / "idl")}')
    arguments = root / 'arguments.json'
    arguments.write_text(json.dumps({
        'package_name': 'control_msgs', 'output_dir': str(root / 'out'),
        'idl_tuples': idl_tuples,
        'include_paths': [f'{name}:{_share(name)}' for name in DEPENDENCIES]}))
    hashes = {}
    for generated in generate_type_hash(str(arguments)):
        for entry in json.loads(Path(generated).read_text())['type_hashes']:
            hashes[entry['type_name']] = entry['hash_string']
    return hashes


@pytest.mark.unit
@pytest.mark.slow
def test_installed_type_descriptions_have_the_jazzy_hashes(jazzy_hashes):
    share = _share('control_msgs')
    installed = {}
    for path in share.glob('*/*.json'):
        for entry in json.loads(path.read_text())['type_hashes']:
            installed[entry['type_name']] = entry['hash_string']
    for name in ('control_msgs/msg/JointTolerance', 'control_msgs/msg/JointComponentTolerance',
                 'control_msgs/msg/JointTrajectoryControllerState',
                 'control_msgs/action/FollowJointTrajectory',
                 'control_msgs/action/FollowJointTrajectory_Goal',
                 'control_msgs/action/FollowJointTrajectory_Result',
                 'control_msgs/action/FollowJointTrajectory_Feedback',
                 'control_msgs/action/FollowJointTrajectory_FeedbackMessage',
                 'control_msgs/srv/QueryTrajectoryState'):
        assert name in jazzy_hashes, name
        assert installed.get(name) == jazzy_hashes[name], name


@pytest.mark.dds
@pytest.mark.parallel
def test_a_publisher_announces_the_jazzy_hash(jazzy_hashes):
    """The hash the built C type support gives DDS (what a ROS install's node compares)."""
    from control_msgs.msg import JointTrajectoryControllerState
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node('type_hash_probe', context=context)
        node.create_publisher(JointTrajectoryControllerState, '/type_hash_probe', 1)
        (info,) = node.get_publishers_info_by_topic('/type_hash_probe')
        announced = str(info.topic_type_hash)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    assert announced == jazzy_hashes['control_msgs/msg/JointTrajectoryControllerState'], (
        announced, sys.prefix)


@pytest.mark.unit
@pytest.mark.slow
def test_a_bag_writer_stores_the_jazzy_hash(jazzy_hashes):
    """rosbags ships no control_msgs: the writer takes the installed definition (the schema a
    bag of ~/controller_state carries) and gives the Jazzy type hash."""
    from anat_control.bag.writer import message_definition

    name = 'control_msgs/msg/JointTrajectoryControllerState'
    msgdef, type_hash = message_definition(name)
    assert type_hash == jazzy_hashes[name]
    assert 'float64 speed_scaling_factor' in msgdef
    assert 'MSG: trajectory_msgs/MultiDOFJointTrajectoryPoint' in msgdef
