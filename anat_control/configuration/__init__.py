"""Every node parameter defined once, and the pure conversions from parameter values to the
core's objects (no rclpy here).

* :mod:`.definitions`: :data:`PLANT_PARAMETERS`, :data:`CONTROLLER_PARAMETERS`,
  :data:`RECORDER_PARAMETERS` (each a tuple of :class:`~anat_control.params.Param`);
* :mod:`.conversions`: :func:`plant_scenario`, :func:`controller_law_settings`,
  :func:`controller_inertia_model` (M(q) for ``m_bar_source model``),
  :func:`controller_reference`, :func:`controller_trajectory_settings` and the encodings
  (effort limit 0 = none, position limits 0 and 0 = none, one number = every joint);
* :mod:`.files`: parameter YAML files: load, check, ``config/arms/<arm>.yaml``, and the
  offline run a file describes;
* :mod:`.docs`: ``docs/parameters.md`` (``python -m anat_control.configuration --markdown``).
"""
from .conversions import (
    arm_joint_names,
    controller_core_options,
    controller_core_reference,
    controller_defaults,
    controller_inertia_model,
    controller_joints,
    controller_law_settings,
    controller_reference,
    controller_reference_mode,
    controller_reference_settings,
    controller_trajectory_settings,
    effort_limits_to_law,
    law_values,
    per_joint_list,
    plant_defaults,
    plant_joint_names,
    plant_publish_order,
    plant_scenario,
    position_limits_to_core,
    preset_reference_parameters,
    preset_scenario,
    validate_values,
)
from .definitions import (
    CONTROLLER_PARAMETERS,
    LAW_PARAMETER_NAMES,
    NODE_PARAMETERS,
    PLANT_PARAMETERS,
    PRESET_PARAMETERS,
    RECORDER_PARAMETERS,
    REFERENCE_MODES,
    TRAJECTORY_PARAMETER_NAMES,
    TRAJECTORY_PARAMETERS,
)
from .files import (
    ParameterFileError,
    arm_file,
    check_nodes,
    check_parameter_file,
    load_parameter_file,
    model_file_parameters,
    offline_run,
    offline_run_nodes,
    write_parameter_file,
)

__all__ = [
    'CONTROLLER_PARAMETERS', 'LAW_PARAMETER_NAMES', 'NODE_PARAMETERS', 'PLANT_PARAMETERS',
    'PRESET_PARAMETERS', 'ParameterFileError', 'RECORDER_PARAMETERS', 'REFERENCE_MODES',
    'TRAJECTORY_PARAMETERS', 'TRAJECTORY_PARAMETER_NAMES', 'arm_file',
    'arm_joint_names', 'check_nodes', 'check_parameter_file', 'controller_core_options',
    'controller_core_reference', 'controller_defaults', 'controller_inertia_model',
    'controller_joints', 'controller_law_settings',
    'controller_reference', 'controller_reference_mode', 'controller_reference_settings',
    'controller_trajectory_settings', 'effort_limits_to_law', 'law_values', 'load_parameter_file',
    'model_file_parameters', 'offline_run', 'offline_run_nodes', 'per_joint_list', 'plant_defaults',
    'plant_joint_names', 'plant_publish_order', 'plant_scenario', 'position_limits_to_core',
    'preset_reference_parameters',
    'preset_scenario', 'validate_values', 'write_parameter_file',
]
