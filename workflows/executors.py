"""Executors for campaign jobs: any ``concurrent.futures.Executor`` will do.

- ``local``: a ``ProcessPoolExecutor`` of spawned processes (no LAMMPS, MPI or numba state
  inherited through fork);
- ``dask``: ``dask.distributed``'s ``Client.get_executor()``, on a ``LocalCluster`` or, with
  ``address``, on a running scheduler whose workers the user started (``dask worker ADDRESS``,
  or dask-jobqueue on a batch system: docs/workflows.md).

Each job runs in a process of its own under its worker (workflows.jobs), and LAMMPS with more
than one rank is launched by the job itself through the MPICH wheel's mpiexec (``ranks``), so
an executor only has to run Python callables somewhere that sees the campaign folder. (The
former ``mpi`` executor, mpi4py.futures, was removed: see docs/workflows.md.)
"""
from __future__ import annotations

import concurrent.futures as cf
import multiprocessing

EXECUTORS = ("local", "dask")


def make_executor(kind: str, workers: int, *, address: str | None = None):
    """A ``concurrent.futures.Executor`` and a closer. ``dask`` is imported lazily."""
    if kind not in EXECUTORS:
        raise ValueError(f"--executor {kind!r} is not a valid option. Please choose one of " + ", ".join(EXECUTORS))
    if not isinstance(workers, int) or workers < 1:
        raise ValueError(f"--workers = {workers!r} is not allowed: expected a positive integer")
    if kind == "local":
        if address:
            raise ValueError("--scheduler is only used by --executor dask")
        ex = cf.ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))
        return ex, lambda: ex.shutdown(wait=True, cancel_futures=True)
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise RuntimeError("--executor dask needs dask.distributed: pip install 'dask[distributed]'") from None
    if address:
        client, cluster = Client(address, timeout=30), None
    else:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
        client = Client(cluster)

    def close():
        client.close()
        if cluster is not None:
            cluster.close()
    return client.get_executor(pure=False), close


def is_pool_broken(exc: BaseException) -> bool:
    """The executor lost a worker process (its pool must be rebuilt)."""
    return isinstance(exc, cf.process.BrokenProcessPool) or type(exc).__name__ in ("KilledWorker", "CommClosedError")
