"""Every parameter defined once: name, type, default, bounds, description.

A :class:`Param` is the single definition of one setting. The ROS 2 nodes declare their
parameters from these definitions (descriptor, type, read-only), validate values with
:meth:`Param.validate` (the message names the parameter), the YAML files in ``config/`` are
checked against them, and the docs table is generated from them.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

TYPES = ('float', 'int', 'bool', 'str', 'float_list', 'str_list', 'per_joint')


@dataclass(frozen=True)
class Param:
    """One parameter.

    Attributes
    ----------
    name : the parameter's name (ROS parameter and settings field).
    type : one of :data:`TYPES`. ``per_joint`` takes one number (every joint) or a list
        with one number per joint.
    default : the default value (for ``per_joint``, one number).
    description : one line for the ROS descriptor and the docs; says the unit.
    low, high : bounds of a number (or of each element); ``None`` = unbounded.
    low_inclusive, high_inclusive : whether the bound itself is allowed.
    choices : the allowed values of a ``str``.
    read_only : fixed once the node runs (else changeable at run time).
    """

    name: str
    type: str
    default: object
    description: str
    low: float | None = None
    high: float | None = None
    low_inclusive: bool = True
    high_inclusive: bool = True
    choices: tuple | None = None
    read_only: bool = True

    def __post_init__(self):
        if self.type not in TYPES:
            raise ValueError(f'{self.name}: type must be one of {TYPES}, got {self.type!r}')

    def _check_number(self, value: float, what: str) -> None:
        if isinstance(value, float) and math.isnan(value):
            raise ValueError(f'{what} must be a number, got NaN')
        if self.low is not None and (value < self.low or (value == self.low
                                                          and not self.low_inclusive)):
            raise ValueError(f"{what} must be {'>=' if self.low_inclusive else '>'} "
                             f'{self.low:g}, got {value!r}')
        if self.high is not None and (value > self.high or (value == self.high
                                                            and not self.high_inclusive)):
            raise ValueError(f"{what} must be {'<=' if self.high_inclusive else '<'} "
                             f'{self.high:g}, got {value!r}')

    def validate(self, value, n_joints: int | None = None):
        """Return ``value`` converted to this parameter's type, or raise ValueError.

        The message starts with ``parameter '<name>'``. For ``per_joint`` and ``n_joints``
        given, a list must have n_joints entries; one number stays one number.
        """
        where = f'parameter {self.name!r}'
        try:
            if self.type == 'bool':
                if not isinstance(value, (bool, np.bool_)):
                    raise ValueError(f'{where} must be true or false, got {value!r}')
                return bool(value)
            if self.type == 'str':
                if not isinstance(value, str):
                    raise ValueError(f'{where} must be a string, got {value!r}')
                if self.choices is not None and value not in self.choices:
                    raise ValueError(f'{where} must be one of {list(self.choices)}, '
                                     f'got {value!r}')
                return value
            if self.type == 'str_list':
                if isinstance(value, str) or not all(isinstance(v, str) for v in value):
                    raise ValueError(f'{where} must be a list of strings, got {value!r}')
                return [str(v) for v in value]
            if self.type == 'int':
                if isinstance(value, bool) or not float(value).is_integer():
                    raise ValueError(f'{where} must be a whole number, got {value!r}')
                self._check_number(int(value), where)
                return int(value)
            if self.type == 'float':
                if isinstance(value, (bool, str)):
                    raise ValueError(f'{where} must be a number, got {value!r}')
                self._check_number(float(value), where)
                return float(value)
            # float_list and per_joint
            if self.type == 'per_joint' and isinstance(value, (int, float)) \
                    and not isinstance(value, bool):
                self._check_number(float(value), where)
                return float(value)
            if isinstance(value, (str, bytes)) or not hasattr(value, '__len__'):
                raise ValueError(f'{where} must be a list of numbers, got {value!r}')
            numbers = [float(v) for v in value]
            if self.type == 'per_joint' and n_joints is not None and len(numbers) != n_joints:
                raise ValueError(f'{where} must be one number or a list of {n_joints} '
                                 f'(one per joint), got {list(value)!r}')
            for i, v in enumerate(numbers):
                self._check_number(v, f'{where}[{i}]')
            return numbers
        except (TypeError, ValueError) as error:
            text = str(error)
            raise ValueError(text if text.startswith(where) else f'{where}: {text}') from None

    def default_for(self, n_joints: int):
        """The default for n joints: a per-joint default written as a list (the paper's three
        amplitudes) covers the first joints and the others get 0; a default of one number
        stays one number (it applies to every joint); a tuple default becomes a list."""
        default = self.default
        if self.type == 'per_joint' and isinstance(default, (tuple, list)):
            return [float(v) for v in default[:n_joints]] + [0.0] * max(0, n_joints
                                                                        - len(default))
        return list(default) if isinstance(default, tuple) else default

    def bounds_text(self) -> str:
        """The bounds as the docs show them, e.g. ``(0, 0.5)`` or ``>= 0``."""
        if self.choices is not None:
            return ' | '.join(str(c) for c in self.choices)
        if self.low is None and self.high is None:
            return ''
        if self.low is not None and self.high is not None:
            left = '[' if self.low_inclusive else '('
            right = ']' if self.high_inclusive else ')'
            return f'{left}{self.low:g}, {self.high:g}{right}'
        if self.low is not None:
            return f"{'>=' if self.low_inclusive else '>'} {self.low:g}"
        return f"{'<=' if self.high_inclusive else '<'} {self.high:g}"


def by_name(params) -> dict[str, Param]:
    """``{name: Param}``, refusing a name defined twice."""
    table: dict[str, Param] = {}
    for param in params:
        if param.name in table:
            raise ValueError(f'parameter {param.name!r} is defined twice')
        table[param.name] = param
    return table


def per_joint_list(name: str, value, n: int) -> list[float]:
    """A per-joint value of the parameter ``name`` as n numbers: one number applies to every
    joint."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return [float(value)] * n
    values = [float(v) for v in value]
    if len(values) != n:
        raise ValueError(f'parameter {name!r} must be one number or a list of {n} (one per '
                         f'joint), got {values!r}')
    return values
