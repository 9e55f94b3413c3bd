"""The trajectory client's logic without rclpy: arguments → goal, status message → outcome.

The messages are the real ``trajectory_msgs`` / ``diagnostic_msgs`` Python types (they need no
rclpy to be built). The client over DDS is test/test_send_trajectory_process.py.
"""
import json
import subprocess
import sys

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
import pytest

from anat_control.reference.trajectory import Outcome, TrajectoryGoal, check_goal
from anat_control.tools import send_trajectory as client
from anat_control.tools.send_trajectory import (
    EXIT_BAD_ARGUMENTS,
    EXIT_FAILED,
    EXIT_SUCCEEDED,
    UsageError,
    build_parser,
    controller_topics,
    default_timeout,
    goal_from_options,
    joints_from_settings,
    main,
    make_token,
    needs_controller_joints,
    status_outcome,
    trajectory_message,
)

pytestmark = pytest.mark.unit

JOINTS = ('joint1', 'joint2', 'joint3')


def options(*argv):
    return build_parser().parse_args(list(argv))


def status(token, outcome, reason='', goal_id='4', with_values=True):
    level = {'accepted': DiagnosticStatus.OK, 'succeeded': DiagnosticStatus.OK,
             'replaced': DiagnosticStatus.WARN}.get(outcome, DiagnosticStatus.ERROR)
    values = [KeyValue(key='goal_id', value=goal_id), KeyValue(key='outcome', value=outcome),
              KeyValue(key='reason', value=reason), KeyValue(key='client_id', value=token)]
    return DiagnosticStatus(level=level, name='anat_controller/trajectory',
                            message=f'{outcome}: {reason}', hardware_id=token,
                            values=values if with_values else [])


# --- arguments → goal ---------------------------------------------------------------------
def test_a_pose_with_joint_names_is_one_point_at_rest():
    goal = goal_from_options(options('--pose', '0.6', '-0.4', '0.5', '--time', '3',
                                     '--joints', 'joint1', 'joint2,joint3'))
    assert goal.joint_names == JOINTS
    assert goal.start_time_ns == 0
    (point,) = goal.points
    assert point.time_from_start == 3.0
    assert point.positions == (0.6, -0.4, 0.5)
    assert point.velocities == point.accelerations == (0.0, 0.0, 0.0)  # ends at rest


def test_a_pose_without_names_takes_the_controllers():
    parsed = options('--pose', '0.1', '0.2', '--time', '2', '--start-at', '12.5')
    assert needs_controller_joints(parsed)
    with pytest.raises(UsageError, match='joint names'):
        goal_from_options(parsed)
    settings = json.dumps({'joints': ['a', 'b'], 'law': {'law': 'ntsosm'}})
    goal = goal_from_options(parsed, joints_from_settings(settings))
    assert goal.joint_names == ('a', 'b')
    assert goal.start_time_ns == 12_500_000_000


@pytest.mark.parametrize('argv, match', [
    (['--pose', '0.1', '0.2', '--joints', 'a', 'b'], '--time'),
    (['--pose', '0.1', '--time', '0', '--joints', 'a'], 'duration'),
    (['--pose', '0.1', '--time', '-1', '--joints', 'a'], 'duration'),
    (['--pose', '0.1', '0.2', '--time', '1', '--joints', 'a'], '2 positions for the 1 joints'),
    (['--pose', 'nan', '--time', '1', '--joints', 'a'], 'not finite'),
    (['--pose', '0.1', '0.2', '--time', '1', '--joints', 'a', 'a'], 'more than once'),
    (['--pose', '0.1', '--time', '1', '--joints', 'a', '--start-at', '-1'], '--start-at'),
    (['--pose', '0.1', '--time', '1', '--joints', 'a', '--timeout', '0'], '--timeout'),
    (['--pose', '0.1', '--time', '1', '--joints', 'a', '--controller', '/'], '--controller'),
])
def test_bad_pose_arguments_say_what_is_wrong(argv, match):
    with pytest.raises(UsageError, match=match):
        goal_from_options(options(*argv))


def test_a_waypoint_file_keeps_its_points_and_gets_the_start_time(tmp_path):
    csv = tmp_path / 'w.csv'
    csv.write_text('time_from_start, a, b, a/velocity, b/velocity\n'
                   '1.0, 0.5, -0.2, 0.1, 0.0\n3.0, 0.0, 0.4, 0.0, 0.0\n')
    goal = goal_from_options(options('--file', str(csv), '--start-at', '2'))
    assert goal.joint_names == ('a', 'b')
    assert [p.time_from_start for p in goal.points] == [1.0, 3.0]
    assert goal.points[0].velocities == (0.1, 0.0)
    assert goal.start_time_ns == 2 * 10**9
    yaml_file = tmp_path / 'w.yaml'
    yaml_file.write_text('joint_names: [a]\npoints:\n  - {time_from_start: 2.0, '
                         'positions: [0.3]}\n')
    assert goal_from_options(options('--file', str(yaml_file))).points[0].positions == (0.3,)


@pytest.mark.parametrize('text, match', [
    ('time_from_start, a\n2.0, 0.1\n1.0, 0.2\n', 'strictly increase'),
    ('time_from_start, a\n1.0, x\n', 'not a number'),
    ('a, b\n1.0, 0.2\n', 'time_from_start'),
])
def test_bad_waypoint_files_are_bad_arguments(tmp_path, text, match):
    path = tmp_path / 'w.csv'
    path.write_text(text)
    with pytest.raises(UsageError, match=match):
        goal_from_options(options('--file', str(path)))


def test_files_that_cannot_be_read_or_combined_options_are_bad_arguments(tmp_path):
    with pytest.raises(UsageError, match='cannot read'):
        goal_from_options(options('--file', str(tmp_path / 'missing.csv')))
    (tmp_path / 'w.txt').write_text('x')
    with pytest.raises(UsageError, match='.csv, .yaml or .yml'):
        goal_from_options(options('--file', str(tmp_path / 'w.txt')))
    with pytest.raises(UsageError, match='--time goes with --pose'):
        goal_from_options(options('--file', str(tmp_path / 'w.txt'), '--time', '1'))
    with pytest.raises(UsageError, match='--joints goes with --pose'):
        goal_from_options(options('--file', str(tmp_path / 'w.txt'), '--joints', 'a'))


def test_main_exits_2_on_bad_arguments_before_any_ros(capsys, tmp_path):
    assert main(['--pose', '0.1', '--joints', 'a']) == EXIT_BAD_ARGUMENTS
    assert '--pose needs --time' in capsys.readouterr().err
    assert main(['--time', '1']) == EXIT_BAD_ARGUMENTS  # neither --pose nor --file (argparse)
    assert main(['--pose', 'one', '--time', '1']) == EXIT_BAD_ARGUMENTS
    assert main(['--file', str(tmp_path / 'nothing.yaml')]) == EXIT_BAD_ARGUMENTS
    assert 'nothing.yaml' in capsys.readouterr().err


@pytest.mark.slow
def test_the_logic_imports_no_rclpy():
    code = ('import sys\n'
            'from anat_control.tools.send_trajectory import main\n'
            "assert main(['--pose', '0.1', '--joints', 'a']) == 2\n"
            "assert 'rclpy' not in sys.modules, 'rclpy imported'\n")
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 0, result.stderr


@pytest.mark.parametrize('text, match', [
    ('not json', 'not JSON'), ('{"law": {}}', 'no list of joint names'),
    ('{"joints": []}', 'no list of joint names'), ('[1, 2]', 'no list of joint names'),
])
def test_settings_without_joint_names_are_refused(text, match):
    with pytest.raises(ValueError, match=match):
        joints_from_settings(text)


def test_controller_topics_live_under_the_node():
    assert controller_topics('/anat_controller') == {
        'trajectory': '/anat_controller/joint_trajectory',
        'status': '/anat_controller/trajectory_status',
        'settings': '/anat_controller/settings',
        'action': '/anat_controller/follow_joint_trajectory', 'node': '/anat_controller'}
    assert controller_topics('arm/ctrl/')['status'] == '/arm/ctrl/trajectory_status'


@pytest.mark.parametrize('status, code, text, outcome, exit_code', [
    (4, 0, 'goal reached', 'succeeded', 0),
    (6, -4, 'joint j2 off', 'aborted', 1),
    (6, -1, 'preempted: replaced by goal 3', 'aborted', 1),
    (5, 0, 'canceled', 'canceled', 1),
])
def test_an_action_result_is_judged_by_its_status(status, code, text, outcome, exit_code):
    result = client.action_outcome(status, code, text)
    assert (result.outcome.value, result.exit_code) == (outcome, exit_code)
    assert text in result.reason
    if code == -4:
        assert 'PATH_TOLERANCE_VIOLATED' in str(result)


def test_the_default_timeout_covers_the_trajectory_and_its_start():
    goal = TrajectoryGoal(('a',), [(1.0, (0.1,)), (4.0, (0.2,))])
    now = 100 * 10**9
    base = client.DISCOVERY_TIMEOUT_S + client.OUTCOME_MARGIN_S
    assert default_timeout(goal, now) == pytest.approx(base + 4.0)
    later = TrajectoryGoal(('a',), goal.points, start_time_ns=now + 3 * 10**9)
    assert default_timeout(later, now) == pytest.approx(base + 7.0)
    past = TrajectoryGoal(('a',), goal.points, start_time_ns=now - 3 * 10**9)
    assert default_timeout(past, now) == pytest.approx(base + 4.0)


# --- goal → message -----------------------------------------------------------------------
def test_the_message_carries_the_goal_and_the_token():
    goal = TrajectoryGoal(JOINTS, [(0.5, (0.1, 0.2, 0.3)),
                                   (2.25, (0.0, 0.1, 0.2), (0.0, 0.0, 0.0), (1.0, 2.0, 3.0))],
                          start_time_ns=1_797_000_000_123_456_789)
    token = make_token()
    message = trajectory_message(goal, token)
    assert message.header.frame_id == token
    assert (message.header.stamp.sec, message.header.stamp.nanosec) == (1_797_000_000,
                                                                        123_456_789)
    assert list(message.joint_names) == list(JOINTS)
    first, second = message.points
    assert (first.time_from_start.sec, first.time_from_start.nanosec) == (0, 500_000_000)
    assert (second.time_from_start.sec, second.time_from_start.nanosec) == (2, 250_000_000)
    assert list(first.positions) == [0.1, 0.2, 0.3]
    assert len(first.velocities) == len(first.accelerations) == 0  # "not given"
    assert list(second.accelerations) == [1.0, 2.0, 3.0]
    # and back, as the controller node reads it: the same goal
    again = TrajectoryGoal(
        tuple(message.joint_names),
        [(p.time_from_start.sec + p.time_from_start.nanosec * 1e-9, list(p.positions),
          list(p.velocities), list(p.accelerations)) for p in message.points],
        message.header.stamp.sec * 10**9 + message.header.stamp.nanosec)
    check_goal(again)
    assert again == goal


def test_tokens_are_unique():
    assert len({make_token() for _ in range(100)}) == 100


# --- status → outcome ---------------------------------------------------------------------
def test_only_the_status_of_its_own_goal_counts():
    token = make_token()
    assert status_outcome(status('someone-else', 'succeeded'), token) is None
    assert status_outcome(status('', 'succeeded'), token) is None
    accepted = status_outcome(status(token, 'accepted'), token)
    assert accepted.outcome is Outcome.ACCEPTED and not accepted.final


@pytest.mark.parametrize('outcome, code', [
    ('succeeded', EXIT_SUCCEEDED), ('aborted', EXIT_FAILED), ('refused', EXIT_FAILED),
    ('replaced', EXIT_FAILED)])
def test_final_outcomes_give_the_exit_status_and_the_reason(outcome, code):
    token = 'tok'
    reason = 'joint(s) [\'gripper\'] are not controlled: a reason with: colons'
    result = status_outcome(status(token, outcome, reason, goal_id='7'), token)
    assert result.final and result.exit_code == code
    assert result.reason == reason
    assert str(result) == f'{outcome} (goal 7): {reason}'


def test_a_status_without_values_is_read_from_its_message():
    result = status_outcome(status('tok', 'aborted', 'path tolerance: joint2 |e| = 0.2',
                                   with_values=False), 'tok')
    assert result.outcome is Outcome.ABORTED
    assert result.reason == 'path tolerance: joint2 |e| = 0.2'
    assert status_outcome(status('tok', 'succeeded', with_values=False), 'tok').reason == ''


def test_an_unknown_outcome_of_its_goal_is_an_error():
    with pytest.raises(ValueError, match="unknown outcome 'exploded'"):
        status_outcome(status('tok', 'exploded'), 'tok')
