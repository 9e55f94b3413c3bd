"""The Engine: the same results in this process, on 2 local Dask workers and through a
scheduler address; order kept; errors raised; chunks."""
import numpy as np
import pytest

from anat_control.laws import LawSettings
from anat_control.sim.montecarlo import RunMetrics, monte_carlo_set, run_specs
from anat_control.sim.scenario import get_scenario
from anat_control.tuning.engine import Engine, chunks, echo, run_specs_task

pytestmark = [pytest.mark.unit, pytest.mark.slow]

SETTLE = 1.0


@pytest.fixture(scope='module')
def cluster():
    """One local cluster of 2 worker processes for the module (start-up is the slow part)."""
    with Engine(workers=2) as engine:
        assert engine.client is not None  # started now, once
        yield engine


@pytest.fixture(scope='module')
def task_list():
    scenario = get_scenario('paper', duration=2.0)
    return scenario, LawSettings(), monte_carlo_set(30, seed=9)


def _equal(a: RunMetrics, b: RunMetrics) -> bool:
    return all(np.array_equal(getattr(a, name), getattr(b, name))
               for name in (*RunMetrics.ARRAYS, 'finite'))


def test_serial_and_two_workers_give_identical_results(cluster, task_list):
    scenario, settings, specs = task_list
    serial = Engine('serial')
    in_process = run_specs(scenario, settings, specs, settle_time_s=SETTLE)
    assert cluster.workers == 2 and serial.workers == 1
    for engine, size in ((serial, None), (serial, 7), (cluster, 4), (cluster, 11)):
        result = engine.run_specs(scenario, settings, specs, SETTLE, chunk_size=size)
        assert _equal(result, in_process), (engine.scheduler, size)
    assert in_process.finite.all() and len(set(in_process.rms_after[:, 0])) == 30


def test_both_workers_take_tasks_and_order_is_kept(cluster):
    items = list(range(40))
    assert cluster.map(echo, items) == items
    assert cluster.map(echo, []) == []
    workers = cluster.client.run(lambda: 1)
    assert len(workers) == 2


def test_a_scheduler_address_reaches_the_same_cluster(cluster, task_list):
    scenario, settings, specs = task_list
    address = cluster.client.scheduler.address
    with Engine(address) as remote:
        assert remote.workers == 2
        tasks = [(scenario, settings, part, SETTLE) for part in chunks(specs[:8], 3)]
        remote_parts = remote.map(run_specs_task, tasks)
    local = run_specs(scenario, settings, specs[:8], settle_time_s=SETTLE)
    assert _equal(RunMetrics.concatenate(remote_parts), local)


def test_an_error_in_a_task_is_raised_by_map(cluster, task_list):
    scenario, settings, specs = task_list
    bad = [(scenario, settings, specs[:1], SETTLE), (scenario, settings, specs[:1], 99.0)]
    for engine in (Engine('serial'), cluster):
        with pytest.raises(ValueError, match='settle_time_s'):
            engine.map(run_specs_task, bad)


def test_chunks_and_bad_arguments():
    assert chunks(list(range(7)), 3) == [[0, 1, 2], [3, 4, 5], [6]]
    assert chunks([], 4) == []
    for size in (0, 1.5):
        with pytest.raises(ValueError, match='chunk size'):
            chunks([1], size)
    with pytest.raises(ValueError, match='workers'):
        Engine(workers=0)
    with pytest.raises(ValueError, match='scheduler'):
        Engine('')
    with pytest.raises(RuntimeError, match='serial'):
        assert Engine('serial').client is None
    assert Engine(workers=3).default_chunk(1000) == 84


# A worker process as Dask's nanny makes it: numba imported (by the task's modules) before the
# nanny's env sets NUMBA_NUM_THREADS=1; then the first parallel run starts numba's threads and
# a later kernel compiles (a cache miss). Seen with `robustness --budget full` after an edit
# of the simulator: the worker's warm-up failed with numba's "Cannot set NUMBA_NUM_THREADS".
NANNY_ORDER = r'''
import os, sys
os.environ['NUMBA_NUM_THREADS'] = '2'   # what numba reads at import (the CPU count)
import numba
os.environ['NUMBA_NUM_THREADS'] = '1'   # the nanny's env, set afterwards
if sys.argv[1] == 'sync':
    from anat_control.tuning.engine import sync_numba_threads
    sync_numba_threads()
numba.set_num_threads(1)                # starts numba's threads


@numba.njit(cache=False)
def compiled_after_the_threads(x):
    return x + 1


print(compiled_after_the_threads(1), numba.config.NUMBA_NUM_THREADS)
'''


@pytest.mark.parametrize('sync', [False, True])
def test_a_kernel_compiled_after_the_threads_start_in_a_worker(sync):
    import subprocess
    import sys
    run = subprocess.run([sys.executable, '-c', NANNY_ORDER, 'sync' if sync else 'none'],
                         capture_output=True, text=True, timeout=120)
    if sync:
        assert run.returncode == 0, run.stderr[-2000:]
        assert run.stdout.split() == ['2', '1']  # compiled, on the environment's one thread
    else:  # numba's refusal, which sync_numba_threads avoids
        assert run.returncode != 0 and 'Cannot set NUMBA_NUM_THREADS' in run.stderr
