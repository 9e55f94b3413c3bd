"""tune: M̄ and NTSOSM-TDE's gains for an arm, from its model, over perturbed plants.

``python -m anat_control.tune --arm panda --budget full --out out/tune`` (or ``ur5e``,
``anat3``, a URDF/MJCF file) starts from the arm's parameter file (``config/arms/<arm>.yaml``,
``--config FILE`` for another; for a model file the first-run parameters of
:func:`anat_control.configuration.model_file_parameters`) and

1. computes the paper's tuning rule over the workspace (:mod:`anat_control.tuning.report`):
   ``‖I − M(q)⁻¹M̄‖₂`` over seeded configurations within the joint limits, the admissible
   interval of each diagonal entry of M̄, the practical band of the TDE gains, and a figure;
2. searches M̄ (diagonal) and (λ1, λ2, λ3, K, α, β) for the lowest cost over a Monte-Carlo set
   of perturbed plants (payload, friction, noise, jitter, control rate, a one-sample delay) on
   the reference given (:mod:`anat_control.tuning.search`: the cost, the method and why);
3. checks the tuned gains against the paper's, the starting point and the file's own on a
   validation set (other random perturbations, same kinds), and writes to ``--out``:
   ``params.yaml`` (the arm file with the tuned values: the controller loads it as it is,
   and it passes the configuration checker), ``report.md``, ``report.json`` and figures.

``--reference sinusoid`` (default: the file's own sinusoid), ``quintic`` or another reference
kind with a ``move`` (:mod:`anat_control.reference.registry`: a move from the sinusoid's
offset by its amplitude, within the joint limits; the quintic's takes 3 s from t = 1 s), a
waypoint file (``.csv``, or YAML with ``joint_names`` and ``points``: the format of
``send_trajectory --file``), or a YAML file of controller reference parameters
(``reference: sinusoid|quintic`` with its ``reference_*`` or ``move_*`` values, or a parameter
file whose ``anat_controller`` section holds them). Waypoints are followed as the controller's
``trajectory`` mode follows them (:class:`anat_control.reference.trajectory.FollowedWaypoints`):
the arm holds its start pose, the goal arrives at t = 1 s, and the runs last until at least
2 s after its last point; the written file then has ``reference: trajectory``, for the same
waypoints sent with ``send_trajectory --file``. Runs are evaluated on the engine
(:class:`anat_control.tuning.engine.Engine`): a local cluster of ``--workers`` processes by
default, ``--scheduler serial`` in this process, or ``--scheduler tcp://host:port`` on a
running cluster; results do not depend on which.
Exit status: 0 written, 2 bad arguments or a file that does not check.
"""
from __future__ import annotations

from dataclasses import asdict
import math
from pathlib import Path
import shlex
import sys
import time

import numpy as np
import yaml

from .. import topics
from ..arms import DEFAULT_ARM, is_shipped, load_arm, model_path
from ..arms.registry import arm_choices_text
from ..configuration import (
    ParameterFileError,
    arm_file,
    check_parameter_file,
    model_file_parameters,
    offline_run,
    offline_run_nodes,
    write_parameter_file,
)
from ..reference import make_reference, registry
from ..reference.trajectory import TrajectoryGoal, load_waypoints, waypoints_reference
from ..sim.simulate import simulate
from ..tuning import report as reports
from ..tuning import search as searching
from ..tuning.engine import EngineError
from .cli import (
    LOCAL,
    SCHEDULER_HELP,
    ToolParser,
    positive_float,
    positive_int,
    say,
    scheduler_argument,
    show_progress,
)

#: The reference kinds ``--reference`` names (the registry's generated kinds).
REFERENCES = registry.GENERATED
#: The kind every other one is built from: the arm file's own (its sinusoid).
BASE_REFERENCE = registry.GENERATED[0]
# Controller parameters a reference file may give.
REFERENCE_KEYS = ('reference', *(p.name for p in registry.REFERENCE_PARAMETERS))
# Validation runs are drawn from another seed than the search's.
VALIDATION_SEED_OFFSET = 1
# The small budget's default plant time (s); the full budget runs the file's duration.
SMALL_DURATION_S = 8.0
# A waypoint file: its goal arrives this long after the start (as the quintic's move starts),
# and the runs go on at least this long after its last point.
WAYPOINTS_T_START_S = 1.0
WAYPOINTS_TAIL_S = 2.0


def base_nodes(args) -> tuple[dict, str]:
    """The parameter file's nodes the tuning starts from, and where they came from."""
    if args.config is not None:
        return check_parameter_file(args.config), str(args.config)
    if is_shipped(args.arm):
        path = arm_file(args.arm)
        return check_parameter_file(path), str(path)
    model_path(args.arm)  # a clear error for a missing file or a wrong suffix
    return model_file_parameters(args.arm), f'--arm {args.arm} (first-run parameters)'


def waypoint_goal(kind: str) -> TrajectoryGoal | None:
    """The goal of a waypoint file given as ``--reference`` (``.csv``, or YAML with
    ``joint_names`` and ``points``); None for anything else (:func:`reference_values`)."""
    if kind in REFERENCES:
        return None
    path = Path(kind)
    suffix = path.suffix.lower()
    if suffix in ('.yaml', '.yml'):
        try:
            document = yaml.safe_load(path.read_text())
        except (OSError, yaml.YAMLError):
            return None  # reference_values says what is wrong with it
        if not (isinstance(document, dict) and {'joint_names', 'points'} <= set(document)):
            return None
    elif suffix != '.csv':
        return None
    try:
        return load_waypoints(path)
    except OSError as error:
        raise ValueError(f'--reference {kind}: cannot read it: {error}') from None
    except ValueError as error:
        raise ValueError(f'--reference: {error}') from None


def reference_values(kind: str, controller: dict, limits: np.ndarray, n: int) -> dict:
    """Controller parameters for ``--reference``."""
    from ..configuration import controller_reference_settings

    if kind not in REFERENCES:  # a file
        path = Path(kind)
        try:
            document = yaml.safe_load(path.read_text())
        except (OSError, yaml.YAMLError) as error:
            raise ValueError(f'--reference {kind}: cannot read it: {error}') from None
        if isinstance(document, dict) and topics.CONTROLLER_NODE in document:
            document = (document[topics.CONTROLLER_NODE] or {}).get('ros__parameters', {})
        if not isinstance(document, dict) or not set(document) & set(REFERENCE_KEYS):
            raise ValueError(f'--reference {kind}: expected a mapping of controller reference '
                             f'parameters ({", ".join(REFERENCE_KEYS)})')
        unknown = sorted(set(document) - set(REFERENCE_KEYS))
        if unknown:
            raise ValueError(f'--reference {kind}: not reference parameters: {unknown}')
        values = dict(document)
        values.setdefault('reference', BASE_REFERENCE)
        return values
    module = registry.get_kind(kind)
    if not hasattr(module, 'move'):  # the file's own parameters of that kind
        return {'reference': kind}
    # a move of that kind across the file's sinusoid: from its offset by its amplitude,
    # within the joint limits
    sinusoid = controller_reference_settings({**controller, 'reference': BASE_REFERENCE}, n)
    start = np.asarray(sinusoid['offset'], dtype=float)
    goal = start + np.asarray(sinusoid['amplitude'], dtype=float)
    low, high = limits[:, 0], limits[:, 1]
    goal = np.clip(goal, np.where(np.isfinite(low), low + 0.05, -np.inf),
                   np.where(np.isfinite(high), high - 0.05, np.inf))
    settings = module.move(start, [float(round(v, 4)) for v in goal])
    return registry.parameters_from_settings(kind, settings)


def with_reference(nodes: dict, reference: dict) -> dict:
    """The nodes with the controller's reference parameters replaced."""
    out = {node: dict(values) for node, values in nodes.items()}
    out.setdefault(topics.CONTROLLER_NODE, {}).update(reference)
    return out


def tuned_nodes(nodes: dict, candidate, terminal: float) -> dict:
    """The nodes with the tuned controller values (everything else as it was)."""
    out = {node: dict(values) for node, values in nodes.items()}
    controller = out.setdefault(topics.CONTROLLER_NODE, {})
    controller['law'] = 'ntsosm'
    controller['m_bar'] = [float(v) for v in candidate.m_bar]
    for name, value in candidate.gains().items():
        controller[name] = float(value)
    controller['terminal_gain_limit'] = float(terminal)
    return out


def header(command: str, source: str, arm: str) -> str:
    return (f'# {arm}: parameters written by anat_control.tune (docs/tuning.md, "The tune tool"):\n'
            f'#   {command}\n'
            f'# from {source}; the controller section\'s m_bar, lambda1, lambda2, lambda3,\n'
            '# switching_gain, alpha, beta and terminal_gain_limit are the tuned values (see\n'
            '# report.md next to this file); every other key is the source file\'s.\n')


def validation_table(problem, labels, metrics) -> dict:
    limits = problem.effort_limits
    limited = np.isfinite(limits)
    costs, _ = searching.run_costs(metrics, problem)
    ok = searching.passes(metrics, problem)
    with np.errstate(invalid='ignore'):
        peak = np.max(metrics.peak_torque[:, limited] / limits[limited], axis=1) \
            if limited.any() else np.full(len(labels), math.nan)
    return {'worst_rms': np.max(metrics.rms_after, axis=1).tolist(),
            'rms_after': np.asarray(metrics.rms_after).tolist(),
            'tv_per_s': np.asarray(metrics.tv_per_s).tolist(),
            'peak_torque': np.asarray(metrics.peak_torque).tolist(),
            'peak_ratio': peak.tolist(), 'run_cost': costs.tolist(), 'pass': ok.tolist(),
            'passed': int(np.count_nonzero(ok)), 'finite': np.asarray(metrics.finite).tolist(),
            'cost': searching.aggregate_cost(metrics, problem)}


def cost_text(cost) -> str:
    return (f"Per run: max_j RMS_j / {cost.rms_target:g} rad + {cost.tv_weight:g} · mean_j "
            f"TV_j / T_j + {cost.peak_weight:g} · max_j (peak_j / limit_j)^{cost.peak_power:g}, "
            f"RMS and TV (torque total variation per second) after {cost.settle_time_s:g} s, "
            f"T_j the effort limit (or the starting point's nominal peak where there is none); "
            f"over the runs: the {'maximum' if cost.aggregate == 'worst' else 'mean'}. A run "
            f"that reaches an effort limit or diverges makes the candidate infeasible (cost "
            f"≥ {searching.INFEASIBLE:g}).")


def main(argv=None) -> int:
    parser = ToolParser('tune', __doc__)
    parser.add_argument('--arm', default=DEFAULT_ARM, help=arm_choices_text())
    parser.add_argument('--config', type=Path,
                        help='the parameter file to start from (default with --arm NAME: '
                             'config/arms/NAME.yaml)')
    parser.add_argument('--reference', default=BASE_REFERENCE,
                        help=f'{BASE_REFERENCE} (the file\'s), '
                             f'{", ".join(REFERENCES[1:])} (a move across it), a waypoint '
                             'file (.csv, or YAML with joint_names and points, as '
                             'send_trajectory --file), or a YAML file of reference parameters')
    parser.add_argument('--out', type=Path, default=Path('out/tune'),
                        help='directory for params.yaml, report.md, report.json, figures')
    parser.add_argument('--budget', choices=sorted(searching.BUDGETS), default='small',
                        help='search size: small (a quick check, short runs) or full')
    parser.add_argument('--seed', type=int, default=0,
                        help='seed of the perturbed runs and of the search')
    parser.add_argument('--scheduler', type=scheduler_argument, default=LOCAL,
                        help=SCHEDULER_HELP)
    parser.add_argument('--workers', type=positive_int, default=None,
                        help='local cluster workers (default: the CPU count)')
    parser.add_argument('--aggregate', choices=searching.AGGREGATES, default='worst',
                        help='cost over the Monte-Carlo runs: worst (max) or mean')
    parser.add_argument('--duration', type=positive_float,
                        help=f'plant time of each run (s); default the file\'s (full budget) '
                             f'or {SMALL_DURATION_S:g} s (small)')
    parser.add_argument('--settle-time', type=float, default=5.0,
                        help='start of the steady-state window of the cost (s)')
    parser.add_argument('--rule-samples', type=positive_int, default=2000,
                        help='poses sampled over the workspace for the M-bar rule figure')
    parser.add_argument('--quiet', action='store_true',
                        help='no progress bar (none either when stdout is not a terminal)')
    args = parser.parse_args(argv)
    command = 'tune ' + shlex.join(
        sys.argv[1:] if argv is None else list(argv))
    started = time.perf_counter()
    budget = searching.BUDGETS[args.budget]
    try:
        nodes, source = base_nodes(args)
        scenario, base = offline_run_nodes(nodes, source)
        arm = load_arm(scenario.arm)
        n = arm.n_joints
        limits = np.asarray(arm.position_limits, dtype=float)
        goal = waypoint_goal(args.reference)
        reference = {'reference': 'trajectory'} if goal is not None else reference_values(
            args.reference, nodes.get(topics.CONTROLLER_NODE, {}), limits, n)
        nodes_with_reference = with_reference(nodes, reference)
        waypoints = None if goal is None else waypoints_reference(  # followed from the start
            goal, arm.joint_names, scenario.q0, WAYPOINTS_T_START_S, limits[:, 0],
            limits[:, 1])
        scenario, base = offline_run_nodes(nodes_with_reference, source, reference=waypoints)
        duration = args.duration or (SMALL_DURATION_S if args.budget == 'small' else None)
        if goal is not None and args.duration is None:
            end_s = make_reference(**scenario.reference).end_s
            duration = max(duration or scenario.duration,
                           float(math.ceil(end_s + WAYPOINTS_TAIL_S)))
        if duration is not None:
            scenario = scenario.replace(duration=duration)
        if not scenario.duration > args.settle_time:
            raise ValueError(f'the runs ({scenario.duration:g} s) must last longer than the '
                             f'settling time ({args.settle_time:g} s)')
        cost = searching.CostSettings(aggregate=args.aggregate, settle_time_s=args.settle_time)
        labels, specs = searching.tuning_set(scenario, n, budget.random_runs, args.seed,
                                             budget.named)
        problem = searching.make_problem(scenario, base, specs, cost)
    except (ValueError, ParameterFileError) as error:
        parser.error(str(error))
    try:  # the file's own gains: a candidate and a gain set of the report
        own = searching.Candidate.from_settings(base, n).rounded()
    except ValueError as error:
        print(f'the file\'s own gains are left out of the comparison: {error}', flush=True)
        own = None
    args.out.mkdir(parents=True, exist_ok=True)
    print(f'tune {scenario.arm}: {n} joints, {scenario.duration:g} s runs at '
          f'{1 / scenario.control_period:g} Hz, {len(specs)} perturbed runs per candidate, '
          f'budget {budget.name}', flush=True)

    try:
        with searching.Engine(args.scheduler, args.workers, progress=show_progress(args.quiet),
                              log=None if args.quiet else say) as engine:
            start = searching.start_candidate(problem)
            problem = searching.with_torque_scale(problem, engine, start)
            result = searching.search(problem, engine, budget, args.seed,
                                      extra=[] if own is None else [own],
                                      log=lambda text: print(text, flush=True))
            best = result.best
            print(f'search: {len(result.history)} candidates in {result.wall_s:.1f} s; best cost '
                  f'{best.cost:.4g}, {best.passed}/{best.runs} runs pass', flush=True)

            # The validation set: the same kinds of perturbation, other random draws.
            v_labels, v_specs = searching.tuning_set(scenario, n, budget.validation_runs,
                                                     args.seed + VALIDATION_SEED_OFFSET,
                                                     budget.named)
            paper = searching.Candidate(m_bar=(searching.PAPER_M_BAR,) * n, **searching.PAPER_GAINS)
            sets = {'tuned': (best.candidate, best.terminal_gain_limit),
                    "paper's": (paper, 0.0),
                    'start': (start, result.start.terminal_gain_limit),
                    'file': (own, float(np.max(base.terminal_gain_limit)))}
            if own is None:
                del sets['file']
            settings = [searching.law_settings(problem, c, t) for c, t in sets.values()]
            v_started = time.perf_counter()
            metrics = searching.evaluate_settings(engine, scenario, settings, v_specs,
                                                  cost.settle_time_s)
            v_wall = time.perf_counter() - v_started
    except EngineError as error:  # an unreachable scheduler, a cluster that died
        parser.error(str(error))
    validation = {'labels': v_labels, 'seed': args.seed + VALIDATION_SEED_OFFSET,
                  'wall_s': v_wall, 'specs': [asdict(s) for s in v_specs],
                  'sets': {name: validation_table(problem, v_labels, m)
                           for name, m in zip(sets, metrics, strict=True)}}
    tuned_pass = validation['sets']['tuned']['passed']
    paper_pass = validation['sets']["paper's"]['passed']
    print(f'validation: {len(v_specs)} runs per gain set in {v_wall:.1f} s; tuned passes '
          f"{tuned_pass}/{len(v_specs)}, the paper's {paper_pass}/{len(v_specs)}", flush=True)

    # The parameter file, checked as the nodes would, then run offline as they would.
    written = tuned_nodes(nodes_with_reference, best.candidate, best.terminal_gain_limit)
    params_path = args.out / 'params.yaml'
    write_parameter_file(params_path, written)
    params_path.write_text(header(command, source, scenario.arm) + params_path.read_text())
    check_parameter_file(params_path)
    # (with waypoints the file is in trajectory mode: the offline run follows the waypoints,
    # as the node does once they are sent)
    file_scenario, file_settings = offline_run(params_path, reference=waypoints)
    trace = simulate(file_scenario.replace(duration=scenario.duration), file_settings)
    after = trace.t >= cost.settle_time_s
    rms = np.sqrt(np.mean(trace.eps[after] ** 2, axis=0))
    limits = problem.effort_limits
    limited = np.isfinite(limits)
    peak = float(np.max(np.max(np.abs(trace.tau), axis=0)[limited] / limits[limited])) \
        if limited.any() else math.nan
    file_check = {'worst_rms': float(rms.max()), 'rms_after': rms.tolist(), 'peak_ratio': peak}

    # The rule over the workspace for the M̄ compared.
    path = searching.reference_path(scenario)
    bands = {name: reports.band_of(c.lambda1, c.lambda3, scenario.control_period)
             for name, (c, _) in sets.items()}
    m_bars = {name: list(c.m_bar) for name, (c, _) in sets.items()}
    rule = reports.workspace_rule(arm, m_bars, path, problem.shape, bands,
                                  samples=args.rule_samples, seed=args.seed,
                                  joint_ranges_of=['tuned', "paper's"])
    figures = {
        'rule': reports.rule_figure(rule, arm.joint_names, args.out / 'rule.png',
                                    title=f'{scenario.arm}: the M-bar rule').name,
        'perturbations': reports.perturbation_figure(
            {name: {'rms': t['worst_rms'], 'peak': t['peak_ratio']}
             for name, t in validation['sets'].items()}, v_labels, cost.rms_target,
            args.out / 'perturbations.png', title=f'{scenario.arm}: each gain set').name,
        'search': reports.search_figure(
            [e.to_dict() for e in result.history], searching.INFEASIBLE,
            args.out / 'search.png',
            title=f'{scenario.arm}: tuning search, NTSOSM-TDE, budget {budget.name}').name,
    }
    report = {
        'arm': scenario.arm, 'command': command, 'source': source,
        'joint_names': list(arm.joint_names), 'reference': scenario.reference,
        'duration_s': scenario.duration, 'control_period': scenario.control_period,
        'settle_time_s': cost.settle_time_s, 'rms_target': cost.rms_target,
        'budget': budget.to_dict(), 'seed': args.seed, 'engine_workers': engine.workers,
        'scheduler': args.scheduler, 'cost': vars(cost), 'cost_text': cost_text(cost),
        'search_runs': len(specs), 'search_labels': labels,
        'search': result.to_dict(), 'validation': validation, 'rule': rule,
        'gain_sets': {name: {**c.to_dict(), 'terminal_gain_limit': t}
                      for name, (c, t) in sets.items()},
        'file_check': file_check, 'figures': figures,
        'files': {'parameters': str(params_path), 'report': str(args.out / 'report.md'),
                  'json': str(args.out / 'report.json')},
        'holds': bool(tuned_pass == len(v_specs)),
    }
    report['wall_s'] = time.perf_counter() - started
    reports.write_json(args.out / 'report.json', report)
    (args.out / 'report.md').write_text(reports.markdown(report))
    print(f'wrote {params_path}, {args.out / "report.md"}, {args.out / "report.json"} '
          f'({report["wall_s"]:.1f} s)', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
