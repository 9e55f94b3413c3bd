"""`colcon build` of a copy of the package, then the INSTALLED plant and controller talk.

This is the layout `ros2 run anat_control controller` uses on a real ROS 2 install: the
console scripts in ``install/anat_control/lib/anat_control/``, the ament index marker, the
config under ``share/``. The nodes are started from there with ``PYTHONPATH`` and
``AMENT_PREFIX_PATH`` pointing at the install space (as ``install/setup.sh`` would set), so
the installed copy of the package runs, not the editable one of the venv.
"""
from __future__ import annotations

import os
from pathlib import Path
import re
import subprocess
import sys

import pytest
from support.package import PACKAGE, copy_package

from anat_control.tools.processes import stop

pytestmark = [pytest.mark.colcon, pytest.mark.slow, pytest.mark.parallel]

EXECUTABLES = ('plant', 'controller', 'recorder', 'bringup', 'analyze')
STATES = 200  # 2 s of plant time at 100 Hz


def _prepend(path: Path | str, rest: str | None) -> str:
    return str(path) + (os.pathsep + rest if rest else '')


def test_colcon_build_installs_runnable_nodes(tmp_path, ros_env):
    copy_package(tmp_path / 'src' / PACKAGE)
    colcon = Path(sys.executable).parent / 'colcon'
    assert colcon.is_file(), f'no colcon in the venv ({colcon})'
    build = subprocess.run([str(colcon), 'build', '--base-paths', 'src'], cwd=tmp_path,
                           env=ros_env, capture_output=True, text=True, timeout=180)
    assert build.returncode == 0, (
        f'colcon build failed ({build.returncode}):\n{build.stdout[-4000:]}\n'
        f'{build.stderr[-4000:]}')

    prefix = tmp_path / 'install' / PACKAGE
    for name in EXECUTABLES:
        script = prefix / 'lib' / PACKAGE / name
        assert script.is_file(), f'missing executable {script}'
        assert os.access(script, os.X_OK), f'{script} is not executable'
    assert (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / PACKAGE).is_file()
    config = prefix / 'share' / PACKAGE / 'config' / 'anat.yaml'
    assert config.is_file()
    site_packages = sorted(prefix.glob('lib/python3*/site-packages'))
    assert len(site_packages) == 1, site_packages
    site_packages = site_packages[0]
    assert (site_packages / PACKAGE / 'nodes' / 'controller.py').is_file()

    env = dict(ros_env)
    env['PYTHONPATH'] = _prepend(site_packages, env.get('PYTHONPATH'))
    ament = env.get('AMENT_PREFIX_PATH')
    if sys.prefix not in (ament or '').split(os.pathsep):
        ament = _prepend(sys.prefix, ament)  # rclpy's own packages live in the venv
    env['AMENT_PREFIX_PATH'] = _prepend(prefix, ament)

    # The installed copy is the one imported, and the ament index finds its share directory.
    where = subprocess.run(
        [sys.executable, '-c',
         'import anat_control; from ament_index_python.packages import '
         'get_package_share_directory as share; '
         'print(anat_control.__file__); print(share("anat_control"))'],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=60)
    assert where.returncode == 0, where.stderr
    module_file, share_dir = where.stdout.split()
    assert Path(module_file).is_relative_to(site_packages), module_file
    assert Path(share_dir) == prefix / 'share' / PACKAGE

    bin_dir = prefix / 'lib' / PACKAGE
    params = ['--ros-args', '--params-file', str(config)]
    controller_log = tmp_path / 'controller.log'
    plant_log = tmp_path / 'plant.log'
    with open(controller_log, 'w') as log:
        controller = subprocess.Popen([str(bin_dir / 'controller'), *params, '-p',
                                       'autostart:=true', '-p', 'lockstep:=true'], cwd=tmp_path,
                                      env=env, stdout=log, stderr=subprocess.STDOUT)
    try:
        # A guard against a hang, not a time limit: the fresh install compiles the laws with
        # numba from an empty cache, 20-45 s per node on a loaded 2-core machine (measured).
        with open(plant_log, 'w') as log:
            plant = subprocess.run(
                [str(bin_dir / 'plant'), *params, '-p', 'clock:=lockstep',
                 '-p', 'duration_s:=2.0'],
                cwd=tmp_path, env=env, stdout=log, stderr=subprocess.STDOUT, timeout=180)
    finally:
        controller_code = stop(controller)
    plant_text = plant_log.read_text()
    controller_text = controller_log.read_text()
    assert plant.returncode == 0, plant_text
    assert f'after {STATES} states' in plant_text, plant_text
    assert controller_code == 0, controller_text
    answered = re.search(r'answered (\d+) states', controller_text)
    assert answered, controller_text
    assert int(answered.group(1)) >= STATES - 10, controller_text
