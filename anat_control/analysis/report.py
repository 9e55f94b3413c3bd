"""The metrics table, ``metrics.json`` and the figures of a set of runs (simulated or from bags)."""
from __future__ import annotations

from pathlib import Path

from . import metrics
from .trace import Trace


def report(traces: dict[str, Trace], out: Path, settle_time: float = 5.0,
           extra: dict | None = None, figures: bool = True) -> dict:
    """Metrics table on stdout, ``out/metrics.json`` and (unless ``figures`` is false) the
    figures; returns the metrics."""
    out.mkdir(parents=True, exist_ok=True)
    results = {law: metrics.compute(trace, settle_time=settle_time,
                                    switching_gain=_switching_gain(trace))
               for law, trace in traces.items()}
    print(metrics.format_table(results))
    metrics.write_json(out / 'metrics.json', results, extra=extra)
    if not figures:
        print(f'wrote {out / "metrics.json"} (no figures: --no-figures)')
        return results
    from . import figures as plots  # matplotlib only when figures are wanted

    ntsosm = traces.get('ntsosm')
    gains = None
    if ntsosm is not None:
        g = ntsosm.settings['gains']
        gains = {'lam1': g['lambda1'], 'lam2': g['lambda2'], 'alpha': g['alpha'],
                 'beta': g['beta']}
    extra = extra or {}
    context = ', '.join(part for part in (
        extra.get('arm'), extra.get('scenario') and f'scenario {extra["scenario"]}',
        extra.get('run')) if part)
    paths = plots.write_all(traces, out, gains=gains, context=context)
    print(f'wrote {out / "metrics.json"} and {len(paths)} figures in {out}')
    return results


def _switching_gain(trace: Trace):
    gains = trace.settings.get('gains', {})
    return gains.get('switching_gain') if trace.law == 'ntsosm' else None
