"""The engine that runs batches of closed-loop runs: in this process, on a local cluster, or
on a real cluster, with the same results whatever the number of workers.

It is Dask distributed (``dask[distributed]`` from PyPI): a pure-Python scheduler whose
``LocalCluster`` needs no set-up (so ``tune`` works out of the box on one machine) and whose
scheduler address is all a real cluster takes (``dask scheduler`` on one host,
``dask worker tcp://HOST:8786`` on the others). Ray would do the same job, but its wheels are
large (hundreds of MB, a C++ core), its start-up takes seconds more and its object store
needs shared memory sized up front; nothing here needs what Ray adds (actors, a GPU
scheduler). See docs/lab.md.

A task is a module-level function and one item (picklable plain data: a scenario, law
settings, a list of :class:`~anat_control.sim.montecarlo.RunSpec`); the work is deterministic
given the item (every run carries its own seed), so the results do not depend on which
worker ran which item, nor on how many workers there were. ``Engine.map`` returns them in item
order.

Workers run one thread each, with numba, OpenMP and BLAS held to one thread (the parallelism
is the workers'), and load the compiled kernels from numba's on-disk cache when they start
(:func:`warm_worker`), so a task does not pay a compilation.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
import contextlib
import logging
import math
import os
import shutil
import time

#: The environment of a local worker: one thread per library (the workers are the
#: parallelism; numba's prange and BLAS would otherwise each take every core).
WORKER_ENVIRONMENT = {'NUMBA_NUM_THREADS': '1', 'OMP_NUM_THREADS': '1',
                      'OPENBLAS_NUM_THREADS': '1', 'MKL_NUM_THREADS': '1'}
SERIAL = 'serial'
CONNECT_TIMEOUT_S = 10  # a scheduler address that does not answer: an error after this (s)


class EngineError(RuntimeError):
    """The cluster cannot be started, or its scheduler cannot be reached; a one-line message."""


def chunks(items: Sequence, size: int) -> list[list]:
    """``items`` cut into consecutive lists of ``size`` (the last may be shorter), in order."""
    if int(size) != size or size < 1:
        raise ValueError(f'chunk size must be an integer >= 1, got {size!r}')
    size = int(size)
    items = list(items)
    return [items[i:i + size] for i in range(0, len(items), size)]


def sync_numba_threads() -> None:
    """Make numba's thread count the environment's, before numba's threads start.

    Dask's nanny sets a worker's ``env`` (:data:`WORKER_ENVIRONMENT`) in the worker process
    after it has imported the task's modules, so numba may have read NUMBA_NUM_THREADS before
    it was there (the CPU count). numba rereads its environment at every compilation and
    refuses a changed thread count once its threads run: a kernel compiled in a worker after
    the first parallel run (a cache miss: a new law, an upgraded package) then failed with
    "Cannot set NUMBA_NUM_THREADS to a different value once the threads have been launched".
    Rereading the environment here, before any kernel runs, makes both agree.
    """
    from numba.core import config
    from numba.np.ufunc import parallel

    if not parallel._is_initialized:  # numba's own guard (private; numba has no public one)
        config.reload_config()


def warm_worker(laws: Sequence[str] | None = None) -> float:
    """Import the simulator and load the compiled kernels of ``laws`` (default: the default
    law) from numba's cache (compiling them if the cache has none), numba on one thread; the
    seconds it took.

    Run on every worker when a cluster starts, so that the first task does not pay for it.
    """
    started = time.perf_counter()
    import numba

    from ..arms import anat3
    from ..laws import LAWS
    from ..sim import montecarlo

    sync_numba_threads()
    # a worker is one process on one core: the compiled loop's threads would oversubscribe it
    numba.set_num_threads(1)
    anat3.warm_up()
    montecarlo.warm_up(list(laws) if laws else [LAWS[0]])
    return time.perf_counter() - started


@contextlib.contextmanager
def _quiet(prefix: str, level: int = logging.ERROR):
    """Loggers named ``prefix*`` at ``level`` for the block, then as they were."""
    loggers = [logging.getLogger(prefix)] + [
        logging.getLogger(name) for name in list(logging.root.manager.loggerDict)
        if name.startswith(prefix + '.')]
    levels = [logger.level for logger in loggers]
    for logger in loggers:
        logger.setLevel(level)
    try:
        yield
    finally:
        for logger, old in zip(loggers, levels, strict=True):
            logger.setLevel(old)


def echo(item):
    """An empty task: what a round trip through the engine costs (bench/bench_lab.py)."""
    return item


class Engine:
    """Where batches run: ``'serial'`` (this process), a local Dask cluster, or a scheduler.

    Parameters
    ----------
    scheduler : str, optional
        None: a local Dask distributed cluster of ``workers`` processes with one thread each,
        started at the first :meth:`map` and stopped by :meth:`close`; ``'serial'``: every
        task in this process, in order (tests, debugging, a profile); ``'tcp://host:port'``
        (or any address Dask takes): the scheduler of a running cluster.
    workers : int, optional
        The local cluster's size (default: the CPU count, as this process may use them).
        Not used with a scheduler address (the cluster has its own).
    warm : bool or list of str
        Load the compiled kernels on every worker when the cluster starts: True (default)
        those of the default law, a list those of the laws named, False none.
    progress : bool
        Show each map's progress (runs done / total, elapsed, an estimate of the rest) on
        stderr with tqdm; the tools turn it off under ``--quiet`` and when stdout or stderr is
        not a terminal (:func:`anat_control.tools.cli.show_progress`).
    log : callable, optional
        Told where the cluster is (workers, dashboard address) when it starts.

    Notes
    -----
    A context manager: ``with Engine() as engine: engine.map(fn, items)``.
    """

    def __init__(self, scheduler: str | None = None, workers: int | None = None,
                 warm: bool | Sequence[str] = True, progress: bool = False,
                 log: Callable[[str], None] | None = None):
        if scheduler is not None and (not isinstance(scheduler, str) or not scheduler):
            raise ValueError(f"scheduler must be None, 'serial' or a Dask scheduler address "
                             f"such as 'tcp://host:8786', got {scheduler!r}")
        if workers is not None and (int(workers) != workers or workers < 1):
            raise ValueError(f'workers must be an integer >= 1, got {workers!r}')
        self.scheduler = scheduler
        self._requested = None if workers is None else int(workers)
        self._warm = warm if isinstance(warm, bool) else list(warm)
        self._cluster = None
        self._client = None
        self.start_time_s = None  # how long starting (and warming) the cluster took
        self.progress = progress
        self._log = log
        self.dashboard: str | None = None  # the Dask dashboard's address, when there is one

    # --- life cycle -----------------------------------------------------------------------

    @property
    def serial(self) -> bool:
        return self.scheduler == SERIAL

    @property
    def local(self) -> bool:
        return self.scheduler is None

    def _default_workers(self) -> int:
        try:
            return len(os.sched_getaffinity(0))
        except AttributeError:  # not Linux
            return os.cpu_count() or 1

    @property
    def workers(self) -> int:
        """The number of workers tasks run on (1 for serial; a remote cluster's current
        count, which starts the connection)."""
        if self.serial:
            return 1
        if self.local:
            return self._requested or self._default_workers()
        return max(1, len(self.client.scheduler_info(n_workers=-1)['workers']))

    @property
    def client(self):
        """The Dask client (the cluster is started or connected to on first use)."""
        if self.serial:
            raise RuntimeError('a serial engine has no Dask client')
        if self._client is None:
            self._start()
        return self._client

    def _start(self) -> None:
        try:
            from distributed import Client, LocalCluster
        except ImportError as error:  # a clear message instead of a bare ImportError
            raise RuntimeError('the Engine needs Dask distributed: pip install '
                               '"dask[distributed]" (or use scheduler="serial")') from error
        started = time.perf_counter()
        try:
            self._connect(Client, LocalCluster)
        except (OSError, TimeoutError) as error:  # TimeoutError: no scheduler at the address
            self.close()
            where = 'start a local Dask cluster' if self.local else \
                f'reach the Dask scheduler at {self.scheduler}'
            reason = ' '.join(str(error).split()) or type(error).__name__
            raise EngineError(f'cannot {where}: {reason}') from None
        self.dashboard = _dashboard_link(self._client)
        if self._log is not None:
            kind = (f'a local Dask cluster of {self.workers} worker(s)' if self.local
                    else f'the Dask scheduler at {self.scheduler}')
            self._log(f'engine: {kind}; ' + (f'dashboard {self.dashboard}' if self.dashboard
                      else 'no dashboard (Dask shows one when bokeh is installed)'))
        if self._warm:
            self._client.run(warm_worker, None if self._warm is True else self._warm)
        self.start_time_s = time.perf_counter() - started

    def _connect(self, Client, LocalCluster) -> None:  # noqa: N803 (the classes, passed in)
        if self.local:
            self._cluster = LocalCluster(
                n_workers=self.workers, threads_per_worker=1, processes=True,
                host='127.0.0.1', silence_logs=logging.ERROR,
                # the scheduler's dashboard (when bokeh is installed) and HTTP endpoints on a
                # free port (not 8787, which another cluster on the machine may hold)
                dashboard_address=None, worker_dashboard_address=None,
                scheduler_kwargs={'dashboard_address': ':0'},
                # set in each worker before it runs a task (not in this process: numba
                # refuses a change of its thread count once its threads run)
                env=dict(WORKER_ENVIRONMENT))
            self._client = Client(self._cluster)
        else:
            self._client = Client(self.scheduler, timeout=CONNECT_TIMEOUT_S)

    def close(self) -> None:
        """Stop the local cluster (or disconnect from the scheduler); a later map restarts."""
        client, cluster = self._client, self._cluster
        self._client = self._cluster = None
        if client is not None:
            client.close()
        if cluster is not None:
            with _quiet('distributed'):  # the cluster logs its shutdown at INFO
                cluster.close()

    def __enter__(self) -> Engine:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):  # a forgotten close() must not leave worker processes behind
        with contextlib.suppress(Exception):  # at interpreter exit: nothing to report to
            self.close()

    # --- work -----------------------------------------------------------------------------

    def map(self, fn: Callable, items: Sequence, sizes: Sequence[int] | None = None,
            label: str = 'runs') -> list:
        """``fn(item)`` for each item, the results in item order.

        ``fn`` must be a module-level function (it is pickled by name for the workers). An
        exception in a task is raised here (the first in item order, for serial). ``sizes``:
        how many runs each item holds, for the progress bar (default 1 each), counted as
        ``label``.
        """
        items = list(items)
        if not items:
            return []
        sizes = [1] * len(items) if sizes is None else list(sizes)
        bar = self._progress_bar(sum(sizes), label)
        try:
            if self.serial:
                results = []
                for item, size in zip(items, sizes, strict=True):
                    results.append(fn(item))
                    bar.update(size)
                return results
            client = self.client
            # pure=False: every item is a task of its own (no hashing of the items, no
            # merging of equal ones); gather returns them in submission order.
            futures = client.map(fn, items, pure=False)
            try:
                if not bar.disable:
                    from distributed import as_completed

                    size_of = {future.key: size
                               for future, size in zip(futures, sizes, strict=True)}
                    for future in as_completed(futures):
                        bar.update(size_of[future.key])
                return client.gather(futures)
            finally:
                del futures
        finally:
            bar.close()

    def _progress_bar(self, total: int, label: str):
        """A tqdm bar on stderr (shown at once, before a cluster starts), or a disabled one."""
        from tqdm import tqdm

        # shutil's width: 80 columns where the terminal reports none (tqdm would draw nothing)
        return tqdm(total=total, unit=label.split()[-1], desc=label, disable=not self.progress,
                    ncols=shutil.get_terminal_size().columns, leave=False)

    def default_chunk(self, count: int, per_worker: int = 4, largest: int = 256) -> int:
        """A chunk size that gives each worker about ``per_worker`` tasks of ``count`` runs
        (balance against per-task overhead), at most ``largest``."""
        if count <= 0:
            return 1
        tasks = max(1, self.workers * per_worker)
        return max(1, min(largest, math.ceil(count / tasks)))

    def run_specs(self, scenario, settings, specs: Sequence, settle_time_s: float = 5.0,
                  chunk_size: int | None = None):
        """:func:`anat_control.sim.montecarlo.run_specs` over the workers, in chunks.

        The result is the same RunMetrics, row for row, as one ``run_specs`` call in this
        process: each run depends only on its spec.
        """
        from ..sim.montecarlo import RunMetrics, run_specs

        specs = list(specs)
        if not specs or self.serial and chunk_size is None:
            return run_specs(scenario, settings, specs, settle_time_s)
        size = chunk_size or self.default_chunk(len(specs))
        tasks = [(scenario, settings, part, settle_time_s) for part in chunks(specs, size)]
        return RunMetrics.concatenate(self.map(run_specs_task, tasks,
                                               sizes=[len(task[2]) for task in tasks]))


def _dashboard_link(client) -> str | None:
    """The dashboard's address, if the scheduler serves one (it needs bokeh)."""
    try:
        import bokeh  # noqa: F401 (only whether it is there)
    except ImportError:
        return None
    with contextlib.suppress(Exception):  # an old scheduler without the information
        return client.dashboard_link
    return None


def run_specs_task(task: tuple):
    """One engine task: ``(scenario, settings, specs, settle_time_s)`` through run_specs."""
    from ..sim.montecarlo import run_specs

    scenario, settings, specs, settle_time_s = task
    return run_specs(scenario, settings, specs, settle_time_s)


__all__ = ['Engine', 'EngineError', 'WORKER_ENVIRONMENT', 'chunks', 'echo', 'run_specs_task',
           'sync_numba_threads', 'warm_worker']
