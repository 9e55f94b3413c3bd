"""Shared fixtures and the test kinds (markers).

Every test process gets a ROS_DOMAIN_ID nobody else on the machine holds. Domain IDs are
claimed with an exclusive lock file (:mod:`anat_control.tools.domains`), so parallel pytest
runs (a developer and CI on one machine) never cross-talk; each test that starts nodes gets
a fresh ID of its own.

Every test is of one kind of :data:`KINDS` (a module's ``pytestmark``, or a test's own mark),
and may be ``slow`` as well; collection fails naming any test that is not (docs/testing.md).
``-m "unit and not slow"`` is the quick subset (``scripts/test --quick``).
"""
from __future__ import annotations

import os
import re
import tempfile

import pytest

from anat_control.tools.domains import claim_domain_id, release_domain_id
from anat_control.tools.processes import node_environment

#: The kinds of test; each test is marked with exactly one.
KINDS = {
    'unit': 'pure logic in the test process: no ROS graph, no node process',
    'dds': 'talks over DDS: node processes, or an rclpy node in the test process',
    'netns': 'two hosts in network namespaces (root only; skipped elsewhere with the reason)',
    'colcon': 'builds or installs the package (colcon, a wheel) in a temporary directory',
}
#: The quick subset (``--quick``).
QUICK = 'unit and not slow'
_MODULE_MARKS = re.compile(r'^pytestmark = (.+)$', re.M)
#: Marks a test may carry besides its kind.
EXTRA_MARKS = {
    'slow': 'takes 5 s or more alone on a 2-core machine (left out of the quick subset)',
    'timed': 'asserts a wall-clock bound: scripts/test runs it in its serial phase, never '
             'beside another test',
    'parallel': 'a process test whose checks do not depend on the machine\'s load (lockstep '
                'runs, refusals, packaging): scripts/test runs it on two workers with the unit '
                'tests',
}



def pytest_addoption(parser):
    parser.addoption('--quick', action='store_true',
                     help=f'the quick subset: -m "{QUICK}", without importing the modules '
                          'whose own pytestmark leaves them out of it')


def pytest_configure(config):
    for name, text in {**KINDS, **EXTRA_MARKS}.items():
        config.addinivalue_line('markers', f'{name}: {text}')
    if config.getoption('quick'):
        config.option.markexpr = QUICK
    # In-process rclpy users (if any) get a domain of their own too.
    os.environ['ROS_DOMAIN_ID'] = str(claim_domain_id())
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.setdefault('ROS_LOG_DIR', tempfile.mkdtemp(prefix='anat_ros_log_'))
    os.environ.setdefault('MPLBACKEND', 'Agg')


def pytest_ignore_collect(collection_path, config):
    """With --quick, skip importing a test module whose pytestmark is not unit or is slow:
    none of its tests is in the subset, and importing rclpy, MuJoCo and the rest costs a
    third of the quick run."""
    if not config.getoption('quick') or not collection_path.name.startswith('test_') \
            or collection_path.suffix != '.py':
        return None
    found = _MODULE_MARKS.search(collection_path.read_text())
    if found and ('slow' in found.group(1) or 'mark.unit' not in found.group(1)):
        return True
    return None


def pytest_collection_modifyitems(config, items):
    """Refuse a test that is of no kind, or of two (say which, and where to mark them)."""
    wrong = {}
    for item in items:
        kinds = sorted({mark.name for mark in item.iter_markers() if mark.name in KINDS})
        if len(kinds) != 1:
            wrong[item.nodeid] = kinds
    if hasattr(config, 'workerinput'):  # a pytest-xdist worker (they all collect alike)
        # On workers, the process tests first (the longest: builds, lockstep bringups, the
        # wheel's tune run), the many short unit tests after them to fill in: in file order
        # the wheel test came last and one worker waited for it alone for two minutes.
        items.sort(key=lambda item: 0 if item.get_closest_marker('parallel') else 1)
    if wrong:
        listed = '\n'.join(f'  {nodeid}: {kinds or "no kind"}'
                           for nodeid, kinds in sorted(wrong.items())[:20])
        raise pytest.UsageError(
            f'{len(wrong)} test(s) not marked with exactly one of {sorted(KINDS)} (a module\'s '
            f'pytestmark or the test\'s own mark; see test/conftest.py):\n{listed}')


@pytest.fixture
def ros_env(tmp_path):
    """Environment for node subprocesses: a private domain, localhost discovery, own logs."""
    env = node_environment(claim_domain_id(), tmp_path / 'ros_log')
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
