"""The shipped arms by name: adding one is a model file and one line in :data:`SHIPPED_ARMS`
(docs/architecture.md, "How to add"), plus its parameter file ``config/arms/<name>.yaml`` and
its section of docs/arms.md (test/test_arms_registry.py checks all three for every arm here).
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ShippedArm:
    """One shipped arm.

    Attributes
    ----------
    name : the value of ``arm`` (plant parameter, ``--arm`` of the tools).
    title : the heading of its section in docs/arms.md.
    model_file : its MuJoCo MJCF (or URDF) file in ``anat_control/arms/models/``; None for a
        closed-form model.
    closed_form : ``'<module>.<class>'`` of a closed-form model in this package (an
        :class:`~anat_control.arms.base.ArmModel`); None for a model file.
    """

    name: str
    title: str
    model_file: str | None = None
    closed_form: str | None = None

    def __post_init__(self):
        if (self.model_file is None) == (self.closed_form is None):
            raise TypeError(f'arm {self.name!r}: give a model_file or a closed_form, not both')


# One line per arm. The first is the default arm (the paper's).
SHIPPED_ARMS = (
    ShippedArm('anat3', 'ANAT-3', closed_form='anat3.Anat3Arm'),
    ShippedArm('ur5e', 'UR5e', model_file='ur5e.xml'),
    ShippedArm('panda', 'Panda', model_file='panda.xml'),
)
ARMS = {arm.name: arm for arm in SHIPPED_ARMS}
ARM_NAMES = tuple(ARMS)
DEFAULT_ARM = ARM_NAMES[0]
#: The arms shipped as model files, by the name ``arm:`` takes.
SHIPPED_MODELS = {arm.name: arm.model_file for arm in SHIPPED_ARMS if arm.model_file}


def is_shipped(arm: str) -> bool:
    """Whether ``arm`` names a shipped arm (else it is the path of a model file)."""
    return arm in ARMS


def arm_choices_text() -> str:
    """What ``arm`` takes, for help texts and descriptions."""
    return f'{", ".join(ARM_NAMES)} or the path of a URDF/MJCF file'
