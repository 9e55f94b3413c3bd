"""The parameters of each node, each defined once as a :class:`~anat_control.params.Param`.

The nodes declare their ROS parameters from these tables, validate values with them, the
YAML files of ``config/`` are checked against them, and ``docs/parameters.md`` is generated
from them (``python -m anat_control.configuration --markdown``).

Encodings that differ from the core's, each converted in one place
(:mod:`anat_control.configuration.conversions`):

* ``effort_limits``: in ROS parameters 0 means "no limit", as ros2_control users write it;
  the law's own encoding is inf;
* ``inner_step_s``: 0 means the arm's own default step (the core's None);
* ``armature``: -1 means the model's own (ArmPerturbation's None);
* ``position_min`` / ``position_max``: a joint with both 0 has no position limits (the core's
  −inf / inf);
* the trajectory tolerances, ``start_tolerance`` included: 0 means not checked (JTC's
  meaning; the core's ``start_tolerance`` inf);
* a per-joint value given as one number applies to every joint.

The plant parameters marked *preset* take their default from the ``scenario`` preset (the
``robust`` preset's payload, friction and noise, for example): a parameter file that leaves
them out gets the preset's values; one that sets them overrides the preset.
"""
from __future__ import annotations

from dataclasses import replace
import math

from .. import topics
from ..arms.registry import DEFAULT_ARM, arm_choices_text
from ..control.options import MODES, OPTION_PARAMETERS, REFERENCE_MODE
from ..laws import LAW_PARAMETERS as _LAW_PARAMETERS
from ..laws.tde import MAX_DELAY_SAMPLES
from ..params import Param, by_name
from ..reference.registry import REFERENCE_PARAMETERS as KIND_PARAMETERS
from ..reference.trajectory_parameters import TRAJECTORY_SETTINGS_PARAMETERS
from ..sim.scenario import SCENARIOS

INF = math.inf
PAPER = SCENARIOS['paper']


# --- the law's settings, as the controller's ROS parameters --------------------------------
#: The one place where the ROS encoding of "no effort limit" (0) is defined; the conversion
#: to the law's inf is :func:`anat_control.configuration.conversions.law_values`.
ROS_NO_EFFORT_LIMIT = 0.0


def _ros_law_parameter(param: Param) -> Param:
    if param.name != 'effort_limits':
        return param
    return replace(param, default=ROS_NO_EFFORT_LIMIT, low=0.0, low_inclusive=True,
                   high=INF, high_inclusive=False,
                   description='|τ| bound per joint (N·m), 0 = none; the clamped torque is '
                               'fed back to the TDE')


LAW_PARAMETERS = tuple(_ros_law_parameter(p) for p in _LAW_PARAMETERS)
LAW_PARAMETER_NAMES = tuple(p.name for p in LAW_PARAMETERS)

# --- plant ------------------------------------------------------------------------------------
#: Plant parameters whose default comes from the ``scenario`` preset (left out of the arm
#: files, so that ``scenario: robust`` really brings the robust perturbations).
PRESET_PARAMETERS = ('rate_hz', 'disturbance_scale', 'payload_mass', 'viscous_friction',
                     'coulomb_friction', 'armature', 'mass_scale', 'wrist_inertia_scale',
                     'noise_q_std', 'noise_dq_std', 'jitter_std', 'seed',
                     'initial_positions', 'initial_velocities', 'inner_step_s')

#: The ROS encoding of "the model's own armature" (ArmPerturbation's None); converted in
#: :func:`anat_control.configuration.conversions.plant_scenario`.
ROS_MODEL_ARMATURE = -1.0
_ARM_TEXT = arm_choices_text()
_STRICT_TEXT = ('a parameter given to the node (file or command line) that it does not know '
                '(a misspelt name, which ROS 2 would ignore): false = a warning naming the '
                'closest known name; true = refuse to start (configure fails)')
_NONNEG = dict(low=0.0, high=INF, high_inclusive=False)

PLANT_PARAMETERS = (
    Param('scenario', 'str', 'paper', 'preset giving the defaults of the parameters marked '
          'preset (perturbations, noise, pose)', choices=tuple(sorted(SCENARIOS))),
    Param('arm', 'str', DEFAULT_ARM, f'the arm model: {_ARM_TEXT}'),
    Param('joints', 'str_list', (), "names published for the arm's joints, in the model's "
          'order (= the order of the effort command); default: the model\'s joint names; '
          'renaming keeps the count'),
    Param('publish_order', 'str_list', ('',), 'order of names in joint_states; may add extra '
          '(unactuated, zero) joints; [""] = the order of joints'),
    Param('rate_hz', 'float', 1.0 / PAPER.control_period, 'state rate (Hz): 1 / L',
          low=1.0, high=10000.0),
    Param('clock', 'str', 'realtime', 'realtime (wall timer) or lockstep (publishes /clock, '
          'waits for each answer: the offline trajectory exactly)',
          choices=('realtime', 'lockstep')),
    Param('command_timeout_s', 'float', 0.5, 'act on on_command_timeout when no command came '
          'for this long (wall s); 0 = off', **_NONNEG),
    Param('on_command_timeout', 'str', 'zero_torque',
          'real time, on a command timeout: zero_torque (the arm falls under gravity: the '
          'worst case a controller has to resume from) or brake (the arm stops where it is '
          'and is held, as a real driver\'s brakes do, until the next command)',
          choices=('zero_torque', 'brake')),
    Param('command_max_age_s', 'float', 0.1, 'real time: refuse a command older than this (s, '
          'its DDS source timestamp against the estimated offset of the two clocks), as one '
          'delivered late after a cut link; 0 = no limit', **_NONNEG),
    Param('diagnostics_period_s', 'float', 1.0, 'publish a DiagnosticArray on /diagnostics '
          'this often (s); 0 = off', **_NONNEG),
    Param('duration_s', 'float', 0.0, 'stop after this much plant time (s); 0 = run until '
          'stopped', **_NONNEG),
    Param('start_on_first_command', 'bool', True,
          'realtime: hold the arm still (brakes) until the first command arrives'),
    Param('start_subscribers', 'int', 1, 'publish nothing until joint_states has this many '
          'subscribers, so that a recorder misses no state', low=0),
    Param('start_clock_subscribers', 'int', 0,
          'lockstep: also wait until /clock has this many subscribers (a recorder of it)',
          low=0),
    Param('qos_reliability', 'str', 'reliable', 'joint_states reliability',
          choices=('reliable', 'best_effort')),
    Param('disturbance_scale', 'float', PAPER.disturbance_scale,
          'scale of the disturbance τ_d of eq. (31); 0 = none; default: the preset\'s on '
          'anat3, 0 on other arms (it was sized for ANAT-3)', **_NONNEG),
    Param('payload_mass', 'float', PAPER.perturbation.payload_mass,
          'point payload at the tool (kg), unknown to the controller', **_NONNEG),
    Param('viscous_friction', 'per_joint', 0.0,
          'viscous friction added per joint (N·m·s/rad), unknown to the controller',
          **_NONNEG),
    Param('coulomb_friction', 'per_joint', 0.0,
          'smooth Coulomb friction added per joint (N·m), unknown to the controller',
          **_NONNEG),
    Param('armature', 'per_joint', ROS_MODEL_ARMATURE,
          "rotor inertia per joint (kg·m²), replacing the model's, unknown to the controller; "
          "-1 = the model's (an ideal link-side torque interface is 0)",
          low=ROS_MODEL_ARMATURE, high=INF, high_inclusive=False),
    Param('mass_scale', 'float', PAPER.perturbation.mass_scale,
          'multiplies the mass and inertia of every link, unknown to the controller',
          low=0.0, low_inclusive=False, high=INF, high_inclusive=False),
    Param('wrist_inertia_scale', 'float', PAPER.perturbation.wrist_inertia_scale,
          'multiplies, on top of mass_scale, the mass and inertia of the links the last '
          'three joints move (the last joint on an arm of fewer than six): a similar arm with '
          'lighter or heavier wrists', low=0.0, low_inclusive=False, high=INF,
          high_inclusive=False),
    Param('noise_q_std', 'float', PAPER.noise_q_std,
          'std of the position measurement noise (rad)', **_NONNEG),
    Param('noise_dq_std', 'float', PAPER.noise_dq_std,
          'std of the velocity measurement noise (rad/s)', **_NONNEG),
    Param('jitter_std', 'float', PAPER.jitter_std,
          'lockstep: std of the sample period (s), truncated to ±L/2, as offline', **_NONNEG),
    Param('seed', 'int', PAPER.seed, 'seed of the noise and the jitter', low=0),
    Param('initial_positions', 'float_list', PAPER.q0,
          'initial q (rad), one per joint; default: the preset\'s on anat3, zeros on '
          'other arms'),
    Param('initial_velocities', 'float_list', (),
          'initial q̇ (rad/s), one per joint; default: at rest'),
    Param('inner_step_s', 'float', PAPER.inner_step,
          "largest integration step (s); 0 = the arm's own (RK4 0.5 ms on anat3, 1 ms on "
          'MuJoCo arms); at most 1 / rate_hz', **_NONNEG),
    Param('actuation_delay_samples', 'int', 0, 'lockstep: a command acts this many samples '
          'after the state it answers (zero torque before); a driver that forwards commands '
          'at its next cycle is 1 late', low=0, high=MAX_DELAY_SAMPLES),
    Param('strict_parameters', 'bool', False, _STRICT_TEXT),
)

# --- controller -------------------------------------------------------------------------------
#: The reference modes (:data:`anat_control.control.options.MODES`); a real arm starts in hold.
REFERENCE_MODES = MODES
#: The reference mode, then each generated kind's parameters (its module in
#: :mod:`anat_control.reference.kinds`, found through :mod:`anat_control.reference.registry`).
REFERENCE_PARAMETERS = (REFERENCE_MODE, *KIND_PARAMETERS)

# --- trajectory mode: limits and tolerances, JTC's names where JTC has the setting ---------
#: The one place where the ROS encoding of "no position limit" is defined: a joint whose
#: position_min and position_max are both this value has none (the core's −inf, inf); the
#: conversion is :func:`anat_control.configuration.conversions.position_limits_to_core`.
ROS_NO_POSITION_LIMIT = 0.0
#: The ROS encoding of "not checked" of every tolerance (JTC's 0).
ROS_NOT_CHECKED = 0.0
#: What the ROS parameters say differently from the core's settings (the encodings above).
_ROS_TRAJECTORY = {
    'position_min': dict(default=ROS_NO_POSITION_LIMIT, description=(
        'trajectory: lowest position a trajectory point may give, per joint (rad); a joint '
        'with position_min = position_max = 0 has no limits')),
    'position_max': dict(default=ROS_NO_POSITION_LIMIT, description=(
        'trajectory: highest position a trajectory point may give, per joint (rad); 0 and 0 '
        '= no limits')),
    'start_tolerance': dict(description=(
        'trajectory: largest distance of a first point at time_from_start 0 from the '
        'desired position, per joint (rad), else the goal is refused (JTC would jump to '
        'it); 0 = not checked')),
    'continuous_joints': dict(default=('',), description=(
        'trajectory: joints that turn without limit (angles wrap at ±π: goals take the short '
        "way, errors are wrapped); JTC reads them from the URDF; [''] = none")),
}


def _ros_trajectory_parameter(param: Param) -> Param:
    """The controller parameter of a trajectory setting: finite numbers (the core's inf is
    the ROS encodings' 0), and what :data:`_ROS_TRAJECTORY` says."""
    changes = dict(_ROS_TRAJECTORY.get(param.name, {}))
    if param.type in ('float', 'per_joint'):
        if param.low is None:
            changes.update(low=-INF, low_inclusive=False)
        if param.high is None:
            changes.update(high=INF, high_inclusive=False)
    return replace(param, **changes)


TRAJECTORY_PARAMETERS = tuple(_ros_trajectory_parameter(p)
                              for p in TRAJECTORY_SETTINGS_PARAMETERS)
TRAJECTORY_PARAMETER_NAMES = tuple(p.name for p in TRAJECTORY_PARAMETERS)
OPTION_PARAMETER_NAMES = tuple(p.name for p in OPTION_PARAMETERS)

CONTROLLER_PARAMETERS = (
    Param('joints', 'str_list', ('joint1', 'joint2', 'joint3'),
          'controlled joints, in the order of the effort command (picked by name out of '
          'joint_states)'),
    *LAW_PARAMETERS,
    Param('model_file', 'str', '',
          "the arm model M̄ is taken from with m_bar_source model: "
          f"{_ARM_TEXT} (as the plant's arm; a relative path from the working "
          "directory); the controller's joints are found in it by name; empty = "
          'robot_description'),
    Param('robot_description', 'str', '',
          'the URDF (or MJCF) text of the arm, as ROS arms publish it and ros2_control passes '
          'it to controllers: the model of m_bar_source model when model_file is empty '
          '(package:// meshes are dropped: M(q) needs only the inertials)'),
    *REFERENCE_PARAMETERS,
    *TRAJECTORY_PARAMETERS,
    *OPTION_PARAMETERS,
    Param('autostart', 'bool', False, 'configure and activate at start; false = a managed '
          'node, unconfigured until its lifecycle services are called (as ros2_control '
          'controllers wait for their spawner); bringup activates it'),
    Param('diagnostics_period_s', 'float', 1.0, 'publish a DiagnosticArray on /diagnostics '
          'this often (s); 0 = off', **_NONNEG),
    Param('action_monitor_rate', 'float', 20.0, 'trajectory: feedback of a running '
          "FollowJointTrajectory goal this often (Hz); JTC's", low=0.0, low_inclusive=False,
          high=1000.0),
    Param('state_qos', 'str', 'best_effort', 'joint_states subscription: best_effort '
          '(matches any publisher) or reliable', choices=('best_effort', 'reliable')),
    Param('profile_output', 'str', '', 'write per-state processing times (JSON: wall '
          'and thread CPU time, µs) to this file at exit; empty = do not'),
    Param('strict_parameters', 'bool', False, _STRICT_TEXT),
)

# --- recorder ---------------------------------------------------------------------------------
RECORDER_PARAMETERS = (
    Param('topics', 'str_list', topics.RECORDED_TOPICS,
          'topics to record; each is subscribed once it has a publisher'),
    Param('output', 'str', '', 'bag directory to create (must not exist or be empty); '
          'empty = bags/anat_<UTC timestamp>'),
    Param('flush_interval_s', 'float', 0.5, 'longest time (s) recorded data stays in memory: '
          'bounds what a crash or SIGKILL loses', low=0.0, low_inclusive=False, high=INF,
          high_inclusive=False),
)

#: Parameters every ROS 2 node has (rclpy declares them); allowed in a parameter file.
BUILTIN_PARAMETERS = ('use_sim_time', 'start_type_description_service')

#: The parameters of each node, by node name (the top-level keys of a parameter file).
NODE_PARAMETERS = {
    topics.PLANT_NODE: by_name(PLANT_PARAMETERS),
    topics.CONTROLLER_NODE: by_name(CONTROLLER_PARAMETERS),
    topics.RECORDER_NODE: by_name(RECORDER_PARAMETERS),
}
#: The controller parameters that may change while it runs (``read_only=False``): the node
#: applies each (:func:`anat_control.configuration.runtime.apply_changes`) or refuses it.
CONTROLLER_CHANGEABLE = tuple(p.name for p in CONTROLLER_PARAMETERS if not p.read_only)
