"""bringup: plant, controller and recorder as separate processes, then the bag's analysis.

There is no ``ros2 launch`` here, so this script does its job: it starts the recorder and
the controller with the arm's parameter file, configures the controller (a managed node)
through its lifecycle services, waits until the recorder listens to the controller's topics,
activates it, starts the plant (which stops itself after ``--duration`` s of plant
time), shows progress, stops the others with SIGINT, and runs
:mod:`anat_control.analysis.analyze` on the bag. A node that dies early stops the rest; the
script then says which one died and exits with 1. Each node's output goes to
``OUT/logs/<node>.log``.

The parameter file is ``config/arms/<arm>.yaml`` for ``--arm anat3|ur5e|panda`` (default
anat3), or ``--config FILE``. ``--arm FILE`` (a URDF/MJCF model of your own) without
``--config`` runs the parameters' defaults on that model's joints (the paper's gains and
amplitudes, M̄ and effort limits from the model, a zero pose, no disturbance; written to
``OUT/params.yaml``): a first look, not a tuning. For your arm's own gains, M̄, effort
limits and reference give ``--config`` (start from a copy of ``config/arms/ur5e.yaml``);
the plant then gets ``arm:=FILE``. The file is checked against the parameter definitions
before anything starts. ``--scenario`` and ``--rate`` override the file's (the scenario
preset gives every plant value the file leaves out, see docs/parameters.md); on anat3, a
preset with its own reference (``quintic``) also sets the controller's.
"""
from __future__ import annotations

from datetime import datetime, timezone
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from .. import topics
from ..arms import ARM_NAMES
from ..configuration import (
    ParameterFileError,
    arm_file,
    check_nodes,
    check_parameter_file,
    controller_joints,
    model_file_parameters,
    plant_joint_names,
    plant_scenario,
    preset_reference_parameters,
    write_parameter_file,
)
from ..laws import LAWS
from ..sim.scenario import SCENARIOS
from .cli import ToolParser, positive_float

NODES = ('recorder', 'controller', 'plant')
CONTROLLER_TOPICS = topics.CONTROLLER_TOPICS


class Bringup:
    def __init__(self, args):
        self.args = args
        self.out = args.out
        self.logs = self.out / 'logs'
        self.bag = self.out / 'bag'
        self.processes: dict[str, subprocess.Popen] = {}

    def command(self, node: str) -> list[str]:
        a = self.args
        ros = ['--ros-args', '--params-file', str(a.config)]
        if node == 'recorder':
            ros += ['-p', f'output:={self.bag}']
        elif node == 'controller':
            ros += ['-p', f'law:={a.law}', '-p', f'profile_output:={self.logs}/profile.json']
            ros += [item for name, value in a.controller_overrides.items()
                    for item in ('-p', f'{name}:={ros_text(value)}')]
            if a.lockstep:  # a lockstep plant waits for answers: wall time means nothing
                ros += ['-p', 'state_timeout_s:=0.0', '-p', 'state_qos:=reliable',
                        '-p', 'lockstep:=true']
            ros += ['-p', 'autostart:=false']  # a managed node: activated by run()
        else:
            ros += ['-p', f'duration_s:={float(a.duration)}', '-p', 'start_subscribers:=2',
                    '-p', f'start_clock_subscribers:={int(self.records_clock())}',
                    '-p', f'clock:={"lockstep" if a.lockstep else "realtime"}']
            ros += [item for name, value in a.plant_overrides.items()
                    for item in ('-p', f'{name}:={ros_text(value)}')]
        return [sys.executable, '-m', f'anat_control.nodes.{node}', *ros]

    def records_clock(self) -> bool:
        """Whether the config's recorder records /clock (then the plant waits for it)."""
        topics_recorded = self.args.parameters.get(topics.RECORDER_NODE, {}).get('topics')
        return topics_recorded is None or topics.CLOCK_TOPIC in topics_recorded

    def start(self, node: str):
        log = open(self.logs / f'{node}.log', 'w')  # noqa: SIM115 (closed with the process)
        self.processes[node] = subprocess.Popen(self.command(node), stdout=log,
                                                stderr=subprocess.STDOUT)
        log.close()

    def died(self) -> str | None:
        for node, process in self.processes.items():
            code = process.poll()
            if code is not None and not (node == 'plant' and code == 0):
                return f'{node} exited with code {code} (see {self.logs / (node + ".log")})'
        return None

    def stop(self):
        for node in ('plant', 'controller', 'recorder'):  # the recorder last: it sees all
            process = self.processes.get(node)
            if process is None or process.poll() is not None:
                continue
            process.send_signal(signal.SIGINT)
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()

    def transition(self, watcher, name: str, timeout_s: float = 30.0):
        """Take the controller through the lifecycle transition ``name``."""
        from ..nodes.lifecycle_client import LifecycleError

        deadline = time.monotonic() + timeout_s
        while not watcher.lifecycle.wait(0.2):
            failure = self.died()
            if failure:
                raise RuntimeError(failure)
            if time.monotonic() > deadline:
                raise RuntimeError(f'no lifecycle services of the controller within '
                                   f'{timeout_s:g} s')
        try:
            if not watcher.lifecycle.change(name, timeout_s):
                raise RuntimeError(f'the controller refused to {name} (see '
                                   f'{self.logs / "controller.log"})')
        except LifecycleError as error:
            raise RuntimeError(str(error)) from error

    def wait_for_recorder(self, watcher, timeout_s=30.0):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            failure = self.died()
            if failure:
                raise RuntimeError(failure)
            if all(watcher.recorder_listens(t) for t in CONTROLLER_TOPICS):
                return
            time.sleep(0.1)
        raise RuntimeError(f'the recorder did not subscribe to {CONTROLLER_TOPICS} '
                           f'within {timeout_s:g} s')

    def run(self) -> int:
        self.logs.mkdir(parents=True, exist_ok=True)
        watcher = GraphWatcher()
        try:
            self.start('recorder')
            self.start('controller')
            # As ros2_control's spawner does: configure (its topics are made), let the
            # recorder subscribe to them, activate, then start the arm.
            self.transition(watcher, 'configure')
            self.wait_for_recorder(watcher)
            self.transition(watcher, 'activate')
            self.start('plant')
            mode = 'lockstep' if self.args.lockstep else 'real time'
            print(f'[bringup] {self.args.law} on {self.args.arm} ({self.args.scenario}), '
                  f'{mode}, {self.args.rate:g} Hz, {self.args.duration:g} s, '
                  f'{self.args.config} -> {self.out}', flush=True)
            started = shown = time.monotonic()
            while self.processes['plant'].poll() is None:
                failure = self.died()
                if failure:
                    raise RuntimeError(failure)
                time.sleep(0.1)
                if time.monotonic() - shown < 1.0:
                    continue
                shown = time.monotonic()
                states = recorded_counts(self.bag).get(topics.JOINT_STATES_TOPIC, 0)
                print(f'[bringup] {time.monotonic() - started:5.1f} s wall, {states} states '
                      f'recorded (≈ {states / self.args.rate:.1f} s of plant time)',
                      flush=True)
            failure = self.died()
            if failure:
                raise RuntimeError(failure)
        except RuntimeError as error:
            print(f'[bringup] stopping everything: {error}', file=sys.stderr)
            self.stop()
            return 1
        except KeyboardInterrupt:
            print('[bringup] interrupted: stopping the nodes', file=sys.stderr)
            self.stop()
            return 130
        finally:
            watcher.close()
        self.stop()
        print(f'[bringup] done; analysing {self.bag}', flush=True)
        from .analyze import main as analyze

        settle = min(5.0, self.args.duration / 2)  # a short run still gets metrics
        return analyze([str(self.bag), '--out', str(self.out / 'analysis'), '--law',
                        self.args.law, '--config', str(self.args.config),
                        '--settle-time', f'{settle:g}', '--title',
                        f'{self.args.arm}, scenario {self.args.scenario}, ROS 2 '
                        f'{"lockstep" if self.args.lockstep else "real time"}']
                       + (['--no-figures'] if self.args.no_figures else []))


class GraphWatcher:
    """A small rclpy node that only looks at the ROS graph: who subscribes to what.

    It subscribes to nothing, so it adds no load to the loop; progress comes from the
    recorder's ``metadata.yaml``, which it rewrites about once a second.
    """

    def __init__(self):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        self._rclpy = rclpy
        self._context = rclpy.Context()
        rclpy.init(context=self._context, args=[],
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node('bringup', context=self._context)
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self.node)
        from ..nodes.lifecycle_client import LifecycleClient

        self.lifecycle = LifecycleClient(self.node, '/' + topics.CONTROLLER_NODE,
                                         self._executor.spin_once)

    def recorder_listens(self, topic: str) -> bool:
        self._executor.spin_once(timeout_sec=0.05)
        return any(info.node_name == 'recorder'
                   for info in self.node.get_subscriptions_info_by_topic(topic))

    def close(self):
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self._context)


def recorded_counts(bag: Path) -> dict[str, int]:
    """Message counts per topic from the bag's metadata.yaml (empty while there is none)."""
    import yaml

    try:
        info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
        return {entry['topic_metadata']['name']: int(entry['message_count'])
                for entry in info['topics_with_message_count']}
    except (OSError, KeyError, TypeError, ValueError, yaml.YAMLError):
        return {}


def ros_text(value) -> str:
    """A parameter value as ``-p name:=value`` takes it (YAML, one line)."""
    import yaml

    text = yaml.safe_dump(list(value) if isinstance(value, tuple) else value,
                          default_flow_style=True, width=10_000)
    return text.removesuffix('\n...\n').strip()


def resolve(args, parser) -> None:
    """The parameter file and the overrides of this run, checked before anything starts.

    Sets ``args.config``, ``args.parameters`` (the file's), ``args.plant_overrides``,
    ``args.controller_overrides`` and the effective ``args.arm``, ``args.scenario``,
    ``args.rate``.
    """
    own_model = args.arm not in ARM_NAMES
    if own_model and args.config is None:
        # A first run on a model of one's own: the defaults, with its joints (written into
        # OUT, so that the run says what it used).
        try:
            nodes = model_file_parameters(str(Path(args.arm).resolve()))
        except ValueError as error:
            parser.error(f'--arm: {error}')
        args.out.mkdir(parents=True, exist_ok=True)
        args.config = write_parameter_file(args.out / 'params.yaml', nodes)
    args.config = (args.config or arm_file(args.arm)).resolve()
    if not args.config.is_file():
        parser.error(f'--config: no such file {args.config}')
    plant_overrides = {}
    if own_model or args.arm_given:
        plant_overrides['arm'] = str(Path(args.arm).resolve()) if own_model else args.arm
    if args.scenario is not None:
        plant_overrides['scenario'] = args.scenario
    if args.rate is not None:
        plant_overrides['rate_hz'] = float(args.rate)
    try:
        # Each value of the file, then everything built together with the overrides.
        parameters = check_parameter_file(args.config, build=False)
        nodes = {**parameters, topics.PLANT_NODE: {
            **parameters.get(topics.PLANT_NODE, {}), **plant_overrides}}
        check_nodes(nodes, args.config)
        plant = {k: v for k, v in nodes[topics.PLANT_NODE].items() if k != 'use_sim_time'}
        scenario = plant_scenario(plant)
        controller = parameters.get(topics.CONTROLLER_NODE, {})
        if len(controller_joints(controller)) != len(plant_joint_names(plant)):
            raise ValueError(f'the controller controls {controller_joints(controller)}, the '
                             f'plant has the joints {plant_joint_names(plant)}')
    except (ParameterFileError, ValueError) as error:
        parser.error(str(error) if str(args.config) in str(error)
                     else f'{args.config}: {error}')
    args.parameters = parameters
    args.plant_overrides = plant_overrides
    args.controller_overrides = preset_reference_parameters(scenario.name, scenario.arm)
    args.arm, args.scenario = scenario.arm, scenario.name
    args.rate = 1.0 / scenario.control_period


def main(argv=None) -> int:
    parser = ToolParser('bringup', __doc__)
    stamp = datetime.now(timezone.utc).strftime('%Y%m%d-%H%M%S')
    parser.add_argument('--arm', default=None,
                        help=f'{" | ".join(ARM_NAMES)} | a URDF/MJCF file (default: anat3, '
                             'or the --config file\'s); picks config/arms/<arm>.yaml')
    parser.add_argument('--duration', type=positive_float, default=20.0,
                        help='plant time of the run (s)')
    parser.add_argument('--lockstep', action='store_true',
                        help='step plant and controller in lockstep (fast, repeatable)')
    parser.add_argument('--law', choices=LAWS, default='ntsosm', help='the control law')
    parser.add_argument('--rate', type=positive_float, default=None,
                        help="state rate (Hz, 1 to 10000); default: the file's, else the "
                             "scenario's")
    parser.add_argument('--scenario', choices=sorted(SCENARIOS), default=None,
                        help="scenario preset; default: the file's (paper)")
    parser.add_argument('--out', type=Path, default=None,
                        help='run directory: bag, logs, analysis (default: out/run-<UTC time>)')
    parser.add_argument('--config', type=Path, default=None,
                        help='parameter file (default: config/arms/<arm>.yaml of the package)')
    parser.add_argument('--no-figures', action='store_true',
                        help='analyse the bag into metrics only, without the figures')
    args = parser.parse_args(argv)
    args.out = args.out or Path('out') / f'run-{stamp}'
    args.arm_given = args.arm is not None
    args.arm = args.arm or 'anat3'
    if not (args.duration > 0 and (args.rate is None or 1 <= args.rate <= 10000)):
        parser.error('--duration must be > 0 and --rate within [1, 10000] Hz')
    if (args.out / 'bag').exists():
        parser.error(f'{args.out / "bag"} exists: choose another --out (nothing is overwritten)')
    resolve(args, parser)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    return Bringup(args).run()


if __name__ == '__main__':
    sys.exit(main())
