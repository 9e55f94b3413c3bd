"""bench/bench_ros.py --quick runs and writes well-formed JSON (no timing is asserted); it runs
the default executor only (the comparison with the SingleThreadedExecutor is the full run's)."""
import json
import math
from pathlib import Path
import subprocess
import sys

import pytest

pytestmark = [pytest.mark.dds, pytest.mark.slow, pytest.mark.parallel]  # no timing asserted

ROOT = Path(__file__).resolve().parents[1]
FIGURE_KEYS = {'unit', 'median', 'p10', 'p90', 'p99', 'mean', 'min', 'max', 'n', 'target',
               'target_stat', 'better', 'pass', 'role'}
STATS = ('median', 'p10', 'p90', 'p99', 'mean', 'min', 'max')


def test_bench_ros_quick(tmp_path, ros_env):
    out = tmp_path / 'ros.json'
    run = subprocess.run([sys.executable, str(ROOT / 'bench' / 'bench_ros.py'), '--quick',
                          '--out', str(out)], cwd=ROOT, env=ros_env, capture_output=True,
                         text=True, timeout=180)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    assert 'latency_ms.events.1khz' in run.stdout  # the table was printed
    result = json.loads(out.read_text())

    assert {'date', 'machine', 'config', 'checks', 'figures', 'all_pass'} <= set(result)
    assert result['quick'] is True
    for key in ('platform', 'cpu_count', 'python', 'rclpy', 'rmw'):
        assert result['machine'][key], key

    figures = result['figures']
    expected = {'lockstep_speed.bringup', 'lockstep_speed.plant_controller',
                'bag_read_rate.read_bag', 'bag_read_rate.anyreader',
                'processing_us.in_process_no_dds.100hz', 'processing_us.in_process_no_dds.1khz'}
    for executor in ('events',):  # --quick runs the default executor only
        expected.add(f'processing_us.{executor}.100hz')
        for rate in ('100hz', '1khz'):
            expected |= {f'latency_ms.{executor}.{rate}', f'answered_share.{executor}.{rate}',
                         f'processing_us.{executor}.{rate}.probe'}
    assert expected <= set(figures), expected - set(figures)
    targeted = {'processing_us.events.100hz', 'latency_ms.events.1khz',
                'answered_share.events.1khz', 'lockstep_speed.bringup', 'bag_read_rate.read_bag'}
    for name, entry in figures.items():
        assert set(entry) >= FIGURE_KEYS, name
        assert entry['n'] >= 1, name
        for stat in STATS:
            value = entry[stat]
            assert isinstance(value, float) and math.isfinite(value) and value >= 0, (name, stat)
        assert entry['min'] <= entry['p10'] <= entry['median'] <= entry['p99'] <= entry['max']
        assert entry['role'] in ('default', 'comparison'), name
        if entry['target'] is None:
            assert entry['pass'] is None, name
        else:
            assert entry['target'] > 0 and isinstance(entry['pass'], bool), name
            assert entry['target_stat'] in STATS, name
    for name in targeted:
        assert figures[name]['target'] is not None and figures[name]['role'] == 'default', name
    for name, entry in figures.items():
        if name.startswith('answered_share.'):
            assert 0.0 <= entry['mean'] <= 1.0 and entry['sent'] >= 1, name
    assert isinstance(result['all_pass'], bool)
