"""Long work shows its progress: ``robustness --budget full`` in a terminal shows runs done /
total, the elapsed time and an estimate within 5 s of its start; nothing of it under
``--quiet`` or when the output is not a terminal.

The terminal is a pseudo-terminal of 24 x 80 characters (a real one has a size; tqdm draws
nothing on a terminal of 0 rows). The full budget is 360 runs; the test stops the tool (its
whole process group, the local cluster's workers included) once the bar has moved.
"""
from __future__ import annotations

import fcntl
import os
import pty
import re
import select
import signal
import struct
import subprocess
import sys
import termios
import time

import pytest

from anat_control.tuning.robustness import BUDGETS, LAB_LAWS, MAPS

pytestmark = pytest.mark.unit

FIRST_BAR_S = 5.0  # the bound, from the start of the process
MOVED_S = 120.0    # the bar must count runs done well within the run (~30-60 s here)
BAR = re.compile(rb'(\d+)/(\d+) \[(\d\d:\d\d)<(\d\d:\d\d|\?)')


def _full_runs() -> int:
    budget = BUDGETS['full']
    return sum(len(budget.axes[x]) * len(budget.axes[y]) for _, x, y in MAPS) * len(LAB_LAWS)


def _robustness(*args: str, **popen) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, '-m', 'anat_control.robustness', *args],
                            start_new_session=True, **popen)


def _stop(proc: subprocess.Popen) -> None:
    for sig in (signal.SIGINT, signal.SIGKILL):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(timeout=10)
            return
        except subprocess.TimeoutExpired:
            continue


@pytest.mark.slow
@pytest.mark.timed  # the bar within 5 s of the start
def test_robustness_full_shows_runs_done_elapsed_and_estimate_at_once(tmp_path):
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack('HHHH', 24, 80, 0, 0))
    started = time.monotonic()
    proc = _robustness('--budget', 'full', '--workers', '1', '--out', str(tmp_path),
                       stdin=subprocess.DEVNULL, stdout=slave, stderr=slave)
    os.close(slave)
    output, first, moved = b'', None, None
    try:
        while time.monotonic() - started < MOVED_S and moved is None:
            ready, _, _ = select.select([master], [], [], 0.1)
            if ready:
                try:
                    output += os.read(master, 65536)
                except OSError:  # the process ended
                    break
            bars = BAR.findall(output)
            if bars and first is None:
                first = time.monotonic() - started
            if any(int(done) > 0 for done, *_ in bars):
                moved = bars[-1]
    finally:
        _stop(proc)
        os.close(master)
    text = output.decode(errors='replace')
    assert first is not None, f'no progress bar in:\n{text[-2000:]}'
    assert first <= FIRST_BAR_S, f'the bar came {first:.1f} s after the start'
    assert moved is not None, f'the bar never counted a run:\n{text[-2000:]}'
    done, total, elapsed, remaining = moved
    assert int(total) == _full_runs() == 360
    assert re.fullmatch(rb'\d\d:\d\d', remaining), moved  # an estimate once runs are done
    assert 'dashboard' in text  # where the cluster is said


@pytest.mark.slow
def test_no_bar_when_quiet_or_not_on_a_terminal(tmp_path):
    for quiet in ((), ('--quiet',)):
        proc = _robustness('--budget', 'small', '--scheduler', 'serial', '--laws', 'tdc',
                           '--out', str(tmp_path / f'out{len(quiet)}'), *quiet,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        out, err = proc.communicate(timeout=120)
        assert proc.returncode == 0, err.decode()
        assert not BAR.search(out + err), (out + err).decode()[-1000:]
