"""The controller core's own options, each defined once as a :class:`~anat_control.params.Param`.

:class:`CoreOptions` is generated from :data:`OPTION_PARAMETERS` as
:class:`~anat_control.laws.LawSettings` is from the laws' parameters: its fields are the
parameters, each value checked (and converted) by its ``Param`` and nowhere else. The
controller node declares the same parameters (:data:`anat_control.configuration.
CONTROLLER_PARAMETERS` holds these), so a default, a bound or a description is written once.
The options with ``read_only=False`` may change at run time (:data:`CHANGEABLE_OPTIONS`,
:meth:`ControllerCore.configure`); the others are fixed when the core is made.
"""
from __future__ import annotations

from dataclasses import field, make_dataclass, replace
import math

from ..params import Param, by_name
from ..reference.registry import GENERATED

#: The core's own reference modes; the generated ones are the registry's kinds with
#: parameters (:data:`anat_control.reference.registry.GENERATED`).
OWN_MODES = ('hold', 'trajectory')
MODES = (*OWN_MODES, *GENERATED)
ON_STATE_TIMEOUT = ('zero', 'silent')
RESUME_AFTER_STOP = ('hold', 'reference')
#: max_state_age_s by default (s), whatever the state timeout. Above what a healthy link and
#: host add to a state's delay (scheduling jitter of a non-real-time host, ms; a reliable
#: sample repaired by DDS, tens of ms), so fresh states are never refused; far below the
#: cut's queue (states up to 1.07 s old in issue 8) and below the 0.5 s state and command
#: timeouts, so a cut shorter than the timeouts is caught too; and 10 periods at 100 Hz
#: (100 at 1 kHz): a command computed from a state older than that acts on an arm that has
#: moved on under another torque. A lockstep run measures no age (``lockstep``).
DEFAULT_MAX_STATE_AGE_S = 0.1
_NONNEG = dict(low=0.0, high=math.inf, high_inclusive=False)

#: The reference mode (fixed once the core runs: a mode brings its own generator or follower).
REFERENCE_MODE = Param(
    'reference', 'str', 'hold',
    'hold: keep the measured pose (q_d = q at the first state and after every restart); '
    'trajectory: hold, and follow what arrives on ~/joint_trajectory; '
    f'{", ".join(GENERATED)}: the built-in generators of the reference kinds (the paper\'s '
    f'scenario; the arm files use {GENERATED[0]})', choices=MODES)

OPTION_PARAMETERS: tuple[Param, ...] = (
    Param('state_timeout_s', 'float', 0.5, 'stop commanding when no state came for this long '
          '(wall s; a running trajectory is aborted); the next state restarts the law, '
          'holding the measured pose (see resume_after_stop); 0 = off', read_only=False,
          **_NONNEG),
    Param('on_state_timeout', 'str', 'zero', 'zero: send one zero command on a timeout; '
          'silent: none', choices=ON_STATE_TIMEOUT, read_only=False),
    Param('max_state_age_s', 'float', DEFAULT_MAX_STATE_AGE_S, 'refuse a state older than '
          'this (s, against the estimated offset of the stamps to the local clock; real time '
          'only) and restart the law from the measured effort at the next fresh one; 0 = no '
          'limit', read_only=False, **_NONNEG),
    Param('resume_after_stop', 'str', 'hold', 'after a stop (state timeout, deactivation) '
          'the next state restarts the law: hold = holding the measured pose in every '
          f'reference mode; reference = the generated modes ({", ".join(GENERATED)}) go on with '
          "their time (the demo of the paper's scenario; hold and trajectory always hold)",
          choices=RESUME_AFTER_STOP, read_only=False),
    Param('lockstep', 'bool', False, 'the plant waits for each answer (a lockstep plant): '
          'every state is answered in order, no age is measured, so the run is the offline '
          "one; real time (false): only the newest waiting state is answered"),
)
OPTIONS_BY_NAME = by_name(OPTION_PARAMETERS)
#: The options that may change while the core runs (``read_only=False``).
CHANGEABLE_OPTIONS = tuple(p.name for p in OPTION_PARAMETERS if not p.read_only)


class _CoreOptionsMethods:
    """The methods of :class:`CoreOptions` (whose fields come from OPTION_PARAMETERS)."""

    def __post_init__(self):
        for param in OPTION_PARAMETERS:  # the one validation: each field by its Param
            object.__setattr__(self, param.name, param.validate(getattr(self, param.name)))

    def replace(self, **changes) -> CoreOptions:
        return replace(self, **changes)

    def changed(self, changes) -> CoreOptions:
        """These options with run-time ``changes`` (only :data:`CHANGEABLE_OPTIONS`)."""
        fixed = sorted(set(changes) - set(CHANGEABLE_OPTIONS))
        if fixed:
            raise ValueError(f'{fixed} cannot change while the controller runs (read only); '
                             f'changeable: {list(CHANGEABLE_OPTIONS)}')
        return replace(self, **changes)

    def to_dict(self) -> dict:
        return {param.name: getattr(self, param.name) for param in OPTION_PARAMETERS}


def _options_doc() -> str:
    lines = ["The controller core's options (:data:`OPTION_PARAMETERS`), keyword arguments "
             'only;', 'each checked by its Param.', '', 'Attributes', '----------']
    for param in OPTION_PARAMETERS:
        lines.append(f'{param.name} : {param.description} (default {param.default!r}).')
    return '\n'.join(lines)


_FIELD_TYPES = {'float': float, 'int': int, 'bool': bool, 'str': str}
CoreOptions = make_dataclass(
    'CoreOptions',
    [(p.name, _FIELD_TYPES[p.type], field(default=p.default)) for p in OPTION_PARAMETERS],
    bases=(_CoreOptionsMethods,), frozen=True, kw_only=True,
    namespace={'__doc__': _options_doc(), '__module__': __name__})
