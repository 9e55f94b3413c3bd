"""simulate: the offline closed loop on any arm, then the metrics table and the figures.

``python -m anat_control.simulate --scenario paper --law all --out DIR`` runs the paper's
preset on ANAT-3 (today's numbers, docs/offline.md). ``--arm ur5e`` (or ``panda``, ``anat3``)
runs the arm's parameter file ``config/arms/<arm>.yaml`` (``--config FILE`` names another):
its plant section gives the arm, pose and rates, its controller section the gains and the
reference, exactly as the plant and controller nodes read them, so the offline run predicts a
lockstep ROS 2 run of the same file sample by sample. ``--scenario`` then picks the preset
whose perturbations (payload, friction, noise, jitter) apply. ``--arm FILE.urdf`` (or an MJCF
file) runs a user's own model with the parameters ``bringup --arm FILE`` starts it with
(:func:`anat_control.configuration.model_file_parameters`: the paper's gains, M̄ from the
model, its effort limits, a sinusoid reference around zero). It prints a metrics table and
writes ``DIR/metrics.json`` and the figures.
"""
from __future__ import annotations

from pathlib import Path
import sys
import time

from ..analysis.report import report
from ..arms import is_shipped, model_path
from ..arms.registry import arm_choices_text
from ..configuration import (
    ParameterFileError,
    arm_file,
    model_file_parameters,
    offline_run,
    offline_run_nodes,
)
from ..laws import INTEGRATION_CONSTANTS, LAWS, LawSettings
from ..sim.scenario import SCENARIOS, Scenario, get_scenario
from ..sim.simulate import run_laws
from .cli import ToolParser, positive_float


def setup(args) -> tuple[Scenario, LawSettings]:
    """The scenario and law settings the command line asks for (ValueError if it cannot)."""
    overrides = {}
    if args.rate is not None:
        if not args.rate > 0:
            raise ValueError('--rate must be > 0 Hz')
        overrides['control_period'] = 1.0 / args.rate
    if args.config is None and args.arm is None:  # the presets on ANAT-3, as the paper
        scenario = get_scenario(args.scenario, **overrides)
        base = LawSettings()
    elif args.config is not None or is_shipped(args.arm):
        path = args.config or arm_file(args.arm)
        scenario, base = offline_run(path, scenario=args.scenario)
        scenario = scenario.replace(**overrides)
    else:  # a user's own URDF/MJCF: the first-run parameters bringup uses too
        model_path(args.arm)  # a clear error for a missing file or a wrong suffix
        scenario, base = offline_run_nodes(model_file_parameters(args.arm),
                                           f'--arm {args.arm}', scenario=args.scenario)
        scenario = scenario.replace(**overrides)
    if args.duration is not None:
        scenario = scenario.replace(duration=args.duration)
    base = base.replace(integration_constant=args.integration_constant)
    base.arrays(len(scenario.q0))
    return scenario, base


def main(argv=None) -> int:
    parser = ToolParser('simulate', __doc__)
    parser.add_argument('--arm', help=f'{arm_choices_text()} (default: the paper\'s presets '
                                      'on ANAT-3)')
    parser.add_argument('--config', type=Path,
                        help='a parameter file with plant and anat_controller sections '
                             '(default with --arm NAME: config/arms/NAME.yaml)')
    parser.add_argument('--scenario', default='paper', choices=sorted(SCENARIOS),
                        help='preset: its perturbations (payload, friction, noise, jitter) '
                             'and, without --arm/--config, its arm, gains and reference')
    parser.add_argument('--law', default='all', choices=(*LAWS, 'all'),
                        help='the law to run, or all of them side by side')
    parser.add_argument('--out', type=Path, default=Path('out/simulate'),
                        help='directory for metrics.json and the figures')
    parser.add_argument('--duration', type=positive_float,
                        help="plant time of the run (s); default: the scenario's")
    parser.add_argument('--rate', type=positive_float,
                        help="control rate (Hz); default: the scenario's")
    parser.add_argument('--integration-constant', choices=INTEGRATION_CONSTANTS,
                        default='zero_s0', help="NTSOSM-TDE's S(0) handling (docs/method.md)")
    parser.add_argument('--settle-time', type=float, default=5.0,
                        help='start of the steady-state window of the metrics (s)')
    parser.add_argument('--no-figures', action='store_true',
                        help='write the metrics only, without the figures')
    args = parser.parse_args(argv)
    try:
        scenario, base = setup(args)
        if not scenario.duration > args.settle_time:
            raise ValueError(f'the run ({scenario.duration:g} s) must last longer than '
                             f'--settle-time ({args.settle_time:g} s)')
    except (ValueError, ParameterFileError) as error:
        parser.error(str(error))
    laws = LAWS if args.law == 'all' else (args.law,)
    started = time.perf_counter()
    traces = run_laws(scenario, laws, base)
    wall = time.perf_counter() - started
    print(f'{args.scenario} on {scenario.arm}: {len(laws)} law(s) x {scenario.duration:g} s '
          f'simulated in {wall:.2f} s wall')
    report(traces, args.out, settle_time=args.settle_time,
           extra={'scenario': args.scenario, 'arm': scenario.arm},
           figures=not args.no_figures)
    return 0


if __name__ == '__main__':
    sys.exit(main())
