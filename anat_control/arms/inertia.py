"""M(q) of an arm model for a controller's joints: the nominal inertia of ``m_bar_source model``.

The controller knows its joints by name; the model (a URDF or MJCF file, or the URDF text a
ROS arm publishes as ``robot_description``) has joints of its own, in its own order, and may
have more (a gripper's fingers). :class:`ModelInertia` maps the two by name: the controller's
q goes to the model's joints of the same names, the model's other joints stay at the pose the
model starts in (its first keyframe, else zero), and M(q) comes back as the (n, n) block of
the controlled joints, in the controller's order. The law takes its diagonal at every sample
(:class:`~anat_control.laws.TdeLaw`, ``inertia_model``): a nominal inertia for the TDE, not a
computed-torque model.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np

from . import load_arm
from .base import ArmModel

#: What :func:`without_package_meshes` drops: the geometry of a link, which MuJoCo loads
#: but M(q) does not need.
GEOMETRY_TAGS = ('visual', 'collision')
PACKAGE_SCHEME = 'package://'


class ModelInertia:
    """``q -> M(q)`` of ``arm`` for ``joints`` (the controller's, by name).

    Parameters
    ----------
    arm : ArmModel
        The model (an :class:`~anat_control.arms.mujoco_arm.MujocoArm` or ANAT-3).
    joints : sequence of str
        The controlled joints, in the controller's order; each must be a joint of the model.
    source : str
        What the model came from, for the error message.

    Raises
    ------
    ValueError
        Naming the controlled joints that the model lacks and the model's joints.
    """

    def __init__(self, arm: ArmModel, joints, source: str = 'the arm model'):
        joints = list(joints)
        names = list(arm.joint_names)
        missing = [j for j in joints if j not in names]
        if missing:
            raise ValueError(f'{source} has no joint(s) {missing} of the controller (its '
                             f'joints: {names}); joints are mapped by name')
        self.arm = arm
        self.source = source
        self.joints = tuple(joints)
        self.index = np.array([names.index(j) for j in joints], dtype=np.intp)
        # The model's joints the controller does not control stay where the model starts.
        self._pose = np.asarray(arm.q, dtype=float)
        self._whole = len(joints) == len(names) and bool(
            np.all(self.index == np.arange(len(names))))

    @property
    def n_joints(self) -> int:
        return len(self.joints)

    def __call__(self, q) -> np.ndarray:
        """M(q) (n, n) of the controlled joints, q in the controller's order."""
        if self._whole:  # the controller's joints are the model's, in order: no copy
            return self.arm.mass_matrix(q)
        pose = self._pose.copy()
        pose[self.index] = q
        return self.arm.mass_matrix(pose)[np.ix_(self.index, self.index)]


def without_package_meshes(text: str) -> str:
    """URDF text without the visual and collision elements that name a ``package://`` mesh.

    A ``robot_description`` as ROS publishes it points at meshes by ``package://`` URIs,
    which MuJoCo cannot resolve (it would refuse the whole model); M(q) comes from the links'
    ``<inertial>`` elements only, so those elements are dropped. Anything else (an MJCF, a
    URDF without such meshes, text that is not XML: the loader says what is wrong) is
    returned as it is.
    """
    if PACKAGE_SCHEME not in text:
        return text
    try:
        root = ET.fromstring(text)
    except ET.ParseError:
        return text
    if root.tag != 'robot':
        return text
    for link in root.iter('link'):
        for element in [e for e in link if e.tag in GEOMETRY_TAGS]:
            if any(PACKAGE_SCHEME in (mesh.get('filename') or '')
                   for mesh in element.iter('mesh')):
                link.remove(element)
    return ET.tostring(root, encoding='unicode')


def load_model_inertia(joints, model_file: str = '', robot_description: str = '',
                       ) -> ModelInertia | None:
    """The controller's nominal inertia from ``model_file`` (an arm name the plant takes, or
    a URDF/MJCF path, relative paths from the working directory as the plant's ``arm``), else
    from ``robot_description`` (URDF or MJCF text); None when neither is given.

    Raises
    ------
    ValueError
        Naming the parameter, the file, and the loader's reason (or the joints missing).
    """
    if model_file:
        try:
            arm = load_arm(model_file)
        except (ValueError, OSError) as error:
            raise ValueError(f"parameter 'model_file': cannot load the arm model "
                             f'{model_file!r}: {error}') from None
        source = f'model_file {model_file!r}'
    elif robot_description:
        from .mujoco_arm import MujocoArm

        try:
            arm = MujocoArm.from_string(without_package_meshes(robot_description),
                                        name='robot_description')
        except (ValueError, OSError) as error:
            raise ValueError(f"parameter 'robot_description': cannot load the model it "
                             f'holds: {error}') from None
        source = 'robot_description'
    else:
        return None
    try:
        return ModelInertia(arm, joints, source)
    except ValueError as error:
        name = 'model_file' if model_file else 'robot_description'
        raise ValueError(f'parameter {name!r}: {error}') from None
