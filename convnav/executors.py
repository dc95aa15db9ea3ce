"""Running independent units of work in this process, a process pool or on a Dask cluster.

``map_units(fn, units, ...)`` yields (unit, fn(unit)) as each finishes, in completion order.
``fn`` must be a module-level function and units picklable (spawned workers import them);
results are identical whichever executor runs them, because each unit carries its own
seed. A pool's workers end themselves when the process that started them is gone
(``_watch_parent``): a parent killed alone (SIGTERM, SIGKILL) used to leave them idle,
each holding its problems' memory (4.3 GB apiece for T-OPT on topobathy), until killed.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from typing import Any, TypeVar

from convnav.errors import InvalidParameterError

U = TypeVar("U")
EXECUTORS = ("process", "dask")
PARENT_POLL_S = 1.0  # how often a pool worker checks that its parent is alive


def _watch_parent(parent: int) -> None:
    """A pool worker's initializer: a daemon thread that ends this process (exit status
    1) once its parent process ``parent`` is gone, i.e. it has been given another one."""

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(PARENT_POLL_S)
        os._exit(1)

    threading.Thread(target=watch, name="convnav-parent-watch", daemon=True).start()


def map_units(fn: Callable[[U], Any], units: Sequence[U], *, jobs: int = 1,
              executor: str = "process", scheduler: str | None = None,
              key: Callable[[U], str] = str) -> Iterable[tuple[U, Any]]:
    """Yield (unit, fn(unit)): in this process (jobs = 1), a spawn process pool of ``jobs``
    workers, or on the Dask cluster at ``scheduler`` (``key`` names each task there)."""
    if executor not in EXECUTORS:
        raise InvalidParameterError(f"executor: must be 'process' or 'dask', got {executor!r}")
    if executor == "dask":
        if not scheduler:
            raise InvalidParameterError("scheduler: --executor dask needs --scheduler ADDRESS")
        return _dask_map(fn, units, scheduler, key)
    return _pool_map(fn, units, jobs)


def _pool_map(fn: Callable[[U], Any], units: Sequence[U],
              jobs: int) -> Iterable[tuple[U, Any]]:
    if jobs == 1:
        for u in units:
            yield u, fn(u)
        return
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    ctx = mp.get_context("spawn")
    with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_watch_parent,
                             initargs=(os.getpid(),)) as pool:
        futures = {pool.submit(fn, u): u for u in units}
        for fut in as_completed(futures):
            yield futures[fut], fut.result()


def _dask_map(fn: Callable[[U], Any], units: Sequence[U], scheduler: str,
              key: Callable[[U], str]) -> Iterable[tuple[U, Any]]:
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise InvalidParameterError(
            "executor: dask is not installed (pip install 'convnav[cluster]')") from None
    try:
        client = Client(scheduler, timeout=30)
    except (OSError, TimeoutError, ValueError) as exc:
        raise InvalidParameterError(f"scheduler: cannot connect to {scheduler}: {exc}") from None
    try:
        futures = {client.submit(fn, u, pure=False, key=key(u)): u for u in units}
        for fut in as_completed(list(futures)):
            yield futures[fut], fut.result()
    finally:
        client.close()
