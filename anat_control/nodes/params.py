"""Parameter declaration for the nodes: every parameter has a description and a type.

Validation itself lives in the pure core (``LawSettings.arrays``, ``Scenario``,
``ArmParameters``), which names the offending field; the nodes turn its ``ValueError`` into
a refused parameter (at start: a clear error and exit code 2; at run time: the set fails
with that reason and the old value stays).
"""
from __future__ import annotations

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from .runtime import ConfigurationError


class ParameterError(ConfigurationError):
    """A parameter value the node refuses; the message names the parameter."""


def declare(node: Node, name: str, default, description: str, read_only: bool = False):
    """Declare ``name`` with ``default`` and return its value (from YAML or the command line).

    A typed empty list needs a non-empty default for rclpy to infer its type, so ``default``
    must have the type the parameter takes.
    """
    descriptor = ParameterDescriptor(description=description, read_only=read_only)
    try:
        return node.declare_parameter(name, default, descriptor).value
    except Exception as error:  # rclpy raises several types for a value of the wrong type
        raise ParameterError(f'parameter {name!r}: {error}') from error


def as_float_list(name: str, value) -> list[float]:
    try:
        return [float(v) for v in value]
    except (TypeError, ValueError):
        raise ParameterError(f'parameter {name!r} must be a list of numbers, '
                             f'got {value!r}') from None


def per_joint(name: str, value) -> float | list[float]:
    """A per-joint gain: one number, or a list with one per joint."""
    if isinstance(value, (int, float)):
        return float(value)
    return as_float_list(name, value)
