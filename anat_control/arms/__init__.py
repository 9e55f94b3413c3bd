"""Arm models: the interface the plant steps; ANAT-3 in closed form; URDF/MJCF arms in MuJoCo.

One place to add an arm: a model file in ``arms/models/`` (MJCF or URDF) and a line in
:data:`SHIPPED_MODELS`, or a new :class:`~anat_control.arms.base.ArmModel` subclass and a line
in :func:`load_arm`. A user's own URDF or MJCF file is loaded by giving its path.
"""
from __future__ import annotations

from importlib.resources import files
from pathlib import Path

from .base import ArmModel, ArmPerturbation

# Package data (setup.py's package_data), a real directory since the package installs unzipped.
MODELS_DIR = Path(str(files(__name__) / 'models'))
# The arms shipped as model files (MuJoCo MJCF), by the name ``arm:`` takes.
SHIPPED_MODELS = {'ur5e': 'ur5e.xml', 'panda': 'panda.xml'}
ARM_NAMES = ('anat3', *SHIPPED_MODELS)
MODEL_SUFFIXES = ('.urdf', '.xml', '.mjcf')


def model_path(arm: str) -> Path | None:
    """The model file of a shipped arm name or a file path; None for the closed-form anat3."""
    if arm == 'anat3':
        return None
    if arm in SHIPPED_MODELS:
        return MODELS_DIR / SHIPPED_MODELS[arm]
    path = Path(arm).expanduser()
    if path.suffix.lower() not in MODEL_SUFFIXES:
        raise ValueError(f'arm must be one of {list(ARM_NAMES)} or a URDF/MJCF file '
                         f'({", ".join(MODEL_SUFFIXES)}), got {arm!r}')
    if not path.is_file():
        raise ValueError(f'arm model file {str(path)!r} does not exist')
    return path


def load_arm(arm: str = 'anat3', perturbation: ArmPerturbation | None = None,
             max_step: float | None = None) -> ArmModel:
    """Build an arm by name (``anat3``, ``ur5e``, ``panda``) or from a URDF/MJCF file path.

    Parameters
    ----------
    arm : str
        A name of :data:`ARM_NAMES` or a path to a ``.urdf``, ``.xml`` or ``.mjcf`` file.
    perturbation : ArmPerturbation, optional
        Payload and friction added to the nominal model.
    max_step : float, optional
        Largest integration step (s); default: the model's own (0.5 ms for anat3, 1 ms for
        MuJoCo models).

    Raises
    ------
    ValueError
        For an unknown name, a missing file, or a model that cannot be loaded (the message
        names the file and says why).
    """
    path = model_path(arm)
    options = {} if max_step is None else {'max_step': max_step}
    if path is None:
        from .anat3 import Anat3Arm

        return Anat3Arm(perturbation=perturbation, **options)
    from .mujoco_arm import MujocoArm  # MuJoCo only when a model file is used

    return MujocoArm(path, perturbation=perturbation or ArmPerturbation(), **options)


__all__ = ['ARM_NAMES', 'ArmModel', 'ArmPerturbation', 'SHIPPED_MODELS', 'load_arm',
           'model_path']
