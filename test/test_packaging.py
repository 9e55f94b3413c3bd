"""package.xml's dependencies are keys rosdep can resolve, and they agree with setup.py.

``rosdep install --from-paths src`` fails on the first key it cannot resolve, so every
``*depend`` of package.xml must be a ROS package, a key of rosdistro's rosdep database, or a
key of the rosdep YAML shipped in ``rosdep/`` (registered as docs/install.md says).
"""
import ast
import contextlib
import importlib.metadata
import importlib.util
from pathlib import Path
import re
import sys
import xml.etree.ElementTree as ET

import pytest
import yaml

pytestmark = pytest.mark.unit

REPO = Path(__file__).resolve().parents[1]
PACKAGE_XML = REPO / 'package.xml'
SETUP_PY = REPO / 'setup.py'
ROSDEP_YAML = REPO / 'rosdep' / 'anat_control.yaml'

# ROS 2 packages (rosdep resolves them to ros-jazzy-* packages through the distribution
# file). Each is also a Python package, checked below to be importable.
ROS_PACKAGES = {'rclpy', 'rcl_interfaces', 'sensor_msgs', 'std_msgs', 'rosgraph_msgs',
                'builtin_interfaces', 'trajectory_msgs', 'diagnostic_msgs', 'lifecycle_msgs',
                'control_msgs',
                'ament_index_python'}

# Keys verified in ros/rosdistro rosdep/python.yaml (read at commit
# 8468e88ccd523427f9131e39d2af0938f1c298b2, 2026-08-22): each has a Debian and an Ubuntu
# entry for every release, so it resolves on noble (Jazzy's Ubuntu) too. Value: the PyPI
# distribution it stands for.
ROSDISTRO_KEYS = {
    'python3-numpy': 'numpy',
    'python3-yaml': 'PyYAML',
    'python3-matplotlib': 'matplotlib',
    'python3-pytest': 'pytest',
    'python3-tqdm': 'tqdm',          # apt: 4.64.1 on Debian 12 (measured), >= setup.py's 4.60
    'python3-mujoco-pip': 'mujoco',  # pip on debian and ubuntu
}
# Keys rosdistro defines (same file and commit) that resolve, but to apt packages older than
# setup.py accepts: python3-numba is apt python3-numba on Debian and Ubuntu, 0.56.4 on
# Debian 12 (apt-cache policy, measured) and 0.58.1 on noble, below numba>=0.59. A definition
# of them in our YAML would be ignored (rosdep takes the first definition, and the default
# sources come before ours), so package.xml names our python3-numba-pip instead.
ROSDISTRO_KEYS_TOO_OLD = {'python3-numba'}

# Build tools setup.py needs that are not run-time dependencies.
BUILD_ONLY = {'setuptools'}

PLATFORMS = ('debian', 'ubuntu')  # where rosdep must be able to install each shipped key


def _normalise(name: str) -> str:
    """PEP 503 normalised distribution name (``PyYAML`` and ``pyyaml`` are one package)."""
    return re.sub(r'[-_.]+', '-', name).lower()


def _package_dependencies() -> dict[str, list[str]]:
    """``{tag: [key, ...]}`` for every ``*depend`` element of package.xml."""
    deps: dict[str, list[str]] = {}
    for element in ET.parse(PACKAGE_XML).getroot():
        if isinstance(element.tag, str) and element.tag.endswith('depend'):
            deps.setdefault(element.tag, []).append(element.text.strip())
    return deps


def _setup_keywords() -> dict:
    """The literal keyword arguments of the ``setup(...)`` call in setup.py."""
    tree = ast.parse(SETUP_PY.read_text())
    calls = [node for node in ast.walk(tree) if isinstance(node, ast.Call)
             and getattr(node.func, 'id', None) == 'setup']
    assert len(calls) == 1, 'setup.py must call setup() once'
    keywords = {}
    module_names = {target.id: node.value for node in tree.body if isinstance(node, ast.Assign)
                    for target in node.targets if isinstance(target, ast.Name)}
    for keyword in calls[0].keywords:
        value = keyword.value
        if isinstance(value, ast.Name) and value.id in module_names:
            value = module_names[value.id]
        # Computed values (data_files, built with glob) are not needed here.
        with contextlib.suppress(ValueError):
            keywords[keyword.arg] = ast.literal_eval(value)
    return keywords


def _install_requires() -> set[str]:
    names = set()
    for requirement in _setup_keywords()['install_requires']:
        match = re.match(r'\s*([A-Za-z0-9][A-Za-z0-9._-]*)', requirement)
        assert match, f'cannot read the name of requirement {requirement!r}'
        names.add(_normalise(match.group(1)))
    return names


def _imported_modules() -> set[str]:
    """The top-level modules anat_control's code imports (absolute imports)."""
    imported = set()
    for path in (REPO / 'anat_control').rglob('*.py'):
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if isinstance(node, ast.Import):
                imported.update(alias.name.split('.')[0] for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                imported.add(node.module.split('.')[0])
    return imported


def _shipped_keys() -> dict:
    with ROSDEP_YAML.open() as stream:
        data = yaml.safe_load(stream)
    assert isinstance(data, dict) and data, f'{ROSDEP_YAML.name} must map rosdep keys'
    return data


def _pip_packages(key: str, entry) -> dict[str, list[str]]:
    """``{platform: [pip package, ...]}`` of one shipped key; fails on another installer."""
    assert isinstance(entry, dict), f'{key}: must map platforms to installers, got {entry!r}'
    packages = {}
    for platform, rule in entry.items():
        assert isinstance(rule, dict) and set(rule) == {'pip'}, \
            f'{key}: {platform} must use the pip installer only, got {rule!r}'
        pip = rule['pip']
        assert isinstance(pip, dict) and isinstance(pip.get('packages'), list) \
            and pip['packages'], f'{key}: {platform} needs pip: packages: [...], got {pip!r}'
        packages[platform] = pip['packages']
    return packages


def test_package_xml_names_the_package_of_setup_py():
    root = ET.parse(PACKAGE_XML).getroot()
    keywords = _setup_keywords()
    for field in ('name', 'version'):
        assert root.findtext(field) == keywords[field], \
            f'package.xml {field} {root.findtext(field)!r} != setup.py {keywords[field]!r}'


def test_every_dependency_is_a_key_rosdep_resolves():
    shipped = set(_shipped_keys())
    unknown = {tag: [key for key in keys if key not in ROS_PACKAGES
                     and key not in ROSDISTRO_KEYS and key not in shipped]
               for tag, keys in _package_dependencies().items()}
    unknown = {tag: keys for tag, keys in unknown.items() if keys}
    assert not unknown, (
        f'package.xml depends on keys rosdep cannot resolve: {unknown}. Use a ROS package, a '
        f'key of rosdistro listed in ROSDISTRO_KEYS, or define the key in {ROSDEP_YAML.name}')


@pytest.mark.slow
def test_ros_dependencies_are_ros_packages_and_cover_the_imports():
    """Each ROS dependency can be imported, and every ROS package the code imports is one."""
    declared = {key for keys in _package_dependencies().values() for key in keys
                if key in ROS_PACKAGES}
    missing = sorted(name for name in declared if importlib.util.find_spec(name) is None)
    assert not missing, f'ROS dependencies that cannot be imported here: {missing}'
    imported = _imported_modules()
    ros_imported = {name for name in imported
                    if name.startswith('rcl') or name.endswith(('_msgs', '_interfaces'))}
    undeclared = sorted(ros_imported - declared)
    assert not undeclared, f'ROS packages imported by anat_control but not in package.xml: ' \
                           f'{undeclared}'


def test_shipped_rosdep_yaml_installs_only_what_setup_py_requires():
    required = _install_requires()
    for key, entry in _shipped_keys().items():
        assert key.endswith('-pip'), f'{key}: a pip-only key is named <name>-pip (rosdistro)'
        assert key not in ROSDISTRO_KEYS and key not in ROSDISTRO_KEYS_TOO_OLD, \
            f'{key}: rosdistro defines this key, so our definition would be ignored'
        packages = _pip_packages(key, entry)
        for platform in PLATFORMS:
            assert platform in packages, f'{key}: no rule for {platform}'
        for platform, names in packages.items():
            outside = [name for name in names if _normalise(name) not in required]
            assert not outside, f'{key}: {platform} installs {outside}, which setup.py\'s ' \
                                f'install_requires does not list'


def test_every_requirement_of_setup_py_has_a_dependency_in_package_xml():
    """A pip requirement missing from package.xml would not be installed by rosdep."""
    shipped = _shipped_keys()
    provided = {}
    for keys in _package_dependencies().values():
        for key in keys:
            if key in ROSDISTRO_KEYS:
                provided[_normalise(ROSDISTRO_KEYS[key])] = key
            elif key in shipped:
                for names in _pip_packages(key, shipped[key]).values():
                    provided.update({_normalise(name): key for name in names})
    missing = sorted(_install_requires() - {_normalise(n) for n in BUILD_ONLY} - set(provided))
    assert not missing, f'install_requires without a package.xml dependency: {missing}'


@pytest.mark.parametrize('key', sorted(ROSDISTRO_KEYS_TOO_OLD | {'python3-mcap',
                                                                  'python3-rosbags'}))
def test_keys_that_do_not_resolve_to_a_usable_version_are_not_used(key):
    """Keys package.xml must not name: python3-numba would install an apt numba older than
    setup.py accepts; python3-mcap and python3-rosbags do not exist (``rosdep install``
    stopped on them)."""
    used = {k for keys in _package_dependencies().values() for k in keys}
    assert key not in used


@pytest.mark.slow
def test_every_third_party_module_imported_is_required_by_setup_py():
    """A module the code imports itself (zstandard, lz4 in the bag reader) is a requirement of
    its own, not something that happens to come with another package (mcap)."""
    imported = _imported_modules()
    ros = {name for name in imported if name in ROS_PACKAGES or name.startswith('rcl')
           or name.endswith(('_msgs', '_interfaces'))}
    third_party = imported - set(sys.stdlib_module_names) - ros - {'anat_control', 'bokeh'}
    distributions = importlib.metadata.packages_distributions()
    required = _install_requires()
    missing = sorted(name for name in third_party
                     if not {_normalise(d) for d in distributions.get(name, [name])} & required)
    assert not missing, f'imported by anat_control, not in install_requires: {missing}'


def test_the_docs_index_lists_every_document_and_the_readme_links_it():
    index = (REPO / 'docs' / 'README.md').read_text()
    unlisted = sorted(path.name for path in (REPO / 'docs').glob('*.md')
                      if path.name != 'README.md' and f']({path.name})' not in index)
    assert not unlisted, f'docs/README.md does not link {unlisted}'
    missing = sorted(name for name in re.findall(r'\]\(([\w.-]+\.md)\)', index)
                     if not (REPO / 'docs' / name).is_file())
    assert not missing, f'docs/README.md links documents that do not exist: {missing}'
    assert '(docs/README.md)' in (REPO / 'README.md').read_text()
