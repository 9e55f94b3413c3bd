"""A copy of the package's sources, as colcon or pip would build them (the colcon and wheel
tests)."""
from __future__ import annotations

from pathlib import Path
import shutil

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = 'anat_control'
#: What a build of the package reads: no build/, install/, caches or tests.
SOURCES = ('package.xml', 'setup.py', 'setup.cfg', 'resource', 'anat_control', 'config')


def copy_package(destination: Path) -> None:
    """The package's :data:`SOURCES` copied into ``destination`` (made here), without
    bytecode, numba caches or egg-info."""
    destination.mkdir(parents=True)
    ignore = shutil.ignore_patterns('__pycache__', '*.pyc', '*.nbi', '*.nbc', '*.egg-info')
    for name in SOURCES:
        source = ROOT / name
        if source.is_dir():
            shutil.copytree(source, destination / name, ignore=ignore)
        else:
            shutil.copy2(source, destination / name)
