"""Where the package's data files are: installed (ament index) or in the source tree."""
from __future__ import annotations

from pathlib import Path


def config_file(name: str) -> Path:
    """``config/<name>``: from the ament index when installed, else from the source tree."""
    try:
        from ament_index_python.packages import get_package_share_directory

        installed = Path(get_package_share_directory('anat_control')) / 'config' / name
        if installed.is_file():
            return installed
    except Exception:  # not installed through colcon / ament: use the source tree
        pass
    return Path(__file__).resolve().parent.parent / 'config' / name
