"""Bag analysis without ROS: a simulated run written as the nodes would, read back aligned."""
import json
import math
import shutil

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from anat_control.analysis.analyze import AnalysisError, trace_from_bag
from anat_control.bag.reader import read_bag
from anat_control.bag.writer import BagWriter
from anat_control.laws import SIGNALS
from anat_control.sim.scenario import get_scenario
from anat_control.sim.simulate import simulate
from anat_control.tools.analyze import main

pytestmark = pytest.mark.unit

STORE = get_typestore(Stores.ROS2_JAZZY)
T = STORE.types
JOINT_STATE = 'sensor_msgs/msg/JointState'
T0_NS = 1_797_000_000 * 10**9  # wall-clock stamps, as a real-time driver sends
JOINTS = ['joint1', 'joint2', 'joint3']
STRING = 'std_msgs/msg/String'
SETTINGS = '/anat_controller/settings'


def joint_state(stamp_ns, names, position, velocity=(), effort=()):
    header = T['std_msgs/msg/Header'](
        stamp=T['builtin_interfaces/msg/Time'](sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9),
        frame_id='')
    message = T[JOINT_STATE](header=header, name=list(names),
                             position=np.asarray(position, dtype=float),
                             velocity=np.asarray(velocity, dtype=float),
                             effort=np.asarray(effort, dtype=float))
    return bytes(STORE.serialize_cdr(message, JOINT_STATE))


def string_message(text):
    return bytes(STORE.serialize_cdr(T[STRING](data=text), STRING))


@pytest.fixture(scope='module')
def run():
    return simulate(get_scenario('paper', duration=6.0))


def write_run(path, trace, unanswered=(), settings=()):
    """The three topics as plant and controller publish them; the driver's order differs.
    ``settings``: ``(JSON text, log time ns)`` of messages on the controller's settings topic.
    """
    order = [2, 0, 1]  # joint3, joint1, joint2, then an extra joint
    names = [JOINTS[i] for i in order] + ['gripper']
    with BagWriter(path) as bag:
        if settings:
            bag.add_topic(SETTINGS, STRING, '')
        for text, log_time_ns in settings:
            bag.write(SETTINGS, string_message(text), log_time_ns)
        for topic in ('/joint_states', '/anat_controller/reference', '/anat_controller/signals'):
            bag.add_topic(topic, JOINT_STATE, '')
        for k, t in enumerate(trace.t):
            stamp = T0_NS + int(round(t * 1e9))
            bag.write('/joint_states', joint_state(
                stamp, names, list(trace.q[k, order]) + [9.0], list(trace.dq[k, order]) + [9.0],
                [0.0] * 4), stamp)
            if k in unanswered:
                continue
            bag.write('/anat_controller/reference', joint_state(
                stamp, JOINTS, trace.q_d[k], trace.dq_d[k], [0.0] * 3), stamp + 1000)
            values = np.concatenate([trace.tau[k], trace.eps[k], trace.sigma[k], trace.S[k],
                                     trace.h_hat[k]])
            bag.write('/anat_controller/signals', joint_state(
                stamp, [f'{s}/{j}' for s in SIGNALS for j in JOINTS], values), stamp + 2000)


@pytest.mark.slow
def test_a_bag_gives_back_the_run(tmp_path, run):
    write_run(tmp_path / 'bag', run, unanswered={7, 8})
    trace = trace_from_bag(tmp_path / 'bag')
    keep = np.setdiff1d(np.arange(len(run)), [7, 8])  # states without an answer drop out
    np.testing.assert_allclose(trace.t, run.t[keep], atol=1e-9)
    for name in ('q', 'dq', 'q_d', 'dq_d', 'tau', 'sigma', 'S'):
        np.testing.assert_array_equal(getattr(trace, name), getattr(run, name)[keep], name)
    assert trace.joint_names == JOINTS
    assert trace.settings['message_counts']['/joint_states'] == len(run)


@pytest.mark.slow
def test_the_command_line_writes_metrics_like_the_simulator(tmp_path, run, capsys):
    write_run(tmp_path / 'bag', run)
    assert main([str(tmp_path / 'bag'), '--out', str(tmp_path / 'out')]) == 0
    printed = capsys.readouterr().out
    assert f'/joint_states {len(run)}' in printed  # counts of each topic read
    data = json.loads((tmp_path / 'out' / 'metrics.json').read_text())
    assert data['ntsosm']['rms_after'] == pytest.approx(
        np.sqrt(np.mean(run.eps[run.t >= 5.0] ** 2, axis=0)).tolist(), rel=0.05)
    assert (tmp_path / 'out' / 'ntsosm_torque.png').exists()


@pytest.mark.slow
def test_a_truncated_bag_is_analysed_up_to_the_cut(tmp_path, run):
    write_run(tmp_path / 'bag', run)
    mcap = next((tmp_path / 'bag').glob('*.mcap'))
    cut = tmp_path / 'cut'
    cut.mkdir()
    data = mcap.read_bytes()
    (cut / mcap.name).write_bytes(data[:int(len(data) * 0.8)])
    shutil.copy(tmp_path / 'bag' / 'metadata.yaml', cut / 'metadata.yaml')
    contents = read_bag(cut)
    assert contents.truncated
    trace = trace_from_bag(contents)
    assert 0.5 * len(run) < len(trace) < len(run)
    np.testing.assert_array_equal(trace.q, run.q[:len(trace)])


def test_missing_topics_and_paths_are_clear_errors(tmp_path, capsys):
    with BagWriter(tmp_path / 'bag') as bag:
        bag.add_topic('/joint_states', JOINT_STATE, '')
        bag.write('/joint_states', joint_state(T0_NS, JOINTS, [0.0] * 3, [0.0] * 3), T0_NS)
    with pytest.raises(AnalysisError, match='/anat_controller/reference'):
        trace_from_bag(tmp_path / 'bag')
    with pytest.raises(SystemExit) as exit_code:
        main([str(tmp_path / 'nowhere'), '--out', str(tmp_path / 'out')])
    assert exit_code.value.code == 2
    assert 'nowhere' in capsys.readouterr().err


def test_recorded_gains_use_the_controllers_encoding(tmp_path):
    """An effort limit of 0 in a parameter file means none (inf), as the node reads it; the
    gains written with the metrics are ones the law accepts."""
    from anat_control.laws import LawSettings
    from anat_control.tools.analyze import controller_gains

    config = tmp_path / 'params.yaml'
    config.write_text('anat_controller:\n  ros__parameters:\n'
                      '    joints: [a, b]\n    effort_limits: [0.0, 12.5]\n    m_bar: 0.2\n')
    gains = controller_gains(config, 'smc')
    assert gains['law'] == 'smc'
    assert gains['effort_limits'] == [float('inf'), 12.5]
    assert gains['m_bar'] == 0.2
    LawSettings.from_dict(gains).arrays(2)  # accepted by the law as it is


# --- settings recorded with the data -------------------------------------------------------
def settings_json(**law_changes):
    """The settings JSON exactly as the controller core produces it."""
    from anat_control.control.core import ControllerCore
    from anat_control.laws import LawSettings

    core = ControllerCore(JOINTS, LawSettings(**law_changes), reference='sinusoid')
    return json.dumps(core.settings())


def write_run_with_settings(path, trace, settings):
    write_run(path / 'bag', trace, settings=settings)
    return path / 'bag'


def test_the_bag_reader_gives_every_string_message(tmp_path):
    texts = [settings_json(), settings_json(lambda1=7.0), '{"not": "settings"}']
    with BagWriter(tmp_path / 'bag') as bag:
        bag.add_topic(SETTINGS, STRING, '')
        for k, text in enumerate(texts):
            bag.write(SETTINGS, string_message(text), T0_NS + k)
    topic = read_bag(tmp_path / 'bag')[SETTINGS]
    assert topic.count == 3
    assert [m.data for m in topic.messages] == texts
    assert topic.log_time_ns.tolist() == [T0_NS, T0_NS + 1, T0_NS + 2]


@pytest.mark.slow
def test_gains_come_from_the_bag_not_the_config(tmp_path, run, capsys):
    text = settings_json(lambda1=7.0, m_bar=[0.1, 0.2, 0.3], effort_limits=[math.inf, 40.0,
                                                                            math.inf])
    bag = write_run_with_settings(tmp_path, run, [(text, T0_NS - 500_000_000)])
    config = tmp_path / 'params.yaml'  # what a stale YAML says: must not be used
    config.write_text('anat_controller:\n  ros__parameters:\n    joints: [joint1, joint2, '
                      'joint3]\n    lambda1: 99.0\n')
    assert main([str(bag), '--out', str(tmp_path / 'out'), '--config', str(config)]) == 0
    printed = capsys.readouterr().out
    assert 'settings from the bag' in printed and 'reference sinusoid' in printed
    assert 'not used for the gains' in printed
    assert 'changed during the run' not in printed
    data = json.loads((tmp_path / 'out' / 'metrics.json').read_text())
    gains = data['ntsosm']['settings']['gains']
    assert gains['lambda1'] == [7.0] * 3
    assert gains['m_bar'] == [0.1, 0.2, 0.3]
    assert gains['effort_limits'] == [None, 40.0, None]  # inf (no limit) as JSON null
    assert data['ntsosm']['settings']['reference']['mode'] == 'sinusoid'
    assert data['settings_source'] == 'bag'
    assert data['settings_changed_during_run'] is False
    (entry,) = data['settings_history']
    assert entry['log_time_ns'] == T0_NS - 500_000_000
    assert entry['time_s'] == pytest.approx(-0.5, abs=1e-5)  # before the first answer
    assert entry['settings'] == json.loads(text)


@pytest.mark.slow
def test_a_gain_changed_during_the_run_is_reported_with_its_time(tmp_path, run, capsys):
    from anat_control.tools.analyze import settings_history

    before, after = settings_json(), settings_json(lambda2=3.5, switching_gain=[2.0, 2.5, 2.0])
    bag = write_run_with_settings(tmp_path, run, [
        (before, T0_NS - 200_000_000), (before, T0_NS + 1_000_000_000),  # re-sent, no change
        (after, T0_NS + 3_000_002_000), ('{broken', T0_NS + 4_000_000_000)])
    history, warnings = settings_history(read_bag(bag))
    assert len(history) == 3
    # a bag read without decoding the settings topic: read again for it, same history
    assert settings_history(read_bag(bag, topics=['/joint_states'])) == (history, warnings)
    assert warnings and 'message 3' in warnings[0] and 'left out' in warnings[0]
    assert [e['changes'] for e in history[:2]] == [{}, {}]
    assert history[2]['changes'] == {'law.lambda2': [[2.0] * 3, [3.5] * 3],
                                     'law.switching_gain': [[2.0] * 3, [2.0, 2.5, 2.0]]}
    assert history[2]['time_s'] == pytest.approx(3.0, abs=1e-9)

    assert main([str(bag), '--out', str(tmp_path / 'out')]) == 0
    printed = capsys.readouterr().out
    assert ('changed during the run at t = 3.000 s: law.lambda2 2 -> 3.5; '
            'law.switching_gain 2 -> [2, 2.5, 2]') in printed
    assert 'in force at the end' in printed
    data = json.loads((tmp_path / 'out' / 'metrics.json').read_text())
    assert data['settings_changed_during_run'] is True
    assert data['ntsosm']['settings']['gains']['lambda2'] == [3.5] * 3
    # the t of the last answer received before each message: the re-sent one came 2 µs
    # before the answer to the state of t = 1.0 s (answers are logged 2 µs after their state)
    assert [e['time_s'] for e in data['settings_history']] == pytest.approx(
        [-0.2, 0.99, 3.0], abs=1e-5)


@pytest.mark.slow
def test_the_recorded_law_labels_the_run(tmp_path, run, capsys):
    bag = write_run_with_settings(tmp_path, run, [(settings_json(law='smc'), T0_NS)])
    assert main([str(bag), '--out', str(tmp_path / 'out'), '--law', 'ntsosm']) == 0
    assert '--law ntsosm ignored: the bag says the controller ran smc' in \
        capsys.readouterr().out
    data = json.loads((tmp_path / 'out' / 'metrics.json').read_text())
    assert 'smc' in data and 'ntsosm' not in data
    assert data['smc']['settings']['gains']['law'] == 'smc'


@pytest.mark.slow
def test_an_old_bag_without_settings_takes_the_config(tmp_path, run, capsys):
    write_run(tmp_path / 'bag', run)
    config = tmp_path / 'params.yaml'
    config.write_text('anat_controller:\n  ros__parameters:\n    joints: [joint1, joint2, '
                      'joint3]\n    lambda1: 6.5\n    effort_limits: [0.0, 30.0, 0.0]\n')
    assert main([str(tmp_path / 'bag'), '--out', str(tmp_path / 'out'),
                 '--config', str(config)]) == 0
    assert f'no settings in the bag ({SETTINGS}): gains from --config {config}' in \
        capsys.readouterr().out
    data = json.loads((tmp_path / 'out' / 'metrics.json').read_text())
    gains = data['ntsosm']['settings']['gains']
    assert gains['lambda1'] == 6.5
    assert gains['effort_limits'] == [None, 30.0, None]  # 0 in the file = none
    assert data['settings_source'] == f'--config {config}'
    assert data['settings_history'] == []


@pytest.mark.slow
def test_settings_the_law_refuses_are_left_out_and_the_config_used(tmp_path, run, capsys):
    broken = json.loads(settings_json())
    broken['law']['lambda1'] = [-1.0, 5.0, 5.0]
    bag = write_run_with_settings(tmp_path, run, [(json.dumps(broken), T0_NS)])
    assert main([str(bag), '--out', str(tmp_path / 'out')]) == 0
    printed = capsys.readouterr().out
    assert 'message 0' in printed and 'lambda1' in printed
    assert 'no settings in the bag' in printed
