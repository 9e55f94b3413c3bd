"""An arm that is not its model, through the nodes: a lockstep plant one sample late and a
controller whose M̄ is six times too large on a wrist, as separate processes over Fast DDS.

The controller takes the torque that acted from the effort the plant reports
(``tde_torque: measured``), predicts the state one sample ahead and runs the supervisor; the
run must be the offline run of the same settings (lockstep stays exact with a delay), the
supervisor must lower the wrist's M̄ within 0.5 s and say so in its log, and the arm must
track. And M̄ taken from the arm's model file at every state (``m_bar_source: model``): the
nodes' run is the offline run of the same settings.
"""
from __future__ import annotations

import numpy as np
import pytest
from support.processes import EXACT, START_TIMEOUT_S, probed_lockstep_states, wait_until

from anat_control.arms import MODELS_DIR
from anat_control.configuration import arm_file, controller_reference, offline_run
from anat_control.configuration.files import check_parameter_file
from anat_control.sim.simulate import simulate

pytestmark = [pytest.mark.dds, pytest.mark.parallel]  # lockstep runs only

DURATION_S = 6.0
SETTLE_S = 5.0
RATE_HZ = 100.0
WRIST = 5  # wrist_3_joint


def test_a_late_plant_and_a_wrong_wrist_mbar_run_as_offline_and_are_settled(nodes):
    params = arm_file('ur5e')
    values = check_parameter_file(params)['anat_controller']
    joints = values['joints']
    m_bar = np.array(values['m_bar'], dtype=float)
    m_bar[WRIST] *= 6.0
    options = {'tde_torque': 'measured', 'command_delay_samples': 1,
               'delay_compensation': 'predict', 'supervisor': 'adapt'}
    controller = nodes.node(
        'controller', 'controller', 'lockstep:=true', 'state_qos:=reliable',
        'state_timeout_s:=0.0', f'm_bar:={m_bar.tolist()}',
        *(f'{name}:={value}' for name, value in options.items()), config=params)
    probe = nodes.probe('probe', '/joint_states:JointState')
    plant = nodes.node('plant', 'plant', 'clock:=lockstep', f'duration_s:={DURATION_S}',
                       'start_subscribers:=2', 'actuation_delay_samples:=1', config=params)
    assert plant.wait_exit(START_TIMEOUT_S + 60) == 0, plant.tail() + controller.tail()
    assert controller.stop() == 0, controller.tail()
    samples = round(DURATION_S * RATE_HZ)
    k, position, _ = probed_lockstep_states(probe, joints, samples)

    scenario, settings = offline_run(params, duration=DURATION_S)
    offline = simulate(scenario.replace(delay_samples=1),
                       settings.replace(m_bar=m_bar.tolist(), **options))
    assert np.max(np.abs(position - offline.q[k])) <= EXACT
    events = offline.settings['supervisor']['events']
    wrist = [e for e in events if e['joint'] == joints[WRIST]]
    assert wrist and wrist[0]['t'] <= 0.5, events
    assert f'supervisor: {joints[WRIST]}' in controller.text(), controller.tail()

    reference = controller_reference(values, len(joints))
    t = k / RATE_HZ
    desired = np.array([reference.evaluate(time)[0] for time in t])
    after = t >= SETTLE_S
    rms = np.sqrt(np.mean((position[after] - desired[after]) ** 2, axis=0))
    assert np.all(rms <= 2e-3), f'RMS after {SETTLE_S:g} s: {rms}'


def test_mbar_from_the_model_file_runs_as_offline(nodes):
    """m_bar_source model with the controller's model_file (the UR5e's MJCF by its path):
    M̄(q) = s · diag(M(q)) at every state, the very arithmetic of the offline loop."""
    params = arm_file('ur5e')
    values = check_parameter_file(params)['anat_controller']
    duration = 3.0
    options = {'m_bar_source': 'model', 'm_bar_model_scale': 0.3}
    controller = nodes.node(
        'controller', 'controller', 'lockstep:=true', 'state_qos:=reliable',
        'state_timeout_s:=0.0', f"model_file:={MODELS_DIR / 'ur5e.xml'}",
        *(f'{name}:={value}' for name, value in options.items()), config=params)
    probe = nodes.probe('probe', '/joint_states:JointState')
    plant = nodes.node('plant', 'plant', 'clock:=lockstep', f'duration_s:={duration}',
                       'start_subscribers:=2', config=params)
    assert plant.wait_exit(START_TIMEOUT_S + 60) == 0, plant.tail() + controller.tail()
    assert controller.stop() == 0, controller.tail()
    k, position, _ = probed_lockstep_states(probe, values['joints'], round(duration * RATE_HZ))

    scenario, settings = offline_run(params, duration=duration)
    offline = simulate(scenario, settings.replace(**options))
    constant = simulate(scenario, settings)
    assert np.max(np.abs(position - offline.q[k])) <= EXACT
    # and M̄ did come from the model: the run differs from the file's constant M̄
    assert np.max(np.abs(offline.q - constant.q)) > 1e3 * EXACT


def test_a_supervisor_stop_stops_the_controller_and_says_why(nodes):
    """When lowering M̄ is not allowed (floor = the configured M̄) the supervisor asks for a
    stop: the node sends the configured zero command, says why, refuses the states that
    follow and goes on running (it exits cleanly when stopped)."""
    params = arm_file('ur5e')
    values = check_parameter_file(params)['anat_controller']
    m_bar = np.array(values['m_bar'], dtype=float)
    m_bar[WRIST] *= 6.0
    controller = nodes.node(
        'controller', 'controller', 'lockstep:=true', 'state_qos:=reliable',
        'state_timeout_s:=0.0', f'm_bar:={m_bar.tolist()}', 'supervisor:=adapt',
        'supervisor_min_scale:=1.0', config=params)
    probe = nodes.probe('probe', '/joint_states:JointState',
                        '/effort_controller/commands:Float64MultiArray')
    # the plant waits for the probe's state subscription, not for its command one: the stop
    # comes within 0.5 s of plant time (a fraction of a second of wall time in lockstep), so
    # without this wait the probe can be matched to the controller's commands only after the
    # last one (seen in CI: no command at all)
    wait_until(lambda: probe.matched('/effort_controller/commands'), START_TIMEOUT_S,
               "the probe matched to the controller's commands", watch=[controller, probe.proc])
    plant = nodes.node('plant', 'plant', 'clock:=lockstep', 'duration_s:=3.0',
                       'start_subscribers:=2', config=params)
    wait_until(lambda: 'stopped commanding' in controller.text(), START_TIMEOUT_S + 60,
               'the supervisor stop', watch=[controller, plant])
    wait_until(lambda: 'state refused' in controller.text(), 10.0,
               'a state refused after the stop', watch=[controller, plant])
    assert controller.alive(), controller.tail()
    assert plant.alive()  # lockstep: waiting for an answer that does not come
    assert plant.stop() == 0
    assert controller.stop() == 0, controller.tail()
    line = next(text for text in controller.text().splitlines()
                if 'stopped commanding' in text)
    wrist = values['joints'][WRIST]  # named, not numbered
    assert f'supervisor: {wrist}: TDE gain' in line and 'at the smallest M̄' in line, line
    commands = probe.messages('/effort_controller/commands')
    assert commands and commands[-1]['data'] == [0.0] * len(values['joints'])
    states = probe.messages('/joint_states')
    assert states[-1]['stamp'] < 0.5e9  # stopped within 0.5 s of plant time
