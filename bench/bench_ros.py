"""ROS 2 speed of anat_control: controller cost, state→command latency, lockstep, bag reads.

Run by hand: ``python bench/bench_ros.py [--quick] [--out bench/results/ros.json]``.

Everything runs as real processes talking over DDS (Fast DDS, shared memory), on a private
``ROS_DOMAIN_ID`` (claimed with ``anat_control.tools.domains``, as the tests do) with
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``:

1. ``processing_us.*``: the controller's own time per state, message in → command
   published (``profile_output``), with the real plant at 100 Hz in real time; beside it
   the same callback fed directly in one process (``bench_ros.py inprocess``: no DDS on the
   way in, no subscriber to the command), paced at 100 Hz and 1 kHz.
2. ``latency_ms.*`` and ``answered_share.*``: state → command latency as a plant sees it,
   measured by a *probe plant* (this file run as ``bench_ros.py probe``: publishes JointState
   for joint1..3 at the rate, like a wall timer that skips missed periods, and times the
   command coming back from a real controller process). Commands carry no stamp, so the
   i-th command is paired with the i-th ``~/reference`` message (stamped with the state's
   stamp, published by the controller right after the command). Also recorded: the
   controller's processing in those runs, the probe's publish call, CPU shares.
3. ``lockstep_speed.*``: plant time per wall second of ``bringup --lockstep`` (plant,
   controller and recorder), timed by the recorder's receive times of the first and last
   state in the bag; and of plant and controller alone, from the first state (seen by a
   subscription of this process that the plant waits for and that is dropped at that first
   message, so it does not load the loop) to the plant's log line "reached duration_s".
4. ``bag_read_rate.*``: JointState messages per second into numpy, ``read_bag`` (bulk)
   against rosbags' ``AnyReader`` deserialising every message, on a bag written with
   ``BagWriter`` as the recorder writes it (with the functions of ``bench/bench_bag.py``
   when that file is there, else with this file's own).

The machine may be a shared, noisy 2-core VM that pauses for 20–300 ms now and then: every
figure gives median and p99 (and p10/p90) and the variants compared with each other (the
EventsExecutor, default, and the SingleThreadedExecutor in the controller; bringup and
plant+controller) run alternately in the same rounds.
"""
from __future__ import annotations

import argparse
import contextlib
import gc
import json
import math
import os
from pathlib import Path
import re
import shutil
import subprocess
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

from anat_control.tools.domains import claim_domain_id
from anat_control.tools.processes import LogFile, Process, Processes, node_environment

ROOT = Path(__file__).resolve().parent
REPO = ROOT.parent
CONFIG = REPO / 'config' / 'anat.yaml'
DEFAULT_OUT = ROOT / 'results' / 'ros.json'
JOINTS = ['joint1', 'joint2', 'joint3']

PROCESSING_TARGET_US = 50.0     # median controller processing per state, at most
LATENCY_TARGET_MS = 1.0         # p99 state→command at 1 kHz, at most
ANSWERED_TARGET = 0.999         # share of states answered at 1 kHz, at least
LOCKSTEP_TARGET = 20.0          # plant s per wall s in lockstep, at least
BAG_TARGET = 500_000.0          # JointState/s from bag to numpy, at least (issue 6)

EXECUTORS = ('events', 'single')  # ANAT_EXECUTOR of the controller; events is the default
DEFAULT_EXECUTOR = 'events'
WARMUP_STATES = 10              # processing samples dropped at the start of each run
STOP_TIMEOUT_S = 15.0           # a node stopped with SIGINT is SIGKILLed after this

TABLE = {'columns': (('median', 10), ('p10', 10), ('p99', 10), ('n', 7)), 'name_width': 44,
         'unit_width': 14, 'target_width': 14}
FULL = {'processing_s': 20.0, 'processing_rounds': 2, 'inprocess_s': 10.0,
        'executors': EXECUTORS,
        'probe_s': {100: 10.0, 1000: 15.0}, 'probe_rounds': 2,
        'lockstep_duration_s': 20.0, 'lockstep_rounds': 3,
        'bag_messages': 100_000, 'bag_repeats': 5, 'anyreader_repeats': 2}
QUICK = {'processing_s': 1.5, 'processing_rounds': 1, 'inprocess_s': 1.0,
         'executors': ('events',),  # the default only: a smoke run, not a comparison
         'probe_s': {100: 1.0, 1000: 1.5}, 'probe_rounds': 1,
         'lockstep_duration_s': 6.0, 'lockstep_rounds': 1,  # analyze needs > 5 s
         'bag_messages': 10_000, 'bag_repeats': 2, 'anyreader_repeats': 1}


# --- statistics -------------------------------------------------------------------------

def figure(samples, unit: str, target: float | None = None, stat: str = 'median',
           better: str = 'lower', role: str = 'default', **extra) -> dict:
    """Summary of samples; ``pass`` compares ``stat`` (median, p99, mean) with the target.

    ``role`` is 'default' for the configuration the package ships (counted in
    ``all_pass``) and 'comparison' for the alternatives measured beside it.
    """
    values = np.asarray(samples, dtype=float)
    if values.size == 0:
        values = np.array([math.nan])
    p10, median, p90, p99 = percentiles(values, 10, 50, 90, 99)
    summary = {'unit': unit, 'median': median, 'p10': p10, 'p90': p90, 'p99': p99,
               'mean': float(values.mean()), 'min': float(values.min()),
               'max': float(values.max()), 'n': int(values.size)}
    return {**summary, 'target': target, 'target_stat': stat if target is not None else None,
            'better': better if target is not None else None,
            'pass': meets(summary[stat], target, better), 'role': role, **extra}


# --- processes --------------------------------------------------------------------------

def cpu_seconds(pid: int) -> float | None:
    """User + system CPU time of a process so far (Linux /proc), or None."""
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def node_command(node: str, *parameters: str) -> list[str]:
    ros = ['--ros-args', '--params-file', str(CONFIG)]
    if node == 'controller':  # a managed node: configured and activated at start here
        parameters = ('autostart:=true', *parameters)
    for parameter in parameters:
        ros += ['-p', parameter]
    return [sys.executable, '-m', f'anat_control.nodes.{node}', *ros]


def read_profile(path: Path) -> dict:
    if not path.is_file():
        raise RuntimeError(f'the controller wrote no profile at {path}')
    return json.loads(path.read_text())


def log_time(path: Path, text: str) -> float | None:
    """Wall time (s since the epoch) of the first log line of ``path`` containing text."""
    events = LogFile(path.stem, path).events(text)
    return events[0][0] if events else None


# --- 1. controller processing with the real plant ---------------------------------------

def bench_processing(cfg: dict, procs: Processes, work: Path) -> tuple[dict, dict]:
    samples = {name: [] for name in cfg['executors']}
    runs = []
    for round_index in range(cfg['processing_rounds']):
        for executor in cfg['executors']:
            tag = f'processing_{executor}_{round_index}'
            profile = work / f'{tag}.json'
            env = {**procs.env, 'ANAT_EXECUTOR': executor}
            controller = procs.start(f'{tag}_controller',
                                     node_command('controller', f'profile_output:={profile}'),
                                     env=env)
            plant = procs.start(f'{tag}_plant',
                                node_command('plant', 'clock:=realtime', 'rate_hz:=100.0',
                                             f'duration_s:={cfg["processing_s"]}'))
            code = plant.wait_exit(timeout_s=cfg['processing_s'] + 60)
            controller.stop(timeout_s=STOP_TIMEOUT_S)
            if code != 0:
                raise RuntimeError(f'plant exited with {code} (see {procs.directory / tag}*)')
            data = read_profile(profile)
            values = data['processing_us'][WARMUP_STATES:]
            samples[executor].extend(values)
            runs.append({'executor': executor, 'round': round_index,
                         'answered': data['answered'], 'refused': data['refused'],
                         'median_us': float(np.median(values)) if values else None})
            print(f'  {executor:>6}: {data["answered"]} states answered, median '
                  f'{runs[-1]["median_us"]:.1f} µs', flush=True)
    inprocess = {}
    for rate in (100, 1000):
        out = work / f'inprocess_{rate}.json'
        process = procs.start(f'inprocess_{rate}',
                              [sys.executable, str(Path(__file__).resolve()), 'inprocess',
                               '--rate', str(rate), '--states',
                               str(round(cfg['inprocess_s'] * rate)), '--out', str(out)])
        code = process.wait_exit(timeout_s=cfg['inprocess_s'] + 60)
        if code != 0:
            raise RuntimeError(f'inprocess run exited with {code} (see {procs.directory})')
        inprocess[rate] = json.loads(out.read_text())['processing_us'][WARMUP_STATES:]
        print(f'  in process, no DDS, {rate:>4} Hz: median '
              f'{np.median(inprocess[rate]):.1f} µs', flush=True)
    figures = {f'processing_us.{executor}.100hz': figure(
        samples[executor], 'us', PROCESSING_TARGET_US, 'median',
        role='default' if executor == DEFAULT_EXECUTOR else 'comparison',
        executor=executor, rate_hz=100.0) for executor in cfg['executors']}
    for rate, values in inprocess.items():
        figures[f'processing_us.in_process_no_dds.{"1khz" if rate == 1000 else "100hz"}'] = \
            figure(values, 'us', role='comparison', rate_hz=float(rate),
                   how='callback called directly, command published to no subscriber')
    return figures, {'runs': runs, 'warmup_states_dropped': WARMUP_STATES}


def inprocess_main(argv) -> int:
    """The controller's callback in this process, fed directly: no DDS on the way in, and
    no subscriber to the command (what the processing costs without the transport)."""
    parser = argparse.ArgumentParser(prog='bench_ros.py inprocess')
    parser.add_argument('--rate', type=float, required=True)
    parser.add_argument('--states', type=int, required=True)
    parser.add_argument('--out', type=Path, required=True)
    args = parser.parse_args(argv)

    import rclpy
    from sensor_msgs.msg import JointState

    from anat_control.nodes.controller import ControllerNode

    # profile_output: the node keeps its processing times only when asked to
    rclpy.init(args=['--ros-args', '--params-file', str(CONFIG), '-p', 'state_timeout_s:=0.0',
                     '-p', 'autostart:=true', '-p', f'profile_output:={args.out}.profile'])
    node = ControllerNode()
    try:
        period_ns = round(1e9 / args.rate)
        start = time.perf_counter_ns()
        for k in range(args.states):
            t = k * period_ns * 1e-9
            message = JointState(name=list(JOINTS))
            message.header.stamp.sec, message.header.stamp.nanosec = divmod(k * period_ns,
                                                                            1_000_000_000)
            message.position = [0.1 * math.sin(t), -0.1 * math.sin(t), 0.05 * math.cos(t)]
            message.velocity = [0.1 * math.cos(t), -0.1 * math.cos(t), -0.05 * math.sin(t)]
            message.effort = [0.0, 0.0, 0.0]
            delay = start + k * period_ns - time.perf_counter_ns()
            if delay > 0:  # paced as states arrive, so caches go as cold as in a real run
                time.sleep(delay * 1e-9)
            node._on_state(message)
        samples = node._profile.microseconds()
        args.out.write_text(json.dumps({'processing_us': samples.tolist(),
                                        'answered': node.answered}))
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


# --- 2. latency seen by a probe plant ---------------------------------------------------

def probe_main(argv) -> int:
    """The probe plant (a separate process): publish states, time the commands."""
    parser = argparse.ArgumentParser(prog='bench_ros.py probe')
    parser.add_argument('--rate', type=float, required=True)
    parser.add_argument('--duration', type=float, required=True)
    parser.add_argument('--out', type=Path, required=True)
    parser.add_argument('--match-timeout', type=float, default=20.0)
    args = parser.parse_args(argv)

    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.experimental import EventsExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    rclpy.init()
    node = rclpy.create_node('probe_plant')
    publisher = node.create_publisher(
        JointState, 'joint_states', QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    clock = time.perf_counter_ns
    command_ns: list[int] = []
    answer_stamps: list[int] = []
    answer_ns: list[int] = []

    def on_command(_msg):
        command_ns.append(clock())

    def on_reference(msg):
        answer_ns.append(clock())
        answer_stamps.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)

    commands = node.create_subscription(Float64MultiArray, 'effort_controller/commands',
                                        on_command, QoSProfile(depth=1000))
    references = node.create_subscription(JointState, 'anat_controller/reference',
                                          on_reference, QoSProfile(depth=1000))
    executor = EventsExecutor()
    executor.add_node(node)
    period_ns = round(1e9 / args.rate)
    message = JointState(name=list(JOINTS))
    # State k is stamped k * period, and k follows the probe's clock (a late tick, or a
    # warm-up state sent every 20 ms, skips the indices of the periods in between): the stamps
    # then run at the pace of real time, as a driver's do, and the controller's state age
    # (its running minimum of receive time − stamp) sees no state grow older than it is.
    index = 0
    first_sent_ns = None

    def send() -> int:
        nonlocal index, first_sent_ns
        if first_sent_ns is None:
            first_sent_ns = clock()
        index = max(index, (clock() - first_sent_ns) // period_ns)
        t = index * period_ns * 1e-9
        message.header.stamp.sec, message.header.stamp.nanosec = divmod(index * period_ns,
                                                                        1_000_000_000)
        message.position = [0.1 * math.sin(t), -0.1 * math.sin(t), 0.05 * math.cos(t)]
        message.velocity = [0.1 * math.cos(t), -0.1 * math.cos(t), -0.05 * math.sin(t)]
        message.effort = [0.0, 0.0, 0.0]
        sent = clock()
        publisher.publish(message)
        index += 1
        return sent

    def spin_until(deadline_ns: int):
        while True:
            remaining = deadline_ns - clock()
            if remaining <= 0:
                return
            executor.spin_once(timeout_sec=remaining * 1e-9)

    result = {'rate_hz': args.rate}
    try:
        deadline = time.monotonic() + args.match_timeout
        while not (publisher.get_subscription_count() >= 1
                   and commands.get_publisher_count() >= 1
                   and references.get_publisher_count() >= 1):
            if time.monotonic() > deadline:
                raise RuntimeError('no controller matched within '
                                   f'{args.match_timeout:g} s')
            executor.spin_once(timeout_sec=0.05)
        # Warm up: states at 50 Hz until the controller has answered a few.
        warmup_sent = 0
        while len(answer_stamps) < 5:
            if time.monotonic() > deadline:
                raise RuntimeError(f'no answer from the controller within '
                                   f'{args.match_timeout:g} s')
            send()
            warmup_sent += 1
            spin_until(clock() + 20_000_000)
        first_measured = index
        print('measuring', flush=True)
        cpu_start = time.process_time()
        sent_ns, publish_ns, sent_index = [], [], []

        def on_tick():
            sent_index.append(index)
            sent = send()
            sent_ns.append(sent)
            publish_ns.append(clock() - sent)

        # A wall timer, as the plant node uses: a late tick skips the missed periods.
        start = clock()
        end = start + round(args.duration * 1e9)
        timer = node.create_timer(1.0 / args.rate, on_tick)
        gc.disable()  # a collection in the probe is not the controller's latency
        while clock() < end:
            executor.spin_once(timeout_sec=0.05)
        node.destroy_timer(timer)
        gc.enable()
        skipped = max(0, round((clock() - start) / period_ns) - len(sent_ns))
        cpu = time.process_time() - cpu_start
        wall = (clock() - start) * 1e-9
        print('sent', flush=True)
        # Collect the last answers: until every state is answered or 0.5 s of silence.
        quiet_until = clock() + 500_000_000
        last_count = len(answer_stamps)
        while clock() < quiet_until and answer_stamps[-1:] != [index - 1]:
            spin_until(min(quiet_until, clock() + 10_000_000))
            if len(answer_stamps) != last_count:
                last_count = len(answer_stamps)
                quiet_until = clock() + 500_000_000
        spin_until(clock() + 50_000_000)  # a command still in flight after its reference
        result.update(
            period_ns=period_ns, warmup_sent=warmup_sent, first_measured=first_measured,
            sent_index=sent_index, sent_ns=sent_ns, publish_ns=publish_ns, skipped=skipped,
            command_ns=command_ns, answer_stamps=answer_stamps, answer_ns=answer_ns,
            probe_cpu_share=cpu / wall if wall > 0 else None)
        args.out.write_text(json.dumps(result))
        print('done', flush=True)
        return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        return 130
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


def probe_latencies(data: dict) -> dict:
    """Pair commands with the states they answer; latency (ms) of each measured state."""
    period_ns = data['period_ns']
    sent = dict(zip(data['sent_index'], data['sent_ns'], strict=True))
    stamps = np.asarray(data['answer_stamps'], dtype=np.int64) // period_ns
    answer_ns = np.asarray(data['answer_ns'], dtype=np.int64)
    command_ns = np.asarray(data['command_ns'], dtype=np.int64)
    if len(command_ns) == len(stamps):
        alignment, paired = 'in order', command_ns
    else:  # a message lost on one topic: the latest command before each reference
        alignment = 'nearest'
        at = np.clip(np.searchsorted(command_ns, answer_ns, side='right') - 1, 0, None)
        paired = command_ns[at] if len(command_ns) else np.full(len(stamps), -1)
    latencies, answered = [], set()
    for k, received in zip(stamps.tolist(), paired.tolist(), strict=True):
        if k in sent and k not in answered and received >= sent[k]:
            answered.add(k)
            latencies.append((received - sent[k]) * 1e-6)
    return {'latency_ms': latencies, 'sent': len(sent), 'answered': len(answered),
            'alignment': alignment, 'skipped_periods': data['skipped'],
            'commands': len(command_ns), 'references': len(stamps),
            'publish_us': np.asarray(data['publish_ns'], dtype=float) * 1e-3,
            'probe_cpu_share': data['probe_cpu_share']}


def run_probe(rate: float, duration: float, executor: str, procs: Processes, work: Path,
              tag: str) -> dict:
    profile = work / f'{tag}_profile.json'
    env = {**procs.env, 'ANAT_EXECUTOR': executor}
    controller = procs.start(f'{tag}_controller',
                             node_command('controller', 'state_timeout_s:=0.0',
                                          f'profile_output:={profile}'), env=env)
    result_path = work / f'{tag}_probe.json'
    probe = procs.start(f'{tag}_probe',
                        [sys.executable, str(Path(__file__).resolve()), 'probe', '--rate',
                         str(rate), '--duration', str(duration), '--out', str(result_path)],
                        stdout=subprocess.PIPE)
    cpu = {}
    try:
        for line in probe.stdout:
            if line.strip() == 'measuring':
                cpu['start'] = (time.monotonic(), cpu_seconds(controller.pid))
            elif line.strip() == 'sent':
                cpu['end'] = (time.monotonic(), cpu_seconds(controller.pid))
        code = probe.wait_exit(timeout_s=60)
    finally:
        controller.stop(timeout_s=STOP_TIMEOUT_S)
    if code != 0 or not result_path.is_file():
        raise RuntimeError(f'probe exited with {code} (see {probe.log_path})')
    result = probe_latencies(json.loads(result_path.read_text()))
    profile_data = read_profile(profile)
    result['processing_us'] = profile_data['processing_us'][WARMUP_STATES:]
    result['controller_answered'] = profile_data['answered']  # warm-up states included
    result['controller_refused'] = profile_data['refused']
    result['controller_cpu_share'] = None
    if 'start' in cpu and 'end' in cpu and None not in (cpu['start'][1], cpu['end'][1]):
        wall = cpu['end'][0] - cpu['start'][0]
        result['controller_cpu_share'] = (cpu['end'][1] - cpu['start'][1]) / wall
    return result


def bench_latency(cfg: dict, procs: Processes, work: Path) -> tuple[dict, dict]:
    pooled = {(rate, ex): {'latency_ms': [], 'sent': 0, 'answered': 0, 'processing_us': [],
                           'publish_us': [], 'cpu': [], 'probe_cpu': []}
              for rate in cfg['probe_s'] for ex in cfg['executors']}
    runs = []
    for round_index in range(cfg['probe_rounds']):
        for rate, duration in cfg['probe_s'].items():
            for executor in cfg['executors']:
                tag = f'probe_{rate}hz_{executor}_{round_index}'
                r = run_probe(rate, duration, executor, procs, work, tag)
                p = pooled[rate, executor]
                p['latency_ms'].extend(r['latency_ms'])
                p['sent'] += r['sent']
                p['answered'] += r['answered']
                p['processing_us'].extend(r['processing_us'])
                p['publish_us'].extend(r['publish_us'].tolist())
                if r['controller_cpu_share'] is not None:
                    p['cpu'].append(r['controller_cpu_share'])
                if r['probe_cpu_share'] is not None:
                    p['probe_cpu'].append(r['probe_cpu_share'])
                lat = np.asarray(r['latency_ms'])
                runs.append({'rate_hz': rate, 'executor': executor, 'round': round_index,
                             'sent': r['sent'], 'answered': r['answered'],
                             'alignment': r['alignment'], 'commands': r['commands'],
                             'references': r['references'],
                             'controller_answered': r['controller_answered'],
                             'controller_refused': r['controller_refused'],
                             'skipped_periods': r['skipped_periods'],
                             'p50_ms': float(np.median(lat)) if lat.size else None,
                             'p99_ms': float(np.percentile(lat, 99)) if lat.size else None,
                             'controller_cpu_share': r['controller_cpu_share'],
                             'probe_cpu_share': r['probe_cpu_share']})
                print(f'  {rate:>5g} Hz {executor:>6}: {r["answered"]}/{r["sent"]} answered, '
                      f'p50 {runs[-1]["p50_ms"] or math.nan:.3f} ms, '
                      f'p99 {runs[-1]["p99_ms"] or math.nan:.3f} ms', flush=True)
    figures = {}
    for (rate, executor), p in pooled.items():
        label = f'{executor}.{"1khz" if rate == 1000 else f"{rate:g}hz"}'
        role = 'default' if executor == DEFAULT_EXECUTOR else 'comparison'
        fast = rate == 1000
        common = dict(role=role, executor=executor, rate_hz=float(rate))
        figures[f'latency_ms.{label}'] = figure(
            p['latency_ms'], 'ms', LATENCY_TARGET_MS if fast else None, 'p99', **common)
        indicator = np.zeros(p['sent'])
        indicator[:p['answered']] = 1.0
        figures[f'answered_share.{label}'] = figure(
            indicator, 'share', ANSWERED_TARGET if fast else None, 'mean', better='higher',
            sent=p['sent'], answered=p['answered'], **common)
        figures[f'processing_us.{label}.probe'] = figure(p['processing_us'], 'us', **common)
        figures[f'probe_publish_us.{label}'] = figure(p['publish_us'], 'us', **common)
        figures[f'controller_cpu_share.{label}'] = figure(p['cpu'], 'cpu/wall', **common)
        figures[f'probe_cpu_share.{label}'] = figure(p['probe_cpu'], 'cpu/wall', **common)
    return figures, {'runs': runs}


# --- 3. lockstep speed ------------------------------------------------------------------

class FirstStateWatcher:
    """Sees the first lockstep state from this process, then unsubscribes at once.

    With ``gate``, it also subscribes to ``joint_states``, so a plant started with one more
    ``start_subscribers`` than the real subscribers waits for it: the first state is then
    always seen. Without, only ``/clock`` is watched (it may be discovered after the first
    steps; the clock stamp of the first message seen tells how much plant time went by).
    Both subscriptions are dropped on the first message, so they do not load the loop.
    """

    def __init__(self):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        self._rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context, args=[],
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node('bench_lockstep_watcher', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._subscriptions = []
        self.first = None  # (wall s since the epoch, plant time s)

    def arm(self, gate: bool):
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState

        self.disarm()
        self.first = None
        qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
        self._subscriptions.append(
            self.node.create_subscription(Clock, '/clock', self._on_clock, qos))
        if gate:
            self._subscriptions.append(
                self.node.create_subscription(JointState, '/joint_states', self._on_state, qos))

    def _seen(self, wall: float, stamp) -> None:
        if self.first is None:
            self.first = (wall, stamp.sec + stamp.nanosec * 1e-9)
        self.disarm()

    def _on_clock(self, msg):
        self._seen(time.time(), msg.clock)

    def _on_state(self, msg):
        self._seen(time.time(), msg.header.stamp)

    def disarm(self):
        while self._subscriptions:
            self.node.destroy_subscription(self._subscriptions.pop())

    def spin(self, timeout_s=0.02):
        self.executor.spin_once(timeout_sec=timeout_s)

    def close(self):
        self.disarm()
        self.executor.shutdown()
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)


def _watch(watcher: FirstStateWatcher, process: Process, timeout_s: float) -> float:
    started = time.monotonic()
    while process.alive():
        if time.monotonic() - started > timeout_s:
            raise RuntimeError(f'{process.args[:4]} still running after {timeout_s:g} s')
        watcher.spin()
    watcher.disarm()
    return time.monotonic() - started


def _plant_states(plant_log: Path) -> int | None:
    match = re.search(r'after (\d+) states', plant_log.read_text(errors='replace'))
    return int(match.group(1)) if match else None


def _watched_speed(watcher: FirstStateWatcher, plant_log: Path, duration: float) -> dict:
    """Plant time per wall second from the first state seen to "reached duration_s"."""
    reached = log_time(plant_log, 'reached duration_s')
    if reached is None:
        raise RuntimeError(f'no "reached duration_s" in {plant_log}')
    if watcher.first is None:
        return {'speed': None, 'stepping_wall_s': None, 'first_seen_plant_s': None}
    first_wall, first_plant = watcher.first
    wall = reached - first_wall
    return {'speed': (duration - first_plant) / wall, 'stepping_wall_s': wall,
            'first_seen_plant_s': first_plant}


def _bag_speed(bag: Path) -> dict:
    """Plant time over the recorder's receive-time span of joint_states (first to last)."""
    from anat_control.bag.reader import read_bag

    states = read_bag(bag, topics=['/joint_states'])['/joint_states']
    stamps, received = states.stamp_ns, states.log_time_ns
    wall = (received[-1] - received[0]) * 1e-9
    return {'speed': float((stamps[-1] - stamps[0]) * 1e-9 / wall), 'stepping_wall_s': wall,
            'bag_states': int(states.count)}


def bench_lockstep(cfg: dict, procs: Processes, work: Path) -> tuple[dict, dict]:
    duration = cfg['lockstep_duration_s']
    watcher = FirstStateWatcher()
    speeds = {'bringup': [], 'bringup_watched': [], 'plant_controller': []}
    runs = []
    try:
        for round_index in range(cfg['lockstep_rounds']):
            # bringup: recorder, controller, plant (start_subscribers 2), then analyze
            # (metrics only: the figures are not part of the stepping measured).
            # Timed from the bag: the recorder stamps each state with its receive time.
            out = work / f'bringup_{round_index}'
            watcher.arm(gate=False)
            bringup = procs.start(f'bringup_{round_index}',
                                  [sys.executable, '-m', 'anat_control.bringup', '--lockstep',
                                   '--duration', str(duration), '--out', str(out),
                                   '--no-figures'])
            total = _watch(watcher, bringup, timeout_s=duration + 120)
            if bringup.returncode != 0:
                raise RuntimeError(f'bringup exited with {bringup.returncode} '
                                   f'(see {bringup.log_path})')
            plant_log = out / 'logs' / 'plant.log'
            r = _bag_speed(out / 'bag')
            watched = _watched_speed(watcher, plant_log, duration)
            speeds['bringup'].append(r['speed'])
            if watched['speed'] is not None:
                speeds['bringup_watched'].append(watched['speed'])
            runs.append({'variant': 'bringup', 'round': round_index, **r,
                         'states': _plant_states(plant_log), 'watched': watched,
                         'process_wall_s': total})
            print(f'  bringup          : {r["speed"]:.1f}x real time ({r["bag_states"]} states '
                  f'in {r["stepping_wall_s"]:.2f} s; whole bringup {total:.1f} s)', flush=True)

            # plant + controller alone; the watcher gates the start (start_subscribers 2)
            tag = f'lockstep_alone_{round_index}'
            controller = procs.start(f'{tag}_controller',
                                     node_command('controller', 'state_timeout_s:=0.0',
                                                  'state_qos:=reliable', 'lockstep:=true'))
            watcher.arm(gate=True)
            plant = procs.start(f'{tag}_plant',
                                node_command('plant', 'clock:=lockstep',
                                             f'duration_s:={duration}',
                                             'start_subscribers:=2'))
            try:
                total = _watch(watcher, plant, timeout_s=duration + 120)
            finally:
                controller.stop(timeout_s=STOP_TIMEOUT_S)
            plant_log = plant.log_path
            if plant.returncode != 0:
                raise RuntimeError(f'plant exited with {plant.returncode} (see {plant_log})')
            r = _watched_speed(watcher, plant_log, duration)
            if r['speed'] is None:
                raise RuntimeError('the watcher saw no state although the plant waited for it')
            speeds['plant_controller'].append(r['speed'])
            runs.append({'variant': 'plant_controller', 'round': round_index, **r,
                         'states': _plant_states(plant_log), 'process_wall_s': total})
            print(f'  plant+controller : {r["speed"]:.1f}x real time ({_plant_states(plant_log)}'
                  f' states in {r["stepping_wall_s"]:.2f} s)', flush=True)
    finally:
        watcher.close()
    common = dict(duration_s=duration, rate_hz=100.0)
    figures = {
        'lockstep_speed.bringup': figure(
            speeds['bringup'], 'plant_s/wall_s', LOCKSTEP_TARGET, better='higher',
            processes='plant, controller, recorder',
            method='joint_states stamps over the recorder receive times', **common),
        'lockstep_speed.plant_controller': figure(
            speeds['plant_controller'], 'plant_s/wall_s', LOCKSTEP_TARGET, better='higher',
            role='comparison', processes='plant, controller',
            method='first state seen here to the plant log "reached duration_s"', **common),
    }
    if speeds['bringup_watched']:
        figures['lockstep_speed.bringup_watched'] = figure(
            speeds['bringup_watched'], 'plant_s/wall_s', role='comparison',
            method='first /clock seen here to the plant log "reached duration_s"', **common)
    return figures, {'runs': runs}


# --- 4. bag → numpy ---------------------------------------------------------------------

QOS_YAML = (
    '- history: keep_last\n  depth: 10\n  reliability: reliable\n  durability: volatile\n'
    '  deadline:\n    sec: 9223372036\n    nsec: 854775807\n'
    '  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n'
    '  liveliness: automatic\n'
    '  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n'
    '  avoid_ros_namespace_conventions: false'
)


def write_joint_state_bag(path: Path, count: int) -> dict:
    """A recorder-like bag: ``count`` 100 Hz JointState of joint1..3; the expected arrays."""
    from rosbags.typesys import Stores, get_typestore

    from anat_control.bag.writer import BagWriter

    store = get_typestore(Stores.ROS2_JAZZY)
    types = store.types
    k = np.arange(count)
    t = k * 0.01
    position = np.stack([np.sin(t), np.cos(t), 0.1 * t], axis=1)
    velocity = np.stack([np.cos(t), -np.sin(t), np.full(count, 0.1)], axis=1)
    effort = np.stack([k * 1e-3, -k * 1e-3, np.ones(count)], axis=1)
    stamp_ns = 1_700_000_000 * 10**9 + k * 10_000_000
    with BagWriter(path) as bag:
        bag.add_topic('/joint_states', 'sensor_msgs/msg/JointState', QOS_YAML)
        for i in range(count):
            ns = int(stamp_ns[i])
            message = types['sensor_msgs/msg/JointState'](
                header=types['std_msgs/msg/Header'](
                    stamp=types['builtin_interfaces/msg/Time'](sec=ns // 10**9,
                                                               nanosec=ns % 10**9),
                    frame_id=''),
                name=list(JOINTS), position=position[i], velocity=velocity[i],
                effort=effort[i])
            bag.write('/joint_states', bytes(store.serialize_cdr(
                message, 'sensor_msgs/msg/JointState')), ns + 150_000)
    return {'position': position, 'velocity': velocity, 'effort': effort,
            'stamp_ns': stamp_ns}


def read_with_read_bag(path: Path) -> tuple[float, np.ndarray]:
    """read_bag (bulk decoder): seconds taken and the (K, 3) positions."""
    from anat_control.bag.reader import read_bag

    started = time.perf_counter()
    states = read_bag(path, topics=['/joint_states'])['/joint_states']
    arrays = (states.stamp_ns, states['position'], states['velocity'], states['effort'])
    elapsed = time.perf_counter() - started
    if not states.bulk_decoded:
        raise AssertionError('read_bag did not take its bulk path on fixed-layout JointState')
    return elapsed, arrays[1]


def read_with_anyreader(path: Path) -> tuple[float, np.ndarray]:
    """rosbags' AnyReader, one deserialize per message, stacked into the same arrays."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    started = time.perf_counter()
    position, velocity, effort, stamps = [], [], [], []
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        connections = [c for c in reader.connections if c.topic == '/joint_states']
        for connection, _, raw in reader.messages(connections=connections):
            message = reader.deserialize(raw, connection.msgtype)
            position.append(message.position)
            velocity.append(message.velocity)
            effort.append(message.effort)
            stamps.append(message.header.stamp.sec * 1_000_000_000
                          + message.header.stamp.nanosec)
    arrays = (np.array(stamps, dtype=np.int64), np.array(position), np.array(velocity),
              np.array(effort))
    return time.perf_counter() - started, arrays[1]


def _bag_functions():
    """bench/bench_bag.py's writer and readers when it is there (the same measurement),
    else this file's own: (source, make(path, count) -> expected positions or None,
    {name: read(path) -> (seconds, positions)})."""
    try:
        sys.path.insert(0, str(ROOT))
        import bench_bag

        make = bench_bag.joint_state_messages, bench_bag.write
        readers = {'read_bag': bench_bag.read_bulk, 'anyreader': bench_bag.read_rosbags}
    except (ImportError, AttributeError):
        return ('bench/bench_ros.py',
                lambda path, count: write_joint_state_bag(path, count)['position'],
                {'read_bag': read_with_read_bag, 'anyreader': read_with_anyreader})
    finally:
        with contextlib.suppress(ValueError):
            sys.path.remove(str(ROOT))

    def write(path, count):
        make[1](path, make[0](count))

    return 'bench/bench_bag.py', write, readers


def bench_bag(cfg: dict, work: Path) -> tuple[dict, dict]:
    count = cfg['bag_messages']
    path = work / 'bag_bench'
    source, make, readers = _bag_functions()
    started = time.perf_counter()
    expected = make(path, count)
    write_s = time.perf_counter() - started
    checks = {'messages': count, 'write_s': write_s, 'functions_from': source,
              'mcap_bytes': sum(f.stat().st_size for f in path.glob('*.mcap'))}
    positions = {}
    for name, read in readers.items():  # validate once (and warm up imports and caches)
        seconds, positions[name] = read(path)
        checks[f'{name}_first_read_s'] = seconds
        if np.shape(positions[name]) != (count, 3):
            raise AssertionError(f'{name}: positions of shape {np.shape(positions[name])}')
    if not np.array_equal(positions['read_bag'], positions['anyreader']):
        raise AssertionError('read_bag and AnyReader disagree on the positions')
    if expected is not None and not np.array_equal(positions['read_bag'], expected):
        raise AssertionError('read_bag positions differ from what was written')
    rates = {name: [] for name in readers}
    for repeat in range(cfg['bag_repeats']):
        for name, read in readers.items():
            if name == 'anyreader' and repeat >= cfg['anyreader_repeats']:
                continue
            gc.collect()
            seconds, _ = read(path)
            rates[name].append(count / seconds)
    pairs = min(len(rates['read_bag']), len(rates['anyreader']))
    ratio = np.divide(rates['read_bag'][:pairs], rates['anyreader'][:pairs])
    figures = {
        'bag_read_rate.read_bag': figure(rates['read_bag'], 'msg/s', BAG_TARGET,
                                         better='higher', messages=count),
        'bag_read_rate.anyreader': figure(rates['anyreader'], 'msg/s', role='comparison',
                                          messages=count),
        'bag_read_ratio.read_bag_over_anyreader': figure(ratio, 'x', role='comparison'),
    }
    return figures, checks


# --- output -----------------------------------------------------------------------------

def ros_versions() -> dict:
    """rclpy, the RMW in use and the bag libraries (for the machine description)."""
    rmw = os.environ.get('RMW_IMPLEMENTATION')
    with contextlib.suppress(Exception):
        from rclpy.utilities import get_rmw_implementation_identifier

        rmw = get_rmw_implementation_identifier()
    return {'rclpy': package_version('ros-rclpy') or package_version('rclpy'), 'rmw': rmw,
            'rosbags': package_version('rosbags'), 'mcap': package_version('mcap'),
            'numba': package_version('numba')}


def ros_environment(work: Path) -> dict:
    env = node_environment(claim_domain_id(), work / 'ros_log')
    env['MPLBACKEND'] = 'Agg'
    env.pop('ANAT_EXECUTOR', None)
    os.environ.update({k: env[k] for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE',
                                           'ROS_LOG_DIR')})  # for this process's watcher
    return env


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ['probe']:
        return probe_main(argv[1:])
    if argv[:1] == ['inprocess']:
        return inprocess_main(argv[1:])
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--quick', action='store_true', help='short runs (a smoke run)')
    parser.add_argument('--out', type=Path, default=DEFAULT_OUT,
                        help=f'JSON output (default {DEFAULT_OUT.relative_to(REPO)})')
    parser.add_argument('--keep', action='store_true', help='keep the logs and bags')
    args = parser.parse_args(argv)
    cfg = QUICK if args.quick else FULL
    started = time.perf_counter()
    load_before = os.getloadavg()
    work = Path(tempfile.mkdtemp(prefix='anat_bench_ros_'))
    logs = work / 'logs'
    logs.mkdir()
    env = ros_environment(work)
    procs = Processes(env, logs, cwd=REPO)
    figures, checks = {}, {}
    try:
        print(f'work directory {work}, ROS_DOMAIN_ID {env["ROS_DOMAIN_ID"]}', flush=True)
        print('1. controller processing per state (plant, real time, 100 Hz) ...', flush=True)
        f, checks['processing'] = bench_processing(cfg, procs, work)
        figures.update(f)
        print('2. state→command latency (probe plant, real controller) ...', flush=True)
        f, checks['latency'] = bench_latency(cfg, procs, work)
        figures.update(f)
        print('3. lockstep speed ...', flush=True)
        f, checks['lockstep'] = bench_lockstep(cfg, procs, work)
        figures.update(f)
        print('4. bag → numpy ...', flush=True)
        f, checks['bag'] = bench_bag(cfg, work)
        figures.update(f)
    finally:
        procs.close(timeout_s=5.0)
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)

    result = run_result('ros', quick=args.quick,
                        config={**cfg, 'probe_s': {str(k): v for k, v in cfg['probe_s'].items()}},
                        machine=machine_info(**ros_versions()), load_before=load_before,
                        started=started, checks=checks, figures=figures)
    write_json(args.out, result)

    m = result['machine']
    print(f'\n{m["cpu_model"]}, {m["cpu_count"]} CPU(s), python {m["python"]}, rclpy '
          f'{m["rclpy"]} ({m["rmw"]}), load {load_before[0]:.2f} -> {os.getloadavg()[0]:.2f}')
    print(format_table(figures, **TABLE))
    print(f'\n{"all targets met" if result["all_pass"] else "SOME TARGETS MISSED"} (default '
          f'configuration); {result["wall_s"]:.1f} s; wrote {args.out}'
          + (f'; kept {work}' if args.keep else ''))
    return 0


if __name__ == '__main__':
    sys.exit(main())
