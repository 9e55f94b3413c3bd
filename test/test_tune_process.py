"""The parameter file `tune` writes, run by the nodes: plant (the Panda) and controller as
processes over Fast DDS, lockstep, as test_nodes_process.py runs them.

The tune here has the small budget (seconds); the ROS run lasts a few seconds of plant time
and must track as the tuning said: RMS |ε| after 5 s within 2e-3 rad on every joint, the
applied torque below the effort limits, and the very trajectory of the offline run of the
same file.
"""
from __future__ import annotations

import numpy as np
import pytest
from support.processes import EXACT, PERIOD_NS, START_TIMEOUT_S, probed_lockstep_states

from anat_control.configuration import check_parameter_file, controller_reference, offline_run
from anat_control.sim.simulate import simulate
from anat_control.tools import tune

pytestmark = [pytest.mark.dds, pytest.mark.parallel]  # lockstep runs only

DURATION_S = 7.0
SETTLE_S = 5.0
RMS_LIMIT = 2e-3


def test_ros_run_with_the_tuned_panda_file_tracks(nodes, tmp_path):
    out = tmp_path / 'tune'
    assert tune.main(['--arm', 'panda', '--budget', 'small', '--scheduler', 'serial',
                      '--rule-samples', '50', '--out', str(out)]) == 0
    params = out / 'params.yaml'
    values = check_parameter_file(params)['anat_controller']
    joints = values['joints']
    limits = np.asarray(values['effort_limits'], dtype=float)

    controller = nodes.node('controller', 'controller', 'autostart:=true', 'lockstep:=true',
                            'state_qos:=reliable', 'state_timeout_s:=0.0', config=params)
    probe = nodes.probe('probe', '/joint_states:JointState')
    plant = nodes.node('plant', 'plant', 'clock:=lockstep', f'duration_s:={DURATION_S}',
                       'start_subscribers:=2', config=params)
    assert plant.wait_exit(START_TIMEOUT_S + 60) == 0, plant.tail() + controller.tail()
    assert controller.stop() == 0, controller.tail()
    samples = round(DURATION_S * 100)
    k, position, effort = probed_lockstep_states(probe, joints, samples)

    # The ROS run is the offline run of the written file ...
    scenario, settings = offline_run(params, duration=DURATION_S)
    offline = simulate(scenario, settings)
    assert np.max(np.abs(position - offline.q[k])) <= EXACT
    # ... and it tracks: RMS after 5 s against the controller's own reference.
    reference = controller_reference(values, len(joints))
    t = k * PERIOD_NS * 1e-9  # the states' stamps (lockstep: sample k at k periods)
    desired = np.array([reference.evaluate(time)[0] for time in t])
    after = t >= SETTLE_S
    rms = np.sqrt(np.mean((position[after] - desired[after]) ** 2, axis=0))
    assert np.all(rms <= RMS_LIMIT), f'RMS after {SETTLE_S:g} s: {rms}'
    assert np.all(np.max(np.abs(effort), axis=0) < limits), 'an effort limit was reached'
    print(f'ROS run of the tuned file: RMS after {SETTLE_S:g} s {rms.max():.2e} rad (worst '
          f'joint), peak torque {np.max(np.abs(effort) / limits):.2f} of the limit')
