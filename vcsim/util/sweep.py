"""Many independent solves as Dask tasks (``dask.distributed``).

A sweep is a list of task arguments and one pure, module-level function. It runs on a local
multi-process cluster by default, on an existing scheduler when an address is given, or in this
process (``scheduler="inline"``, for small runs and for tests that compare both ways). Results
come back in task order, so a sweep's output does not depend on where it ran.

:func:`map_tasks` runs one sweep. A figure with several dependent stages (solve, then evaluate
the solved patterns at many eye positions) opens one :class:`Sweep` and calls :meth:`Sweep.map`
per stage, so a local cluster starts once; ``shared`` data (the solved patterns) are sent to the
workers once, not once per task.

Every task runs with BLAS and OpenMP held to one thread (:func:`one_thread`), the limit a Dask
worker process starts with, so that a task gives the same bits inline, on a local cluster of any
size and on any worker: LAPACK's rounding depends on its thread count (e.g. the conditioning
figure's ``eigvalsh``). The operator and the fast solver use no BLAS at all, and their threaded
row blocks are independent rows, so they are bit-identical for any thread count anyway.
"""

from __future__ import annotations

import logging
import os
import signal
from collections.abc import Callable, Sequence
from functools import partial

from threadpoolctl import threadpool_limits

from vcsim.errors import VcsimError
from vcsim.util.progress import progress_bar

INLINE = "inline"


def one_thread(func: Callable, *args):
    """``func(*args)`` with BLAS and OpenMP limited to one thread, as in a Dask worker process.

    ``LocalCluster`` (and ``dask worker``) start workers with ``OMP_NUM_THREADS``,
    ``MKL_NUM_THREADS`` and ``OPENBLAS_NUM_THREADS`` set to 1; this gives the inline path and any
    worker started otherwise the same limit. The limit is per process: a worker running several
    tasks at once in threads may lift it when one of them ends (ours run one task at a time).
    """
    with threadpool_limits(limits=1):
        return func(*args)


class Sweep:
    """A place to run task sweeps: ``with Sweep(scheduler) as sweep: sweep.map(func, items)``.

    scheduler : ``None`` starts a local cluster on entry (one single-threaded worker process per
        core, at most ``max_tasks`` when given); ``"inline"`` runs here without Dask; anything
        else is the address of a running ``dask.distributed`` scheduler, e.g. ``tcp://10.0.0.5:8786``.
    workers : local-cluster size (default: CPU count).
    """

    def __init__(self, scheduler: str | None = None, *, workers: int | None = None,
                 max_tasks: int | None = None, progress: bool = True):
        self.scheduler, self.progress = scheduler, progress
        self.workers = max(1, min(workers or os.cpu_count() or 1, max_tasks or 1 << 30))
        self.client = self.cluster = None

    def __enter__(self) -> "Sweep":
        if self.scheduler == INLINE:
            return self
        from dask.distributed import Client, LocalCluster
        if self.scheduler is None:
            # Workers start with Ctrl-C ignored (inherited): a terminal's SIGINT reaches the whole
            # process group, and only this process should answer it, in one line, closing them. The
            # semaphores a Ctrl-C leaves behind in Dask's start-up are freed by multiprocessing's
            # resource tracker (a child started here, with this environment), which would say so
            # in a warning after that line: its own UserWarnings are not printed.
            quiet = "ignore::UserWarning:multiprocessing.resource_tracker"
            if quiet not in os.environ.get("PYTHONWARNINGS", ""):
                os.environ["PYTHONWARNINGS"] = ",".join(filter(None, [os.environ.get("PYTHONWARNINGS"), quiet]))
            previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
            try:
                self.cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1, processes=True,
                                            dashboard_address=None, silence_logs=logging.CRITICAL)
            finally:
                signal.signal(signal.SIGINT, previous)
            self.client = Client(self.cluster)
        else:
            try:
                self.client = Client(self.scheduler, timeout="10s")
            except (OSError, TimeoutError, ValueError) as exc:
                message = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
                raise VcsimError(f"cannot reach Dask scheduler {self.scheduler}: {message}") from None
        return self

    def __exit__(self, *exc_info) -> None:
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()
        self.client = self.cluster = None

    def map(self, func: Callable, items: Sequence, *, shared=None, desc: str = "sweep") -> list:
        """``[func(item) for item in items]`` (``func(item, shared)`` when ``shared`` is given), in order."""
        items = list(items)
        extra = () if shared is None else (shared,)
        bar = progress_bar(len(items), desc, enabled=self.progress)
        try:
            if self.client is None or not items:
                results = []
                for item in items:
                    results.append(one_thread(func, item, *extra))
                    bar.update()
                return results
            from dask.distributed import as_completed
            if extra:
                extra = (self.client.scatter([shared], broadcast=True)[0],)    # one object, not its parts
            futures = self.client.map(partial(one_thread, func), items, *[[e] * len(items) for e in extra],
                                      pure=False)
            for _ in as_completed(futures):
                bar.update()
            return self.client.gather(futures)
        finally:
            bar.close()


def map_tasks(func: Callable, items: Sequence, *, scheduler: str | None = None, workers: int | None = None,
              desc: str = "sweep", progress: bool = True, shared=None) -> list:
    """``[func(item) for item in items]``, run as Dask tasks (see :class:`Sweep` for ``scheduler``).

    Parameters
    ----------
    func : a picklable (module-level) function of one argument (two with ``shared``).
    items : the task arguments.
    scheduler : ``None`` (a local cluster of at most ``len(items)`` workers), ``"inline"``, or an address.
    workers : local-cluster size (default: CPU count).
    shared : optional data every task needs, sent to each worker once: ``func(item, shared)``.
    """
    items = list(items)
    if not items:
        return []
    with Sweep(scheduler, workers=workers, max_tasks=len(items), progress=progress) as sweep:
        return sweep.map(func, items, shared=shared, desc=desc)
