"""M̄ from the arm's model (m_bar_source model) in the controller: the model from model_file
or robot_description, its joints mapped by name to the controller's, and the refusals (no
model, a model that cannot be loaded, a joint the model lacks), without ROS."""
from __future__ import annotations

import numpy as np
import pytest
from support.user_arm import TWO_LINK_URDF

from anat_control.arms import MODELS_DIR, load_arm
from anat_control.arms.inertia import ModelInertia, load_model_inertia, without_package_meshes
from anat_control.configuration import (
    arm_file,
    controller_inertia_model,
    controller_law_settings,
)
from anat_control.configuration.files import check_parameter_file
from anat_control.control.core import ControllerCore

pytestmark = pytest.mark.unit

UR5E = ['shoulder_pan_joint', 'shoulder_lift_joint', 'elbow_joint', 'wrist_1_joint',
        'wrist_2_joint', 'wrist_3_joint']
POSE = np.array([0.1, -1.3, 1.5, -1.87, -1.47, -0.1])


@pytest.mark.slow
def test_the_controllers_joints_are_found_in_the_model_by_name():
    arm = load_arm('ur5e')
    whole = arm.mass_matrix(POSE)
    same = ModelInertia(arm, UR5E)
    np.testing.assert_array_equal(same(POSE), whole)
    # three joints, in another order: the block of those joints, in the controller's order;
    # the model's other joints at the pose the model starts in
    picked = ['wrist_3_joint', 'elbow_joint', 'shoulder_lift_joint']
    index = [UR5E.index(j) for j in picked]
    some = ModelInertia(arm, picked)
    full = arm.q
    full[index] = POSE[index]
    np.testing.assert_allclose(some(POSE[index]),
                               arm.mass_matrix(full)[np.ix_(index, index)], rtol=0, atol=0)
    with pytest.raises(ValueError, match=r"no joint\(s\) \['gripper'\].*mapped by name"):
        ModelInertia(arm, [*UR5E, 'gripper'])


def test_model_file_takes_a_shipped_name_or_a_path_and_robot_description_the_urdf_text():
    by_name = controller_inertia_model({'m_bar_source': 'model', 'model_file': 'ur5e'}, UR5E)
    by_path = controller_inertia_model({'model_file': str(MODELS_DIR / 'ur5e.xml')}, UR5E)
    np.testing.assert_array_equal(by_name(POSE), by_path(POSE))
    assert by_name.source == "model_file 'ur5e'"
    described = controller_inertia_model({'m_bar_source': 'model',
                                          'robot_description': TWO_LINK_URDF},
                                         ['elbow', 'shoulder'])
    assert described.source == 'robot_description'
    m = described(np.array([0.3, 0.0]))
    assert m.shape == (2, 2) and m[1, 1] > m[0, 0] > 0  # the shoulder carries both links
    # model_file wins over robot_description
    both = controller_inertia_model({'model_file': 'ur5e', 'robot_description': TWO_LINK_URDF},
                                    UR5E)
    assert both.source == "model_file 'ur5e'"
    # constant M̄ and no model: nothing to load
    assert controller_inertia_model({}, UR5E) is None


def test_package_meshes_of_a_robot_description_are_dropped():
    """As ROS publishes it: meshes behind package:// URIs, which MuJoCo cannot resolve; M(q)
    needs the inertials only."""
    mesh = ('<visual><geometry><mesh filename="package://arm/meshes/upper.dae"/></geometry>'
            '</visual><collision><geometry><mesh filename="package://arm/meshes/upper.stl"/>'
            '</geometry></collision>')
    text = TWO_LINK_URDF.replace('<link name="upper">', '<link name="upper">' + mesh)
    with pytest.raises(ValueError, match='package://'):
        load_arm_text(text)
    assert 'package://' not in without_package_meshes(text)
    with_meshes = load_model_inertia(['shoulder', 'elbow'], robot_description=text)
    plain = load_model_inertia(['shoulder', 'elbow'], robot_description=TWO_LINK_URDF)
    q = np.array([0.2, -0.4])
    np.testing.assert_array_equal(with_meshes(q), plain(q))
    assert without_package_meshes(TWO_LINK_URDF) == TWO_LINK_URDF


def load_arm_text(text):
    from anat_control.arms.mujoco_arm import MujocoArm

    return MujocoArm.from_string(text)


def test_the_refusals_name_the_parameter_the_file_and_why(tmp_path):
    with pytest.raises(ValueError, match="parameter 'm_bar_source' is model, but no arm model "
                                         "is given: set 'model_file'"):
        controller_inertia_model({'m_bar_source': 'model'}, UR5E)
    missing = tmp_path / 'missing.urdf'
    with pytest.raises(ValueError, match=f"parameter 'model_file': cannot load the arm model "
                                         f"'{missing}': .*does not exist"):
        controller_inertia_model({'m_bar_source': 'model', 'model_file': str(missing)}, UR5E)
    broken = tmp_path / 'broken.urdf'
    broken.write_text('<robot name="x"><link name="a"/>')
    with pytest.raises(ValueError, match=f"parameter 'model_file': cannot load the arm model "
                                         f"'{broken}': .*not an XML file"):
        controller_inertia_model({'model_file': str(broken)}, UR5E)
    with pytest.raises(ValueError, match="parameter 'robot_description': cannot load the "
                                         'model it holds: .*not an XML file'):
        controller_inertia_model({'robot_description': '<robot name='}, UR5E)
    with pytest.raises(ValueError, match="parameter 'model_file': model_file 'ur5e' has no "
                                         r"joint\(s\) \['joint1'\]"):
        controller_inertia_model({'model_file': 'ur5e'}, [*UR5E[:5], 'joint1'])


@pytest.mark.slow
def test_the_core_takes_mbar_from_the_model_and_refuses_model_without_one():
    values = check_parameter_file(arm_file('ur5e'))['anat_controller']
    settings = controller_law_settings({**values, 'm_bar_source': 'model',
                                        'm_bar_model_scale': 0.4}, 6)
    with pytest.raises(ValueError, match="m_bar_source model needs the arm's model.*"
                                         "'model_file', 'robot_description'"):
        ControllerCore(UR5E, settings, 'hold')
    constant = ControllerCore(UR5E, settings.replace(m_bar_source='constant'), 'hold')
    with pytest.raises(ValueError, match="m_bar_source model needs the arm's model"):
        constant.configure(settings)  # at run time: refused, nothing changed
    assert constant.law_settings.m_bar_source == 'constant'
    model = controller_inertia_model({'model_file': 'ur5e'}, UR5E)
    core = ControllerCore(UR5E, settings, 'hold', inertia_model=model)
    assert core.settings()['inertia_model'] == "model_file 'ur5e'"
    gravity = load_arm('ur5e').gravity(POSE)
    core.on_state(0, UR5E, POSE, np.zeros(6), gravity, wall_time_s=0.0)
    core.on_state(10_000_000, UR5E, POSE, np.zeros(6), gravity, wall_time_s=0.01)
    np.testing.assert_allclose(core.law.m_bar, 0.4 * np.diagonal(model(POSE)), rtol=1e-12)
    # switching at run time between constant and model works once a model is there
    core.configure(settings.replace(m_bar_source='constant'))
    core.configure(settings)
