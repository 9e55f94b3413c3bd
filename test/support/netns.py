"""Two test hosts on one machine: two network namespaces joined by a veth pair.

A root process can give a test its own small network: namespace A (10.200.0.1/24) and
namespace B (10.200.0.2/24), each with its loopback up and one end of a veth pair, so that
processes started in A and in B talk over a link the test can cut (``ip link set DEV down``;
``tc netem`` is not available here) and restore. Everything is the test's own: namespace
names carry the test run's pid and a counter (``anat-<pid>-<n>-a``), so parallel runs never
meet, and the addresses exist only inside those namespaces. :meth:`TwoHosts.remove` kills
every process still in them (``ip netns pids``) and deletes both namespaces (which deletes
the veth pair); the fixture :func:`two_hosts` calls it in a ``finally``, so it also runs
when the test fails. Namespaces left by a run that was SIGKILLed (its pid gone) are removed
by the next build.

DDS across the link (Fast DDS 2.14 of the Jazzy wheels, checked on this machine, see
docs/network.md):

- ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (what scripts/venv.sh and the conftest set)
  finds nothing across the link; ``SUBNET`` does: SPDP multicast goes out on the veth (Fast
  DDS picks the interface for each multicast send; a plain socket without
  ``IP_MULTICAST_IF`` gets ENETUNREACH, the namespaces have no default route).
  :meth:`TwoHosts.env` sets ``SUBNET``, and ``ROS_STATIC_PEERS`` with the other host's
  address as well, so discovery does not depend on multicast alone.
- Shared memory does not short-circuit the namespaces: Fast DDS uses its SHM transport only
  towards participants with the same host id, an MD5 of the host's IPv4 addresses, and the
  two namespaces have different addresses (checked: a process in A maps none of B's
  ``/dev/shm/fastrtps_port*`` segments, while two processes in one namespace map each
  other's). :func:`shared_memory_crossings` is that check, for a test to assert;
  ``udp_only=True`` (``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``) takes SHM out altogether should
  a Fast DDS version decide otherwise (Fast DDS 3 uses the machine id, the same in every
  namespace).
"""
from __future__ import annotations

import contextlib
import itertools
import os
from pathlib import Path
import re
import shutil
import signal
import subprocess
import time

import pytest

IP_CANDIDATES = ('/usr/sbin/ip', '/sbin/ip', '/usr/bin/ip', '/bin/ip')
ADDRESSES = ('10.200.0.1', '10.200.0.2')
PREFIX_LENGTH = 24
NAME_PREFIX = 'anat-'
_NAME = re.compile(r'^anat-(?P<pid>\d+)-\d+-[ab]$')
_counter = itertools.count()


class NamespaceError(RuntimeError):
    """Namespaces could not be made here; the message says which command failed and why."""


def ip_command() -> str | None:
    """Path of iproute2's ``ip`` (it is in /usr/sbin or /sbin, not always on PATH)."""
    for candidate in IP_CANDIDATES:
        if os.access(candidate, os.X_OK):
            return candidate
    return shutil.which('ip')


def unavailable_reason() -> str | None:
    """Why two hosts cannot be built here (not root, no ``ip``), or None."""
    if os.geteuid() != 0:
        return f'network namespaces need root (euid is {os.geteuid()})'
    if ip_command() is None:
        return f'iproute2 ip not found (looked in {", ".join(IP_CANDIDATES)} and PATH)'
    return None


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    done = subprocess.run([ip_command(), *args], capture_output=True, text=True, timeout=30,
                          check=False)
    if check and done.returncode != 0:
        raise NamespaceError(f'ip {" ".join(args)} failed ({done.returncode}): '
                             f'{done.stderr.strip()}')
    return done


def namespaces() -> list[str]:
    """Names in ``ip netns list`` (each line is ``NAME`` or ``NAME (id: N)``)."""
    return [line.split()[0] for line in _ip('netns', 'list').stdout.splitlines()
            if line.strip()]


def pids_in(namespace: str) -> list[int]:
    """Processes in ``namespace`` (``ip netns pids``); [] if it is gone."""
    done = _ip('netns', 'pids', namespace, check=False)
    return [int(p) for p in done.stdout.split()] if done.returncode == 0 else []


def _kill_all_in(namespace: str, grace_s: float = 5.0) -> None:
    """SIGTERM every process in ``namespace``, SIGKILL what is left after ``grace_s``."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        for pid in pids_in(namespace):
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, sig)
        deadline = time.monotonic() + grace_s
        while pids_in(namespace) and time.monotonic() < deadline:
            time.sleep(0.05)
        if not pids_in(namespace):
            return


def remove_stale() -> list[str]:
    """Delete namespaces of this harness whose run is gone (its pid no longer exists).

    Finalizers do not run when pytest itself is SIGKILLed; the next run cleans up. Only
    names of the form ``anat-<pid>-<n>-a|b`` are touched.
    """
    removed = []
    for name in namespaces():
        match = _NAME.match(name)
        if match and not Path(f'/proc/{match["pid"]}').exists():
            _kill_all_in(name)
            _ip('netns', 'delete', name, check=False)
            removed.append(name)
    return removed


class Host:
    """One side: a namespace, its end of the veth pair and its address."""

    def __init__(self, namespace: str, device: str, address: str):
        self.namespace = namespace
        self.device = device
        self.address = address

    def wrap(self, args: list[str]) -> list[str]:
        """``args`` run inside this host's namespace (``ip netns exec`` execs them: the pid
        is the command's own, so signals reach it directly)."""
        return [ip_command(), 'netns', 'exec', self.namespace, *args]

    def __repr__(self) -> str:
        return f'Host({self.namespace}, {self.device}, {self.address})'


class TwoHosts:
    """Namespaces A and B joined by a veth pair; :meth:`build`, :meth:`cut`,
    :meth:`restore`, :meth:`remove`.

    Parameters
    ----------
    udp_only : bool
        Give the processes ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4`` (no shared memory, also
        between processes of one namespace). Not needed with Fast DDS 2.14 (module
        docstring).
    """

    def __init__(self, udp_only: bool = False):
        run = f'{NAME_PREFIX}{os.getpid()}-{next(_counter)}'
        self.a = Host(f'{run}-a', 'anat-a', ADDRESSES[0])
        self.b = Host(f'{run}-b', 'anat-b', ADDRESSES[1])
        self.udp_only = udp_only
        self.events: list[tuple[float, float, str]] = []  # (before, after, what): cuts, restores
        self._built = False

    @property
    def hosts(self) -> tuple[Host, Host]:
        return self.a, self.b

    def peer(self, host: Host) -> Host:
        return self.b if host is self.a else self.a

    def build(self) -> TwoHosts:
        """Create both namespaces, the veth pair, the addresses; bring every link up.

        Raises :class:`NamespaceError` (after removing what was made) if a step fails.
        """
        remove_stale()
        self._built = True
        try:
            for host in self.hosts:
                _ip('netns', 'add', host.namespace)
            # Each end is created directly in its namespace: no name in the root namespace.
            _ip('link', 'add', self.a.device, 'netns', self.a.namespace, 'type', 'veth',
                'peer', 'name', self.b.device, 'netns', self.b.namespace)
            for host in self.hosts:
                _ip('-n', host.namespace, 'link', 'set', 'lo', 'up')
                _ip('-n', host.namespace, 'addr', 'add', f'{host.address}/{PREFIX_LENGTH}',
                    'dev', host.device)
                _ip('-n', host.namespace, 'link', 'set', host.device, 'up')
            self.wait_until_up()
        except Exception:
            self.remove()
            raise
        return self

    def wait_until_up(self, timeout_s: float = 10.0) -> float:
        """Wait until both ends report ``state UP`` (carrier on); seconds it took.

        Needed before a process starts: Fast DDS lists the interfaces once, when its
        participant is created, and one started while the veth had no carrier yet announces
        only its loopback, so the other host never discovers it (seen here: a node started
        right after :meth:`build` without this wait was never matched).
        """
        start = time.monotonic()
        while not all(self.link_state(host) == 'UP' for host in self.hosts):
            if time.monotonic() - start > timeout_s:
                raise NamespaceError(f'the veth pair is not up after {timeout_s:g} s: '
                                     + ', '.join(f'{h.device} {self.link_state(h)}'
                                                 for h in self.hosts))
            time.sleep(0.01)
        return time.monotonic() - start

    def env(self, base: dict, host: Host) -> dict:
        """``base`` (the test's environment: its claimed ROS_DOMAIN_ID, its log dir, the venv
        PATH) made fit for ``host``: discovery over the subnet, the other host as a static
        peer, UDP only if asked."""
        env = dict(base)
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SUBNET'
        env['ROS_STATIC_PEERS'] = self.peer(host).address
        env.pop('ROS_LOCALHOST_ONLY', None)  # the pre-Jazzy switch would override SUBNET
        if self.udp_only:
            env['FASTDDS_BUILTIN_TRANSPORTS'] = 'UDPv4'
        return env

    def _set_links(self, state: str, side: str) -> tuple[float, float]:
        if side not in ('a', 'b', 'both'):
            raise ValueError(f"side must be 'a', 'b' or 'both', got {side!r}")
        hosts = {'a': (self.a,), 'b': (self.b,), 'both': self.hosts}[side]
        before = time.time()
        for host in hosts:
            _ip('-n', host.namespace, 'link', 'set', 'dev', host.device, state)
        after = time.time()
        self.events.append((before, after, f'{state} {side}'))
        return before, after

    def cut(self, side: str = 'both') -> tuple[float, float]:
        """Take the link down on ``side`` ('a', 'b' or 'both').

        One end down is enough to cut it: the other end loses its carrier
        (``LOWERLAYERDOWN``), but keeps its routes, so what its host sends waits in the
        kernel's neighbour queue (about 100 packets) and goes out when the link returns. An
        end set down itself has no route: its host's sends fail at once, nothing waits.

        Returns
        -------
        (float, float)
            Wall time (``time.time()``, the clock rclpy stamps its log lines with) just
            before the first ``ip`` command and just after the last.
        """
        return self._set_links('down', side)

    def restore(self) -> tuple[float, float]:
        """Both ends up again; wall times before the ``ip`` commands and after both ends
        have their carrier back (a few ms)."""
        before, _ = self._set_links('up', 'both')
        self.wait_until_up()
        after = time.time()
        self.events[-1] = (before, after, self.events[-1][2])
        return before, after

    def link_state(self, host: Host) -> str:
        """``UP``, ``DOWN`` or ``LOWERLAYERDOWN`` (the peer is down) of ``host``'s veth end."""
        out = _ip('-n', host.namespace, '-o', 'link', 'show', 'dev', host.device).stdout
        match = re.search(r'state (\S+)', out)
        return match[1] if match else 'unknown'

    def remove(self) -> None:
        """Kill every process in both namespaces and delete them (the veth pair goes with
        them). Safe to call twice and after a failed build."""
        if not self._built:
            return
        errors = []
        for host in self.hosts:
            _kill_all_in(host.namespace)
            done = _ip('netns', 'delete', host.namespace, check=False)
            if done.returncode != 0 and host.namespace in namespaces():
                errors.append(f'{host.namespace}: {done.stderr.strip()}')
        self._built = False
        if errors:
            raise NamespaceError('could not delete ' + '; '.join(errors))


def shared_memory_segments(pid: int) -> set[str]:
    """Fast DDS shared-memory port segments (``/dev/shm/fastrtps_port<N>``) ``pid`` maps."""
    try:
        maps = Path(f'/proc/{pid}/maps').read_text()
    except (FileNotFoundError, ProcessLookupError, PermissionError):
        return set()
    return set(re.findall(r'/dev/shm/(fastrtps_port\d+)\b', maps))


def shared_memory_crossings(hosts: TwoHosts) -> set[str]:
    """SHM port segments mapped by processes of both namespaces: Fast DDS talks shared memory
    across the "link" through these (a cut would not cut it). Empty is what a test wants."""
    mapped = [set().union(*(shared_memory_segments(p) for p in pids_in(h.namespace)))
              for h in hosts.hosts]
    return mapped[0] & mapped[1]


@contextlib.contextmanager
def built_two_hosts(udp_only: bool = False):
    """A built :class:`TwoHosts`, removed on leaving the block, also on an exception;
    ``pytest.skip`` (with the reason) where namespaces cannot be made."""
    reason = unavailable_reason()
    if reason:
        pytest.skip(reason)
    hosts = TwoHosts(udp_only=udp_only)
    try:
        hosts.build()
    except NamespaceError as error:
        pytest.skip(f'cannot build two network namespaces here: {error}')
    try:
        yield hosts
    finally:
        hosts.remove()


@pytest.fixture
def two_hosts():
    """A :class:`TwoHosts` built for the test and removed after it, also when it fails;
    the test is skipped (with the reason) where namespaces cannot be made."""
    with built_two_hosts() as hosts:
        yield hosts
