"""Parameter files (``ros__parameters`` YAML, as ``--params-file`` takes): load, check, use.

:func:`check_parameter_file` refuses a file with a node or a parameter its node does not
know (a ROS 2 node silently ignores a parameter it does not declare: a misspelt name would
go unnoticed), a value its definition refuses or one ROS 2 would refuse for its type, with
an error naming the file, the node and the parameter; it also builds what the nodes would
build (the plant's scenario, the controller's law settings and reference), so a file that
passes starts the nodes.

:func:`arm_file` is ``config/arms/<arm>.yaml``; :func:`offline_run` turns a parameter file
into the offline simulator's (Scenario, LawSettings), the very objects the plant and
controller nodes build from it, so that a lockstep ROS run and the offline run can be
compared sample by sample.
"""
from __future__ import annotations

import difflib
import fnmatch
import math
from pathlib import Path

import numpy as np
import yaml

from .. import topics
from ..arms import load_arm
from ..laws import LawSettings
from ..paths import config_file
from ..sim.scenario import Scenario
from ..tuning import diagonal_m_bar
from .conversions import (
    GENERATED_REFERENCES,
    arm_joint_names,
    controller_joints,
    controller_law_settings,
    controller_reference,
    controller_reference_mode,
    controller_reference_settings,
    controller_trajectory_settings,
    plant_joint_names,
    plant_publish_order,
    plant_scenario,
)
from .definitions import BUILTIN_PARAMETERS, NODE_PARAMETERS, ROS_NO_EFFORT_LIMIT

ARMS_DIR = 'arms'


class ParameterFileError(ValueError):
    """A parameter file the nodes would refuse; the message names file, node, parameter.

    ``problems``: every problem found (one line each), when more than one was looked for.
    """

    def __init__(self, message: str, problems: list[str] | None = None):
        super().__init__(message)
        self.problems = list(problems) if problems else [message]


def arm_file(arm: str) -> Path:
    """``config/arms/<arm>.yaml`` (installed or in the source tree)."""
    return config_file(f'{ARMS_DIR}/{arm}.yaml')


def suggestion(name: str, known) -> str:
    """``; did you mean 'lambda2'?`` for the close matches of a misspelt name (difflib)."""
    close = difflib.get_close_matches(name, sorted(known), n=1, cutoff=0.6)
    return f'; did you mean {close[0]!r}?' if close else ''


def unknown_parameter_message(node: str, name: str, table) -> str:
    """One unknown parameter of ``node``, with the closest known names."""
    return (f'node {node!r}: parameter {name!r} is not a parameter of {node} (ROS 2 would '
            f'ignore it){suggestion(name, [*table, *BUILTIN_PARAMETERS])}')


def section_nodes(key) -> list[str] | None:
    """The nodes of this package a section key applies to, in any namespace: ``plant``,
    ``/plant``, ``/arm1/anat_controller``, ``/**``, ``/arm1/*``. None: no node of this
    package (an unknown name).

    rcl reads a key as a fully qualified node name with wildcards, ``*`` for one token and
    ``**`` for any; the namespace a node runs in is not known here, so any namespace is
    taken, and the key's last token is matched against the node names.
    """
    tokens = str(key).strip('/').split('/')
    last = tokens[-1]
    matched = [node for node in NODE_PARAMETERS
               if last == '**' or fnmatch.fnmatchcase(node, last)]
    return matched or None


def _is_wildcard(key) -> bool:
    return '*' in str(key)


def read_parameter_sections(path) -> list[tuple[str, dict]]:
    """``[(section key, {parameter: value})]`` of a ``ros__parameters`` YAML file, in order.

    Refuses (:class:`ParameterFileError`) what rcl's parser refuses: YAML that does not parse,
    aliases, a section that is not ``{ros__parameters: {...}}``. Nested parameter names
    (``a: {b: 1}``) are joined with dots, as ROS 2 does.
    """
    path = Path(path)
    try:
        text = path.read_text()
        document = yaml.safe_load(text)
        aliases = [token for token in yaml.scan(text) if isinstance(token, yaml.AliasToken)]
    except (OSError, yaml.YAMLError) as error:
        raise ParameterFileError(f'{path}: cannot read the parameter file: {error}') from None
    if aliases:  # rcl's parser refuses them: the nodes would not start
        line = aliases[0].start_mark.line + 1
        raise ParameterFileError(f'{path}: line {line}: YAML aliases (*name) are not '
                                 'supported by ROS 2 parameter files: write the value out')
    if document is None:
        return []
    if not isinstance(document, dict):
        raise ParameterFileError(f'{path}: a parameter file maps node names to '
                                 f'{{ros__parameters: ...}}, got {type(document).__name__}')
    sections = []
    for key, section in document.items():
        if not isinstance(section, dict) or set(section) != {'ros__parameters'} or \
                not isinstance(section['ros__parameters'], dict | None):
            raise ParameterFileError(f'{path}: node {str(key).lstrip("/")!r}: expected exactly '
                                     'one key ros__parameters holding the parameters')
        sections.append((str(key), _flatten(section['ros__parameters'] or {})))
    return sections


def _flatten(values: dict, prefix: str = '') -> dict:
    flat = {}
    for name, value in values.items():
        if isinstance(value, dict):
            flat.update(_flatten(value, f'{prefix}{name}.'))
        else:
            flat[f'{prefix}{name}'] = value
    return flat


def load_parameter_file(path) -> dict[str, dict]:
    """``{node name: {parameter: value}}`` of a ``ros__parameters`` YAML file.

    Each section goes to the nodes of this package its key names, as ROS 2 applies it:
    ``plant`` and ``/plant``, a namespaced ``/arm1/anat_controller``, a wildcard ``/**`` (to
    every node, each taking the parameters it knows), later sections overriding earlier
    ones. Only the structure is checked here; :func:`check_parameter_file` checks the rest.
    """
    nodes: dict[str, dict] = {}
    for key, values in read_parameter_sections(path):
        matched = section_nodes(key)
        if matched is None:  # an unknown node: kept under its name for the check to name
            nodes.setdefault(str(key).lstrip('/'), {}).update(values)
            continue
        for node in matched:
            table = NODE_PARAMETERS[node]
            given = values if not _is_wildcard(key) else {
                name: value for name, value in values.items()
                if name in table or name in BUILTIN_PARAMETERS}
            nodes.setdefault(node, {}).update(given)
    return nodes


def _is_int(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def ros_typing_problem(param, value) -> str | None:
    """What ROS 2 would refuse in a value of a file that the definition alone would accept.

    ROS 2 types parameters: a whole number given for a float parameter (``100`` for
    ``rate_hz``) is refused by the node (a per-joint value excepted: it takes any number),
    and a list must hold one type (``[1, 0.5]`` stops the node before it starts).
    """
    if isinstance(value, list) and len({type(v) for v in value}) > 1:
        return (f'parameter {param.name!r}: a list must hold one type (write every number '
                f'with a decimal point, e.g. 1.0), got {value!r}')
    if param.type == 'float' and _is_int(value):
        return f'parameter {param.name!r} is a float: write {value}.0, not {value}'
    if param.type == 'float_list' and isinstance(value, list) and value and \
            all(_is_int(v) for v in value):
        return (f'parameter {param.name!r} is a list of floats: write '
                f'{[float(v) for v in value]}, not {value}')
    if param.type == 'int' and isinstance(value, float):
        return f'parameter {param.name!r} is a whole number (int), got {value!r}'
    return None


def _own(values: dict) -> dict:
    return {k: v for k, v in values.items() if k not in BUILTIN_PARAMETERS}


def parameter_file_problems(path) -> list[str]:
    """Every problem of a parameter file, each naming file, node and parameter (with the
    closest known name for a misspelt one); empty for a file the nodes would accept.

    Checks each section for the nodes its key names (:func:`section_nodes`): an unknown node
    name; a parameter no node of a wildcard section knows, or one its node does not know; a
    value its definition refuses or ROS 2 would refuse for its type.
    """
    path = Path(path)
    try:
        sections = read_parameter_sections(path)
    except ParameterFileError as error:
        return [str(error)]
    problems = []
    for key, values in sections:
        matched = section_nodes(key)
        if matched is None:
            node = str(key).lstrip('/').rsplit('/', 1)[-1]
            problems.append(f'{path}: node {str(key)!r} is none of this package\'s nodes '
                            f'{sorted(NODE_PARAMETERS)}{suggestion(node, NODE_PARAMETERS)}')
            continue
        for name, value in _own(values).items():
            knowing = [node for node in matched if name in NODE_PARAMETERS[node]]
            if not knowing:
                if len(matched) == 1:
                    problems.append(f'{path}: ' + unknown_parameter_message(
                        matched[0], name, NODE_PARAMETERS[matched[0]]))
                else:
                    every = {n for node in matched for n in NODE_PARAMETERS[node]}
                    problems.append(f'{path}: section {key!r}: parameter {name!r} is a '
                                    f'parameter of none of {matched}{suggestion(name, every)}')
                continue
            for node in knowing:
                param = NODE_PARAMETERS[node][name]
                try:
                    param.validate(value)
                except ValueError as error:
                    problems.append(f'{path}: node {node!r}: {error}')
                    continue
                problem = ros_typing_problem(param, value)
                if problem:
                    problems.append(f'{path}: node {node!r}: {problem}')
    return problems


def check_parameter_file(path, build: bool = True) -> dict[str, dict]:
    """Load ``path`` and check every node, parameter and value against the definitions.

    Parameters
    ----------
    path : path of the YAML file.
    build : also build the plant's scenario and the controller's settings and reference
        (checks the values together: lengths against the arm's joints, bounds between
        fields), and check that the controller's joints are joints the plant publishes.

    Returns
    -------
    dict
        ``{node: {parameter: value}}`` as the nodes get it (:func:`load_parameter_file`).

    Raises
    ------
    ParameterFileError
        Every problem at once (:func:`parameter_file_problems`), one per line, each
        ``<file>: node '<node>': parameter '<name>' ...``; :attr:`ParameterFileError.problems`
        lists them.
    """
    path = Path(path)
    problems = parameter_file_problems(path)
    if problems:
        raise ParameterFileError('\n'.join(problems), problems)
    nodes = load_parameter_file(path)
    if build:
        check_nodes(nodes, path)
    return nodes


def check_nodes(nodes: dict, path='parameters') -> None:
    """Build what the nodes would build from ``{node: values}`` (a file's, perhaps with
    command-line overrides): the plant's scenario, the controller's settings and reference,
    and check that the controller's joints are joints the plant publishes.

    Raises
    ------
    ParameterFileError
        ``<path>: node '<node>': parameter '<name>' ...``.
    """
    plant_names = None
    node = topics.PLANT_NODE
    try:
        if node in nodes:
            values = _own(nodes[node])
            plant_scenario(values)
            plant_names = plant_publish_order(values, plant_joint_names(values))
        node = topics.CONTROLLER_NODE
        if node in nodes:
            values = _own(nodes[node])
            joints = controller_joints(values)
            controller_law_settings(values, len(joints))
            controller_reference(values, len(joints))
            controller_trajectory_settings(values, joints)
            if plant_names is not None:
                missing = [j for j in joints if j not in plant_names]
                if missing:
                    raise ValueError(f"parameter 'joints': {missing} are not joints the plant "
                                     f'publishes ({plant_names})')
    except ValueError as error:
        raise ParameterFileError(f'{path}: node {node!r}: {error}') from None


class _NoAliasDumper(yaml.SafeDumper):
    """ROS 2's parameter file parser refuses YAML aliases: write every value out."""

    def ignore_aliases(self, data):
        return True


def write_parameter_file(path, nodes: dict[str, dict]) -> Path:
    """Write ``{node: {parameter: value}}`` as a ``ros__parameters`` file (no aliases)."""
    path = Path(path)
    document = {node: {'ros__parameters': dict(values)} for node, values in nodes.items()}
    path.write_text(yaml.dump(document, Dumper=_NoAliasDumper, sort_keys=False,
                              allow_unicode=True))
    return path


def model_file_parameters(arm: str) -> dict[str, dict]:
    """The parameters of a first run on a model file of one's own (a URDF/MJCF path).

    The definitions' defaults (which are ``config/arms/anat3.yaml``'s node options and the
    paper's gains) with the arm and its joint names: no eq. (31) disturbance, a zero pose,
    the model's effort limits, M̄ = 0.3 diag(M(0)) from the model (the starting point of
    docs/tuning.md, :func:`anat_control.tuning.diagonal_m_bar`: the paper's 0.15 on every
    joint suits no arm but ANAT-3), the sinusoid reference with the paper's amplitudes on the
    first three joints (as the arm files: the default mode, ``hold``, would keep the
    simulated arm still). A starting point, not a tuning: copy ``config/arms/ur5e.yaml`` for
    an arm's own file.
    """
    model = load_arm(arm)
    names = list(model.joint_names)
    m_bar = diagonal_m_bar(model.mass_matrix, np.zeros(len(names)))
    limits = [ROS_NO_EFFORT_LIMIT if not math.isfinite(v) else float(v)
              for v in model.effort_limits]
    return {topics.PLANT_NODE: {'arm': arm},
            topics.CONTROLLER_NODE: {'joints': names, 'reference': 'sinusoid',
                                     'm_bar': m_bar.tolist(), 'effort_limits': limits},
            topics.RECORDER_NODE: {}}


def offline_run(path, scenario: str | None = None, law: str | None = None,
                duration: float | None = None,
                reference: dict | None = None) -> tuple[Scenario, LawSettings]:
    """The offline simulator's (Scenario, LawSettings) from a parameter file.

    The plant section gives the scenario (``scenario`` overrides its preset), the controller
    section the law settings and the reference (which replaces the preset's). The
    controller must control every joint of the arm, in the arm's order (as the offline loop
    does). ``reference``, a Scenario reference (e.g. the ``waypoints`` of
    :func:`anat_control.reference.trajectory.waypoints_reference`), replaces the controller's
    own: the file may then be in ``hold`` or ``trajectory`` mode, which follow what the arm is
    sent.
    """
    path = Path(path)
    return offline_run_nodes(check_parameter_file(path), str(path), scenario, law, duration,
                             reference)


def offline_run_nodes(nodes: dict[str, dict], source: str = 'parameters',
                      scenario: str | None = None, law: str | None = None,
                      duration: float | None = None,
                      reference: dict | None = None) -> tuple[Scenario, LawSettings]:
    """:func:`offline_run` of ``{node: {parameter: value}}`` (e.g.
    :func:`model_file_parameters`); errors name ``source``."""
    plant = _own(nodes.get(topics.PLANT_NODE, {}))
    if scenario is not None:
        plant['scenario'] = scenario
    controller = _own(nodes.get(topics.CONTROLLER_NODE, {}))
    if law is not None:
        controller['law'] = law
    mode = controller_reference_mode(controller)
    if mode not in GENERATED_REFERENCES and reference is None:
        raise ParameterFileError(
            f"{source}: node {topics.CONTROLLER_NODE!r}: parameter 'reference' is {mode!r}; "
            f'the offline run follows a generator: set reference to one of '
            f'{list(GENERATED_REFERENCES)}')
    try:
        run = plant_scenario(plant)
        n = len(arm_joint_names(run.arm))
        joints = controller_joints(controller)
        if joints != plant_joint_names(plant):
            raise ValueError(f"the controller's joints {joints} are not the arm's joints "
                             f'{plant_joint_names(plant)} in order, as the offline loop needs')
        if reference is None:
            reference = controller_reference_settings(controller, n)
        run = run.replace(reference=reference,
                          **({} if duration is None else {'duration': duration}))
        return run, controller_law_settings(controller, n)
    except ValueError as error:
        raise ParameterFileError(f'{source}: {error}') from None
