"""The built wheel, installed with pip alone (no colcon, no ament index), runs from anywhere:
``simulate --arm ur5e``, ``tune --arm ur5e --budget small`` and ``robustness --budget small``
(issue 15), the last two on their default local Dask cluster, whose worker imports the
package from the wheel too.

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
    _run([sys.executable, '-m', 'pip', 'wheel', '-q', '--no-deps', '--disable-pip-version-check',
          '-w', str(wheels), str(source)], cwd=tmp_path)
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

    # The lab's tools on their default local Dask cluster: its worker process starts from
    # this venv's python, so it too must find the arm files and models in the wheel. One
    # worker and short runs: each worker of a fresh install compiles the numba kernels
    # (about a minute here), and what is checked is the install, not the search. The full
    # `tune --arm ur5e --budget small` and `robustness --budget small` (2 workers, every law)
    # passed from such a venv too: 137 s (docs/install.md).
    tuned = elsewhere / 'tuned'
    _run([str(venv / 'bin' / 'tune'), '--arm', 'ur5e', '--budget', 'small', '--workers', '1',
          '--duration', '2', '--settle-time', '1', '--out', str(tuned)], cwd=elsewhere, env=env,
         timeout=600)
    params = (tuned / 'params.yaml').read_text()
    assert 'anat_controller' in params and 'ros__parameters' in params, params[:500]
    maps = elsewhere / 'maps'
    _run([str(venv / 'bin' / 'robustness'), '--budget', 'small', '--workers', '1', '--laws',
          'ntsosm', '--out', str(maps)], cwd=elsewhere, env=env, timeout=600)
    result = json.loads((maps / 'robustness_anat3.json').read_text())
    assert result, 'robustness wrote an empty result'
    assert sorted(maps.glob('*.png')), 'robustness wrote no figure'
