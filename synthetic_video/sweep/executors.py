"""Where the runs execute: serially, in a local process pool, or on a Dask cluster.

All three call the same task on the same :class:`~synthetic_video.sweep.grid.RunSpec`\\ s; a
run's result depends only on its spec (its own seed), so the rows are identical whichever
executor produced them, in whatever order they finish. Results come back to the calling
process, which alone writes ``runs.csv``.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any

Task = Callable[[Any], dict[str, Any]]
OnResult = Callable[[dict[str, Any]], None]


def run_serial(task: Task, specs: Sequence[Any], *, on_result: OnResult) -> None:
    """Run the tasks one after another in this process."""
    for spec in specs:
        on_result(task(spec))


def _share_cores(threads: int) -> None:
    """Worker initializer: cap numba's thread pool (the batch integrator's ``prange``) so that
    ``workers x threads`` does not oversubscribe the cores. Results do not depend on it."""
    try:
        import numba
    except ImportError:  # pragma: no cover - numba is a dependency
        return
    numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))


def run_process_pool(task: Task, specs: Sequence[Any], *, workers: int, on_result: OnResult) -> None:
    """Run the tasks on ``workers`` local processes (``spawn`` start method).

    At most ``workers`` tasks are in flight, so an interruption loses at most that many runs.
    Each worker gets ``cores // workers`` numba threads. ``task`` must be importable by name
    (a module-level function).
    """
    ctx = multiprocessing.get_context("spawn")
    pending = list(specs)[::-1]
    threads = max(1, (os.cpu_count() or 1) // workers)
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_share_cores,
                             initargs=(threads,)) as pool:
        running = set()
        try:
            while pending or running:
                while pending and len(running) < workers:
                    running.add(pool.submit(task, pending.pop()))
                done, running = wait(running, return_when=FIRST_COMPLETED)
                for fut in done:
                    on_result(fut.result())
        except BaseException:
            for fut in running:
                fut.cancel()
            pool.shutdown(wait=False, cancel_futures=True)
            raise


def run_dask(task: Task, specs: Sequence[Any], *, scheduler: str, on_result: OnResult) -> None:
    """Submit the tasks to the Dask distributed scheduler at ``scheduler`` (e.g. ``tcp://h:8786``).

    Dask is imported only here (the optional ``dask`` extra).
    """
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise ValueError("--dask-scheduler needs dask[distributed]: pip install 'disctrack[dask]'") from None
    try:
        client = Client(scheduler, timeout=10)
    except (OSError, TimeoutError) as exc:
        raise ValueError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
    try:
        futures = client.map(task, list(specs), pure=False)
        try:
            for fut in as_completed(futures):
                on_result(fut.result())
        except BaseException:
            client.cancel(futures)
            raise
    finally:
        client.close()


def run_tasks(task: Task, specs: Sequence[Any], *, workers: int = 1, scheduler: str | None = None,
              on_result: OnResult) -> None:
    """Run every spec through ``task`` and hand each row to ``on_result`` as it completes.

    Parameters
    ----------
    task : callable
        ``spec -> row``.
    specs : sequence
    workers : int
        Local processes (1: serial, in this process). Ignored with ``scheduler``.
    scheduler : str, optional
        Dask scheduler address; when given the tasks go to that cluster.
    on_result : callable
        Called in this process with each finished row.
    """
    if scheduler:
        run_dask(task, specs, scheduler=scheduler, on_result=on_result)
    elif workers <= 1 or len(specs) <= 1:
        run_serial(task, specs, on_result=on_result)
    else:
        run_process_pool(task, specs, workers=min(int(workers), len(specs)), on_result=on_result)
