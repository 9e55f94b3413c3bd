"""One command-line style across the tools: a bad input is one line on stderr and exit code 2.

Each tool's ``main`` runs in this process with a list of bad inputs (an unknown option value,
a value out of range, a missing file, a bad scheduler address, an unreachable scheduler): it
must end with exit code 2 and exactly one line on stderr, ``<program>: error: ...``, the
program named as the user types it (the console script), never a traceback (an exception
escaping ``main`` fails the test). Nothing here starts a ROS node: every input is refused
before that.
"""
from __future__ import annotations

import importlib

import pytest

from anat_control.tuning import engine

pytestmark = pytest.mark.unit

BAD_INPUTS = {
    'simulate': [
        ['--arm', 'no_such_arm'], ['--arm', 'missing.urdf'], ['--law', 'pid'],
        ['--duration', 'x'], ['--duration', '-1'], ['--rate', '0'],
        ['--config', 'no/such/file.yaml'], ['--duration', '2'],  # shorter than --settle-time
    ],
    'analyze': [['no/such/bag'], [], ['bag', '--law', 'pid']],
    'bringup': [['--duration', '0'], ['--rate', 'fast'], ['--config', 'no/such/file.yaml'],
                ['--arm', 'missing.urdf'], ['--scenario', 'nope']],
    'tune': [['--scheduler', 'none'], ['--workers', '0'], ['--budget', 'huge'],
             ['--arm', 'missing.urdf', '--scheduler', 'serial'],
             ['--config', 'no/such/file.yaml', '--scheduler', 'serial'],
             ['--duration', '-3'], ['--rule-samples', 'many']],
    'robustness': [['--scheduler', 'none'], ['--workers', '0'], ['--budget', 'huge'],
                   ['--arm', 'missing.urdf', '--scheduler', 'serial'], ['--laws', 'pid']],
    'lifecycle': [['bogus'], ['--timeout', '-1', 'get'], []],
    'send_trajectory': [['--pose', 'a'], [], ['--pose', '1', '--file', 'x.csv']],
}
CASES = [(tool, argv) for tool, inputs in BAD_INPUTS.items() for argv in inputs]


def _run(tool: str, argv: list[str]) -> int:
    main = importlib.import_module(f'anat_control.tools.{tool}').main
    try:
        code = main(argv)
    except SystemExit as exit_:
        code = exit_.code
    return code


def _check_one_line_error(tool: str, code, err: str) -> None:
    lines = err.strip().splitlines()
    assert code == 2, (code, err)
    assert len(lines) == 1, f'{tool}: {len(lines)} lines on stderr:\n{err}'
    assert lines[0].startswith(f'{tool}: ') and 'error' in lines[0], lines[0]
    assert 'Traceback' not in err


@pytest.mark.parametrize(('tool', 'argv'), CASES, ids=[f'{t}:{" ".join(a)}' for t, a in CASES])
def test_a_bad_input_is_one_line_and_exit_code_2(tool, argv, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)  # relative paths name nothing; outputs stay in tmp
    _check_one_line_error(tool, _run(tool, argv), capsys.readouterr().err)


@pytest.mark.parametrize('tool', ['tune', 'robustness'])
@pytest.mark.slow
def test_an_unreachable_scheduler_is_one_line_and_exit_code_2(tool, tmp_path, monkeypatch,
                                                             capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(engine, 'CONNECT_TIMEOUT_S', 1)  # the refusal, sooner than 10 s
    code = _run(tool, ['--scheduler', 'tcp://127.0.0.1:9', '--quiet'])
    err = capsys.readouterr().err
    _check_one_line_error(tool, code, err)
    assert 'tcp://127.0.0.1:9' in err


@pytest.mark.parametrize('tool', sorted(BAD_INPUTS))
def test_every_option_has_help_and_the_program_its_command_name(tool, capsys):
    assert _run(tool, ['--help']) == 0
    text = capsys.readouterr().out
    assert text.startswith(f'usage: {tool} '), text[:80]
    assert 'python -m' not in text and '``' not in text
    # every option line of the help has a text after its name (argparse prints the name
    # alone on its line, and the text on the next, when the name is long)
    lines = text.split('options:', 1)[1].splitlines()
    for i, line in enumerate(lines):
        stripped = line.strip()
        if stripped.startswith('-') and '  ' not in stripped:
            follows = lines[i + 1] if i + 1 < len(lines) else ''
            assert follows.startswith(' ' * 10) and not follows.strip().startswith('-'), \
                f'{tool}: no help for {stripped!r}'


@pytest.mark.parametrize('tool', ['tune', 'robustness'])
def test_tune_and_robustness_default_the_same_arm(tool, capsys):
    assert _run(tool, ['--help']) == 0
    help_text = ' '.join(capsys.readouterr().out.split())
    assert 'URDF/MJCF file (default: anat3)' in help_text
