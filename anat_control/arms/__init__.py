"""Arm models: the interface the plant steps; ANAT-3 in closed form; URDF/MJCF arms in MuJoCo.

One place to add an arm: a model file in ``arms/models/`` (MJCF or URDF), or a new
:class:`~anat_control.arms.base.ArmModel` subclass, and a line in
:data:`.registry.SHIPPED_ARMS` (with its parameter file and docs section). A user's own URDF
or MJCF file is loaded by giving its path.
"""
from __future__ import annotations

from importlib import import_module
from importlib.resources import files
from pathlib import Path

from .base import ArmModel, ArmPerturbation
from .registry import ARM_NAMES, ARMS, DEFAULT_ARM, SHIPPED_ARMS, SHIPPED_MODELS, is_shipped

# Package data (setup.py's package_data), a real directory since the package installs unzipped.
MODELS_DIR = Path(str(files(__name__) / 'models'))
MODEL_SUFFIXES = ('.urdf', '.xml', '.mjcf')


def model_path(arm: str) -> Path | None:
    """The model file of a shipped arm name or a file path; None for a closed-form model."""
    if arm in ARMS and ARMS[arm].closed_form is not None:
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


def load_arm(arm: str = DEFAULT_ARM, perturbation: ArmPerturbation | None = None,
             max_step: float | None = None) -> ArmModel:
    """Build an arm by name (:data:`ARM_NAMES`) or from a URDF/MJCF file path.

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
    if path is None:  # a closed-form model: its class, imported when used
        module, name = ARMS[arm].closed_form.rsplit('.', 1)
        return getattr(import_module(f'.{module}', __name__), name)(
            perturbation=perturbation, **options)
    from .mujoco_arm import MujocoArm  # MuJoCo only when a model file is used

    return MujocoArm(path, perturbation=perturbation or ArmPerturbation(), **options)


__all__ = ['ARMS', 'ARM_NAMES', 'ArmModel', 'ArmPerturbation', 'DEFAULT_ARM', 'SHIPPED_ARMS',
           'SHIPPED_MODELS', 'is_shipped', 'load_arm', 'model_path']
