"""One command-line style for every tool: the name the user types, defaults in the help,
one-line errors with exit code 2.

* :class:`ToolParser`: ``argparse`` with the console script's name as ``prog``, each option's
  default appended to its help (unless the help already says it), the description's
  reStructuredText markup dropped, and an error printed as one line
  (``simulate: error: ... (see simulate --help)``) with exit code 2;
* :func:`scheduler_argument`: ``--scheduler`` of ``tune`` and ``robustness`` (``local``,
  ``serial`` or a Dask scheduler address);
* :func:`positive_float`, :func:`positive_int`: values that must be > 0;
* :func:`show_progress`: whether a long tool shows its progress bar.
"""
from __future__ import annotations

import argparse
import re
import sys

SCHEDULER_HELP = ("where the runs go: local (a Dask cluster on this machine, --workers "
                  "processes), serial (this process, one run after another) or the address "
                  "of a running Dask scheduler (tcp://HOST:8786)")
LOCAL = 'local'


class _Formatter(argparse.RawDescriptionHelpFormatter):
    """The default of an option after its help (``(default: 5.0)``), unless there is none
    to show or the help names it already."""

    def _get_help_string(self, action):
        text = action.help or ''
        default = action.default
        if not action.option_strings or default is None or default is False or \
                default == argparse.SUPPRESS or 'default' in text:
            return text
        if isinstance(default, (list, tuple)):
            default = ' '.join(str(v) for v in default)
        return f'{text} (default: {default})'


class ToolParser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` in the tools' one style (see the module docstring).

    Parameters
    ----------
    prog : str
        The console script's name (what the user types: ``simulate``, not
        ``python -m anat_control.simulate``).
    doc : str
        The tool's module docstring: its first line is the description.
    """

    def __init__(self, prog: str, doc: str, **kwargs):
        description = re.sub(r'``([^`]*)``', r'\1', doc.strip().split('\n\n')[0])
        description = ' '.join(description.split())
        super().__init__(prog=prog, description=description, formatter_class=_Formatter,
                         **kwargs)

    def error(self, message: str):
        """One line on stderr, exit code 2 (argparse prints the usage block first)."""
        message = ' '.join(str(message).split())
        self.exit(2, f'{self.prog}: error: {message} (see {self.prog} --help)\n')


def scheduler_argument(text: str) -> str | None:
    """``--scheduler``: ``local`` → None (the Engine's local cluster), ``serial``, or an
    address with a scheme or a port (``tcp://host:8786``, ``host:8786``)."""
    if text == LOCAL:
        return None
    if text == 'serial' or re.fullmatch(r'[a-z]+://\S+|[\w.\-]+:\d+', text):
        return text
    raise argparse.ArgumentTypeError(
        f"{text!r} is not local, serial or a Dask scheduler address (tcp://HOST:PORT)")


def positive_float(text: str) -> float:
    """A finite number > 0 (a duration, a rate)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a number') from None
    if not 0 < value < float('inf'):
        raise argparse.ArgumentTypeError(f'{text!r} must be a number > 0')
    return value


def positive_int(text: str) -> int:
    """A whole number >= 1 (a count of workers, of samples)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a whole number') from None
    if value < 1:
        raise argparse.ArgumentTypeError(f'{text!r} must be >= 1')
    return value


def show_progress(quiet: bool) -> bool:
    """A progress bar unless ``--quiet`` or stdout or stderr (where the bar goes) is not a
    terminal (a log file, a pipe, a test)."""
    return not quiet and sys.stdout.isatty() and sys.stderr.isatty()


def say(text: str) -> None:
    """A line on stdout at once (the engine's note on where the cluster is)."""
    print(text, flush=True)
