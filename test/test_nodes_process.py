"""The nodes as real processes over Fast DDS: lockstep equivalence with the offline simulator,
real time, joint order, timeouts, a killed recorder, bad input and bad parameters.

The harness (processes, probes, waits, log lines) is :mod:`support.processes`.
"""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from support.processes import (
    ALL_TOPICS,
    CONFIG,
    CONTROLLER_TOPICS,
    EXACT,
    JOINTS,
    PARAM_SCRIPT,
    PERIOD_NS,
    PUBLISH_SCRIPT,
    RATE_HZ,
    RT_RMS_FACTOR,
    RT_RMS_SLACK,
    START_TIMEOUT_S,
    LogFile,
    Nodes,
    bringup,
    bringup_log,
    by_name,
    clean_shared_memory,
    count_in_log,
    hold,
    probed_lockstep_states,
    recorder_listens_to_controller,
    refused_only_superseded,
    sample_index,
    stall,
    wait_until,
)
from support.user_arm import TWO_LINK_URDF
import yaml

from anat_control.analysis import metrics
from anat_control.analysis.analyze import trace_from_bag
from anat_control.arms import SHIPPED_MODELS
from anat_control.bag.reader import read_bag
from anat_control.configuration import arm_file, offline_run
from anat_control.sim.scenario import get_scenario
from anat_control.sim.simulate import simulate

pytestmark = pytest.mark.dds


# --- 1. lockstep: the same trajectory as offline ------------------------------------------
def check_no_lockstep_timeout(plant: LogFile) -> None:
    """The lockstep plant never waited a whole command timeout for an answer."""
    timeouts = plant.events('no command for')
    assert not timeouts, f'{len(timeouts)} command timeout(s) in a lockstep run'


def check_recorded_everything(contents, expected: int, topics=ALL_TOPICS) -> None:
    """Each topic holds ``expected`` messages: every message published was recorded."""
    wanted = {topic: expected for topic in topics}
    found = {topic: contents.counts.get(topic, 0) for topic in topics}
    assert found == wanted, f'bag counts {contents.counts}, expected {wanted}'


@pytest.mark.parallel
def test_lockstep_bringup_reproduces_the_offline_simulation(nodes, tmp_path):
    out = tmp_path / 'run'
    bringup(nodes, out, '--lockstep', '--duration', '10', '--no-figures')
    contents = read_bag(out / 'bag')
    offline = simulate(get_scenario('paper', duration=10.0))
    samples = round(10.0 * RATE_HZ)  # states 0 .. 999; the plant stops on reaching t = 10 s
    check_no_lockstep_timeout(bringup_log(out, 'plant'))
    published = count_in_log(bringup_log(out, 'plant'), r'after (\d+) states')
    answered = count_in_log(bringup_log(out, 'controller'), r'answered (\d+) states')
    assert published == answered == samples
    assert not contents.truncated

    # q and q̇ from /joint_states, by name, at the samples their stamps say; the torques
    # sent (tau/<joint> of ~/signals, stamped with the state they answer).
    states = contents['/joint_states']
    k = sample_index(states.stamp_ns)
    assert np.all(np.diff(k) > 0) and k[0] >= 0 and k[-1] < samples, k
    assert np.max(np.abs(by_name(states, 'position') - offline.q[k])) <= EXACT
    assert np.max(np.abs(by_name(states, 'velocity') - offline.dq[k])) <= EXACT
    signals = contents['/anat_controller/signals']
    k_signals = sample_index(signals.stamp_ns)
    tau = by_name(signals, 'position', [f'tau/{j}' for j in JOINTS])
    assert np.max(np.abs(tau - offline.tau[k_signals])) <= EXACT
    assert set(contents['/clock']['clock_ns']) <= set(np.arange(samples) * PERIOD_NS)

    written = json.loads((out / 'analysis' / 'metrics.json').read_text())
    assert not sorted((out / 'analysis').glob('*.png'))  # --no-figures: the metrics only
    cut = _first_samples(offline, samples)
    expected = metrics.compute(cut, settle_time=5.0, switching_gain=[2.0, 2.0, 2.0])
    missing = set(expected) - set(written['ntsosm'])
    assert not missing, f'metrics.json lacks the offline keys {sorted(missing)}'

    # Every message published was recorded, once, on each of the five topics.
    check_recorded_everything(contents, samples)
    commands = contents['/effort_controller/commands']['data']  # answers, in state order
    assert np.max(np.abs(commands - offline.tau[:samples])) <= EXACT
    trace = trace_from_bag(contents)
    assert len(trace) == samples
    np.testing.assert_allclose(trace.t, offline.t[:samples], rtol=0, atol=1e-12)
    for name in ('q', 'dq', 'q_d', 'dq_d', 'tau', 'sigma', 'S'):
        error = np.max(np.abs(getattr(trace, name) - getattr(offline, name)[:samples]))
        assert error <= EXACT, (name, error)
    # ... so the analysis found the offline simulator's metrics.
    for key in ('rms_after', 'max_after', 'convergence_time_s', 'peak_torque'):
        np.testing.assert_allclose(written['ntsosm'][key], expected[key], rtol=1e-9,
                                   err_msg=key)


def _first_samples(trace, count):
    fields = {name: getattr(trace, name)[:count] for name in
              ('t', 'q', 'dq', 'q_d', 'dq_d', 'tau', 'sigma', 'S', 'h_hat')}
    return type(trace)(**fields, joint_names=trace.joint_names, law=trace.law,
                       settings=trace.settings)


# --- 2. real time at 100 Hz ------------------------------------------------------------------
# Tracking tolerance, real time vs the offline (ideal, zero-latency) loop: RMS of |ε| after
# 5 s, per joint, ≤ 4 × offline + 1e-3 rad. Real time adds what the offline loop has not:
# ~0.5 ms from state to applied command (5 % of the period, a phase lag the TDE sees as a


# The held start (issue 15): the states before the first command repeat the first stamp and
# the plant's time starts at that command (its timer restarted there), so the stamps have no
# gap at the start: the first step after the held stamp is one period, bounded here by
# START_GAP_S (3 periods: a skipped timer period and a VM pause of 10 ms pass; the bug's gap
# was 0.7-1.1 s, a numba kernel compiled in the loop). The start's torques are then the
# offline run's: over the first START_WINDOW_S, per joint at most START_PEAK_FACTOR x
# offline's peak plus the holding torque G(q0) the held plant reports, which the bumpless
# start takes as τ_init (offline τ_init is 0: the unheld arm reports no effort), so the first
# real-time command is offline's plus G(q0). Measured (5 runs, empty numba cache): 6.3-7.3 /
# 19.5-23.5 / 4.2 N·m against 6.2 / 19.4 / 3.4 offline, G(q0) = 0 / -8.5 / -1.7; the bug
# pinned them at the effort limits, 10 / 25 / 9.3. Later in the first second joint 3 can
# reach 9 N·m in real time (its chattering under timing jitter, hf_share 0.6, not the start).
START_GAP_S = 3 * PERIOD_NS / 1e9
START_WINDOW_S = 0.25
START_PEAK_FACTOR = 1.4


def check_held_start(states, signals) -> None:
    """No gap after the held start; the start's torques as offline's (see above)."""
    stamps = np.unique(states.stamp_ns)
    gaps = np.diff(stamps) / 1e9
    print(f'state stamps: first step {gaps[0] * 1e3:.1f} ms, largest {gaps.max() * 1e3:.1f} ms, '
          f'{np.sum(gaps > 0.015)} of {gaps.size} steps above 15 ms')
    assert gaps[0] <= START_GAP_S, f'the stamps jump by {gaps[0]:.3f} s after the first state'
    offline = simulate(get_scenario('paper', duration=START_WINDOW_S))
    offline_peak = np.max(np.abs(offline.tau), axis=0)
    start = signals.stamp_ns < signals.stamp_ns[0] + round(START_WINDOW_S * 1e9)
    tau = by_name(signals, 'position', [f'tau/{j}' for j in JOINTS])[start]
    peak = np.max(np.abs(tau), axis=0)
    holding = np.abs(by_name(states, 'effort')[0])  # the held start's reported G(q0)
    bound = START_PEAK_FACTOR * offline_peak + holding
    print(f'first {START_WINDOW_S:g} s peak |tau|: real time {peak}, offline {offline_peak}, '
          f'bound {bound}')
    assert np.all(peak <= bound), (peak, offline_peak, holding)


def test_realtime_bringup_answers_states_and_tracks_like_offline(nodes, tmp_path):
    # A restart after a state timeout would spoil the tracking measured here (the timeout
    # itself is test_controller_stops_commanding_when_states_stop's); config/anat.yaml's
    # 0.5 s rides out this VM's 20-300 ms pauses, and the copy below makes that explicit.
    config = yaml.safe_load(CONFIG.read_text())
    config['anat_controller']['ros__parameters']['state_timeout_s'] = 0.5
    (tmp_path / 'anat.yaml').write_text(yaml.safe_dump(config))
    out = tmp_path / 'run'
    # An empty numba cache, as on a clean clone's first run: a kernel compiled in the loop
    # (issue 15: G(q), ~0.7 s) would show as a gap after the first state.
    nodes.env['NUMBA_CACHE_DIR'] = str(tmp_path / 'numba_cache')
    bringup(nodes, out, '--duration', '10', '--config', str(tmp_path / 'anat.yaml'))
    controller = bringup_log(out, 'controller')
    assert not controller.events('states are back'), \
        f'the controller restarted: a gap of > 0.5 s between states\n{controller.tail()}'
    contents = read_bag(out / 'bag')
    states, signals = contents['/joint_states'], contents['/anat_controller/signals']

    # The bag starts with the run: the plant publishes nothing before both the controller
    # and the recorder listen (start_subscribers 2; before 8fdab5e the recorder could miss
    # the first answered states: it subscribes /joint_states only once it sees the plant).
    assert signals.stamp_ns[0] in states.stamp_ns, \
        f'{np.sum(signals.stamp_ns < states.stamp_ns[0])} answered states are not in the bag'
    # The plant publishes while braked until the controller's first command: only states
    # from the first answer on can be answered.
    first, last = signals.stamp_ns[0], signals.stamp_ns[-1]
    window = states.stamp_ns[(states.stamp_ns >= first) & (states.stamp_ns <= last)]
    answered_share = np.isin(window, signals.stamp_ns).mean()
    # Real time: the plant's wall timer publishes ~97 Hz of its 100 (skipped periods); 0.9 of
    # 10 s of states leaves another 0.7 s of skipped ticks for the pauses of a loaded VM.
    assert window.size >= 0.9 * 10.0 * RATE_HZ, window.size
    # The controller answers the newest of the states waiting at once: a pause of d s of its
    # process leaves about d x 100 of them unanswered (superseded or stale). A healthy run
    # answers all but ~1 in 1000 (docs/network.md); 1 % leaves 0.1 s of such pauses per run.
    assert answered_share >= 0.99, f'{answered_share:.2%} of {window.size} states answered'
    answered = count_in_log(controller, r'answered (\d+) states')
    assert np.all(np.diff(signals.stamp_ns) > 0)
    check_held_start(states, signals)

    written = json.loads((out / 'analysis' / 'metrics.json').read_text())['ntsosm']
    offline = metrics.compute(simulate(get_scenario('paper', duration=10.0)),
                              settle_time=5.0, switching_gain=[2.0, 2.0, 2.0])
    bound = RT_RMS_FACTOR * np.asarray(offline['rms_after']) + RT_RMS_SLACK
    rms = np.asarray(written['rms_after'])
    print(f'RMS after 5 s: real time {rms}, offline {offline["rms_after"]}, bound {bound}; '
          f'{answered_share:.2%} of {window.size} states answered')
    assert np.all(rms <= bound), f'RMS after 5 s {rms} > {bound} (offline {offline["rms_after"]})'
    assert None not in written['convergence_time_s'], written  # inside 1e-2 rad at the end

    figures = sorted((out / 'analysis').glob('*.png'))
    assert figures, f'no figures in {out / "analysis"}'
    for figure in figures:
        assert figure.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n', figure
    # Every answer was recorded (the commands also hold the zero command of the timeout).
    check_recorded_everything(contents, answered, CONTROLLER_TOPICS[1:])


# --- 3. joint order and extra joints ---------------------------------------------------------
def start_recorded_lockstep(nodes: Nodes, tag: str, duration_s: float, *plant_params: str):
    """Recorder, controller, then a lockstep plant (no bringup): (recorder, controller,
    plant, bag directory)."""
    bag = nodes.directory / f'bag_{tag}'
    recorder = nodes.node(f'recorder_{tag}', 'recorder', f'output:={bag}')
    controller = nodes.node(f'controller_{tag}', 'controller', 'state_qos:=reliable',
                            'state_timeout_s:=0.0', 'lockstep:=true')
    wait_until(lambda: recorder_listens_to_controller(recorder), START_TIMEOUT_S,
               "the recorder's subscriptions to the controller", watch=[recorder, controller])
    # Two joint_states subscribers: the plant starts when both the controller and the
    # recorder listen (and the recorder listens to /clock).
    plant = nodes.node(f'plant_{tag}', 'plant', 'clock:=lockstep', f'duration_s:={duration_s}',
                       'start_subscribers:=2', 'start_clock_subscribers:=1', *plant_params)
    return recorder, controller, plant, bag


def run_lockstep(nodes: Nodes, tag: str, *plant_params: str, duration_s: float = 5.0):
    """A whole recorded lockstep run; returns the bag's contents."""
    recorder, controller, plant, bag = start_recorded_lockstep(nodes, tag, duration_s,
                                                               *plant_params)
    wait_until(lambda: not plant.alive(), START_TIMEOUT_S + 30, f'the {tag} plant to finish',
               watch=[recorder, controller])
    assert plant.popen.returncode == 0, plant.tail()
    assert controller.stop() == 0, controller.tail()
    assert recorder.stop() == 0, recorder.tail()
    return read_bag(bag)


@pytest.mark.parallel
def test_joint_order_and_extra_joints_do_not_change_the_trajectory(nodes):
    normal = run_lockstep(nodes, 'normal')
    mixed = run_lockstep(nodes, 'mixed', 'publish_order:=[joint3,gripper,joint1,joint2]')
    samples = round(5.0 * RATE_HZ)
    a, b = normal['/joint_states'], mixed['/joint_states']
    assert a.joint_names == JOINTS
    assert b.joint_names == ['joint3', 'gripper', 'joint1', 'joint2']
    common, in_a, in_b = np.intersect1d(a.stamp_ns, b.stamp_ns, return_indices=True)
    assert common.size >= 0.5 * samples, common.size
    for field in ('position', 'velocity', 'effort'):
        difference = np.max(np.abs(by_name(a, field)[in_a] - by_name(b, field)[in_b]))
        assert difference <= EXACT, (field, difference)
        assert np.all(by_name(b, field, ['gripper']) == 0.0), field  # unactuated, at rest
    offline = simulate(get_scenario('paper', duration=5.0))
    k = sample_index(b.stamp_ns)
    assert np.max(np.abs(by_name(b, 'position') - offline.q[k])) <= EXACT
    for contents in (normal, mixed):
        check_recorded_everything(contents, samples)
    np.testing.assert_array_equal(a.stamp_ns, b.stamp_ns)
    command_difference = np.max(np.abs(normal['/effort_controller/commands']['data']
                                       - mixed['/effort_controller/commands']['data']))
    assert command_difference <= EXACT


@pytest.mark.parallel
def test_lockstep_recording_survives_a_stalled_recorder(nodes):
    # A recorder that stops for 0.3 s (SIGSTOP: a disk stall, a GC pause, CPU contention)
    # while the lockstep loop runs must still get every message: nothing forces the loop to
    # outrun it, and bringup's lockstep promise is a complete, repeatable bag.
    recorder, controller, plant, bag = start_recorded_lockstep(nodes, 'stall', 5.0)
    wait_until(lambda: 'subscribed /clock (' in recorder.text(), START_TIMEOUT_S,
               'the recorder subscribing /clock', watch=[recorder, controller, plant])
    stall(recorder, 0.3, watch=[controller])  # the stall being tested
    wait_until(lambda: not plant.alive(), 60.0, 'the plant to finish',
               watch=[recorder, controller])
    assert plant.popen.returncode == 0
    assert controller.stop() == 0 and recorder.stop() == 0
    contents = read_bag(bag)
    # ... and the latched settings once; no trajectory goal, so no status; /diagnostics at
    # 1 Hz of wall time (its count depends on how long the run took).
    counts = dict(contents.counts)
    assert counts.pop('/diagnostics') >= 1, contents.counts
    assert counts == {**{t: 500 for t in ALL_TOPICS}, '/anat_controller/settings': 1,
                      '/anat_controller/trajectory_status': 0}, contents.counts


@pytest.mark.parallel
def test_lockstep_controller_stall_keeps_states_and_answers_paired(nodes):
    # The controller stops for 0.8 s (> command_timeout_s 0.5) in the middle of a lockstep
    # run. The plant waits (lockstep never advances without an answer) and re-sends the
    # state; the copy of the answer is dropped, so every state is answered by its own
    # command: effort of state j+1 (the torque applied over [t_j, t_j+1]) == the tau the
    # controller sent in answer to state j.
    probe = nodes.probe('probe', '/anat_controller/signals:JointState')
    recorder, controller, plant, bag = start_recorded_lockstep(nodes, 'stall', 30.0)
    wait_until(lambda: len(probe.messages('/anat_controller/signals')) >= 20, START_TIMEOUT_S,
               'the lockstep loop running', watch=[recorder, controller, plant])
    stall(controller, 0.8, watch=[plant])  # the stall being tested
    resumed = time.time()
    wait_until(lambda: plant.events('commands are back', since=resumed - 1.0), 10.0,
               'the plant taking commands again', watch=[plant, controller])
    wait_until(lambda: len(probe.messages('/anat_controller/signals', since=resumed)) >= 200
               or 'state refused' in controller.text() or not plant.alive(), 20.0,
               '200 answers after the stall (or a refused state)', watch=[controller])
    for proc in (plant, controller, recorder):
        proc.stop()
    contents = read_bag(bag)
    states, signals = contents['/joint_states'], contents['/anat_controller/signals']
    effort = dict(zip(sample_index(states.stamp_ns).tolist(), by_name(states, 'effort'),
                      strict=True))
    tau = by_name(signals, 'position', [f'tau/{j}' for j in JOINTS])
    unpaired = [j for j, answer in zip(sample_index(signals.stamp_ns).tolist(), tau,
                                       strict=True)
                if j + 1 in effort and not np.array_equal(effort[j + 1], answer)]
    assert len(unpaired) <= 1, (f'{len(unpaired)} states got another answer than their own '
                                f'(first: {unpaired[:5]})')
    assert np.all(np.isfinite(states['position'])), 'the plant published non-finite states'


# --- 4. timeouts -------------------------------------------------------------------------------
def test_controller_stops_commanding_when_states_stop(nodes):
    controller = nodes.node('controller', 'controller', 'state_timeout_s:=0.1')
    probe = nodes.probe('probe', '/effort_controller/commands:Float64MultiArray',
                        '/anat_controller/signals:JointState')
    latencies = []
    zero_at = None  # when the last zero command arrived
    for round_, sig in enumerate((signal.SIGINT, signal.SIGKILL)):
        plant = nodes.node(f'plant{round_}', 'plant')  # real time, 100 Hz, until stopped
        started = time.time()
        wait_until(lambda since=started: len(probe.messages('/anat_controller/signals',
                                                           since=since)) >= 20,
                   START_TIMEOUT_S, 'the controller answering', watch=[controller, plant])
        if zero_at is not None:
            back = controller.events('states are back: law reset', since=started)
            assert back, controller.tail()
            silent = [m for m in probe.messages('/effort_controller/commands', since=zero_at)
                      if zero_at < m['t'] < back[0][0]]
            assert not silent, f'{len(silent)} commands while no state came'
        plant.send(sig)
        killed = time.time()
        warning = wait_until(lambda since=killed: controller.events('no joint state for', since),
                             5.0, f'the controller noticing the {sig.name}', watch=[controller])
        # from the last answer the probe got: a plant may take a while to act on SIGINT
        last_answer = max(m['t'] for m in probe.messages('/anat_controller/signals')
                          if m['t'] <= warning[0][0])
        latencies.append(warning[0][0] - last_answer)
        # state_timeout_s 0.1 after the last answer, on the controller's timer: measured
        # 0.10-0.11 s (docs/network.md's fault table); 1 s leaves 0.9 s for a pause of the
        # controller's process on a loaded machine, and still fails a timeout that never fires
        assert latencies[-1] <= 1.0, \
            f'"no joint state" {latencies[-1]:.2f} s after the last answer'
        # One zero command (on_state_timeout: zero), then silence until states come back.
        zero = wait_until(lambda since=killed: [
            m for m in probe.messages('/effort_controller/commands', since=since)
            if m['data'] == [0.0, 0.0, 0.0]], 5.0, 'the zero command', watch=[controller])
        zero_at = zero[0]['t']
        assert plant.wait_exit(10.0) == (0 if sig == signal.SIGINT else -signal.SIGKILL)
    print(f'"no joint state" logged {", ".join(f"{x:.3f}" for x in latencies)} s after '
          'the last answer before the SIGINT, SIGKILL of the plant')
    assert controller.stop() == 0, controller.tail()
    assert refused_only_superseded(controller), controller.tail()


def test_best_effort_driver_is_controlled(nodes):
    # A driver publishing joint_states best effort (sensor-data QoS): the controller's
    # default best-effort subscription matches it as it matches a reliable one.
    nodes.node('plant', 'plant', 'qos_reliability:=best_effort')
    controller = nodes.node('controller', 'controller')
    probe = nodes.probe('probe', '/anat_controller/signals:JointState')
    wait_until(lambda: len(probe.messages('/anat_controller/signals')) >= 100,
               START_TIMEOUT_S, '100 answers to a best-effort driver', watch=[controller])
    assert controller.stop() == 0, controller.tail()
    assert refused_only_superseded(controller), controller.tail()


@pytest.mark.parallel
def test_bringup_stops_everything_and_names_the_node_that_died(nodes, tmp_path):
    out = tmp_path / 'run'
    proc = nodes.start('bringup', [sys.executable, '-m', 'anat_control.bringup',
                                   '--out', str(out), '--duration', '60'])
    wait_until(lambda: 'states recorded (≈ 1' in proc.text(), START_TIMEOUT_S + 10,
               'bringup running the loop', watch=[proc])
    # the controller is the child whose command line holds this run's profile path
    marker = f'profile_output:={out}/logs/profile.json'
    found = subprocess.run(['pgrep', '-f', marker], capture_output=True, text=True, check=False)
    pids = [int(p) for p in found.stdout.split()]
    assert len(pids) == 1, found
    os.kill(pids[0], signal.SIGKILL)
    assert proc.wait_exit(30.0) == 1, proc.tail()
    assert 'controller exited with code -9' in proc.text(), proc.tail()
    left = subprocess.run(['pgrep', '-f', str(out)], capture_output=True, text=True,
                          check=False)
    assert not left.stdout.split(), f'processes left running: {left.stdout}'
    clean_shared_memory(nodes.env)


# The restart after the brakes (test_plant_applies_zero_torque_or_brakes_...[brake]). A new
# controller in hold starts from the reported effort, the holding torque G(q) of the braked
# pose: its first command is exactly that torque (τ_0 = τ_init + M̄ v_0 with v_0 = 0 at ε = ε̇ =
# 0: docs/hold.md §7.1, "the first torque is τ_init"), and so is every answer to a braked
# state (a = 0 there); it holds q_d = the braked pose. Both are exact, whatever the load, and
# asserted so. The arm then stands in equilibrium: on the standing arm (no eq. (31)
# disturbance) it moved by 0 rad, exactly, in 4 runs at load average 10-14 on the 2 cores
# (with the paper's unbounded terminal term and with G = 40/s below).
# What the drift measured before, with the paper scenario's disturbance on (a 2.8e-3 rad
# failure against 2e-3): the brakes held G(q) + τ_d(t), up to 2.5 N·m with a 0.5 N·m 100 Hz
# term, but reported G(q) only, so at the release τ_d pushed the arm until the TDE saw it
# in the next sample's acceleration; with commands 1-3 periods late on a loaded machine the
# loop then rang (docs/delay.md): 3.5e-2 rad with the paper's gains, 1.3e-2 to 6.2e-2 rad
# with G = 40/s, at load average 10-14. That is the disturbance and the load, not the
# restart, so the disturbance is off here. RELEASE_DRIFT bounds what a change of arithmetic
# could leave (a roundoff residue, which the terminal_gain_limit of docs/hold.md §6 keeps from
# growing: the hold from 1.001 x the holding torque moves 1.0e-4 rad offline, hold.md §7.1)
# and fails a start that is not bumpless: from τ_init = 0 the arm falls by 1e-2 rad in the
# first periods whatever G (hold.md §7.1), 5 times the bound.
RELEASE_DRIFT = 2e-3  # rad
RELEASE_STATES = 100  # 1 s of states after the release
ANAT3_TERMINAL_GAIN_LIMIT = 40.0  # 1/s, docs/hold.md §6


def check_bumpless_release(nodes, plant, probe, braked: dict) -> None:
    """A new controller releases the brakes with the holding torque and holds the pose."""
    restarted = time.time()
    again = nodes.node('controller_again', 'controller', 'reference:=hold',
                       f'terminal_gain_limit:={ANAT3_TERMINAL_GAIN_LIMIT}')
    back = wait_until(lambda: plant.events('commands are back', since=restarted),
                      START_TIMEOUT_S, 'the plant taking commands again', watch=[plant, again])
    released_at = back[0][0]  # wall stamp of the log line, as the probe's receive times

    def released():
        return [m for m in probe.messages('/joint_states', since=released_at)]

    after = wait_until(lambda: len(released()) >= RELEASE_STATES and released(), 5.0,
                       f'{RELEASE_STATES} states after the release', watch=[plant, again])
    holding = braked['effort']
    assert after[0]['effort'] == holding, (after[0]['effort'], holding)
    # the probe discovers the new controller's reference publisher on its own schedule (the
    # plant's match with its commands says nothing of it): wait for it, never assume it
    references = wait_until(
        lambda: probe.messages('/anat_controller/reference', since=restarted), START_TIMEOUT_S,
        'a reference from the restarted controller', watch=[plant, again, probe.proc])
    assert all(m['position'] == braked['position'] for m in references), \
        (references[0]['position'], braked['position'])
    moved = np.abs(np.array([m['position'] for m in after]) - braked['position']).max(axis=0)
    print(f'after the release: first torque {after[0]["effort"]} (holding {holding}); '
          f'moved {moved} rad over {len(after)} states')
    assert moved.max() <= RELEASE_DRIFT, moved


@pytest.mark.parametrize('on_timeout', ['zero_torque', 'brake'])
def test_plant_applies_zero_torque_or_brakes_and_keeps_publishing_when_commands_stop(
        nodes, on_timeout):
    # brake: a standing arm, as test_controller_process's, without eq. (31)'s disturbance: the
    # brakes report the holding torque G(q) only, so at their release a controller could not
    # know of a disturbance they were holding too (see the restart below)
    standing = ('disturbance_scale:=0.0',) if on_timeout == 'brake' else ()
    plant = nodes.node('plant', 'plant',  # real time, command_timeout_s 0.5 (config)
                       f'on_command_timeout:={on_timeout}', *standing)
    controller = nodes.node('controller', 'controller')
    probe = nodes.probe('probe', '/joint_states:JointState',
                        '/anat_controller/reference:JointState')

    def commanded_states():
        # while braked the plant reports the constant holding torque; commands change it
        states = probe.messages('/joint_states')
        return [m for m in states if m['effort'] != states[0]['effort']]

    wait_until(lambda: len(commanded_states()) >= 30, START_TIMEOUT_S,
               'states carrying commanded effort', watch=[plant, controller])
    controller.send(signal.SIGKILL)
    killed = time.time()
    warning = wait_until(lambda: plant.events('no command for', since=killed), 5.0,
                         'the plant noticing the lost controller', watch=[plant])
    stamp = warning[0][0]
    # command_timeout_s (0.5 s) after the last command, which came within a period of the
    # kill: measured 0.50-0.51 s (docs/network.md). Both ends are this host's wall clock (the
    # log line's stamp, time.time()); 0.4 catches a timeout counted from before the last
    # command, 1.5 leaves 1 s for a pause of the plant's process.
    assert 0.4 <= stamp - killed <= 1.5, f'"no command" {stamp - killed:.2f} s after the kill'
    assert ('applying zero torque' if on_timeout == 'zero_torque' else 'braking') \
        in warning[0][1]
    print(f'"no command" logged {stamp - killed:.3f} s after the SIGKILL of the controller')

    def later_states():
        return [m for m in probe.messages('/joint_states') if m['stamp'] * 1e-9 > stamp]

    later = wait_until(lambda: len(later_states()) >= 100 and later_states(), 5.0,
                       'joint states for 1 s after the timeout', watch=[plant])
    assert all(np.isfinite(m['position']).all() for m in later)
    assert np.all(np.diff([m['stamp'] for m in later]) > 0)
    if on_timeout == 'zero_torque':
        assert all(m['effort'] == [0.0, 0.0, 0.0] for m in later), later[0]['effort']
    else:
        # braked where it was: the pose does not change, at rest, carrying its holding torque
        # G(q) (not zero: the arm is not in a gravity-free pose)
        assert all(m['position'] == later[0]['position'] for m in later)
        assert all(m['velocity'] == [0.0, 0.0, 0.0] for m in later)
        assert all(m['effort'] == later[0]['effort'] for m in later)
        assert np.abs(later[0]['effort']).max() > 0.1, later[0]['effort']
    assert controller.wait_exit(10.0) == -signal.SIGKILL
    if on_timeout == 'brake':
        check_bumpless_release(nodes, plant, probe, braked=later[0])
    assert plant.alive()
    assert plant.stop() == 0, plant.tail()


# --- 5. a recorder killed with SIGKILL ---------------------------------------------------------
def test_sigkilled_recorder_leaves_an_analysable_bag(nodes, tmp_path):
    bag = tmp_path / 'bag'
    recorder = nodes.node('recorder', 'recorder', f'output:={bag}')  # flush_interval_s 0.5
    controller = nodes.node('controller', 'controller')
    wait_until(lambda: recorder_listens_to_controller(recorder), START_TIMEOUT_S,
               "the recorder's subscriptions to the controller", watch=[recorder, controller])
    plant = nodes.node('plant', 'plant', 'start_subscribers:=2')  # as bringup: wait for both
    wait_until(lambda: 'subscribed /joint_states (' in recorder.text(), START_TIMEOUT_S,
               'the recorder subscribing /joint_states', watch=[recorder, controller, plant])
    hold(4.0, watch=[recorder, controller, plant])
    recorder.send(signal.SIGKILL)
    killed = time.time()
    assert recorder.wait_exit(10.0) == -signal.SIGKILL
    assert plant.stop() == 0 and controller.stop() == 0

    contents = read_bag(bag)
    states = contents['/joint_states']
    recorded_s = killed - states.log_time_ns[0] * 1e-9
    lost_s = killed - states.log_time_ns[-1] * 1e-9
    assert contents.truncated  # no footer after SIGKILL: read up to the cut
    # What a SIGKILL loses is what the recorder had not flushed: up to flush_interval_s (0.5
    # s) of messages; 1.5 s leaves 1 s for a write delayed by the load (the timer skipped, the
    # disk slow), and still fails a recorder that flushes only at exit.
    assert states.count >= (recorded_s - 1.5) * RATE_HZ, (states.count, recorded_s)
    assert lost_s <= 1.5, f'the last recorded state is {lost_s:.2f} s older than the kill'
    print(f'recorded {recorded_s:.2f} s, {states.count} states; the last {lost_s:.3f} s '
          'before the SIGKILL are lost')

    # --settle-time 1: the default 5 s steady-state window is longer than this ~3 s trace
    # (analyze then refuses the bag: "trace too short for metrics").
    analyze = nodes.start('analyze', [sys.executable, '-m', 'anat_control.analyze', str(bag),
                                      '--out', str(tmp_path / 'analysis'),
                                      '--settle-time', '1.0', '--no-figures'])
    assert analyze.wait_exit(120.0) == 0, analyze.tail()
    report = analyze.text()
    assert f'/joint_states {states.count}' in report, report
    assert 'truncated' in report
    for topic in CONTROLLER_TOPICS:
        assert f'{topic} {contents.counts[topic]}' in report
    assert (tmp_path / 'analysis' / 'metrics.json').is_file()


# --- 6. bad input and bad parameters -----------------------------------------------------------
def joint_state(stamp_s, names, position, velocity):
    return {'stamp': round(stamp_s * 1e9), 'name': names, 'position': position,
            'velocity': velocity}


BAD_COMMANDS_SCRIPT = r'''
"""Publish malformed effort commands once the plant listens, then good zero ones."""
import math
import time

import rclpy
from std_msgs.msg import Float64MultiArray

rclpy.init()
node = rclpy.create_node('bad_commander')
publisher = node.create_publisher(Float64MultiArray, '/effort_controller/commands', 10)
deadline = time.monotonic() + 30.0
while publisher.get_subscription_count() < 1 and time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.05)
for data in ([math.nan, 0.0, 0.0], [1.0, 2.0], [math.inf, 1.0, 1.0, 1.0], [0.0, 0.0, 0.0]):
    publisher.publish(Float64MultiArray(data=data))
    time.sleep(0.05)  # pacing, not synchronisation: the test waits on the plant's log
time.sleep(0.5)
node.destroy_node()
rclpy.try_shutdown()
'''


@pytest.mark.parallel
def test_plant_refuses_malformed_commands_and_stays_finite(nodes):
    plant = nodes.node('plant', 'plant', 'start_on_first_command:=false')
    probe = nodes.probe('probe', '/joint_states:JointState')
    nodes.script('bad_commander', BAD_COMMANDS_SCRIPT)
    wait_until(lambda: len(plant.events('command refused')) >= 1, START_TIMEOUT_S,
               'the plant refusing a malformed command', watch=[plant])
    started = time.time()
    wait_until(lambda: len(probe.messages('/joint_states', since=started)) >= 50, 10.0,
               'states after the bad commands', watch=[plant])
    states = probe.messages('/joint_states')
    assert all(math.isfinite(v) for m in states for v in m['position'] + m['effort'])
    assert 'need 3 finite efforts' in plant.text()
    assert plant.stop() == 0, plant.tail()


@pytest.mark.parallel
def test_controller_refuses_bad_states_and_answers_good_ones(nodes, tmp_path):
    # Valid states: the offline run's samples 0..39, stamped from 2 s on, in varying joint
    # orders, one with a NaN on an extra (uncontrolled) joint. The bad states between them
    # must leave the law untouched: the answers then equal the offline torques exactly.
    offline = simulate(get_scenario('paper', duration=0.5))
    nan, inf = math.nan, math.inf
    orders = [JOINTS, ['joint3', 'gripper', 'joint1', 'joint2'], ['joint2', 'joint1', 'joint3']]

    def valid(k):
        names = orders[k % 3]
        q = dict(zip(JOINTS, offline.q[k].tolist(), strict=True))
        dq = dict(zip(JOINTS, offline.dq[k].tolist(), strict=True))
        extra = nan if k == 7 else 0.0
        return joint_state(2.0 + 0.01 * k, names, [q.get(n, extra) for n in names],
                           [dq.get(n, extra) for n in names])

    q0, dq0 = offline.q[0].tolist(), offline.dq[0].tolist()
    bad_before = [
        joint_state(1.00, JOINTS, [nan, *q0[1:]], dq0),                       # NaN
        joint_state(1.01, JOINTS, q0[:2], dq0),                                # 2 positions
        joint_state(1.02, ['a', 'b', 'c'], q0, dq0),                           # unknown names
        joint_state(1.03, JOINTS, q0, []),                                     # no velocities
        joint_state(1.04, [*JOINTS, 'joint1'], [*q0, 0.0], [*dq0, 0.0]),       # duplicate
        joint_state(1.05, JOINTS, q0, [dq0[0], inf, dq0[2]]),                  # inf
    ]
    bad_between = [
        joint_state(2.195, JOINTS, q0, [nan] * 3),                             # NaN q̇
        joint_state(2.05, JOINTS, q0, dq0),                                    # older stamp
        joint_state(2.196, JOINTS[:2], q0[:2], dq0[:2]),                       # joint3 missing
    ]
    messages = bad_before + [valid(k) for k in range(20)] + bad_between + \
        [valid(k) for k in range(20, 40)]
    (tmp_path / 'messages.json').write_text(json.dumps(messages))

    # Reliable, no state timeout and every state answered in order (lockstep: in real time a
    # VM stall of over 10 ms would let a later state supersede one, and the law would skip a
    # sample): the counts below are then exact (no loss, no restart, no superseded state).
    controller = nodes.node('controller', 'controller', 'state_qos:=reliable',
                            'state_timeout_s:=0.0', 'lockstep:=true')
    probe = nodes.probe('probe', '/effort_controller/commands:Float64MultiArray',
                        '/anat_controller/signals:JointState')
    wait_until(lambda: probe.matched('/effort_controller/commands') and
               probe.matched('/anat_controller/signals'), START_TIMEOUT_S,
               'the probe matching the controller', watch=[controller, probe.proc])
    source = nodes.script('source', PUBLISH_SCRIPT, str(tmp_path / 'messages.json'))
    assert source.wait_exit(60.0) == 0, source.tail() + controller.tail()
    wait_until(lambda: len(probe.messages('/anat_controller/signals')) >= 40, 10.0,
               '40 answers', watch=[controller])
    assert controller.stop() == 0
    assert probe.proc.stop() == 0

    log = controller.text()
    assert 'state refused' in log
    assert 'answered 40 states, refused 9' in log, log
    commands = np.array([m['data'] for m in probe.messages('/effort_controller/commands')])
    assert commands.shape == (40, 3)
    assert np.all(np.isfinite(commands))
    assert np.max(np.abs(commands - offline.tau[:40])) <= EXACT
    answered_stamps = [m['stamp'] for m in probe.messages('/anat_controller/signals')]
    assert answered_stamps == [valid(k)['stamp'] for k in range(40)]


@pytest.mark.parallel
@pytest.mark.parametrize(('module', 'param', 'name'), [
    ('controller', 'lambda1:=[-1.0,5.0,5.0]', 'lambda1'),
    ('controller', 'alpha:=0.7', 'alpha'),
    ('plant', 'rate_hz:=0.0', 'rate_hz'),
    ('plant', 'publish_order:=[joint1,joint2]', 'publish_order'),
    ('plant', 'arm:=no_such_arm.urdf', 'arm'),
    ('plant', 'initial_positions:=[0.1,0.2]', 'initial_positions'),
    ('plant', 'joints:=[a,b]', 'joints'),
    ('controller', 'effort_limits:=-1.0', 'effort_limits'),
    ('controller', 'reference_amplitude:=[0.1,0.2]', 'reference_amplitude'),
])
def test_bad_parameter_exits_with_code_2_naming_it(nodes, module, param, name):
    proc = nodes.node(module, module, param)
    assert proc.wait_exit(60.0) == 2, proc.tail()
    error = [line for line in proc.text().splitlines() if line.startswith('error:')]
    assert error and name in error[0], proc.text()
    assert 'Traceback' not in proc.text()


# A misspelt parameter (issue 15): ROS 2 keeps it as an override nobody reads. Given through
# a namespaced section and a wildcard one (as rcl applies them), each node names it with the
# close match at configure, and strict_parameters:=true refuses it (exit 2).
TYPO_FILE = ('/**:\n  ros__parameters:\n    use_sim_time: false\n'
             '/anat_controller:\n  ros__parameters:\n    lamda2: 2.0\n'
             '/plant:\n  ros__parameters:\n    rate_hzz: 100.0\n')


@pytest.mark.parallel
@pytest.mark.parametrize(('module', 'typo', 'meant'), [
    ('controller', 'lamda2', 'lambda2'), ('plant', 'rate_hzz', 'rate_hz')])
def test_a_misspelt_parameter_is_named_with_its_close_match(nodes, tmp_path, module, typo,
                                                            meant):
    config = tmp_path / 'with_typos.yaml'  # the shipped file, then the one with the typos
    config.write_text(CONFIG.read_text() + TYPO_FILE)
    warned = nodes.node(module, module, config=config)
    wanted = f'parameter {typo!r} is not a parameter'
    lines = wait_until(lambda: [line for line in warned.text().splitlines() if wanted in line],
                       30.0, f'the warning about {typo}', watch=[warned])
    assert 'WARN' in lines[0] and f"did you mean {meant!r}" in lines[0], lines
    assert warned.stop() in (0, -signal.SIGINT), warned.tail()
    strict = nodes.node(f'{module}_strict', module, 'strict_parameters:=true', config=config)
    assert strict.wait_exit(60.0) == 2, strict.tail()
    error = [line for line in strict.text().splitlines() if line.startswith('error:')]
    assert error and typo in error[0] and meant in error[0], strict.text()
    assert 'Traceback' not in strict.text()


@pytest.mark.parallel
def test_runtime_parameter_changes_are_validated(nodes):
    controller = nodes.node('controller', 'controller')
    # lockstep is read only (state_timeout_s, which was too, may change at run time now)
    changes = [['lambda1', [-1.0, 5.0, 5.0]], ['alpha', 0.7], ['lockstep', True],
               ['lambda1', [4.0, 4.5, 5.0]], ['switching_gain', 3.0],
               ['effort_limits', [0.0, 20.0, 0.0]], ['m_bar', [0.1, 0.2]]]
    names = ['lambda1', 'alpha', 'lockstep', 'switching_gain', 'effort_limits', 'm_bar']
    client = nodes.script('params', PARAM_SCRIPT, json.dumps(changes), json.dumps(names))
    assert client.wait_exit(60.0) == 0, client.tail() + controller.tail()
    lines = [json.loads(line) for line in client.text().splitlines() if line.startswith('{')]
    results, got = lines[:-1], lines[-1]['get']
    assert [r['set'] for r in results] == [c[0] for c in changes], lines
    (refused_lambda, refused_alpha, refused_read_only, accepted, accepted_scalar,
     accepted_limits, refused_length) = results
    for refused, word in ((refused_lambda, 'lambda1'), (refused_alpha, 'alpha'),
                          (refused_read_only, 'read-only'), (refused_length, 'm_bar')):
        assert not refused['successful'], refused
        assert word in refused['reason'], refused
    assert accepted['successful'] and accepted_scalar['successful'], results
    assert accepted_limits['successful'], accepted_limits  # 0 = no limit, as in the file
    assert got == {'lambda1': [4.0, 4.5, 5.0], 'alpha': 0.25, 'lockstep': False,
                   'switching_gain': 3.0, 'effort_limits': [0.0, 20.0, 0.0],
                   'm_bar': [0.15, 0.15, 0.15]}, got
    assert controller.alive()
    assert controller.stop() == 0
    assert controller.text().count('gains changed') == 3, controller.tail()


# --- 7. presets, any arm ------------------------------------------------------------------------
def states_by_stamp(contents_or_messages, names):
    """(stamps ns, position, velocity, effort) of recorded /joint_states, columns by name."""
    states = contents_or_messages['/joint_states']
    return (states.stamp_ns, by_name(states, 'position', names),
            by_name(states, 'velocity', names), by_name(states, 'effort', names))


def offline_rows(trace, stamps_ns):
    """Rows of the offline trace at the given stamps (its times, in ns as the plant has them)."""
    offline_ns = np.round(trace.t * 1e9).astype(np.int64)
    rows = np.searchsorted(offline_ns, stamps_ns)
    keep = (rows < offline_ns.size) & (offline_ns[np.minimum(rows, offline_ns.size - 1)]
                                       == stamps_ns)
    return rows, keep


@pytest.mark.parallel
def test_robust_scenario_on_the_plant_node_applies_the_robust_perturbations(nodes):
    # config/anat.yaml leaves the preset-driven values out, so `scenario:=robust` brings the
    # robust payload, friction, noise and jitter: the lockstep run is the offline robust run.
    # (Before, the file set them explicitly to the paper's values, which overrode the preset.)
    contents = run_lockstep(nodes, 'robust', 'scenario:=robust', duration_s=3.0)
    # the offline run of the same file (its effort limits clamp the robust start's peak)
    robust = simulate(*offline_run(CONFIG, scenario='robust', duration=3.0))
    paper = simulate(get_scenario('paper', duration=3.0))
    stamps, position, velocity, _ = states_by_stamp(contents, JOINTS)
    assert np.any(stamps % PERIOD_NS != 0), 'no jitter: the robust preset was not applied'
    rows, keep = offline_rows(robust, stamps)
    assert keep.sum() >= 290, f'{keep.sum()} of {stamps.size} stamps are offline sample times'
    assert np.max(np.abs(position[keep] - robust.q[rows[keep]])) <= EXACT
    assert np.max(np.abs(velocity[keep] - robust.dq[rows[keep]])) <= EXACT
    # ... and that is not the paper run: the perturbations change the trajectory.
    assert np.max(np.abs(robust.q[:250] - paper.q[:250])) > 1e-4


@pytest.mark.parallel
def test_plant_node_runs_a_users_two_joint_urdf_and_publishes_the_applied_torque(nodes,
                                                                                  tmp_path):
    # A user's own arm: a 2-DOF URDF, its joints renamed, a parameter file of its own. The
    # lockstep run is the offline run built from the same file, and the effort published
    # is the torque applied: the command clamped to the URDF's limits (30 and 5 N·m).
    urdf = tmp_path / 'two_link.urdf'
    urdf.write_text(TWO_LINK_URDF)
    joints = ['arm_shoulder', 'arm_elbow']
    params = tmp_path / 'two_link.yaml'
    params.write_text(yaml.safe_dump({
        'plant': {'ros__parameters': {
            'arm': str(urdf), 'joints': list(joints), 'disturbance_scale': 0.0,
            'initial_positions': [0.3, 0.5], 'clock': 'lockstep', 'duration_s': 3.0,
            'start_subscribers': 2}},
        'anat_controller': {'ros__parameters': {
            'joints': list(joints), 'm_bar': [0.08, 0.008], 'reference': 'sinusoid',
            'reference_offset': [0.2, 0.4], 'reference_amplitude': 0.2, 'state_timeout_s': 0.0,
            'state_qos': 'reliable', 'lockstep': True}}}))
    scenario, settings = offline_run(params)
    offline = simulate(scenario, settings)
    assert np.max(np.abs(offline.tau[:, 1])) > 5.0, 'the test needs a command beyond 5 N·m'

    controller = nodes.node('controller', 'controller', config=params)
    probe = nodes.probe('probe', '/joint_states:JointState')
    plant = nodes.node('plant', 'plant', config=params)
    assert plant.wait_exit(START_TIMEOUT_S + 30) == 0, plant.tail() + controller.tail()
    assert 'two_link' in plant.text() or str(urdf) in plant.text()
    assert f'publishing {joints}' in plant.text(), plant.tail()
    assert controller.stop() == 0, controller.tail()
    assert 'refused 0' in controller.text()
    k, position, effort = probed_lockstep_states(probe, joints, 300)
    assert np.max(np.abs(position - offline.q[k])) <= EXACT
    applied = np.clip(offline.tau[k[1:] - 1], [-30.0, -5.0], [30.0, 5.0])
    assert np.max(np.abs(effort[1:] - applied)) <= EXACT
    assert np.max(np.abs(effort[:, 1])) == 5.0  # the elbow's limit was reached, and held
    assert np.all(effort[0] == 0.0)  # no torque acted before the first state


@pytest.mark.parallel
@pytest.mark.parametrize('arm', list(SHIPPED_MODELS))
def test_lockstep_bringup_on_a_real_arm_reproduces_the_offline_run(nodes, tmp_path, arm):
    # The arm's one parameter file, no overrides: the ROS run and the offline run built from
    # that file through the same conversions agree to 1e-9 on every sample.
    out = tmp_path / 'run'
    bringup(nodes, out, '--arm', arm, '--lockstep', '--duration', '5', '--no-figures')
    scenario, settings = offline_run(arm_file(arm), duration=5.0)
    offline = simulate(scenario, settings)
    contents = read_bag(out / 'bag')
    joints = offline.joint_names
    samples = round(5.0 / scenario.control_period)
    check_recorded_everything(contents, samples)
    stamps, position, velocity, _ = states_by_stamp(contents, joints)
    k = sample_index(stamps)
    assert k.tolist() == list(range(samples))
    assert np.max(np.abs(position - offline.q[k])) <= EXACT
    assert np.max(np.abs(velocity - offline.dq[k])) <= EXACT
    signals = contents['/anat_controller/signals']
    tau = by_name(signals, 'position', [f'tau/{j}' for j in joints])
    assert np.max(np.abs(tau - offline.tau[sample_index(signals.stamp_ns)])) <= EXACT
    written = json.loads((out / 'analysis' / 'metrics.json').read_text())['ntsosm']
    assert len(written['rms_after']) == len(joints)
