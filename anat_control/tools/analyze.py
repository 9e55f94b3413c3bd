"""analyze: a bag of a run → the metrics table, ``metrics.json`` and the figures.

``analyze BAG --out DIR [--config FILE] [--law LAW]``: the bag's controller topics are aligned
into a Trace (:func:`anat_control.analysis.analyze.trace_from_bag`) and reported as the
offline simulator's runs are.

The settings recorded with the metrics (the law, every gain, M̄, the effort limits, the
reference mode) come from the bag: the controller publishes its effective settings as JSON
on ``/anat_controller/settings`` (latched) at start and after every accepted parameter
change, and the recorder records that topic. Every settings message is listed with its time
in ``metrics.json`` (``settings_history``); the metrics' ``gains`` are the settings in force
at the end of the run, and the output says when they changed during it (a ``ros2 param set``).
A bag without settings (recorded before the controller published them) falls back on the
controller's section of ``--config`` (the parameter file the run used), read through the
same conversions as the controller node (an effort limit of 0 there means none), and on
``--law``.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
import sys

import numpy as np

from ..analysis.analyze import AnalysisError, trace_from_bag
from ..analysis.report import report
from ..bag.reader import BagFormatError, read_bag
from ..configuration import controller_joints, controller_law_settings, load_parameter_file
from ..laws import LAWS, LawSettings
from ..topics import CONTROLLER_NODE, SETTINGS_TOPIC, SIGNALS_TOPIC
from .cli import ToolParser

DEFAULT_LAW = 'ntsosm'


def controller_gains(config: Path | None, law: str) -> dict:
    """The law settings a run used: the defaults, updated from a parameters YAML."""
    values = {}
    if config is not None:
        values = load_parameter_file(config).get(CONTROLLER_NODE, {})
    values = {**values, 'law': law}
    return controller_law_settings(values, len(controller_joints(values))).to_dict()


# --- the settings recorded in the bag -------------------------------------------------------
def law_gains(settings: dict) -> dict:
    """The ``law`` part of a settings message as the law takes it (``null`` effort limits =
    none = inf, as :meth:`LawSettings.from_dict` reads JSON), every setting validated.

    Raises
    ------
    ValueError
        A settings message without a ``law`` mapping, or with values the law refuses.
    """
    law = settings.get('law') if isinstance(settings, dict) else None
    if not isinstance(law, dict) or law.get('law') not in LAWS:
        raise ValueError(f"no 'law' mapping naming one of {list(LAWS)}: {law!r}")
    gains = LawSettings.from_dict(law)
    gains.arrays(len(settings.get('joints') or [None]))  # every field, named when wrong
    return gains.to_dict()


def _changes(before, after, prefix: str = '') -> list[tuple[str, object, object]]:
    """``(dotted key, old, new)`` for every value that differs between two settings."""
    if isinstance(before, dict) and isinstance(after, dict):
        found = []
        for key in list(before) + [k for k in after if k not in before]:
            found += _changes(before.get(key), after.get(key), f'{prefix}{key}.')
        return found
    return [] if before == after else [(prefix.rstrip('.'), before, after)]


def _settings_texts(contents, bag_path) -> list[str]:
    """The ``data`` of every settings message, in log-time order.

    Strings are not bulk-decoded fields: they are in ``TopicData.messages`` (the reader's
    per-message path). Should a reader have decoded the topic in bulk, it is read again
    per message.
    """
    data = contents[SETTINGS_TOPIC]
    messages = data.messages
    if messages is None or len(messages) != data.count:
        data = read_bag(bag_path, topics=[SETTINGS_TOPIC], bulk=False)[SETTINGS_TOPIC]
        messages = data.messages or []
    return [m.data for m in messages]


def settings_history(contents, bag_path=None) -> tuple[list[dict], list[str]]:
    """Every settings message of the bag, with its time, and warnings for unusable ones.

    Parameters
    ----------
    contents : BagContents
        From :func:`read_bag`.
    bag_path : path, optional
        The bag (default ``contents.path``), read again if the topic needs per-message decoding.

    Returns
    -------
    history : list of dict
        One entry per message that parses: ``log_time_ns`` (receive time on the recorder's
        clock), ``time_s`` (when, in the metrics' t, the change came: the t, from the state
        stamps, of the last answer on ``/anat_controller/signals`` the recorder had received
        before it, so a burst of late deliveries to a stalled recorder does not shift it;
        before the first answer, the negative receive time before that answer, as the
        settings published at start), ``changes`` (``{dotted key:
        [old, new]}`` against the entry before, empty for the first), ``settings`` (the JSON)
        and ``gains`` (the law settings as the law takes them).
    warnings : list of str
        Messages left out (not JSON, no law, values the law refuses), saying why.
    """
    if SETTINGS_TOPIC not in contents or contents[SETTINGS_TOPIC].count == 0:
        return [], []
    log_times = contents[SETTINGS_TOPIC].log_time_ns
    texts = _settings_texts(contents, bag_path or contents.path)
    answers = None
    if SIGNALS_TOPIC in contents and contents[SIGNALS_TOPIC].count:
        answers = contents[SIGNALS_TOPIC]
        if answers.stamp_ns is None:  # read without decoding it: its stamps are needed
            answers = read_bag(bag_path or contents.path, topics=[SIGNALS_TOPIC])[SIGNALS_TOPIC]
    history, warnings = [], []
    for k, (log_time_ns, text) in enumerate(zip(log_times.tolist(), texts, strict=True)):
        try:
            settings = json.loads(text)
            gains = law_gains(settings)
        except (ValueError, TypeError) as error:  # json.JSONDecodeError is a ValueError
            warnings.append(f'{SETTINGS_TOPIC} message {k} (log time {log_time_ns} ns) left '
                            f'out: {error}')
            continue
        previous = history[-1]['settings'] if history else None
        changes = {} if previous is None else {
            key: [old, new] for key, old, new in _changes(previous, settings)}
        history.append({
            'log_time_ns': int(log_time_ns),
            'time_s': None if answers is None else _run_time_s(answers, int(log_time_ns)),
            'changes': changes, 'settings': settings, 'gains': gains})
    return history, warnings


def _run_time_s(answers, log_time_ns: int) -> float:
    """The metrics' t of the last answer received before ``log_time_ns``; before the first
    answer, the (negative) receive time before it."""
    received, stamps = answers.log_time_ns, answers.stamp_ns
    last = int(np.searchsorted(received, log_time_ns, side='right')) - 1
    if last < 0:
        return (log_time_ns - int(received[0])) * 1e-9
    return (int(stamps[last]) - int(stamps[0])) * 1e-9


def _format_value(value) -> str:
    """``2`` for one value on every joint, ``[2, 2.5, 2]`` for several, ``null`` = none."""
    if isinstance(value, list) and value and all(v == value[0] for v in value):
        value = value[0]
    if isinstance(value, list):
        return '[' + ', '.join(_format_value(v) for v in value) + ']'
    if isinstance(value, float) and math.isfinite(value):
        return f'{value:g}'
    return json.dumps(value)


def _at(entry) -> str:
    return 'at ?' if entry['time_s'] is None else f"at t = {entry['time_s']:.3f} s"


def describe_history(history: list[dict]) -> list[str]:
    """Lines for the terminal: where the gains come from and every change during the run."""
    final = history[-1]
    reference = final['settings'].get('reference', {})
    lines = [f'settings from the bag ({SETTINGS_TOPIC}, {len(history)} message(s)): law '
             f"{final['gains']['law']}, reference {reference.get('mode', '?')}"]
    changed = [entry for entry in history[1:] if entry['changes']]
    for entry in changed:
        what = '; '.join(f'{key} {_format_value(old)} -> {_format_value(new)}'
                         for key, (old, new) in entry['changes'].items())
        lines.append(f'  changed during the run {_at(entry)}: {what}')
    if changed:
        lines.append('  the gains reported are those in force at the end (last changed '
                     f'{_at(changed[-1])})')
    return lines


def run_settings(contents, config: Path | None, law: str | None) -> tuple[dict, dict, list]:
    """The settings of the run for the trace, the extra entries of ``metrics.json``, and the
    lines to print.

    From the bag's settings messages when it has any (``--config`` is then not needed; a
    ``--law`` that differs from the recorded one is overridden, with a note), else from
    ``config`` and ``law``.
    """
    history, lines = settings_history(contents)
    if not history:
        law = law or DEFAULT_LAW
        source = f'--config {config}' if config is not None else "the defaults (the paper's)"
        lines.append(f'no settings in the bag ({SETTINGS_TOPIC}): gains from {source}')
        trace_settings = {'gains': controller_gains(config, law), 'settings_source': source}
        return trace_settings, {'settings_source': source, 'settings_history': []}, lines
    final = history[-1]
    recorded_law = final['gains']['law']
    if law is not None and law != recorded_law:
        lines.append(f'--law {law} ignored: the bag says the controller ran {recorded_law}')
    if config is not None:
        lines.append(f'--config {config} not used for the gains: the bag has the settings')
    lines += describe_history(history)
    changed = any(entry['changes'] for entry in history[1:])
    trace_settings = {'gains': final['gains'],
                      'reference': final['settings'].get('reference'),
                      'settings_source': 'bag', 'settings_changed_during_run': changed}
    extra = {'settings_source': 'bag', 'settings_changed_during_run': changed,
             'settings_history': history}
    return trace_settings, extra, lines


def main(argv=None) -> int:
    parser = ToolParser('analyze', __doc__)
    parser.add_argument('bag', type=Path, help='bag directory or .mcap file')
    parser.add_argument('--out', type=Path, default=Path('out/analysis'),
                        help='directory for metrics.json and the figures')
    parser.add_argument('--law', choices=LAWS,
                        help='the law the controller ran (labels and the reaching bound); '
                             f'default: the one recorded in the bag, else {DEFAULT_LAW}')
    parser.add_argument('--config', type=Path,
                        help="for bags without recorded settings: the parameters YAML whose "
                             "anat_controller gains the run used (default: the paper's)")
    parser.add_argument('--settle-time', type=float, default=5.0,
                        help='start of the steady-state window of the metrics (s, from the '
                             'first state)')
    parser.add_argument('--title',
                        help="what the figures' titles call the run (the arm, the scenario); "
                             'default: ROS 2 bag <name>')
    parser.add_argument('--no-figures', action='store_true',
                        help='the metrics only (the figures take most of the time: several '
                             'seconds for a long run or many joints)')
    args = parser.parse_args(argv)
    try:
        contents = read_bag(args.bag)
        print(f'read {args.bag}: ' + ', '.join(f'{t} {n}' for t, n in contents.counts.items())
              + (' (truncated: read up to the cut)' if contents.truncated else ''))
        trace_settings, extra, lines = run_settings(contents, args.config, args.law)
        for line in lines:
            print(line)
        law = trace_settings['gains']['law']
        trace = trace_from_bag(contents, law=law, settings=trace_settings)
        report({law: trace}, args.out, settle_time=args.settle_time,
               extra={'message_counts': contents.counts, **extra,
                      'run': args.title or f'ROS 2 bag {args.bag.resolve().name}'},
               figures=not args.no_figures)
    except (OSError, BagFormatError, AnalysisError, ValueError) as error:
        parser.error(str(error))
    return 0


if __name__ == '__main__':
    sys.exit(main())
