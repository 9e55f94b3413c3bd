"""Run-time parameter changes of the controller, without rclpy: what the node's
on-set-parameters callback does with them.

The changeable parameters are those defined with ``read_only=False``
(:data:`~anat_control.configuration.definitions.CONTROLLER_CHANGEABLE`); each belongs to one
of the core's settings (the law's, the trajectory tolerances', the core's options), and a
change is applied to the running core through :meth:`ControllerCore.configure`, all together
or not at all. A changeable parameter no setting takes would be refused with that reason
(:data:`UNAPPLIED` is empty: test_configuration checks it), never accepted and ignored.
"""
from __future__ import annotations

from collections.abc import Mapping

from .. import topics
from .conversions import controller_trajectory_settings, law_values, validate_values
from .definitions import (
    CONTROLLER_CHANGEABLE,
    LAW_PARAMETER_NAMES,
    NODE_PARAMETERS,
    OPTION_PARAMETER_NAMES,
    TRAJECTORY_PARAMETER_NAMES,
)

CONTROLLER = NODE_PARAMETERS[topics.CONTROLLER_NODE]
#: The settings a run-time change goes to, by the parameters each takes.
GROUPS = {'law': LAW_PARAMETER_NAMES, 'trajectory': TRAJECTORY_PARAMETER_NAMES,
          'options': OPTION_PARAMETER_NAMES}
#: Changeable parameters that no setting takes (refused if set; empty).
UNAPPLIED = tuple(name for name in CONTROLLER_CHANGEABLE
                  if not any(name in names for names in GROUPS.values()))


def group_changes(given: Mapping) -> dict[str, dict]:
    """The changes given, by setting (:data:`GROUPS`); ``'other'``: parameters that are not
    the controller's (``use_sim_time``: rclpy's own)."""
    groups = {group: {} for group in (*GROUPS, 'other')}
    for name, value in given.items():
        group = next((g for g, names in GROUPS.items() if name in names), 'other')
        groups[group][name] = value
    return groups


def check_changeable(given: Mapping) -> None:
    """Refuse (ValueError with the reason) a change of a read-only or an unapplied parameter."""
    fixed = sorted(name for name in given if name in CONTROLLER
                   and name not in CONTROLLER_CHANGEABLE)
    if fixed:
        raise ValueError(f'parameter(s) {fixed} are read only (fixed once the node runs)')
    unapplied = sorted(set(given) & set(UNAPPLIED))
    if unapplied:
        raise ValueError(f'parameter(s) {unapplied} are changeable but no setting takes them')


def apply_changes(core, trajectory_values: Mapping, given: Mapping) -> tuple[dict, dict]:
    """Apply run-time changes to a running core: each value checked by its definition, then
    all together by the core (:meth:`ControllerCore.configure`: nothing changes when one is
    refused).

    Parameters
    ----------
    core : ControllerCore
    trajectory_values : mapping
        The trajectory parameters as set (ROS encoding), which a change is merged into.
    given : mapping
        ``{parameter name: value}`` (ROS encoding).

    Returns
    -------
    (dict, dict)
        The trajectory parameters now set, and the changes applied by setting (the groups of
        :func:`group_changes` that are not empty, ``'other'`` left out).

    Raises
    ------
    ValueError
        Naming the parameter; nothing changed then.
    """
    check_changeable(given)
    groups = group_changes(given)
    n = core.n_joints
    law = None
    if groups['law']:
        law = core.law_settings.replace(**law_values(groups['law'], n))
    trajectory, merged = None, dict(trajectory_values)
    if groups['trajectory']:
        merged.update(validate_values(CONTROLLER, groups['trajectory'], n_joints=n,
                                      node='controller'))
        trajectory = controller_trajectory_settings(merged, core.joints)
    options = validate_values(CONTROLLER, groups['options'], node='controller')
    core.configure(law, trajectory, **options)
    return merged, {group: values for group, values in groups.items()
                    if values and group != 'other'}
