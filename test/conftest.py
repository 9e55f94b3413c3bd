"""Shared fixtures: every test process gets a ROS_DOMAIN_ID nobody else on the machine holds.

Domain IDs are claimed with an exclusive lock file, so parallel pytest runs (a developer and
CI on one machine) never cross-talk; each test that starts nodes gets a fresh ID of its own.
"""
from __future__ import annotations

import fcntl
import os
from pathlib import Path
import sys
import tempfile

import pytest

_LOCK_DIR = Path(tempfile.gettempdir()) / 'anat_control_domain_locks'
_held = {}  # domain -> open lock file: the lock lasts as long as the file stays open


def claim_domain_id(first: int = 1, last: int = 100) -> int:
    """Lock and return a ROS_DOMAIN_ID in [first, last] that no other process holds."""
    _LOCK_DIR.mkdir(exist_ok=True)
    start = os.getpid() % (last - first + 1)
    for offset in range(last - first + 1):
        domain = first + (start + offset) % (last - first + 1)
        handle = open(_LOCK_DIR / f'{domain}.lock', 'w')  # noqa: SIM115 (held open)
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        _held[domain] = handle
        return domain
    raise RuntimeError(f'no free ROS_DOMAIN_ID between {first} and {last}')


def release_domain_id(domain: int) -> None:
    handle = _held.pop(domain, None)
    if handle is not None:
        handle.close()


def pytest_configure(config):
    # In-process rclpy users (if any) get a domain of their own too.
    os.environ['ROS_DOMAIN_ID'] = str(claim_domain_id())
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.setdefault('ROS_LOG_DIR', tempfile.mkdtemp(prefix='anat_ros_log_'))
    os.environ.setdefault('MPLBACKEND', 'Agg')


@pytest.fixture
def ros_env(tmp_path):
    """Environment for node subprocesses: a private domain, localhost discovery, own logs."""
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(claim_domain_id())
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['ROS_LOG_DIR'] = str(tmp_path / 'ros_log')
    env['PYTHONUNBUFFERED'] = '1'
    # The venv's bin first, so console scripts and `python -m` resolve to this interpreter.
    env['PATH'] = str(Path(sys.executable).parent) + os.pathsep + env.get('PATH', '')
    yield env
    release_domain_id(int(env['ROS_DOMAIN_ID']))
