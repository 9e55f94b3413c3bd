"""Where the package's data files are: installed package, ament index, or source tree.

``config/`` ships twice when installed: inside the Python package as ``anat_control/config``
(package data, so a plain ``pip install`` finds it through :mod:`importlib.resources`) and in
``share/anat_control/config`` for ROS tools (colcon's ``data_files``). The arm models are
package data of :mod:`anat_control.arms` (``arms/models``).
"""
from __future__ import annotations

from importlib.resources import files
from pathlib import Path

PACKAGE = 'anat_control'
SOURCE_CONFIG = Path(__file__).resolve().parent.parent / 'config'


def package_file(*parts: str) -> Path | None:
    """A file of the installed package (``anat_control/<parts...>``), None if absent.

    The package is installed unzipped (``zip_safe=False``), so its resources are real files
    and their paths can be handed to YAML readers, MuJoCo and Fast DDS.
    """
    resource = files(PACKAGE).joinpath(*parts)
    return Path(str(resource)) if resource.is_file() else None


def config_file(name: str) -> Path:
    """``config/<name>``: package data, else the ament index, else the source tree.

    Parameters
    ----------
    name : str
        Path below ``config/``, e.g. ``'arms/ur5e.yaml'`` or ``'fastdds.xml'``.

    Returns
    -------
    Path
        The first existing candidate; the source tree's path (which may not exist: the
        caller's error then names it) when none does.
    """
    packaged = package_file('config', *name.split('/'))
    if packaged is not None:
        return packaged
    try:
        from ament_index_python.packages import get_package_share_directory

        installed = Path(get_package_share_directory(PACKAGE)) / 'config' / name
        if installed.is_file():
            return installed
    except Exception:  # not installed through colcon / ament: use the source tree
        pass
    return SOURCE_CONFIG / name
