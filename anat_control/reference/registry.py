"""The reference kinds by name: adding a kind is one module in :mod:`.kinds` and one line in
_MODULES (docs/architecture.md, "How to add").

A kind module defines

* ``NAME``: the kind (a Scenario's ``reference['kind']``; the controller's ``reference``
  mode when the kind has parameters);
* ``CLASS``: the generator, a frozen dataclass whose fields are its settings, with
  ``n_joints`` and ``evaluate(t) -> (q_d, q̇_d, q̈_d, q_d⁽³⁾)``;
* ``PARAMETERS`` and ``PREFIX``: its controller parameters (:class:`~anat_control.params.
  Param`), each named ``PREFIX + <field of CLASS>``; ``()`` and None for a kind run offline
  only (``waypoints``: the controller follows goals in its ``trajectory`` mode);
* optionally ``move(start, goal) -> settings``: a move of this kind from one pose to another
  (``tune --reference KIND`` builds one across the arm file's sinusoid).

The generated kinds (with parameters) are sampled at t by the controller core, the offline
loop, the tuning and the Monte-Carlo runs (whose compiled loop has its own kernels for
``sinusoid`` and ``quintic`` and samples any other kind into a table first).
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import fields
from importlib import import_module
from types import ModuleType

from ..params import Param, by_name, per_joint_list

# One line per kind: its module in .kinds. The first generated one is the default offline
# reference (a parameter file in hold or trajectory mode runs it offline).
_MODULES = (
    'sinusoid',
    'quintic',
    'waypoints',
    'ramp',
)

KIND_MODULES: dict[str, ModuleType] = {}
for _module in (import_module(f'.kinds.{name}', __package__) for name in _MODULES):
    if _module.NAME in KIND_MODULES:
        raise TypeError(f'reference kind {_module.NAME!r} is defined by two modules')
    KIND_MODULES[_module.NAME] = _module

KINDS = tuple(KIND_MODULES)
#: The kinds with controller parameters: the controller's generated reference modes.
GENERATED = tuple(name for name, module in KIND_MODULES.items() if module.PARAMETERS)
#: Every generated kind's controller parameters, in kind order.
REFERENCE_PARAMETERS: tuple[Param, ...] = tuple(
    param for name in GENERATED for param in KIND_MODULES[name].PARAMETERS)
by_name(REFERENCE_PARAMETERS)  # refuses a parameter defined twice


def get_kind(name: str) -> ModuleType:
    """The module of the kind ``name``; an unknown name is a ValueError naming the known."""
    try:
        return KIND_MODULES[name]
    except (KeyError, TypeError):
        raise ValueError(f'reference must be one of {list(KINDS)}, got {name!r}') from None


def field_of(module: ModuleType, param: Param) -> str:
    """The field of ``module.CLASS`` that the controller parameter ``param`` sets."""
    return param.name[len(module.PREFIX):]


def make_reference(kind: str, **settings):
    """Build a reference by kind from keyword settings (lists are taken as tuples)."""
    cls = get_kind(kind).CLASS
    return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in settings.items()})


def settings_from_parameters(kind: str, values: Mapping, n: int) -> dict:
    """The settings of a generated kind for n joints from controller parameter values
    (checked by their definitions; a parameter not given takes its default for n joints;
    a per-joint one becomes n numbers)."""
    module = get_kind(kind)
    settings = {}
    for param in module.PARAMETERS:
        value = param.validate(values[param.name], n) if param.name in values \
            else param.default_for(n)
        settings[field_of(module, param)] = per_joint_list(param.name, value, n) \
            if param.type == 'per_joint' else value
    return settings


def parameters_from_settings(kind: str, settings: Mapping) -> dict:
    """The controller parameters (``reference`` and the kind's own) that give a generated
    kind these settings (a Scenario's reference without its ``kind``)."""
    module = get_kind(kind)
    if not module.PARAMETERS:
        raise ValueError(f'the {kind} reference has no controller parameters')
    names = {field_of(module, param): param.name for param in module.PARAMETERS}
    values = {'reference': kind}
    for key, value in settings.items():
        values[names[key]] = [float(v) for v in value] if isinstance(value, (list, tuple)) \
            else float(value)
    return values


def check_kind(module: ModuleType) -> None:
    """A kind's parameters must be named PREFIX + a field of its class."""
    own = {f.name for f in fields(module.CLASS)}
    wrong = [p.name for p in module.PARAMETERS
             if not (module.PREFIX and p.name.startswith(module.PREFIX)
                     and field_of(module, p) in own)]
    if wrong:
        raise TypeError(f'reference kind module {module.__name__}: parameters {wrong} must be '
                        f'named PREFIX ({module.PREFIX!r}) + a field of {module.CLASS.__name__}')


for _module in KIND_MODULES.values():
    check_kind(_module)
