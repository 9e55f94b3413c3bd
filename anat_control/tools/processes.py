"""Child processes for the benches and the tests: started, watched, stopped by their starter.

A :class:`Process` runs in a session of its own (so a signal reaches it and what it started,
and nothing else on the machine), with stdout and stderr in one log file
``<directory>/<name>.log`` (or stdout on a pipe for the caller to read). It is stopped with
SIGINT, then SIGKILL when it has not exited in time. :class:`Processes` keeps the processes
it started and stops them all, the last started first, in :meth:`Processes.close`; when one
had to be SIGKILLed it runs ``fastdds shm clean``, since a killed Fast DDS participant leaves
its shared-memory files in /dev/shm. :class:`LogFile` reads such a log: its text, its tail,
and the rclpy log lines with their wall-clock stamps; :func:`node_environment` is the
environment node processes get.

Used by ``bench/bench_ros.py``, ``bench/bench_soak.py`` and the process tests
(``test/support/processes.py``).
"""
from __future__ import annotations

import contextlib
import os
from pathlib import Path
import re
import shutil
import signal
import subprocess
import sys

#: One rclpy console log line: ``[LEVEL] [stamp] [node]: text`` (stamp: wall s since the epoch).
LOG_LINE = re.compile(r'^\[(?P<level>\w+)\] \[(?P<stamp>\d+\.\d+)\] \[(?P<node>[^\]]+)\]: '
                      r'(?P<text>.*)$', re.M)


class ProcessTimeoutError(RuntimeError):
    """A process did not exit in the time given (it has been stopped); the message has its
    log's tail."""


class LogFile:
    """A process's output file: its text, its tail, its rclpy log lines with their stamps."""

    def __init__(self, name: str, log_path: Path):
        self.name = name
        self.log_path = Path(log_path)

    def text(self) -> str:
        return self.log_path.read_text(errors='replace')

    def tail(self, lines: int = 25) -> str:
        return f'--- {self.name} ({self.log_path}) ---\n' + '\n'.join(
            self.text().splitlines()[-lines:])

    def events(self, needle: str, since: float = 0.0) -> list[tuple[float, str]]:
        """(wall stamp, text) of the rclpy log lines containing ``needle``, stamped ≥ since."""
        return [(float(m['stamp']), m['text']) for m in LOG_LINE.finditer(self.text())
                if needle in m['text'] and float(m['stamp']) >= since]


class Process(LogFile):
    """One child process in a session of its own, its output in ``log_path``.

    Parameters
    ----------
    name : what messages call it.
    args : the command line.
    env : its environment.
    log_path : the file its stderr (and its stdout, unless ``stdout`` is given) goes to.
    cwd : its working directory (None: this process's).
    stdout : ``subprocess.PIPE`` to read its stdout (as text) from :attr:`stdout`.
    """

    def __init__(self, name: str, args: list[str], env: dict, log_path: Path,
                 cwd: Path | None = None, stdout=None):
        super().__init__(name, log_path)
        self.args = list(args)
        with open(self.log_path, 'w') as log:
            self.popen = subprocess.Popen(
                self.args, stdout=stdout if stdout is not None else log,
                stderr=log if stdout is not None else subprocess.STDOUT, env=env, cwd=cwd,
                start_new_session=True, text=True)
        self.sigkilled = False

    @property
    def pid(self) -> int:
        return self.popen.pid

    @property
    def stdout(self):
        """Its stdout, when started with ``stdout=subprocess.PIPE``."""
        return self.popen.stdout

    @property
    def returncode(self) -> int | None:
        return self.popen.poll()

    def alive(self) -> bool:
        return self.popen.poll() is None

    def send(self, sig) -> None:
        """Signal the process's group (only this process and its children: it has a session
        of its own)."""
        if self.alive():
            if sig == signal.SIGKILL:
                self.sigkilled = True
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.popen.pid, sig)

    def wait_exit(self, timeout_s: float) -> int:
        """Its exit code, once it exits; after ``timeout_s`` it is stopped and
        :class:`ProcessTimeoutError` raised."""
        try:
            return self.popen.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.stop()
            raise ProcessTimeoutError(f'{self.name} did not exit within {timeout_s:g} s\n'
                                 f'{self.tail()}') from None

    def stop(self, sig=signal.SIGINT, timeout_s: float = 10.0) -> int:
        """Send ``sig``, wait; SIGKILL the group if it does not exit in time. Exit code."""
        self.send(sig)
        try:
            return self.popen.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.send(signal.SIGKILL)
            return self.popen.wait(10.0)


class Processes:
    """The processes one bench or test started; :meth:`close` stops every one of them.

    Parameters
    ----------
    env : the environment of every process (:meth:`start` may give another).
    directory : where the logs go (``<name>.log``).
    cwd : the processes' working directory.
    """

    process_class = Process

    def __init__(self, env: dict, directory: Path, cwd: Path | None = None):
        self.env = env
        self.directory = Path(directory)
        self.cwd = cwd
        self.procs: list[Process] = []

    def start(self, name: str, args: list[str], env: dict | None = None,
              stdout=None) -> Process:
        proc = self.process_class(name, args, self.env if env is None else env,
                                  self.directory / f'{name}.log', cwd=self.cwd, stdout=stdout)
        self.procs.append(proc)
        return proc

    def close(self, timeout_s: float = 10.0) -> None:
        """Stop every process still running (SIGINT, then SIGKILL), the last started first;
        ``fastdds shm clean`` if one was SIGKILLed."""
        for proc in reversed(self.procs):
            proc.stop(signal.SIGINT, timeout_s=timeout_s)
        if any(proc.sigkilled for proc in self.procs):
            clean_shared_memory(self.env)


def node_environment(domain_id: int, ros_log_dir: Path, base=None) -> dict:
    """The environment of node processes: ``base`` (default ``os.environ``) with
    ``ROS_DOMAIN_ID``, discovery on this host only (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``),
    the ROS logs in ``ros_log_dir``, unbuffered output, and this interpreter's ``bin`` first
    on ``PATH`` (so console scripts and ``python -m`` resolve to this interpreter)."""
    env = dict(os.environ if base is None else base)
    env.update(ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               ROS_LOG_DIR=str(ros_log_dir), PYTHONUNBUFFERED='1')
    env['PATH'] = str(Path(sys.executable).parent) + os.pathsep + env.get('PATH', '')
    return env


def stop(popen: subprocess.Popen, sig=signal.SIGINT, timeout_s: float = 10.0) -> int:
    """Stop a plain ``subprocess.Popen`` (not a :class:`Process`): send ``sig``, wait, SIGKILL
    if it does not exit in time. Its exit code."""
    if popen.poll() is None:
        popen.send_signal(sig)
        try:
            popen.wait(timeout_s)
        except subprocess.TimeoutExpired:
            popen.kill()
            popen.wait()
    return popen.returncode


def clean_shared_memory(env: dict) -> None:
    """Remove what SIGKILLed Fast DDS participants left in /dev/shm (``fastdds shm clean``)."""
    fastdds = shutil.which('fastdds', path=str(Path(sys.executable).parent)) or \
        shutil.which('fastdds', path=env.get('PATH'))
    if fastdds:
        subprocess.run([fastdds, 'shm', 'clean'], env=env, capture_output=True, timeout=30,
                       check=False)
