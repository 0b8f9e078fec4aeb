"""Independent tasks on a dask.distributed cluster, or serially, with the same results.

``map_tasks(run_one, jobs)`` runs on a LocalCluster started for the call,
``map_tasks(run_one, jobs, "tcp://head:8786")`` on an existing cluster,
``map_tasks(run_one, jobs, serial=True)`` in this process.

Every task is ``fn(item)`` on its own; results come back in the order of ``items``. The
serial path and the cluster run the same function on the same item, so the results are
bit-identical (tests compare the bytes). What the cluster changes is only where the work
runs:

* ``scheduler=None``: a :class:`distributed.LocalCluster` is started for the call and
  closed after it: worker *processes* (numba kernels hold the GIL between calls), one
  thread each, ``n_workers = min(len(items), cores)``, no dashboard, logs silenced below
  ERROR. It starts in well under a second plus the import of the task's module in each
  worker. With one task or one core there is nothing to share, and the call runs in this
  process instead.
* ``scheduler="tcp://host:port"``: the tasks go to a running cluster. Its workers must see
  the same file system and the same cutforce version (the function travels by reference:
  ``fn`` must be a top-level function of an importable module, the items picklable).
* ``serial=True``: a plain loop in this process, no dask at all.

Memory: workers keep dask's default limit (the machine's memory shared among them). Tasks
should take file names (or small objects) and return small summaries, writing their bulk
output themselves, so that neither the scheduler nor this process holds the arrays.
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Callable, Iterable, Iterator
from typing import TYPE_CHECKING, Any, TypeVar

if TYPE_CHECKING:
    from distributed import Client, LocalCluster

__all__ = ["CONNECT_TIMEOUT", "available_cores", "local_cluster", "map_tasks"]

T = TypeVar("T")
R = TypeVar("R")

#: Seconds to wait for an existing scheduler to answer.
CONNECT_TIMEOUT = 10.0


def available_cores() -> int:
    """Return the number of CPU cores this process may use (at least 1)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)


def local_cluster(n_workers: int) -> LocalCluster:
    """Start the LocalCluster :func:`map_tasks` uses: quick and quiet.

    Parameters
    ----------
    n_workers : int
        Worker processes, one thread each.

    Returns
    -------
    distributed.LocalCluster
        Running; the caller closes it.
    """
    from distributed import LocalCluster  # deferred: dask is only needed for batches

    if n_workers < 1:
        raise ValueError(f"n_workers must be >= 1, got {n_workers}")
    return LocalCluster(
        n_workers=n_workers,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        # no dashboard; the scheduler's remaining HTTP endpoint on a free local port, so
        # that clusters never compete for 8787 (and warn about it)
        scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
        silence_logs=logging.ERROR,
    )


def map_tasks(
    fn: Callable[[T], R],
    items: Iterable[T],
    scheduler: str | Client | None = None,
    *,
    serial: bool = False,
    n_workers: int | None = None,
    return_exceptions: bool = False,
    progress: Callable[[float], None] | None = None,
) -> list[Any]:
    """Run ``fn(item)`` for every item, on a dask cluster or serially (see the module doc).

    Parameters
    ----------
    fn : callable
        A top-level function (picklable by reference), called once per item.
    items : iterable
        Arguments, one per task; picklable.
    scheduler : str or distributed.Client, optional
        Address of a running scheduler, or a connected client (left open). None: start a
        LocalCluster for this call.
    serial : bool
        Run in this process without dask (``scheduler`` must then be None).
    n_workers : int, optional
        Workers of the LocalCluster; default ``min(len(items), available_cores())``.
    return_exceptions : bool
        Put a failed task's exception in its place in the result list instead of raising
        it (the other tasks run to the end).
    progress : callable, optional
        Called with the fraction of tasks done (0..1) after each task, in this process.

    Returns
    -------
    list
        ``[fn(item) for item in items]``, in order (with exceptions in place of failed
        results when ``return_exceptions``).

    Raises
    ------
    Exception
        Without ``return_exceptions``: the exception of the first task that fails (the
        remaining tasks are cancelled).
    OSError
        If the scheduler cannot be reached.
    """
    items = list(items)
    if serial and scheduler is not None:
        raise ValueError("serial=True runs without dask: do not give a scheduler as well")
    if n_workers is not None and n_workers < 1:
        raise ValueError(f"n_workers must be >= 1, got {n_workers}")
    workers = n_workers or min(len(items), available_cores())
    if serial or not items or (scheduler is None and workers <= 1):
        return _serial(fn, items, return_exceptions, progress)
    with _client(scheduler, workers) as client:
        return _on_cluster(client, fn, items, return_exceptions, progress)


def _serial(
    fn: Callable[[T], R],
    items: list[T],
    return_exceptions: bool,
    progress: Callable[[float], None] | None,
) -> list[Any]:
    results: list[Any] = []
    for item in items:
        try:
            results.append(fn(item))
        except Exception as exc:
            if not return_exceptions:
                raise
            results.append(exc)
        if progress is not None:
            progress(len(results) / len(items))
    return results


@contextlib.contextmanager
def _client(scheduler: str | Client | None, n_workers: int) -> Iterator[Client]:
    from distributed import Client

    if isinstance(scheduler, Client):
        yield scheduler
        return
    cluster = local_cluster(n_workers) if scheduler is None else None
    address = cluster.scheduler_address if cluster is not None else str(scheduler)
    try:
        try:
            client = Client(address, timeout=CONNECT_TIMEOUT, set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise OSError(
                f"cannot connect to the dask scheduler at {address}: {_one_line(exc)}"
            ) from None
        with client:
            yield client
    finally:
        if cluster is not None:
            cluster.close()


def _on_cluster(
    client: Client,
    fn: Callable[[T], R],
    items: list[T],
    return_exceptions: bool,
    progress: Callable[[float], None] | None,
) -> list[Any]:
    from distributed import as_completed

    # pure=False: equal items are still separate tasks (and no result is shared)
    futures = client.map(fn, items, pure=False)
    index = {future.key: i for i, future in enumerate(futures)}
    results: list[Any] = [None] * len(items)
    done = 0
    try:
        for future in as_completed(futures, loop=client.loop):
            i = index[future.key]
            try:
                results[i] = future.result()
            except Exception as exc:
                if not return_exceptions:
                    raise
                results[i] = exc
            done += 1
            if progress is not None:
                progress(done / len(items))
    finally:
        client.cancel([f for f in futures if not f.done()])
    return results


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__
