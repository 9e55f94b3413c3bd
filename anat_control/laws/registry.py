"""The laws by name: adding a law is one module (like :mod:`.smc`) and one line in _MODULES.

A law module defines

* ``NAME`` (the ``law`` setting) and ``PARAMETERS`` (its settings, as
  :class:`~anat_control.params.Param`: ``per_joint`` ones become its gain rows, in order, the
  others its scalar settings, a ``str`` with choices passed as the index of its value);
* its layouts ``GAINS``, ``SCALARS``, ``STATE``, ``OUT``, extending those of :mod:`.tde`
  (``OUT`` stages one ``next_<row>`` for each row the law adds to ``STATE``);
* ``command``, its kernel for v_k, σ and S, and ``step_row``/``step_batch``, the
  :mod:`.tde` kernels with that command compiled in.
"""
from __future__ import annotations

from importlib import import_module
from types import ModuleType

from ..params import Param, by_name
from . import supervisor, tde

# One line per law: its module in this package. The first is the default law.
_MODULES = (
    'ntsosm',
    'smc',
    'tdc',
    'super_twisting',
)

LAW_MODULES: dict[str, ModuleType] = {}
for _module in (import_module(f'.{name}', __package__) for name in _MODULES):
    if _module.NAME in LAW_MODULES:
        raise TypeError(f'law {_module.NAME!r} is defined by two modules')
    LAW_MODULES[_module.NAME] = _module

LAWS = tuple(LAW_MODULES)

#: Every law setting, defined once: the law, the shared TDE part, then each law's own.
LAW_PARAMETERS: tuple[Param, ...] = (
    Param('law', 'str', LAWS[0], f"the control law: {', '.join(LAWS)} (a change resets it)",
          choices=LAWS, read_only=False),
    *tde.PARAMETERS,
    *supervisor.PARAMETERS,
    *(param for law in LAW_MODULES.values() for param in law.PARAMETERS),
)
PARAMETERS_BY_NAME = by_name(LAW_PARAMETERS)  # refuses a setting defined twice


def get_law(name: str) -> ModuleType:
    """The module of the law ``name``; an unknown name is a ValueError naming the known."""
    try:
        return LAW_MODULES[name]
    except (KeyError, TypeError):
        raise ValueError(f'unknown law {name!r}; known laws: {list(LAWS)}') from None


def gain_parameters(law: ModuleType) -> tuple[Param, ...]:
    """The per-joint settings of ``law``'s gain rows (the shared ones first), in row order."""
    return tuple(p for p in (*tde.PARAMETERS, *law.PARAMETERS) if p.type == 'per_joint')


def scalar_parameters(law: ModuleType) -> tuple[Param, ...]:
    """The scalar settings of ``law``'s scalar row (the shared ones first), in order."""
    return tuple(p for p in (*tde.PARAMETERS, *law.PARAMETERS) if p.type != 'per_joint')


def check_layouts(law: ModuleType) -> None:
    """A law's layouts must extend the TDE ones and name its settings in order."""
    def fields(layout):
        return tuple(layout._fields)
    problems = []
    for what, layout, shared in (('GAINS', law.GAINS, tde.GAINS),
                                 ('SCALARS', law.SCALARS, tde.SCALARS),
                                 ('STATE', law.STATE, tde.STATE), ('OUT', law.OUT, tde.OUT)):
        if fields(layout)[:len(shared)] != fields(shared):
            problems.append(f'{what} must start with the rows of tde.{what}')
    if fields(law.GAINS) != tuple(p.name for p in gain_parameters(law)):
        problems.append('GAINS must name its per-joint PARAMETERS in order')
    if fields(law.SCALARS) != tuple(p.name for p in scalar_parameters(law)):
        problems.append('SCALARS must name its other PARAMETERS in order')
    own_state = fields(law.STATE)[len(tde.STATE):]
    if fields(law.OUT)[len(tde.OUT):] != tuple(f'next_{row}' for row in own_state):
        problems.append('OUT must stage next_<row> for each row it adds to STATE')
    if problems:
        raise TypeError(f'law module {law.__name__}: ' + '; '.join(problems))


for _module in LAW_MODULES.values():
    check_layouts(_module)
