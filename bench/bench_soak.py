"""A long run at 1 kHz: memory, states answered, latency per minute, the bag, the echo floor.

Run by hand, on a quiet machine: ``python bench/bench_soak.py [--minutes 10]`` (the soak
plus about a minute: 675 s for 10 min here; ``--minutes 1`` to try it) prints a table and writes
``bench/results/soak.json`` and ``docs/figures/soak.png``. Method, figures and the reasons
for the choices: docs/soak.md.

Four processes on one private ROS_DOMAIN_ID (claimed with ``anat_control.tools.domains``,
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``), started as ``bringup`` starts them:

* **plant**: ANAT-3 (``config/arms/anat3.yaml``, scenario ``paper``), real time, ``rate_hz``
  1000, ``duration_s`` = the soak; it logs the states it published;
* **controller** (``anat_controller``, the file's NTSOSM-TDE tracking its sinusoid,
  ``autostart``), which drives the plant;
* **echo** (``bench/echo_node.py``): a bare rclpy node, JointState in, Float64MultiArray out,
  no computation, the controller's QoS and executor, on the same ``joint_states``; its output
  is remapped to ``/echo/commands``, so the plant never applies it;
* **recorder**: the file's topics plus ``/echo/commands``.

Why the echo shares the controller's plant, and is neither on a domain of its own with its
own plant nor alternated minute by minute (docs/soak.md has the trial's figures): a second
plant, echo and recorder made six busy processes on the 2 cores (the machine was busy 2.00
CPUs of 2 and the two plants skipped 10 % and 22 % of their ticks), so the floor and the
controller were measured under an overload the soak itself made; an alternation cannot take
the controller out of the echo's minutes without stopping the soak, so the load would differ
between their minutes anyway. Sharing the plant adds one light process; the controller and
the echo then get the same state message at the same instant, under the same load, and are
timed by the same recorder, so the comparison is paired state by state.

The controller runs the arm file with its own M̄ and the options of the new defaults
(``CONTROLLER_OVERRIDES``, ``--set``: ``tde_torque`` measured and the rest of
:data:`anat_control.tuning.matrix.DEFAULT_OPTIONS`): the TDE takes the torque that acted, as
the plant reports it, so the command arriving one or two periods late (1-1.5 ms here) no
longer makes the loop diverge, as it did with ``tde_torque`` commanded (the soak then ran
with ``m_bar`` 0.05). Also recorded: how long a torque stayed at its effort limit, and what
the supervisor did (its log lines).

What is measured, all from the bag (no probe process adding its own load):

* **latency** of each answer = the recorder's receive time of the command (its log time)
  − the stamp of the state it answers (the plant's node clock at its timer tick, just
  before it integrates and publishes). Both are the ROS system clock (CLOCK_REALTIME) of
  this one host, so they compare directly. The pairing is exact: a controller command is
  paired with the stamped ``/anat_controller/signals`` message whose τ row equals it bit for
  bit (the same array), an echo command with the state whose ``header.stamp`` nanoseconds it
  carries in ``layout.data_offset``. Also given: the **turnaround**, log time of the command
  − log time of the state in the same recorder.
* **states answered**: distinct states answered (paired commands) / states the plant
  published (its log line "after N states"); the controller's own count beside it.
* **bag complete**: distinct state stamps in the bag / states the plant published.
* **memory**: VmRSS of every node process (``/proc/PID/status``) every 10 s; growth = last
  sample − the sample at 1 min (at half the run for runs under 2 min), and the slope after.
* CPU share of every process and of the whole machine (``/proc/stat``) in every interval,
  so that the load the figures were measured under is on record.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
from pathlib import Path
import re
import shutil
import sys
import tempfile
import time

from common import (
    format_table,
    machine_info,
    meets,
    package_version,
    percentiles,
    run_result,
    write_json,
)
import numpy as np
import yaml

from anat_control.tools.domains import claim_domain_id, release_domain_id
from anat_control.tools.processes import Process, Processes, node_environment
from anat_control.tuning.matrix import DEFAULT_OPTIONS

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
CONFIG = REPO / 'config' / 'arms' / 'anat3.yaml'
ECHO_NODE = HERE / 'echo_node.py'
DEFAULT_OUT = HERE / 'results' / 'soak.json'
DEFAULT_FIGURE = REPO / 'docs' / 'figures' / 'soak.png'

RATE_HZ = 1000.0
N_JOINTS = 3                    # ANAT-3
SAMPLE_PERIOD_S = 10.0          # RSS and CPU samples
FIRST_SAMPLE_S = 5.0            # after the plant's start
SETTLED_S = 5.0                 # tracking error counted after this much of the soak
BASELINE_S = 60.0               # memory growth is counted from this sample on
MINUTE_S = 60.0                 # latency bins
RSS_GROWTH_TARGET_MB = 10.0     # after the first minute, at most
ANSWERED_TARGET = 0.999         # share of the plant's states answered, at least
BAG_TARGET = 1.0                # share of the plant's states in the bag
RATIO_TARGET = 1.1              # controller p50 latency / echo p50 latency, at most
START_TIMEOUT_S = 60.0          # nodes up and recorder listening
STOP_TIMEOUT_S = 30.0
ECHO_PAIRING_S = 10             # an echo answer is looked for up to this long after its state
# The arm file's own M̄ with the options of the new defaults (tuning.matrix.DEFAULT_OPTIONS):
# the TDE takes the torque that acted (the effort the plant reports), not the command sent,
# which arrives 1-2 periods late at 1 kHz here; with tde_torque commanded the file's M̄
# diverged within 0.2-2.5 s and the soak ran with m_bar:=0.05 (docs/soak.md).
CONTROLLER_OVERRIDES: tuple[str, ...] = tuple(
    f'{name}:={str(value).lower() if isinstance(value, bool) else value}'
    for name, value in DEFAULT_OPTIONS.items())

STATES, COMMANDS, SIGNALS = ('/joint_states', '/effort_controller/commands',
                             '/anat_controller/signals')
ECHO_COMMANDS = '/echo/commands'
NODES = ('plant', 'controller', 'echo', 'recorder')
SOAK_NODES = ('plant', 'controller', 'recorder')  # the targets are theirs
ANSWERERS = {'controller': COMMANDS, 'echo': ECHO_COMMANDS}
TABLE = {'columns': (('value', 11), ('n', 8)), 'name_width': 40, 'unit_width': 8,
         'target_width': 10}


# --- processes --------------------------------------------------------------------------

def rss_mb(pid: int) -> float | None:
    """Resident set size (VmRSS) of a process in MB (1e6 bytes), or None once it is gone."""
    with contextlib.suppress(OSError):
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) * 1024 / 1e6
    return None


def cpu_seconds(pid: int) -> float | None:
    """User + system CPU time of a process so far (/proc/PID/stat), or None."""
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def machine_jiffies() -> tuple[int, int]:
    """(busy, total) jiffies of all CPUs so far (/proc/stat; idle and iowait are not busy)."""
    fields = [int(v) for v in Path('/proc/stat').read_text().split('\n', 1)[0].split()[1:]]
    total = sum(fields[:8])  # user nice system idle iowait irq softirq steal
    return total - fields[3] - fields[4], total


class GraphWatcher:
    """A node that only looks at the graph (subscribes to nothing), closed before the soak."""

    def __init__(self, domain: int):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        self._rclpy = rclpy
        self._context = rclpy.Context()
        rclpy.init(context=self._context, args=[], domain_id=domain,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node('soak_watcher', context=self._context)
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self.node)

    def listens(self, node_name: str, topic: str) -> bool:
        self._executor.spin_once(timeout_sec=0.02)
        return any(info.node_name == node_name
                   for info in self.node.get_subscriptions_info_by_topic(topic))

    def close(self):
        self._executor.shutdown()
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self._context)


# --- the run ----------------------------------------------------------------------------

def ros_args(*parameters: str, params_file: bool = True, remaps: tuple = ()) -> list[str]:
    ros = ['--ros-args'] + (['--params-file', str(CONFIG)] if params_file else [])
    for parameter in parameters:
        ros += ['-p', parameter]
    for remap in remaps:
        ros += ['-r', remap]
    return ros


def recorded_topics() -> list[str]:
    """The arm file's recorder topics, plus the echo's answers."""
    nodes = yaml.safe_load(CONFIG.read_text())
    topics = list(nodes['recorder']['ros__parameters']['topics'])
    return topics + [ECHO_COMMANDS]


def commands(work: Path, duration_s: float, controller_overrides=()) -> dict[str, list[str]]:
    python = sys.executable
    return {
        'recorder': [python, '-m', 'anat_control.nodes.recorder', *ros_args(
            f'output:={work / "bag"}', f'topics:=[{", ".join(recorded_topics())}]')],
        # autostart: the controller is a lifecycle node (harmless where it is not)
        'controller': [python, '-m', 'anat_control.nodes.controller', *ros_args(
            'autostart:=true', f'profile_output:={work / "profile.json"}',
            *controller_overrides)],
        'echo': [python, str(ECHO_NODE), *ros_args(
            params_file=False, remaps=(f'effort_controller/commands:={ECHO_COMMANDS}',))],
        # start_subscribers 3: controller, echo and recorder listen before the first state
        'plant': [python, '-m', 'anat_control.nodes.plant', *ros_args(
            f'rate_hz:={RATE_HZ}', f'duration_s:={duration_s}', 'clock:=realtime',
            'start_subscribers:=3', 'start_clock_subscribers:=0')],
    }


def node_env(domain: int, work: Path) -> dict:
    env = node_environment(domain, work / 'ros_log')
    env.pop('ANAT_EXECUTOR', None)  # both answering nodes on the default executor
    return env


def check_echo_matches_controller() -> dict:
    """The echo node's QoS depths are the controller's (the floor is only fair if so)."""
    sys.path.insert(0, str(HERE))
    try:
        import echo_node
    finally:
        sys.path.remove(str(HERE))
    from anat_control.control.qos import COMMAND_PUBLISHER_QOS
    from anat_control.nodes import controller

    pairs = {'STATE_QUEUE_DEPTH': (echo_node.STATE_QUEUE_DEPTH, controller.STATE_QUEUE_DEPTH),
             'PUBLISHER_DEPTH': (echo_node.PUBLISHER_DEPTH, COMMAND_PUBLISHER_QOS.depth)}
    differ = {k: v for k, v in pairs.items() if v[0] != v[1]}
    if differ:
        raise RuntimeError(f'bench/echo_node.py no longer matches the controller: {differ} '
                           '(echo, controller)')
    return {k: v[0] for k, v in pairs.items()}


class Soak:
    def __init__(self, minutes: float, work: Path, controller_overrides=()):
        self.minutes = minutes
        self.controller_overrides = list(controller_overrides)
        self.duration_s = minutes * 60.0
        self.work = work
        self.logs = work / 'logs'
        self.logs.mkdir(parents=True, exist_ok=True)
        self.domain = claim_domain_id()
        self.env = node_env(self.domain, work)
        self.procs = Processes(self.env, self.logs, cwd=REPO)
        self.nodes: dict[str, Process] = {}
        self.samples: list[dict] = []

    def start(self, name: str, command: list[str]):
        self.nodes[name] = self.procs.start(name, command)

    def failure(self) -> str | None:
        for node in self.nodes.values():
            code = node.returncode
            if code is not None and not (node.name == 'plant' and code == 0):
                return f'{node.name} exited with {code} (see {node.log_path})'
        return None

    def wait_until_listening(self):
        """Nodes up: the recorder subscribed to both answers, both answerers to the states."""
        watcher = GraphWatcher(self.domain)
        wanted = [('recorder', t) for t in (COMMANDS, '/anat_controller/reference', SIGNALS,
                                            ECHO_COMMANDS)]
        wanted += [('anat_controller', STATES), ('echo', STATES)]
        deadline = time.monotonic() + START_TIMEOUT_S
        try:
            while True:
                failure = self.failure()
                if failure:
                    raise RuntimeError(failure)
                missing = [w for w in wanted if not watcher.listens(*w)]
                if not missing:
                    return
                if time.monotonic() > deadline:
                    raise RuntimeError(f'not subscribed within {START_TIMEOUT_S:g} s: '
                                       f'{missing} (logs in {self.logs})')
                time.sleep(0.1)
        finally:
            watcher.close()

    def sample(self, t0: float, previous: dict | None) -> dict:
        now = time.time()
        busy, total = machine_jiffies()
        entry = {'t_s': now - t0, 'load1': os.getloadavg()[0], 'rss_mb': {}, 'cpu_s': {},
                 'machine_busy_cpus': None, '_jiffies': (busy, total)}
        for name, node in self.nodes.items():
            alive = node.alive()
            entry['rss_mb'][name] = rss_mb(node.pid) if alive else None
            entry['cpu_s'][name] = cpu_seconds(node.pid) if alive else None
        if previous is not None:
            db, dt = busy - previous['_jiffies'][0], total - previous['_jiffies'][1]
            entry['machine_busy_cpus'] = (os.cpu_count() or 1) * db / dt if dt > 0 else None
        return entry

    def run(self) -> float:
        """The soak; returns its start (wall s since the epoch)."""
        command = commands(self.work, self.duration_s, self.controller_overrides)
        for name in ('recorder', 'controller', 'echo'):  # the plant waits for all three
            self.start(name, command[name])
        self.wait_until_listening()
        self.start('plant', command['plant'])
        t0 = time.time()
        print(f'[soak] {self.minutes:g} min at {RATE_HZ:g} Hz on ROS_DOMAIN_ID {self.domain}; '
              f'logs in {self.logs}', flush=True)
        plant = self.nodes['plant']
        deadline = time.monotonic() + self.duration_s + START_TIMEOUT_S + 60.0
        next_sample = time.monotonic() + FIRST_SAMPLE_S  # the plant has loaded by then
        previous = None
        while plant.alive():
            failure = self.failure()
            if failure:
                raise RuntimeError(failure)
            if time.monotonic() > deadline:
                raise RuntimeError(f'the plant still runs {self.duration_s:g} s + margin '
                                   f'after its start (logs in {self.logs})')
            if time.monotonic() >= next_sample:
                previous = self.sample(t0, previous)
                self.samples.append(previous)
                next_sample += SAMPLE_PERIOD_S
                rss = ', '.join(f'{k} {v:.1f}' for k, v in previous['rss_mb'].items()
                                if v is not None)
                busy = previous['machine_busy_cpus']
                print(f'[soak] {previous["t_s"]:6.1f} s  RSS MB: {rss}'
                      + (f'; machine busy {busy:.2f} CPUs' if busy is not None else ''),
                      flush=True)
            time.sleep(0.2)
        if plant.returncode != 0:
            raise RuntimeError(f'the plant exited with {plant.returncode} '
                               f'(see {plant.log_path})')
        self.samples.append(self.sample(t0, previous))  # the others, before they stop
        for name in ('controller', 'echo', 'recorder'):  # the recorder last: it sees all
            self.nodes[name].stop(timeout_s=STOP_TIMEOUT_S)
        return t0

    def close(self):
        self.procs.close(timeout_s=5.0)
        release_domain_id(self.domain)


# --- logs -------------------------------------------------------------------------------

def log_count(text: str, pattern: str, what: str) -> int:
    match = re.search(pattern, text)
    if match is None:
        raise RuntimeError(f'no {what} in the log (pattern "{pattern}")')
    return int(match.group(1))


def log_counts(soak: Soak) -> dict:
    n = soak.nodes
    controller = n['controller'].text()
    warnings = {name: [line for line in node.text().splitlines()
                       if '[WARN]' in line or '[ERROR]' in line]
                for name, node in n.items()}
    return {
        'plant_published': log_count(n['plant'].text(), r'after (\d+) states', 'plant count'),
        'controller_answered': log_count(controller, r'answered (\d+) states',
                                         'controller count'),
        'controller_refused': log_count(controller, r'refused (\d+)', 'refused count'),
        'echo_answered': log_count(n['echo'].text(), r'answered (\d+) states', 'echo count'),
        'recorder_messages': log_count(n['recorder'].text(), r'closed, (\d+) messages',
                                       'bag summary'),
        'killed': [name for name, node in n.items() if node.sigkilled],
        # the supervisor's changes of M̄ and its stop (not the states refused after it)
        'supervisor': [line for line in controller.splitlines()
                       if 'M̄ lowered' in line or ('supervisor:' in line
                                                   and 'stopped commanding' in line)],
        'warning_count': {name: len(lines) for name, lines in warnings.items()},
        'warnings': {name: lines[:10] for name, lines in warnings.items() if lines},
    }


# --- the bag ----------------------------------------------------------------------------

def _row_keys(rows: np.ndarray) -> list[bytes]:
    rows = np.ascontiguousarray(rows, dtype=np.float64)
    return [row.tobytes() for row in rows]


def pair_controller(bag) -> tuple[np.ndarray, np.ndarray, dict]:
    """(state stamp, log time) of each controller command: the stamp of the signals message
    whose τ row (the first block of ``/anat_controller/signals``) is the command, bit for
    bit; -1 where none is (the zero command of a state timeout) or two are (ambiguous)."""
    signals, answers = bag[SIGNALS], bag[COMMANDS]
    stamp_of: dict[bytes, int | None] = {}
    for key, stamp in zip(_row_keys(signals['position'][:, :N_JOINTS]),
                          signals.stamp_ns.tolist(), strict=True):
        stamp_of[key] = None if key in stamp_of else stamp
    found = (stamp_of.get(k, -1) for k in _row_keys(answers['data']))
    stamps = np.array([-1 if s is None else s for s in found], dtype=np.int64)
    info = {'signals': int(signals.count),
            'ambiguous_tau': sum(v is None for v in stamp_of.values()),
            # ε = q − q_d (eq. 4), the second block: is the loop still tracking?
            'eps_stamp_ns': signals.stamp_ns.astype(np.int64),
            'abs_eps_rad': np.abs(signals['position'][:, N_JOINTS:2 * N_JOINTS]).max(axis=1),
            'tau': signals['position'][:, :N_JOINTS]}
    return stamps, answers.log_time_ns.astype(np.int64), info


def pair_echo(bag, state_stamps: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict]:
    """(state stamp, log time) of each echo command: the latest state stamp at or before the
    command's receive time with the nanoseconds it carries (a stall of the machine can make
    that more than a second before; up to ``ECHO_PAIRING_S`` is looked at)."""
    answers = bag[ECHO_COMMANDS]
    tag = answers['layout.data_offset'].astype(np.int64)
    log_ns = answers.log_time_ns.astype(np.int64)
    latest = (log_ns - tag) // 1_000_000_000 * 1_000_000_000 + tag
    stamps = np.full(len(tag), -1, dtype=np.int64)
    for seconds in range(ECHO_PAIRING_S):
        candidate = latest - seconds * 1_000_000_000
        found = (stamps < 0) & np.isin(candidate, state_stamps)
        stamps[found] = candidate[found]
    return stamps, log_ns, {}


def answers_of(who: str, bag, sorted_stamps, sorted_log) -> dict:
    """The first answer of ``who`` to each state: stamps, latency and turnaround (ms)."""
    stamp, log_ns, info = (pair_controller(bag) if who == 'controller'
                           else pair_echo(bag, sorted_stamps))
    where = np.clip(np.searchsorted(sorted_stamps, stamp), 0, max(len(sorted_stamps) - 1, 0))
    known = (stamp >= 0) & (sorted_stamps[where] == stamp)
    first = np.zeros(len(stamp), dtype=bool)
    seen: set[int] = set()
    for i in np.flatnonzero(known).tolist():
        if int(stamp[i]) not in seen:
            seen.add(int(stamp[i]))
            first[i] = True
    return {'commands': len(stamp), 'paired': int(first.sum()),
            'unpaired': int((~known).sum()), 'repeated': int((known & ~first).sum()), **info,
            'stamp_ns': stamp[first],
            'latency_ms': (log_ns[first] - stamp[first]) * 1e-6,
            'turnaround_ms': (log_ns[first] - sorted_log[where[first]]) * 1e-6}


def analyse_bag(path: Path) -> dict:
    from anat_control.bag.reader import read_bag

    bag = read_bag(path, topics=[STATES, COMMANDS, SIGNALS, ECHO_COMMANDS])
    states = bag[STATES]
    stamps = states.stamp_ns.astype(np.int64)
    order = np.argsort(stamps, kind='stable')
    sorted_stamps, sorted_log = stamps[order], states.log_time_ns.astype(np.int64)[order]
    result = {'truncated': bool(bag.truncated), 'warnings': bag.warnings,
              'states': int(states.count), 'unique_state_stamps': int(np.unique(stamps).size),
              'state_stamp_ns': sorted_stamps}
    for who in ANSWERERS:
        result[who] = answers_of(who, bag, sorted_stamps, sorted_log)
    return result


def paired(bag: dict) -> tuple[np.ndarray, np.ndarray]:
    """Controller latency / echo latency, and their difference (ms), for every state both
    answered."""
    c, e = bag['controller'], bag['echo']
    _, ci, ei = np.intersect1d(c['stamp_ns'], e['stamp_ns'], return_indices=True)
    return (c['latency_ms'][ci] / e['latency_ms'][ei],
            c['latency_ms'][ci] - e['latency_ms'][ei])


def per_minute(bag: dict, bins: int) -> list[dict]:
    """Latency and answered share of each minute of the soak (binned by state stamp)."""
    t0_ns = int(bag['state_stamp_ns'][0])

    def minute(stamps):
        return np.clip((stamps - t0_ns) // int(MINUTE_S * 1e9), 0, bins - 1)

    state_minute = minute(bag['state_stamp_ns'])
    rows = []
    for m in range(bins):
        states = int((state_minute == m).sum())
        row = {'minute': m + 1, 'states': states}
        for who in ANSWERERS:
            a = bag[who]
            latency = a['latency_ms'][minute(a['stamp_ns']) == m]
            p50, p99 = percentiles(latency, 50, 99) if latency.size else (math.nan, math.nan)
            row.update({f'{who}_answered': int(latency.size),
                        f'{who}_answered_share': latency.size / states if states else math.nan,
                        f'{who}_p50_ms': p50, f'{who}_p99_ms': p99})
        eps = bag['controller']['abs_eps_rad'][minute(bag['controller']['eps_stamp_ns']) == m]
        row['controller_max_abs_eps_rad'] = float(np.nanmax(eps)) if eps.size else math.nan
        row['ratio_p50'] = row['controller_p50_ms'] / row['echo_p50_ms']
        row['ratio_p99'] = row['controller_p99_ms'] / row['echo_p99_ms']
        rows.append(row)
    return rows


def rss_series(samples: list[dict], name: str) -> tuple[np.ndarray, np.ndarray]:
    kept = [s for s in samples if s['rss_mb'].get(name) is not None]
    return np.array([s['t_s'] for s in kept]), np.array([s['rss_mb'][name] for s in kept])


def rss_growth(samples: list[dict], name: str, duration_s: float) -> dict:
    t, v = rss_series(samples, name)
    wanted_s = BASELINE_S if duration_s >= 2 * BASELINE_S else duration_s / 2
    if t.size == 0:
        return {'baseline_s': wanted_s, 'growth_mb': math.nan, 'n': 0}
    base = int(np.argmin(np.abs(t - wanted_s)))
    slope = (float(np.polyfit(t[base:] / 60.0, v[base:], 1)[0]) if t.size - base >= 3
             else math.nan)
    return {'baseline_s': float(t[base]), 'baseline_mb': float(v[base]),
            'first_mb': float(v[0]), 'last_mb': float(v[-1]), 'max_mb': float(v.max()),
            'growth_mb': float(v[-1] - v[base]), 'slope_mb_per_min': slope, 'n': int(t.size)}


def cpu_shares(samples: list[dict]) -> dict:
    """CPU seconds per wall second of every process, over the samples it was alive in."""
    shares = {}
    for name in samples[0]['cpu_s'] if samples else ():
        alive = [s for s in samples if s['cpu_s'].get(name) is not None]
        if len(alive) >= 2 and alive[-1]['t_s'] > alive[0]['t_s']:
            shares[name] = ((alive[-1]['cpu_s'][name] - alive[0]['cpu_s'][name])
                            / (alive[-1]['t_s'] - alive[0]['t_s']))
    return shares


# --- figures ----------------------------------------------------------------------------

def figure(value: float, unit: str, n: int, target: float | None = None,
           better: str = 'lower', role: str = 'default', **extra) -> dict:
    """One figure: value, target, verdict; role 'comparison' is not counted in all_pass."""
    value = float(value)
    verdict = None if target is None else (False if math.isnan(value)
                                           else meets(value, target, better))
    return {'value': value, 'unit': unit, 'n': int(n), 'target': target,
            'better': better if target is not None else None, 'pass': verdict,
            'role': role, **extra}


def effort_limits() -> np.ndarray:
    """The controller's effort limits in the arm file (0 = none: inf)."""
    nodes = yaml.safe_load(CONFIG.read_text())
    value = nodes['anat_controller']['ros__parameters'].get('effort_limits', 0.0)
    limits = np.broadcast_to(np.asarray(value, dtype=float), (N_JOINTS,))
    return np.where(limits == 0, np.inf, limits)


def longest_run_s(flags: np.ndarray, stamps_ns: np.ndarray) -> float:
    """The longest stretch of stamps (s) over which ``flags`` stays true."""
    longest, start = 0.0, None
    for flag, stamp in zip(flags.tolist(), stamps_ns.tolist(), strict=True):
        if not flag:
            start = None
            continue
        start = stamp if start is None else start
        longest = max(longest, (stamp - start) * 1e-9)
    return longest


def build_figures(bag: dict, counts: dict, growth: dict, cpu: dict, minutes: list) -> dict:
    published = counts['plant_published']
    figures = {}
    for name in NODES:
        g = growth[name]
        figures[f'rss_growth_mb.{name}'] = figure(
            g['growth_mb'], 'MB', g['n'], RSS_GROWTH_TARGET_MB,
            role='default' if name in SOAK_NODES else 'comparison',
            after_s=g.get('baseline_s'), slope_mb_per_min=g.get('slope_mb_per_min'),
            last_mb=g.get('last_mb'))
    figures['bag_complete'] = figure(bag['unique_state_stamps'] / published, 'share',
                                     published, BAG_TARGET, better='higher',
                                     bag_states=bag['states'])
    clock = 'recorder log time of the command - state stamp (both CLOCK_REALTIME)'
    for who in ANSWERERS:
        a = bag[who]
        role = 'default' if who == 'controller' else 'comparison'
        figures[f'answered_share.{who}'] = figure(
            a['paired'] / published, 'share', published, ANSWERED_TARGET, better='higher',
            role=role, method='distinct states paired with a recorded answer / plant count')
        figures[f'answered_share.{who}.own_count'] = figure(
            counts[f'{who}_answered'] / published, 'share', published, role=role,
            method="the node's own count / plant count")
        for stat, q in (('p50', 50), ('p99', 99)):
            figures[f'latency_ms.{who}.{stat}'] = figure(
                percentiles(a['latency_ms'], q)[0] if a['paired'] else math.nan, 'ms',
                a['paired'], role=role, clock=clock)
        figures[f'turnaround_ms.{who}.p50'] = figure(
            percentiles(a['turnaround_ms'], 50)[0] if a['paired'] else math.nan, 'ms',
            a['paired'], role=role, clock='recorder log times: command - state')
    figures['latency_ratio.p50'] = figure(
        figures['latency_ms.controller.p50']['value'] / figures['latency_ms.echo.p50']['value'],
        'x', bag['controller']['paired'], RATIO_TARGET,
        per_minute=[row['ratio_p50'] for row in minutes])
    figures['latency_ratio.p99'] = figure(
        figures['latency_ms.controller.p99']['value'] / figures['latency_ms.echo.p99']['value'],
        'x', bag['controller']['paired'], per_minute=[row['ratio_p99'] for row in minutes])
    ratio, extra = paired(bag)
    figures['latency_ratio.per_state.median'] = figure(
        percentiles(ratio, 50)[0] if ratio.size else math.nan, 'x', ratio.size,
        method='median over the states both answered of controller / echo latency')
    figures['latency_added_ms.per_state.median'] = figure(
        percentiles(extra, 50)[0] if extra.size else math.nan, 'ms', extra.size,
        method='median over the states both answered of controller - echo latency')
    figures['turnaround_ratio.p50'] = figure(
        figures['turnaround_ms.controller.p50']['value']
        / figures['turnaround_ms.echo.p50']['value'], 'x', bag['controller']['paired'],
        method='the p50 turnarounds (recorder: state in -> command in), without the '
               "plant's own stamp-to-publish time that both latencies share")
    settled = (bag['controller']['eps_stamp_ns']
               >= bag['state_stamp_ns'][0] + int(SETTLED_S * 1e9))
    eps = bag['controller']['abs_eps_rad'][settled]
    figures['tracking_max_abs_eps_rad.controller'] = figure(
        float(np.nanmax(eps)) if eps.size else math.nan, 'rad', eps.size,
        after_s=SETTLED_S,
        method='largest |q - q_d| of any joint in /anat_controller/signals after after_s: '
               'is the loop stable? (the arm file with tde_torque commanded was not at 1 kHz: '
               'docs/soak.md)')
    tau, stamps = bag['controller']['tau'], bag['controller']['eps_stamp_ns']
    limits = effort_limits()
    at_limit = np.abs(tau) >= limits * (1 - 1e-9)
    figures['torque_at_limit.samples'] = figure(
        int(at_limit.any(axis=1).sum()), 'states', len(tau), limits=limits.tolist(),
        method='answers with a torque at its effort limit (the file\'s), any joint')
    figures['torque_at_limit.longest_s'] = figure(
        longest_run_s(at_limit.any(axis=1), stamps), 's', len(tau),
        method='longest stretch of state time with a torque at its limit (pinned: the '
               'matrix counts 0.02 s)')
    figures['supervisor_events'] = figure(
        sum('M̄ lowered' in line for line in counts['supervisor']), 'events', 1,
        stopped=any('stopped commanding' in line for line in counts['supervisor']),  # its stop
        method="the controller's log lines 'supervisor: <joint>: ... M̄ lowered to ...'")
    finite = [row['ratio_p50'] for row in minutes if not math.isnan(row['ratio_p50'])]
    figures['latency_ratio.p50.worst_minute'] = figure(max(finite, default=math.nan), 'x',
                                                       len(minutes))
    for name, share in cpu.items():
        figures[f'cpu_share.{name}'] = figure(share, 'cpu/wall', 1)
    return figures


def plot(path: Path, samples: list[dict], growth: dict, minutes: list[dict],
         title: str) -> None:
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, (ax_rss, ax_lat, ax_ratio) = plt.subplots(3, 1, figsize=(8, 9), sharex=True)
    colours = {'plant': 'tab:blue', 'controller': 'tab:red', 'echo': 'tab:green',
               'recorder': 'tab:purple'}
    for name in NODES:
        t, v = rss_series(samples, name)
        if t.size:
            base = int(np.argmin(np.abs(t - growth[name]['baseline_s'])))
            ax_rss.plot(t / 60.0, v - v[base], '.-', color=colours[name],
                        label=f'{name} ({v[base]:.0f} MB at {t[base] / 60:.1f} min)')
    ax_rss.axhline(RSS_GROWTH_TARGET_MB, color='tab:red', lw=1,
                   label=f'target growth {RSS_GROWTH_TARGET_MB:g} MB')
    ax_rss.set_ylabel('RSS − RSS at the baseline (MB)')
    ax_rss.legend(fontsize=7, ncol=2)
    ax_rss.grid(alpha=0.3)
    mid = np.array([row['minute'] - 0.5 for row in minutes])
    for who in ANSWERERS:
        for stat, style in (('p50', '-o'), ('p99', ':s')):
            ax_lat.plot(mid, [row[f'{who}_{stat}_ms'] for row in minutes], style,
                        color=colours[who], label=f'{who} {stat}')
    ax_lat.set_ylabel('state→command (ms)')
    ax_lat.set_yscale('log')
    ax_lat.legend(fontsize=7, ncol=2)
    ax_lat.grid(alpha=0.3, which='both')
    ax_ratio.plot(mid, [row['ratio_p50'] for row in minutes], '-o', color='k',
                  label='controller p50 / echo p50')
    ax_ratio.plot(mid, [row['ratio_p99'] for row in minutes], ':s', color='grey',
                  label='controller p99 / echo p99')
    ax_ratio.axhline(RATIO_TARGET, color='tab:red', lw=1, label=f'target p50 {RATIO_TARGET:g}')
    ax_ratio.set_ylabel('ratio')
    ax_ratio.set_xlabel('minutes of the soak (latency: per minute, at its middle)')
    ax_ratio.legend(fontsize=7)
    ax_ratio.grid(alpha=0.3)
    ax_rss.set_title(title, fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


# --- main -------------------------------------------------------------------------------

def ros_versions() -> dict:
    return {'rclpy': package_version('ros-rclpy') or package_version('rclpy'),
            'rmw': os.environ.get('RMW_IMPLEMENTATION') or 'rmw_fastrtps_cpp (default)',
            'mcap': package_version('mcap'), 'numba': package_version('numba')}


def print_minutes(minutes: list[dict]) -> None:
    print(f'{"minute":>6} {"states":>7} {"ctrl p50":>9} {"ctrl p99":>9} {"echo p50":>9} '
          f'{"echo p99":>9} {"ratio p50":>9} {"ratio p99":>9} {"ctrl answered":>13} '
          f'{"max|eps|":>9}')
    for r in minutes:
        print(f'{r["minute"]:>6} {r["states"]:>7} {r["controller_p50_ms"]:>9.3f} '
              f'{r["controller_p99_ms"]:>9.3f} {r["echo_p50_ms"]:>9.3f} '
              f'{r["echo_p99_ms"]:>9.3f} {r["ratio_p50"]:>9.3f} {r["ratio_p99"]:>9.3f} '
              f'{r["controller_answered_share"]:>13.5f} {r["controller_max_abs_eps_rad"]:>9.2e}')


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--minutes', type=float, default=10.0,
                        help='length of the soak in minutes of plant time (default 10)')
    parser.add_argument('--out', type=Path, default=DEFAULT_OUT,
                        help=f'JSON output (default {DEFAULT_OUT.relative_to(REPO)})')
    parser.add_argument('--figure', type=Path, default=DEFAULT_FIGURE,
                        help=f'figure (default {DEFAULT_FIGURE.relative_to(REPO)})')
    parser.add_argument('--keep', action='store_true', help='keep the logs and the bag')
    parser.add_argument('--set', action='append', default=None, metavar='NAME:=VALUE',
                        help='a controller parameter over the arm file (repeatable; default: '
                             f'{" ".join(CONTROLLER_OVERRIDES) or "none"})')
    args = parser.parse_args(argv)
    if not args.minutes > 0:
        parser.error('--minutes must be > 0')
    started = time.perf_counter()
    load_before = os.getloadavg()
    echo_qos = check_echo_matches_controller()
    work = Path(tempfile.mkdtemp(prefix='anat_soak_'))
    overrides = CONTROLLER_OVERRIDES if args.set is None else tuple(args.set)
    soak = Soak(args.minutes, work, overrides)
    try:
        try:
            t0 = soak.run()
            counts = log_counts(soak)
        finally:
            soak.close()
        bag = analyse_bag(work / 'bag')
    except BaseException:
        print(f'[soak] failed: logs and bag kept in {work}', file=sys.stderr, flush=True)
        raise
    if not args.keep:
        shutil.rmtree(work, ignore_errors=True)
    minutes = per_minute(bag, max(1, math.ceil(args.minutes - 1e-9)))
    growth = {name: rss_growth(soak.samples, name, soak.duration_s) for name in NODES}
    cpu = cpu_shares(soak.samples)
    figures = build_figures(bag, counts, growth, cpu, minutes)

    samples = [{k: v for k, v in s.items() if not k.startswith('_')} for s in soak.samples]
    busy = [s['machine_busy_cpus'] for s in samples if s['machine_busy_cpus'] is not None]
    checks = {
        'log_counts': counts,
        'bag': {k: v for k, v in bag.items() if not isinstance(v, (np.ndarray, dict))},
        'answers': {who: {k: v for k, v in bag[who].items() if not isinstance(v, np.ndarray)}
                    for who in ANSWERERS},
        'echo_qos_depths': echo_qos,
        'domain': soak.domain,
        't0_wall_s': t0,
        'rss_growth': growth,
        'machine_busy_cpus_p50_p90_max': percentiles(busy or [math.nan], 50, 90, 100),
        'load1_max': max((s['load1'] for s in samples), default=math.nan),
    }
    config = {'minutes': args.minutes, 'rate_hz': RATE_HZ,
              'arm_file': str(CONFIG.relative_to(REPO)), 'scenario': 'paper', 'law': 'ntsosm',
              'controller_overrides': list(overrides), 'sample_period_s': SAMPLE_PERIOD_S,
              'baseline_s': BASELINE_S,
              'layout': 'one plant; controller (commands the plant) and echo (answers on '
                        f'{ECHO_COMMANDS}) on the same joint_states; one recorder'}
    result = run_result('soak', quick=args.minutes < 10, config=config,
                        machine=machine_info(**ros_versions()), load_before=load_before,
                        started=started, checks=checks, figures=figures)
    result['per_minute'] = minutes
    result['samples'] = samples
    write_json(args.out, json.loads(json.dumps(result, default=float)))
    m = result['machine']
    plot(args.figure, soak.samples, growth, minutes,
         f'soak {args.minutes:g} min, ANAT-3 at {RATE_HZ:g} Hz: controller and bare echo on '
         f'the same states ({m["cpu_count"]} CPUs, {result["date"]})')

    print(f'\n{m["cpu_model"]}, {m["cpu_count"]} CPU(s), python {m["python"]}, rclpy '
          f'{m["rclpy"]}, load {load_before[0]:.2f} -> {os.getloadavg()[0]:.2f}, machine busy '
          f'median {checks["machine_busy_cpus_p50_p90_max"][0]:.2f} CPUs\n')
    print_minutes(minutes)
    print()
    print(format_table(figures, **TABLE))
    print(f'\n{"all targets met" if result["all_pass"] else "SOME TARGETS MISSED"}; '
          f'{result["wall_s"]:.0f} s; wrote {args.out} and {args.figure}'
          + (f'; kept {work}' if args.keep else ''))
    return 0


if __name__ == '__main__':
    sys.exit(main())
