"""Two hosts (issue 8): the plant and its recorder on one, the controller on the other, over a
link the test cuts.

The hosts are two network namespaces joined by a veth pair (:mod:`support.netns`, root only; the
tests skip elsewhere with the reason): namespace A (10.200.0.1) runs the plant and the
recorder, namespace B (10.200.0.2) the controller, ANAT-3 at 100 Hz in real time with the
arm file config/arms/anat3.yaml (the default sinusoid), each process in the test's own
ROS_DOMAIN_ID, with subnet discovery and the other host as a static peer. Processes are
:class:`support.processes.Proc` (own session, output in ``<tmp>/<name>.log``); waits are on
conditions (a log line, a process exit) with timeouts; the run's length and the cut's are
the experiment's.

- :func:`test_two_hosts_track_like_one_host`: no cut; ≥ 99 % of the states answered and
  the tracking after the settling time within the one-host real-time bound.
- :func:`test_a_cut_link_fires_the_timeouts_it_should_and_the_bag_keeps_every_state`: cuts
  of 1 s of the controller's end and of the plant's, and of 0.3 s and 5 s of the controller's
  end (the case that queues the states), while the arm follows the sinusoid: both timeouts
  fire once, in time (none for 0.3 s); the bag beside the plant holds every state; no
  non-finite command; the analysis shows the gap.
- :func:`test_after_a_cut_the_controller_resumes_in_hold_without_stale_commands`: issue 8's
  resume requirements: no stale state answered, an answer within 0.5 s of the link's return,
  in hold at the measured pose after a stop, a peak torque within 3 × that before the cut.
  One more 1 s cut of the controller's end with the plant braking at its timeout
  (``on_command_timeout:=brake``): the arm held still while braked, and a resume whose peak
  stays within 1.5 × the pre-cut one.
"""
from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
from support.netns import built_two_hosts, namespaces, shared_memory_crossings, two_hosts  # noqa: F401
from support.processes import (
    ROOT,
    RT_RMS_FACTOR,
    RT_RMS_SLACK,
    START_TIMEOUT_S,
    LogFile,
    Proc,
    Processes,
    by_name,
    count_in_log,
    hold,
    node_args,
    recorder_listens_to_controller,
    wait_until,
)
import yaml

from anat_control.analysis import metrics
from anat_control.analysis.analyze import trace_from_bag
from anat_control.bag.reader import read_bag
from anat_control.configuration import arm_file, offline_run
from anat_control.sim.simulate import simulate
from anat_control.tools.domains import claim_domain_id, release_domain_id
from anat_control.tools.processes import node_environment

pytestmark = pytest.mark.netns

HERE = Path(__file__).resolve().parent
ARM_FILE = arm_file('anat3')
ARM = yaml.safe_load(ARM_FILE.read_text())
JOINTS = ARM['anat_controller']['ros__parameters']['joints']
RATE_HZ = 100.0
DURATION_S = 8.0          # plant time, from the first command
SETTLE_S = 5.0            # the metrics' window starts here, as in the one-host test
CUT_AFTER_S = 3.0         # the cut starts this long after the controller's first answer
AFTER_CUT_S = 3.0         # plant time the run goes on after a cut (at least)
# (end of the link set down, length s, the plant's on_command_timeout): issue 8's 0.3, 1 and
# 5 s; the controller's end is the case where the plant's host queues its states and releases
# them when the link returns. zero_torque (the default) is the worst case to resume from;
# brake is what a real driver does.
CUTS = (('b', 1.0, 'zero_torque'), ('a', 1.0, 'zero_torque'), ('b', 0.3, 'zero_torque'),
        ('b', 5.0, 'zero_torque'), ('b', 1.0, 'brake'))
BRAKED_PEAK_FACTOR = 1.5  # with brakes the resume's peak torque stays near the pre-cut one
COMMAND_TIMEOUT_S = ARM['plant']['ros__parameters']['command_timeout_s']
STATE_TIMEOUT_S = ARM['anat_controller']['ros__parameters']['state_timeout_s']
TIMEOUT_SLACK_S = 0.1     # issue 8: each timeout fires within its timeout + 100 ms
RESUME_WITHIN_S = 0.5     # issue 8: resume within 0.5 s of the link's return
RESUME_PEAK_FACTOR = 3.0  # issue 8: resume peak torque ≤ 3 × the peak before the cut
NS = 1_000_000_000
# The warnings each node logs once when its timeout fires (matched at the line's start: the
# controller's "states are back" line quotes the reason of the restart).
PLANT_TIMEOUT = 'no command for'
CONTROLLER_TIMEOUT = 'state timeout: no joint state for'


class HostNodes(Processes):
    """The test's processes, each in a host's namespace with that host's environment."""

    def __init__(self, hosts, env: dict, directory: Path):
        super().__init__(env, directory, cwd=ROOT)
        self.hosts = hosts

    def node(self, name: str, host, module: str, *params: str) -> Proc:
        """``python -m anat_control.nodes.<module>`` with the arm file and ``-p`` params,
        inside ``host``."""
        return self.start(name, host.wrap(node_args(module, *params, config=ARM_FILE)),
                          env=self.hosts.env(self.env, host))


@dataclasses.dataclass
class Run:
    """What one two-host run left: the bag beside the plant, the logs, the cut's times."""

    contents: object
    plant: LogFile
    controller: LogFile
    published: int                  # states the plant published (its last log line)
    shm_crossings: set
    cut: tuple[float, float] | None = None       # wall time before / after `ip link down`
    restored: tuple[float, float] | None = None  # ... and `up`
    on_timeout: str = 'zero_torque'              # the plant's on_command_timeout


def node_env(directory: Path, domain_id: int) -> dict:
    """The environment of a test's nodes (as the ``ros_env`` fixture builds it)."""
    return node_environment(domain_id, directory / 'ros_log')  # hosts.env sets the discovery


def run_on_two_hosts(hosts, env: dict, directory: Path, cut_side: str | None = None,
                     cut_s: float = 1.0, plant_params: tuple = ()) -> Run:
    """Recorder and plant on host A, controller on host B; a run of ``DURATION_S`` of plant
    time (longer for a long cut), with a ``cut_s`` cut of ``cut_side`` ('a', 'b', 'both')
    ``CUT_AFTER_S`` after the first answer if given; ``plant_params`` (``name:=value``) for
    the plant (e.g. ``on_command_timeout:=brake``, measured so in docs/network.md). Every
    process is stopped before it returns, also on failure."""
    nodes = HostNodes(hosts, env, directory)
    duration_s = DURATION_S if cut_side is None else \
        max(DURATION_S, CUT_AFTER_S + cut_s + AFTER_CUT_S)
    try:
        bag = directory / 'bag'
        recorder = nodes.node('recorder', hosts.a, 'recorder', f'output:={bag}')
        controller = nodes.node('controller', hosts.b, 'controller')
        # The recorder subscribes the controller's topics once it discovers them: across the
        # link, so this is the discovery check too.
        wait_until(lambda: recorder_listens_to_controller(recorder), START_TIMEOUT_S,
                   "the recorder (host A) discovering the controller (host B)",
                   watch=[recorder, controller])
        # Two joint_states subscribers, the controller across the link and the recorder: the
        # bag starts with the plant's first state.
        plant = nodes.node('plant', hosts.a, 'plant', 'start_subscribers:=2',
                           f'duration_s:={duration_s}', *plant_params)
        started = wait_until(lambda: controller.events('law started ('), START_TIMEOUT_S,
                             "the controller's first answer", watch=[recorder, controller,
                                                                     plant])[0][0]
        crossings = shared_memory_crossings(hosts)
        cut = restored = None
        if cut_side is not None:
            hold(max(0.0, started + CUT_AFTER_S - time.time()),
                 watch=[recorder, controller, plant])
            cut = hosts.cut(cut_side)
            try:
                hold(cut_s, watch=[recorder, controller, plant])
            finally:
                restored = hosts.restore()
        wait_until(lambda: not plant.alive(), duration_s + 30, 'the plant to finish',
                   watch=[recorder, controller])
        assert plant.popen.returncode == 0, plant.tail()
        assert controller.stop() == 0, controller.tail()
        assert recorder.stop() == 0, recorder.tail()
        published = count_in_log(plant, r'after (\d+) states: stopping')
        return Run(read_bag(bag), plant, controller, published, crossings, cut, restored)
    finally:
        nodes.close()


def warnings_during_run(run: Run, log: LogFile, start_of_line: str) -> list[tuple[float, str]]:
    """(wall stamp, text) of ``log``'s lines that start with ``start_of_line``, up to the
    plant's stop (after it, the controller's state timeout fires before it is stopped)."""
    stopped = run.plant.events('reached duration_s')[0][0]
    return [(t, text) for t, text in log.events(start_of_line)
            if text.startswith(start_of_line) and t <= stopped]


def offline_metrics() -> dict:
    """The offline (ideal, zero-latency) run of the same arm file: tracking after SETTLE_S."""
    scenario, settings = offline_run(ARM_FILE, duration=DURATION_S)
    return metrics.compute(simulate(scenario, settings), settle_time=SETTLE_S)


# --- no cut: two hosts track as one ----------------------------------------------------------
def test_two_hosts_track_like_one_host(two_hosts, ros_env, tmp_path):  # noqa: F811
    run = run_on_two_hosts(two_hosts, ros_env, tmp_path)
    # Fast DDS took UDP over the veth between the hosts, not shared memory (within host A,
    # plant -> recorder, it may use shared memory, as on one machine).
    assert run.shm_crossings == set(), f'shared memory across the hosts: {run.shm_crossings}'
    assert not warnings_during_run(run, run.controller, CONTROLLER_TIMEOUT), \
        run.controller.tail()
    assert not warnings_during_run(run, run.plant, PLANT_TIMEOUT), run.plant.tail()
    contents = run.contents
    states, signals = contents['/joint_states'], contents['/anat_controller/signals']
    assert contents.counts['/joint_states'] == run.published, (contents.counts, run.published)
    # Answered share over the states from the first answer to the last (before the first
    # command the plant publishes braked states nobody has to answer).
    first, last = signals.stamp_ns[0], signals.stamp_ns[-1]
    window = states.stamp_ns[(states.stamp_ns >= first) & (states.stamp_ns <= last)]
    answered = np.isin(window, signals.stamp_ns).mean()
    assert window.size >= 0.9 * DURATION_S * RATE_HZ, window.size
    assert answered >= 0.99, f'{answered:.2%} of {window.size} states answered'
    # Tracking after the settling time: the bound the one-host real-time test holds
    # (test_nodes_process: RMS |ε| per joint ≤ 4 × offline + 1e-3 rad, ≤ 3.3e-3 rad, ~100 ×
    # below the reference amplitudes), so two hosts are held to one host's standard. The
    # link adds ~0.1 ms of latency on a veth: a real cell's network adds more, and a broken
    # loop (lost or stale states, wrong mapping) misses the bound by orders of magnitude.
    two_host = metrics.compute(trace_from_bag(contents), settle_time=SETTLE_S)
    offline = offline_metrics()
    bound = RT_RMS_FACTOR * np.asarray(offline['rms_after']) + RT_RMS_SLACK
    rms = np.asarray(two_host['rms_after'])
    print(f'two hosts: {answered:.2%} of {window.size} states answered; RMS |ε| after '
          f'{SETTLE_S:g} s {rms}, max {two_host["max_after"]}; offline RMS '
          f'{offline["rms_after"]}; bound {bound}')
    assert np.all(rms <= bound), f'RMS after {SETTLE_S:g} s {rms} > {bound}'
    assert None not in two_host['convergence_time_s'], two_host


# --- a cut ---------------------------------------------------------------------------------
@pytest.fixture(scope='module', params=CUTS,
                ids=[f"{'controller' if side == 'b' else 'plant'}_side_{length:g}s"
                     + ('_brake' if on_timeout == 'brake' else '')
                     for side, length, on_timeout in CUTS])
def cut_run(request, tmp_path_factory):
    """One run with a cut of one end of the link, shared by the tests of what the cut does.
    ``b``, the controller's end down: the plant's host keeps its route and queues its states
    in the kernel while there is no carrier, and sends them all when the link comes back
    (the issue's first case). ``a``, the plant's end down: its sends fail, states just stop
    (the issue's second case). With ``brake`` the plant holds the arm at its command
    timeout."""
    side, cut_s, on_timeout = request.param
    directory = tmp_path_factory.mktemp(f'cut_{side}_{cut_s:g}s_{on_timeout}')
    domain_id = claim_domain_id()
    try:
        with built_two_hosts() as hosts:
            run = run_on_two_hosts(hosts, node_env(directory, domain_id), directory,
                                   cut_side=side, cut_s=cut_s,
                                   plant_params=(f'on_command_timeout:={on_timeout}',))
        assert not set(namespaces()) & {h.namespace for h in hosts.hosts}
    finally:
        release_domain_id(domain_id)
    observed = what_the_cut_did(run)
    (directory / 'cut.json').write_text(json.dumps(observed, indent=1))
    print(f'cut of host {side.upper()} for {cut_s:g} s ({on_timeout}):', json.dumps(observed))
    return dataclasses.replace(run, on_timeout=on_timeout), observed


def stops(run: Run) -> bool:
    """Whether the cut is long enough for the timeouts (it then stops both sides)."""
    return run.restored[0] - run.cut[1] > max(COMMAND_TIMEOUT_S, STATE_TIMEOUT_S) + \
        TIMEOUT_SLACK_S


def _columns(topic_data, prefix: str) -> np.ndarray:
    return by_name(topic_data, 'position', [f'{prefix}/{j}' for j in JOINTS])


def answers_after_restore(run: Run) -> np.ndarray:
    """Mask of the answers (signals) that reached host A after the link's return, leaving out
    those made before the cut that DDS repaired to the recorder late: signals are reliable, so
    a 5 s cut of the controller's end holds its last answers in its host until the link is
    back; they arrive after `restored` with a stamp from before the cut, and were neither
    stale answers nor the resume."""
    signals = run.contents['/anat_controller/signals']
    return (signals.log_time_ns / NS >= run.restored[1]) & \
        (signals.stamp_ns / NS > run.cut[1] + 0.02)


def what_the_cut_did(run: Run) -> dict:
    """Numbers of the cut: timeouts, answers to stale states, torques and poses before and
    after. Times in s from the cut's start; a state's age is when host A received its answer
    minus the state's stamp (both hosts share one clock here)."""
    contents = run.contents
    cut, restored = run.cut[0], run.restored[1]
    states, signals = contents['/joint_states'], contents['/anat_controller/signals']
    reference = contents['/anat_controller/reference']
    commands = contents['/effort_controller/commands']
    tau = _columns(signals, 'tau')
    answered_s = signals.log_time_ns / NS
    age_s = (signals.log_time_ns - signals.stamp_ns) / NS
    before = (answered_s >= cut - 2.0) & (answered_s < cut)
    after = answers_after_restore(run)
    zero = np.flatnonzero(np.all(commands['data'] == 0.0, axis=1))
    q = by_name(states, 'position', JOINTS)
    q_d_after = reference['position'][np.isin(reference.stamp_ns, signals.stamp_ns[after])]
    during_or_after = states.stamp_ns / NS >= cut

    def since_cut(events):
        return [round(t - cut, 3) for t, _ in events]

    return {
        'cut_s': round(restored - cut, 3),
        'plant_command_timeout_after_s': since_cut(warnings_during_run(run, run.plant,
                                                                      PLANT_TIMEOUT)),
        'controller_state_timeout_after_s': since_cut(warnings_during_run(
            run, run.controller, CONTROLLER_TIMEOUT)),
        'plant_commands_back_after_s': since_cut(run.plant.events('commands are back')),
        'controller_states_back_after_s': since_cut(run.controller.events('states are back')),
        'states_published': run.published,
        'states_in_bag': int(contents.counts['/joint_states']),
        'answers_after_restore': int(after.sum()),
        # answers to states taken once the link was down: made after it came back (an
        # answer made just before the cut, repaired to the recorder by DDS after it, has an
        # old receive time but was no stale answer)
        'answers_older_than_state_timeout': int(np.sum(
            (age_s > STATE_TIMEOUT_S) & (signals.stamp_ns / NS > run.cut[1] + 0.02))),
        'answers_repaired_after_the_cut': int(np.sum(
            (age_s > STATE_TIMEOUT_S) & (signals.stamp_ns / NS <= run.cut[1] + 0.02))),
        'oldest_answered_state_s': round(float(age_s.max()), 3),
        'first_fresh_answer_after_restore_s': (
            round(float(answered_s[after & (age_s <= STATE_TIMEOUT_S)][0] - restored), 3)
            if np.any(after & (age_s <= STATE_TIMEOUT_S)) else None),
        'zero_commands_received_after_s': [round(float(commands.log_time_ns[i] / NS - cut), 3)
                                           for i in zero],
        'peak_torque_before_cut': np.abs(tau[before]).max(axis=0).round(2).tolist(),
        'peak_torque_after_restore': np.abs(tau[after]).max(axis=0).round(2).tolist()
        if after.any() else None,
        'q_at_cut': q[np.searchsorted(states.stamp_ns / NS, cut)].round(3).tolist(),
        'q_range_from_cut': [q[during_or_after].min(axis=0).round(3).tolist(),
                             q[during_or_after].max(axis=0).round(3).tolist()],
        'max_abs_error_after_restore': (np.abs(q_d_after - q[np.isin(
            states.stamp_ns, signals.stamp_ns[after])]).max(axis=0).round(3).tolist()
            if after.any() else None),
        'non_finite_commands': int(np.sum(~np.all(np.isfinite(commands['data']), axis=1))),
        # states taken while the link was down (under the plant's zero torque once its
        # timeout fired) that were answered after it came back, and how fast
        'answered_states_taken_during_cut': int(np.sum(
            (signals.stamp_ns / NS >= cut) & (signals.stamp_ns / NS < restored))),
        'answers_in_first_10_ms_after_first_answer': int(np.sum(
            (answered_s[after] - answered_s[after][0]) < 0.01)) if after.any() else 0,
        'error_within_1e-2_rad_from_s': _back_in_band(signals, states, reference, after, cut),
        'late_commands_refused_by_plant': len(run.plant.events('command refused (')),
        'stale_states_refused_by_controller': len(run.controller.events('state refused (')),
    }


def _back_in_band(signals, states, reference, after: np.ndarray, cut: float,
                  band: float = 1e-2) -> float | None:
    """Seconds from the cut until |q − q_d| < band on every joint until the end (answers
    `after` the link's return), None if never."""
    stamps = signals.stamp_ns[after]
    q = by_name(states, 'position', JOINTS)[np.searchsorted(states.stamp_ns, stamps)]
    q_d = reference['position'][np.searchsorted(reference.stamp_ns, stamps)]
    outside = np.flatnonzero(np.any(np.abs(q - q_d) >= band, axis=1))
    if outside.size == 0:
        return round(float(stamps[0] / NS - cut), 3) if stamps.size else None
    if outside[-1] + 1 >= stamps.size:
        return None
    return round(float(stamps[outside[-1] + 1] / NS - cut), 3)


def test_a_cut_link_fires_the_timeouts_it_should_and_the_bag_keeps_every_state(cut_run):
    run, observed = cut_run
    cut_before, cut_after = run.cut
    # A cut longer than the timeouts: each side notices it once, within its timeout ± 100 ms
    # of the cut (+: issue 8's bound; -: the warning is the cut's, not an earlier gap's),
    # and says once that the other side is back. A shorter one (0.3 s): neither fires.
    expected = 1 if stops(run) else 0
    for log, needle, timeout in ((run.plant, PLANT_TIMEOUT, COMMAND_TIMEOUT_S),
                                 (run.controller, CONTROLLER_TIMEOUT, STATE_TIMEOUT_S)):
        fired = warnings_during_run(run, log, needle)
        assert len(fired) == expected, \
            f'{log.name}: {len(fired)} "{needle}" warnings\n{log.tail()}'
        for at, _ in fired:
            delay = at - cut_before
            assert timeout - TIMEOUT_SLACK_S <= delay <= timeout + TIMEOUT_SLACK_S, \
                f'{log.name}: "{needle}" {delay:.3f} s after the cut (timeout {timeout:g} s)'
    assert len(run.plant.events('commands are back')) == expected, run.plant.tail()
    assert len(run.controller.events('states are back')) == expected, run.controller.tail()
    # The recorder beside the plant lost nothing: every state the plant published is in
    # the bag, once, in order.
    states = run.contents['/joint_states']
    assert states.count == run.published, (states.count, run.published)
    # In order: the held start repeats the first stamp until the first command acts (the
    # plant's time starts there, docs/ros.md), then every stamp is later than the last.
    steps = np.diff(states.stamp_ns)
    held = np.argmax(steps > 0)
    assert np.all(steps[:held] == 0) and np.all(steps[held:] > 0), steps[:held + 3]
    assert not run.contents.truncated
    # No non-finite command reached the plant's host.
    commands = run.contents['/effort_controller/commands']['data']
    assert commands.shape[1] == len(JOINTS)
    assert np.all(np.isfinite(commands)), observed['non_finite_commands']
    # The analysis shows the states nobody answered as a gap (from the last answer before
    # the cut to the first after it), not drawn over.
    trace = trace_from_bag(run.contents)
    found = metrics.compute(trace, settle_time=SETTLE_S)['gaps']
    first_answer_s = run.contents['/anat_controller/signals'].stamp_ns[0] / NS
    cut_in_t = cut_before - first_answer_s  # both hosts share one clock here
    spanning = [g for g in found if g['from_s'] <= cut_in_t + 0.1 and g['to_s'] >= cut_in_t]
    assert spanning, (found, cut_in_t)
    assert spanning[0]['length_s'] >= 0.8 * (cut_after - cut_before), (spanning, run.cut)


def test_after_a_cut_the_controller_resumes_in_hold_without_stale_commands(cut_run):
    run, observed = cut_run
    restored = run.restored[1]
    signals, reference = run.contents['/anat_controller/signals'], \
        run.contents['/anat_controller/reference']
    states = run.contents['/joint_states']
    # No stale command: no state taken after the link went down is answered older than the
    # controller's own state timeout when its answer reaches host A (the controller refuses
    # those older than its max_state_age_s, 0.1 s: the bound here leaves room for the
    # recorder's own delays).
    age_s = (signals.log_time_ns - signals.stamp_ns) / NS
    assert observed['answers_older_than_state_timeout'] == 0, observed
    # Resume within 0.5 s of the link's return: of the first state that reaches the
    # controller after it ("states are back", logged as it takes that state). The link may
    # take longer to carry states again by itself: once in ten runs the plant's host lost its
    # first second of states after `ip link up` (its neighbour entry for B had failed during
    # the cut; ARP retries once a second), which is the kernel's time, not the controller's.
    after = answers_after_restore(run)
    back = [t for t, _ in run.controller.events('states are back') if t >= restored - 0.1]
    states_back = max(restored, back[0]) if back else restored
    assert after.any() and signals.log_time_ns[after][0] / NS - states_back <= RESUME_WITHIN_S, \
        observed
    assert age_s[after][0] <= STATE_TIMEOUT_S, observed
    if stops(run):
        # ... in hold at the measured pose after the stop: the reference of the first state
        # answered after it (its stamp after the stop; its answer may reach host A a moment
        # before `ip link up` returns) is the pose measured in that state, at rest.
        stopped_ns = (run.cut[0] + STATE_TIMEOUT_S) * NS
        first = signals.stamp_ns[signals.stamp_ns > stopped_ns][0]
        q_d = reference['position'][reference.stamp_ns == first][0]
        dq_d = reference['velocity'][reference.stamp_ns == first][0]
        q = by_name(states, 'position', JOINTS)[states.stamp_ns == first][0]
        np.testing.assert_allclose(q_d, q, rtol=0, atol=1e-6)
        np.testing.assert_allclose(dq_d, 0.0, rtol=0, atol=1e-9)
    # ... and with a peak torque within 3 × that of the 2 s before the cut (the arm has been
    # falling under zero torque); with brakes, the arm held where it was, near that peak.
    peak_before = np.max(observed['peak_torque_before_cut'])
    peak_after = np.max(observed['peak_torque_after_restore'])
    factor = BRAKED_PEAK_FACTOR if run.on_timeout == 'brake' else RESUME_PEAK_FACTOR
    assert peak_after <= factor * peak_before, observed
    if run.on_timeout == 'brake' and stops(run):
        # held still from the timeout on: the states taken while braked have one pose
        braked = [t for t, _ in run.plant.events('braking')]
        assert len(braked) == 1, run.plant.tail()
        q = by_name(states, 'position', JOINTS)
        held = (states.stamp_ns / NS > braked[0] + 0.05) & (states.stamp_ns / NS < restored)
        assert held.sum() > 10 and np.ptp(q[held], axis=0).max() == 0.0, observed


# --- the harness cleans up after a failing test -----------------------------------------------
FAILING_TEST = '''
import json
import os
import subprocess

from support.netns import two_hosts  # noqa: F401


def test_fails_with_processes_in_both_namespaces(two_hosts):
    # Processes the test never stops itself: the harness must kill them.
    pids = [subprocess.Popen(host.wrap(['sleep', '600'])).pid for host in two_hosts.hosts]
    with open(os.environ['NETNS_RECORD'], 'w') as handle:
        json.dump({'namespaces': [h.namespace for h in two_hosts.hosts], 'pids': pids}, handle)
    assert two_hosts.link_state(two_hosts.a) == 'UP'
    assert False, 'failing on purpose'
'''


def test_namespaces_and_their_processes_are_removed_after_a_failing_test(tmp_path):
    from support.netns import unavailable_reason
    reason = unavailable_reason()
    if reason:
        pytest.skip(reason)
    test_file = tmp_path / 'test_failing.py'
    test_file.write_text(textwrap.dedent(FAILING_TEST))
    record = tmp_path / 'record.json'
    env = dict(os.environ, NETNS_RECORD=str(record),
               PYTHONPATH=os.pathsep.join([str(HERE), os.environ.get('PYTHONPATH', '')]))
    done = subprocess.run([sys.executable, '-m', 'pytest', '-q', '-p', 'no:cacheprovider',
                           str(test_file)], cwd=tmp_path, env=env, capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 1, done.stdout + done.stderr  # 1: the test failed, ran
    assert 'failing on purpose' in done.stdout, done.stdout
    made = json.loads(record.read_text())
    assert not set(made['namespaces']) & set(namespaces()), namespaces()
    alive = [pid for pid in made['pids'] if Path(f'/proc/{pid}').exists()
             and 'sleep' in Path(f'/proc/{pid}/cmdline').read_bytes().decode(errors='replace')]
    assert not alive, f'processes left running: {alive}'
