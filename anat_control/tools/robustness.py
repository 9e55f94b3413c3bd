"""robustness: maps of tracking and torque smoothness for five laws, against four perturbations.

``robustness --arm anat3 --out DIR`` runs the robustness lab
(:mod:`anat_control.tuning.robustness`): NTSOSM-TDE, SMC-TDE, TDC, STA-TDE and computed
torque with the nominal model (+10 % on every mass and inertia by default) over two maps,
payload × friction and control rate × sensor noise, and writes ``DIR/robustness_<arm>.json``
(every cell) and one heat-map figure per map and metric (RMS |ε| after 5 s and torque TV per
second, worst joint; one panel per law on a shared logarithmic colour scale). The runs go
through the engine: a local Dask cluster by default (``--workers N``), ``--scheduler ADDR``
for a running cluster, ``--scheduler serial`` in this process. Seeded: a rerun gives the
same numbers whatever the number of workers. Results: docs/robustness.md.
"""
from __future__ import annotations

from pathlib import Path
import sys
import time

from ..arms.registry import DEFAULT_ARM, arm_choices_text
from ..tuning.engine import EngineError
from ..tuning.robustness import (
    BUDGETS,
    DEFAULT_MODEL_ERROR,
    LAB_LAWS,
    make_engine,
    robustness_maps,
    summary,
    write_results,
)
from .cli import (
    LOCAL,
    SCHEDULER_HELP,
    ToolParser,
    positive_int,
    say,
    scheduler_argument,
    show_progress,
)


def main(argv=None) -> int:
    parser = ToolParser('robustness', __doc__)
    parser.add_argument('--arm', default=DEFAULT_ARM, help=arm_choices_text())
    parser.add_argument('--out', type=Path, default=Path('out/robustness'),
                        help='directory for robustness_<arm>.json and the figures')
    parser.add_argument('--budget', choices=sorted(BUDGETS), default='small',
                        help='small: 2 values per axis, 10 s runs; full: 6 per axis, 20 s')
    parser.add_argument('--scheduler', type=scheduler_argument, default=LOCAL,
                        help=SCHEDULER_HELP)
    parser.add_argument('--workers', type=positive_int, default=None,
                        help='workers of the local cluster (default: the CPU count)')
    parser.add_argument('--laws', nargs='+', choices=LAB_LAWS, default=list(LAB_LAWS),
                        help='the laws to map')
    parser.add_argument('--model-error', type=float, default=DEFAULT_MODEL_ERROR,
                        help='computed torque model error e (a fraction): every mass and '
                             'inertia x (1 + e)')
    parser.add_argument('--seed', type=int, default=0, help='base seed of the runs')
    parser.add_argument('--quiet', action='store_true',
                        help='no progress bar (none either when stdout is not a terminal)')
    args = parser.parse_args(argv)
    started = time.perf_counter()
    try:
        with make_engine(args.scheduler, args.workers, progress=show_progress(args.quiet),
                         log=None if args.quiet else say) as engine:
            result = robustness_maps(args.arm, args.budget, engine=engine, laws=args.laws,
                                     model_error=args.model_error, seed=args.seed)
    except (ValueError, FileNotFoundError, EngineError) as error:
        parser.error(str(error))
    written = write_results(result, args.out)
    print('\n'.join(summary(result)))
    print(f'{result["runs"]} runs of {result["duration_s"]:g} s on {result["workers"]} '
          f'worker(s) in {time.perf_counter() - started:.1f} s; wrote '
          f'{", ".join(str(p) for p in written.values())}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
