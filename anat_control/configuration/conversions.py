"""Pure conversions from parameter values (ROS or YAML) to the core's objects.

``values`` is always a mapping ``{parameter name: value}`` of one node, with only the
parameters given (a parameter file's ``ros__parameters``) or all of them (what a node
declared): the defaults fill in what is missing, so both give the same result.

* :func:`plant_scenario`: the plant's :class:`~anat_control.sim.scenario.Scenario`: the
  ``scenario`` preset, on the arm ``arm`` (the preset's friction pattern fitted to the arm's
  joint count), then the values given override it;
* :func:`controller_law_settings`, :func:`controller_reference`: the controller's
  :class:`~anat_control.laws.LawSettings` and reference for n joints;
* :func:`law_values`: the only place where the ROS encoding of "no effort limit" (0) becomes
  the law's inf;
* :func:`controller_trajectory_settings`: the limits and tolerances of ``trajectory`` mode
  (:class:`~anat_control.reference.trajectory.TrajectorySettings`), where
  :func:`position_limits_to_core` is the only place where "no position limit" (0 and 0)
  becomes −inf, inf, and a ``start_tolerance`` of 0 (not checked) becomes inf;
* :func:`controller_core_reference`: the reference mode and the generator settings the
  :class:`~anat_control.control.core.ControllerCore` takes.
"""
from __future__ import annotations

from collections.abc import Mapping
import functools
import math

from .. import topics
from ..arms import load_arm
from ..arms.base import ArmPerturbation
from ..arms.registry import arm_choices_text
from ..control.options import CoreOptions
from ..laws import LawSettings
from ..params import per_joint_list
from ..reference import registry
from ..reference.trajectory import TrajectorySettings
from ..sim.scenario import Scenario, fit_perturbation, get_scenario
from .definitions import (
    LAW_PARAMETER_NAMES,
    NODE_PARAMETERS,
    OPTION_PARAMETER_NAMES,
    ROS_MODEL_ARMATURE,
    ROS_NO_EFFORT_LIMIT,
    ROS_NO_POSITION_LIMIT,
    ROS_NOT_CHECKED,
    TRAJECTORY_PARAMETER_NAMES,
)

#: The reference modes with a generator sampled at t (the offline loop runs these): the
#: registry's kinds with parameters.
GENERATED_REFERENCES = registry.GENERATED

PLANT = NODE_PARAMETERS[topics.PLANT_NODE]
CONTROLLER = NODE_PARAMETERS[topics.CONTROLLER_NODE]
RECORDER = NODE_PARAMETERS[topics.RECORDER_NODE]


def validate_values(table: Mapping, values: Mapping, n_joints: int | None = None,
                    node: str = 'node') -> dict:
    """Each value checked by its definition (``Param.validate``); an unknown name refused.

    Raises
    ------
    ValueError
        Naming the parameter (and, for an unknown one, the node and the known names).
    """
    unknown = sorted(set(values) - set(table))
    if unknown:
        raise ValueError(f'unknown {node} parameter(s) {unknown}; known: {sorted(table)}')
    return {name: table[name].validate(value, n_joints) for name, value in values.items()}


def per_joint_default(table: Mapping, name: str, n: int):
    """The default of a per-joint parameter for n joints (:meth:`Param.default_for`)."""
    return table[name].default_for(n)


# --- the plant --------------------------------------------------------------------------------
@functools.lru_cache(maxsize=32)
def _model_joint_names(arm: str) -> tuple[str, ...]:
    return tuple(load_arm(arm).joint_names)


def arm_joint_names(arm: str) -> tuple[str, ...]:
    """The joint names of an arm (a shipped name or a model file), in the model's order."""
    if arm == 'anat3':
        from ..arms.anat3 import JOINT_NAMES

        return tuple(JOINT_NAMES)
    try:
        return _model_joint_names(arm)
    except ValueError as error:
        raise ValueError(f"parameter 'arm': {error}") from error


def preset_scenario(scenario: str, arm: str, n_joints: int) -> Scenario:
    """The preset ``scenario`` on ``arm``: its perturbation pattern fitted to the arm's joints.

    The presets' initial poses are ANAT-3's: on another arm the default pose is zero (an
    arm's parameter file gives its own, away from joint limits and singularities). The
    eq. (31) disturbance was sized for ANAT-3 (on the UR5e's last wrist link it alone gives
    errors of the order of a radian): on another arm it is off unless asked for.
    """
    try:
        preset = get_scenario(scenario)
    except ValueError as error:
        raise ValueError(f"parameter 'scenario': {error}") from None
    changes = dict(arm=arm, perturbation=fit_perturbation(preset.perturbation, n_joints))
    if arm != 'anat3':
        changes.update(q0=(0.0,) * n_joints, dq0=None, disturbance_scale=0.0)
    return preset.replace(**changes)


def _ros_per_joint(value):
    return float(value) if isinstance(value, (int, float)) else [float(v) for v in value]


def _ros_armature(value):
    """ArmPerturbation's armature (None = the model's) as the ROS value (-1 = the model's)."""
    if value is None:
        return ROS_MODEL_ARMATURE
    return _ros_per_joint(value)


def plant_defaults(scenario: str = 'paper', arm: str = 'anat3') -> dict:
    """The plant parameters' values before any are given, for this preset and arm.

    These are what the plant node declares as defaults: the definitions' defaults, with the
    preset's values for the parameters marked preset and the arm's joint names.
    """
    names = arm_joint_names(arm)
    preset = preset_scenario(scenario, arm, len(names))
    defaults = {name: param.default for name, param in PLANT.items()}
    defaults.update(
        scenario=scenario, arm=arm, joints=list(names), publish_order=[''],
        rate_hz=1.0 / preset.control_period,
        disturbance_scale=float(preset.disturbance_scale),
        payload_mass=float(preset.perturbation.payload_mass),
        viscous_friction=_ros_per_joint(preset.perturbation.viscous_friction),
        coulomb_friction=_ros_per_joint(preset.perturbation.coulomb_friction),
        armature=_ros_armature(preset.perturbation.armature),
        mass_scale=float(preset.perturbation.mass_scale),
        wrist_inertia_scale=float(preset.perturbation.wrist_inertia_scale),
        noise_q_std=float(preset.noise_q_std), noise_dq_std=float(preset.noise_dq_std),
        jitter_std=float(preset.jitter_std), seed=int(preset.seed),
        initial_positions=[float(v) for v in preset.q0],
        initial_velocities=[float(v) for v in preset.initial_velocities],
        inner_step_s=0.0 if preset.inner_step is None else float(preset.inner_step))
    return defaults


def plant_joint_names(values: Mapping) -> list[str]:
    """The names the plant publishes for the arm's joints: ``joints`` or the model's."""
    arm = values.get('arm', PLANT['arm'].default)
    model = arm_joint_names(arm)
    joints = list(values.get('joints') or model)
    if len(joints) != len(model) or len(set(joints)) != len(joints) or not all(joints):
        raise ValueError(f"parameter 'joints' must be {len(model)} distinct non-empty names "
                         f'(arm {arm!r} has joints {list(model)}), got {joints}')
    return joints


def plant_publish_order(values: Mapping, joints: list[str]) -> list[str]:
    """The order of names in joint_states: ``publish_order``, or the joints'."""
    order = list(values.get('publish_order') or [''])
    names = list(joints) if order == [''] else order
    missing = [j for j in joints if j not in names]
    if missing or len(set(names)) != len(names) or not all(names):
        raise ValueError(f"parameter 'publish_order' must name every joint once and add only "
                         f'distinct names (missing {missing}), got {names}')
    return names


# ROS parameter name of each Scenario field the plant sets, for the error messages.
_SCENARIO_FIELD_PARAMETER = {'control_period': 'rate_hz', 'inner_step': 'inner_step_s',
                             'delay_samples': 'actuation_delay_samples',
                             'q0': 'initial_positions', 'dq0': 'initial_velocities'}


def plant_scenario(values: Mapping) -> Scenario:
    """The plant's Scenario from its parameter values.

    The preset named by ``scenario`` (default ``paper``) on the arm ``arm`` (default
    ``anat3``), its friction pattern fitted to the arm's joint count; then every value given
    overrides the preset's. ``duration_s`` 0 (run until stopped) keeps the preset's duration,
    which the node does not use.

    Raises
    ------
    ValueError
        Naming the parameter that is wrong.
    """
    checked = validate_values(PLANT, values, node='plant')
    merged = {**plant_defaults(checked.get('scenario', PLANT['scenario'].default),
                               checked.get('arm', PLANT['arm'].default)), **checked}
    n = len(arm_joint_names(merged['arm']))
    plant_joint_names(merged)
    for name in ('initial_positions', 'initial_velocities'):
        if len(merged[name]) not in ((n, 0) if name == 'initial_velocities' else (n,)):
            raise ValueError(f'parameter {name!r} must have {n} values (one per joint of arm '
                             f"{merged['arm']!r}), got {list(merged[name])}")
    preset = get_scenario(merged['scenario'])
    try:
        perturbation = ArmPerturbation(
            payload_mass=merged['payload_mass'],
            viscous_friction=_fit_friction('viscous_friction', merged, n),
            coulomb_friction=_fit_friction('coulomb_friction', merged, n),
            armature=_armature(merged['armature'], n),
            mass_scale=merged['mass_scale'],
            wrist_inertia_scale=merged['wrist_inertia_scale'])
        return preset.replace(
            arm=merged['arm'],
            duration=merged['duration_s'] if merged['duration_s'] > 0 else preset.duration,
            control_period=1.0 / merged['rate_hz'],
            inner_step=merged['inner_step_s'] or None,
            perturbation=perturbation,
            disturbance_scale=merged['disturbance_scale'],
            q0=tuple(merged['initial_positions']),
            # zeros = at rest = the core's None
            dq0=tuple(merged['initial_velocities']) if any(merged['initial_velocities'])
            else None,
            noise_q_std=merged['noise_q_std'], noise_dq_std=merged['noise_dq_std'],
            jitter_std=merged['jitter_std'], seed=merged['seed'],
            delay_samples=merged['actuation_delay_samples'])
    except ValueError as error:
        text = str(error)
        for field, parameter in _SCENARIO_FIELD_PARAMETER.items():
            if text.startswith(field + ' '):
                text = f'parameter {parameter!r} ({field}): ' + text[len(field) + 1:]
        raise ValueError(text) from None


def _armature(value, n: int):
    """ROS ``armature`` (-1 = the model's; one number = every joint) in ArmPerturbation's
    terms (None = the model's): the one conversion."""
    values = per_joint_list('armature', value, n)
    if all(v == ROS_MODEL_ARMATURE for v in values):
        return None
    if not all(math.isfinite(v) and v >= 0 for v in values):
        raise ValueError(f"parameter 'armature' must be -1 (the model's, on every joint) or "
                         f'finite values >= 0 kg·m², got {values}')
    return values[0] if len(set(values)) == 1 else tuple(values)


def _fit_friction(name: str, values: Mapping, n: int):
    value = values[name]
    return float(value) if isinstance(value, float) else tuple(per_joint_list(name, value, n))


# --- the controller ---------------------------------------------------------------------------
def effort_limits_to_law(value):
    """ROS ``effort_limits`` (0 = none) in the law's terms (inf = none): the one conversion."""
    def one(limit):
        return math.inf if limit == ROS_NO_EFFORT_LIMIT else float(limit)

    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return one(value)
    return [one(v) for v in value]


def law_values(values: Mapping, n_joints: int | None = None) -> dict:
    """The law settings among ``values``, validated and in LawSettings' terms.

    Parameters that are not law settings are ignored; a per-joint gain stays one number or a
    list (checked to have ``n_joints`` entries when given).
    """
    law = {name: CONTROLLER[name].validate(value, n_joints)
           for name, value in values.items() if name in LAW_PARAMETER_NAMES}
    if 'effort_limits' in law:
        law['effort_limits'] = effort_limits_to_law(law['effort_limits'])
    return law


def controller_law_settings(values: Mapping, n: int) -> LawSettings:
    """The controller's LawSettings for n joints from its parameter values.

    A per-joint gain given as one number applies to every joint; ``effort_limits`` 0 means
    no limit. The settings are validated together (``LawSettings.arrays``).
    """
    settings = LawSettings(**law_values(values, n))
    settings.arrays(n)
    return settings


def controller_inertia_model(values: Mapping, joints):
    """The nominal inertia model of ``m_bar_source model``: ``q -> M(q)`` of the controlled
    joints, from ``model_file`` or else ``robot_description``
    (:class:`~anat_control.arms.inertia.ModelInertia`); None when neither is given.

    Raises
    ------
    ValueError
        Naming the parameter: ``m_bar_source`` is model and no model is given, or the model
        cannot be loaded (its path and the loader's reason), or lacks a controlled joint.
    """
    from ..arms.inertia import load_model_inertia  # MuJoCo only when a model is given

    given = {name: CONTROLLER[name].validate(values.get(name, CONTROLLER[name].default))
             for name in ('m_bar_source', 'model_file', 'robot_description')}
    model = load_model_inertia(joints, given['model_file'], given['robot_description'])
    if model is None and given['m_bar_source'] == 'model':
        raise ValueError("parameter 'm_bar_source' is model, but no arm model is given: set "
                         f"'model_file' ({arm_choices_text()}) or "
                         "'robot_description' (the URDF text), or use m_bar_source constant")
    return model


def controller_defaults(n: int) -> dict:
    """The controller parameters' values before any are given, for n joints."""
    return {name: param.default_for(n) for name, param in CONTROLLER.items()}


def controller_core_options(values: Mapping):
    """The core's options (:class:`~anat_control.control.options.CoreOptions`) among the
    controller's parameter values (those not given take their defaults)."""
    return CoreOptions(**{name: values[name] for name in OPTION_PARAMETER_NAMES
                          if name in values})


def controller_reference_settings(values: Mapping, n: int) -> dict:
    """The generator reference as a Scenario holds it: ``{'kind': 'sinusoid', ...}``.

    The kind of ``reference`` when it is a generated one (:data:`GENERATED_REFERENCES`),
    else the first of them (the sinusoid of the ``reference_*`` parameters): the offline
    loop runs generators only, and ``hold`` and ``trajectory`` have none
    (:func:`anat_control.configuration.offline_run` refuses a file in those modes; without a
    ``reference`` given this is the sinusoid of the defaults).
    """
    given = {name: CONTROLLER[name].validate(value, n) for name, value in values.items()
             if name in CONTROLLER}
    mode = given.get('reference', CONTROLLER['reference'].default)
    kind = mode if mode in GENERATED_REFERENCES else GENERATED_REFERENCES[0]
    return {'kind': kind, **registry.settings_from_parameters(kind, given, n)}


def controller_reference_mode(values: Mapping) -> str:
    """The ``reference`` mode given, else the default (``hold``)."""
    return CONTROLLER['reference'].validate(values.get('reference',
                                                       CONTROLLER['reference'].default))


def controller_reference(values: Mapping, n: int):
    """The controller's generator (Sinusoid or QuinticMove) for n joints; None in ``hold``
    and ``trajectory`` (the arm gives the reference)."""
    if controller_reference_mode(values) not in GENERATED_REFERENCES:
        return None
    settings = dict(controller_reference_settings(values, n))
    return registry.make_reference(settings.pop('kind'), **settings)


def controller_core_reference(values: Mapping, n: int) -> tuple[str, dict | None]:
    """``(reference, reference_settings)`` as :class:`~anat_control.control.core.ControllerCore`
    takes them: the mode, and the generator's settings (None in ``hold`` and ``trajectory``).
    """
    mode = controller_reference_mode(values)
    if mode not in GENERATED_REFERENCES:
        return mode, None
    settings = dict(controller_reference_settings(values, n))
    settings.pop('kind')
    return mode, settings


def position_limits_to_core(position_min, position_max, joints) -> tuple[list, list]:
    """ROS ``position_min``/``position_max`` (a joint with both 0 = no limits) in the core's
    terms (−inf, inf = none): the one conversion.

    Raises
    ------
    ValueError
        Naming the parameters and the joints, for a minimum not below its maximum (other than
        0 and 0).
    """
    joints = list(joints)
    n = len(joints)
    low = per_joint_list('position_min', position_min, n)
    high = per_joint_list('position_max', position_max, n)
    core_low, core_high, wrong = [], [], []
    for i, (a, b) in enumerate(zip(low, high, strict=True)):
        if a == b == ROS_NO_POSITION_LIMIT:
            core_low.append(-math.inf)
            core_high.append(math.inf)
            continue
        if not a < b:
            wrong.append(i)
        core_low.append(a)
        core_high.append(b)
    if wrong:
        raise ValueError(
            "parameters 'position_min', 'position_max': the minimum must be below the maximum "
            '(both 0 = no limits), got ' + ', '.join(
                f'[{low[i]:g}, {high[i]:g}] for joint {joints[i]}' for i in wrong))
    return core_low, core_high


def _not_checked_to_inf(values: list[float]) -> list[float]:
    return [math.inf if v == ROS_NOT_CHECKED else v for v in values]


def controller_trajectory_settings(values: Mapping, joints) -> TrajectorySettings:
    """The limits and tolerances of ``trajectory`` mode from the controller's parameters.

    Parameters not given take their defaults (no limits; path and goal tolerances not
    checked; JTC's stopped-velocity tolerance 0.01 rad/s; ``goal_time`` 0; a start tolerance
    of 0.01 rad). ``position_min = position_max = 0`` means no limits for that joint, a
    ``start_tolerance`` of 0 "not checked" (any distance); the path and goal tolerances keep
    their 0, which means "not checked" to the core too.

    Raises
    ------
    ValueError
        Naming the parameter.
    """
    joints = list(joints)
    n = len(joints)
    given = {name: CONTROLLER[name].validate(value, n) for name, value in values.items()
             if name in TRAJECTORY_PARAMETER_NAMES}
    merged = {**{name: CONTROLLER[name].default for name in TRAJECTORY_PARAMETER_NAMES},
              **given}
    low, high = position_limits_to_core(merged['position_min'], merged['position_max'], joints)
    try:
        return TrajectorySettings(
            joints=tuple(joints), position_min=low, position_max=high,
            path_tolerance=per_joint_list('path_tolerance', merged['path_tolerance'], n),
            goal_tolerance=per_joint_list('goal_tolerance', merged['goal_tolerance'], n),
            stopped_velocity_tolerance=merged['stopped_velocity_tolerance'],
            goal_time=merged['goal_time'],
            start_tolerance=_not_checked_to_inf(
                per_joint_list('start_tolerance', merged['start_tolerance'], n)),
            allow_partial_joints_goal=merged['allow_partial_joints_goal'],
            allow_nonzero_velocity_at_trajectory_end=merged[
                'allow_nonzero_velocity_at_trajectory_end'],
            interpolation_method=merged['interpolation_method'],
            cmd_timeout=merged['cmd_timeout'],
            continuous_joints=tuple(j for j in merged['continuous_joints'] if j))
    except ValueError as error:
        text = str(error)
        raise ValueError(text if text.startswith('parameter') else
                         f'trajectory parameters: {text}') from None


def preset_reference_parameters(scenario: str, arm: str) -> dict:
    """The controller parameters that give it the reference of the preset ``scenario``.

    Only for anat3 (the presets' references are ANAT-3's) and a preset with a reference of
    its own (``quintic``); else ``{}``: the controller's parameter file gives the reference.
    """
    reference = dict(get_scenario(scenario).reference)
    kind = reference.pop('kind')
    if arm != 'anat3' or (kind == GENERATED_REFERENCES[0] and not reference):
        return {}
    return registry.parameters_from_settings(kind, reference)


def controller_joints(values: Mapping) -> list[str]:
    """The controlled joints: ``joints`` or the default (ANAT-3's)."""
    joints = list(values.get('joints') or CONTROLLER['joints'].default)
    if len(set(joints)) != len(joints) or not all(joints):
        raise ValueError(f"parameter 'joints' must be distinct non-empty names, got {joints}")
    return joints
