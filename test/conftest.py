"""Shared fixtures: every test process gets a ROS_DOMAIN_ID nobody else on the machine holds.

Domain IDs are claimed with an exclusive lock file (:mod:`anat_control.tools.domains`), so parallel
pytest runs (a developer and CI on one machine) never cross-talk; each test that starts nodes
gets a fresh ID of its own.
"""
from __future__ import annotations

import os
from pathlib import Path
import sys
import tempfile

import pytest

from anat_control.tools.domains import claim_domain_id, release_domain_id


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


@pytest.fixture
def nodes(ros_env, tmp_path):
    """Node processes of a test (support.processes.Nodes), all stopped at its end."""
    from support.processes import Nodes

    started = Nodes(ros_env, tmp_path)
    try:
        yield started
    finally:
        started.close()
