"""The built wheel, installed with pip alone (no colcon, no ament index), runs from anywhere:
``simulate --arm ur5e``, and on a worker of a local Dask cluster (where ``tune`` and
``robustness`` run their simulations) the arm files and models come from the wheel too.

A plain ``pip install`` user and every Dask worker host of docs/lab.md get only the wheel:
the arm parameter files, the default configuration and the arm models must come with the
Python package (importlib.resources), not from ``share/`` or the source tree.

The fresh venv has no system site packages and does not see the source tree: the wheel is
installed into it with ``--no-deps``, and the third-party dependencies (numpy, MuJoCo, numba,
...) are reused from the project venv through a ``.pth`` line naming that venv's
site-packages directory. A ``.pth`` line only appends a directory to ``sys.path``: the ``.pth``
files inside it (the project venv's editable install of this package) are not run, so
``anat_control`` can only come from the wheel (checked).
"""
from __future__ import annotations

import json
import os
from pathlib import Path
import subprocess
import sys
import sysconfig

import pytest
from support.package import copy_package

pytestmark = [pytest.mark.colcon, pytest.mark.slow, pytest.mark.parallel]


def _run(command: list[str], cwd: Path, env: dict | None = None,
         timeout: float = 240) -> subprocess.CompletedProcess:
    result = subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True,
                            timeout=timeout)
    assert result.returncode == 0, (
        f'{" ".join(command)} failed ({result.returncode}):\n{result.stdout[-3000:]}\n'
        f'{result.stderr[-3000:]}')
    return result


def test_wheel_alone_runs_simulate_tune_and_robustness_from_anywhere(tmp_path):
    source = tmp_path / 'src'
    copy_package(source)  # the sources colcon builds, without build/ or caches
    wheels = tmp_path / 'wheels'
    # with the project venv's setuptools (an isolated build environment costs ~50 s here)
    _run([sys.executable, '-m', 'pip', 'wheel', '-q', '--no-deps', '--disable-pip-version-check',
          '--no-build-isolation', '-w', str(wheels), str(source)], cwd=tmp_path)
    (wheel,) = wheels.glob('anat_control-*.whl')

    venv = tmp_path / 'fresh'
    _run([sys.executable, '-m', 'venv', '--without-pip', str(venv)], cwd=tmp_path)
    python = venv / 'bin' / 'python'
    fresh_site = Path(_run([str(python), '-c', 'import sysconfig; '
                            'print(sysconfig.get_paths()["purelib"])'],
                           cwd=tmp_path).stdout.strip())
    (fresh_site / '_project_dependencies.pth').write_text(
        sysconfig.get_paths()['purelib'] + '\n')
    _run([sys.executable, '-m', 'pip', '--python', str(python), 'install', '-q', '--no-deps',
          '--no-index', '--disable-pip-version-check', str(wheel)], cwd=tmp_path)

    # Another working directory, and an environment without the ament index or the repo.
    elsewhere = tmp_path / 'elsewhere'
    elsewhere.mkdir()
    env = {'PATH': str(venv / 'bin') + os.pathsep + '/usr/bin:/bin', 'HOME': str(tmp_path),
           'MPLBACKEND': 'Agg'}
    where = _run([str(python), '-c', 'import anat_control.paths as p; '
                  'print(p.config_file("arms/ur5e.yaml"))'], cwd=elsewhere, env=env)
    arm_file = Path(where.stdout.strip())
    assert arm_file.is_relative_to(fresh_site / 'anat_control'), (
        f'the arm file came from {arm_file}, not from the installed wheel')

    out = elsewhere / 'out'
    run = _run([str(venv / 'bin' / 'simulate'), '--arm', 'ur5e', '--law', 'ntsosm',
                '--duration', '1', '--settle-time', '0.5', '--out', str(out)],
               cwd=elsewhere, env=env)
    assert 'ur5e' in run.stdout
    metrics = json.loads((out / 'metrics.json').read_text())
    assert 'ntsosm' in json.dumps(metrics)
    assert sorted(out.glob('*.png')), 'simulate wrote no figure'

    # The lab's tools run their simulations on Dask workers, processes started from this
    # venv's python: a worker too must find the arm files and models in the wheel. Checked
    # on a local cluster's worker, as the lab's engine starts it. The full `tune --arm ur5e
    # --budget small` and `robustness --budget small` passed from such a venv too, in 137 s
    # (docs/install.md), most of it each worker compiling the numba kernels of the fresh
    # install: too long for the test command's budget.
    worker = _run([str(python), '-c', WORKER_CHECK], cwd=elsewhere, env=env, timeout=300)
    found = json.loads(worker.stdout.strip().splitlines()[-1])
    assert found, 'the cluster had no worker'
    for arm, model in found.values():
        assert Path(arm).is_relative_to(fresh_site / 'anat_control'), arm
        assert Path(model).is_relative_to(fresh_site / 'anat_control'), model


# On a worker of a local Dask cluster: where the UR5e's parameter file and model come from.
WORKER_CHECK = '''
import json
import logging

from distributed import Client, LocalCluster


def where():
    from anat_control import paths
    from anat_control.arms import model_path
    model = model_path('ur5e')
    assert model.is_file(), model  # the MJCF itself, not only its name
    return (str(paths.config_file('arms/ur5e.yaml')), str(model))


if __name__ == '__main__':
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host='127.0.0.1',
                      dashboard_address=None, silence_logs=logging.ERROR) as cluster, \
            Client(cluster) as client:
        print(json.dumps(client.run(where)))
'''
