"""ROS parameter declaration from the definitions of :mod:`anat_control.configuration`.

Each parameter is declared from its :class:`~anat_control.params.Param`: its description and
bounds go into the descriptor (``ros2 param describe``), read-only unless the definition says
it may change at run time, and with dynamic typing for a per-joint value (one number or a
list). Values are checked with the same definition (``Param.validate``), and the pure
conversions build the core's objects; their ``ValueError`` names the parameter. The nodes
turn it into a refused parameter: at start a clear error and exit code 2; at run time the
set fails with that reason and the old value stays.
"""
from __future__ import annotations

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from ..configuration.files import unknown_parameter_message
from ..params import Param
from .runtime import ConfigurationError


class ParameterError(ConfigurationError):
    """A parameter value the node refuses; the message names the parameter."""


def descriptor(param: Param) -> ParameterDescriptor:
    """The ROS descriptor of a definition: description, bounds, read-only, dynamic typing."""
    return ParameterDescriptor(description=param.description,
                               additional_constraints=param.bounds_text(),
                               read_only=param.read_only,
                               dynamic_typing=param.type == 'per_joint')


def _ros_value(value):
    return list(value) if isinstance(value, tuple) else value


def declare(node: Node, param: Param, default=None):
    """Declare ``param`` (default: its definition's, or ``default``) and return its value
    (from a parameter file or the command line), not yet validated.

    rclpy infers the type from the default (a list default must not be empty), except for a
    per-joint parameter, which takes a number or a list.
    """
    value = param.default if default is None else default
    try:
        return node.declare_parameter(param.name, _ros_value(value), descriptor(param)).value
    except Exception as error:  # rclpy raises several types for a value of the wrong type
        raise ParameterError(f'parameter {param.name!r}: {error}') from error


def check_unknown_parameters(node: Node, table, strict: bool) -> list[str]:
    """Warn about each parameter given to ``node`` (file or command line) that it did not
    declare, with the closest known name; with ``strict`` refuse them (ParameterError).

    ROS 2 keeps such values as overrides nobody reads, so a misspelt ``lamda2`` would leave
    λ2 at its default without a word. rclpy has no public accessor for the overrides: they
    are ``Node._parameter_overrides`` (what rcl parsed for this node: wildcard and namespaced
    sections applied), and what the node declared is in its parameters.
    """
    given = getattr(node, '_parameter_overrides', {})
    unknown = sorted(name for name in given if not node.has_parameter(name))
    messages = [unknown_parameter_message(node.get_name(), name, table) for name in unknown]
    if messages and strict:
        raise ParameterError('; '.join(messages) + ' (strict_parameters is true)')
    for message in messages:
        node.get_logger().warning(message)
    return messages
