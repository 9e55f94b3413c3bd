"""bench/bench_core.py --quick runs and writes well-formed JSON (no timing is asserted)."""
import json
import math
from pathlib import Path
import subprocess
import sys

import pytest

pytestmark = [pytest.mark.unit, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[1]
FIGURE_KEYS = {'unit', 'median', 'p10', 'p90', 'repeats', 'target', 'better', 'pass'}


def test_bench_core_quick(tmp_path):
    out = tmp_path / 'core.json'
    run = subprocess.run([sys.executable, str(ROOT / 'bench' / 'bench_core.py'), '--quick',
                          '--out', str(out)], cwd=ROOT, capture_output=True, text=True,
                         timeout=300)
    assert run.returncode == 0, run.stderr
    assert 'law_update_us.ntsosm' in run.stdout  # the table was printed
    result = json.loads(out.read_text())

    assert {'date', 'machine', 'config', 'checks', 'figures', 'all_pass'} <= set(result)
    assert result['quick'] is True
    machine = result['machine']
    for key in ('platform', 'cpu_count', 'python', 'numpy', 'numba', 'numba_threads'):
        assert machine[key], key
    assert machine['numba_threads'] >= 1

    figures = result['figures']
    expected = {f'law_update_us.{law}' for law in ('ntsosm', 'smc', 'tdc', 'numpy_ntsosm')}
    expected |= {'law_update_ratio.numpy_over_tdelaw', 'sim_speed.paper', 'sim_speed.robust'}
    assert expected <= set(figures)
    batch = [name for name in figures if name.startswith('batch_speed.B')]
    assert batch
    for name, entry in figures.items():
        assert set(entry) >= FIGURE_KEYS, name
        for stat in ('median', 'p10', 'p90'):
            value = entry[stat]
            assert isinstance(value, float) and math.isfinite(value) and value > 0, (name, stat)
        assert entry['p10'] <= entry['median'] <= entry['p90'], name
        if entry['target'] is None:
            assert entry['pass'] is None, name
        else:
            assert entry['target'] > 0 and isinstance(entry['pass'], bool), name
    for name in expected - {'law_update_us.numpy_ntsosm', 'law_update_ratio.numpy_over_tdelaw'}:
        assert figures[name]['target'] is not None, name
    assert isinstance(result['all_pass'], bool)

    # The numpy reference was validated against TdeLaw inside the run.
    assert result['checks']['law']['numpy_vs_tdelaw_max_abs_nm'] <= 1e-9
