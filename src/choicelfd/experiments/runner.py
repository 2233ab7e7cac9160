"""Run independent, seeded tasks in order: one process, joblib workers, or a Dask cluster.

Every task carries its own seed, so its result does not depend on which worker ran it, nor on how
many workers there were: ``jobs=1``, ``jobs=8`` and a Dask cluster give the same list.
"""

from __future__ import annotations

import logging
import os
import sys
from collections.abc import Callable, Iterator, Sequence
from typing import Any, TypeVar

__all__ = ["BACKENDS", "resolve_jobs", "run_tasks"]

logger = logging.getLogger(__name__)

T = TypeVar("T")
R = TypeVar("R")

#: The accepted values of ``backend``.
BACKENDS: tuple[str, ...] = ("loky", "dask")


def resolve_jobs(jobs: int | None) -> int:
    """The number of worker processes ``jobs`` asks for: ``None`` or ``-1`` means every core."""
    if jobs is None or jobs == -1:
        return max(os.cpu_count() or 1, 1)
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs must be a positive int, or -1 for every core; got {jobs!r}")
    return jobs


def _single_threaded(fn: Callable[[T], R], task: T) -> R:
    """Run ``fn(task)`` with one BLAS thread.

    The policy fits many tiny (2 x 2) linear-algebra problems; a multi-threaded BLAS spends far
    more time waking its threads than computing, and on a busy machine it was measured 70 times
    slower. Parallelism comes from running tasks side by side instead.
    """
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        return fn(task)


def _progress(total: int, desc: str, progress: bool | None) -> Any:
    from tqdm.auto import tqdm

    enabled = sys.stderr.isatty() if progress is None else progress
    return tqdm(total=total, desc=desc, disable=not enabled, leave=False, unit="task")


def run_tasks(
    fn: Callable[[T], R],
    tasks: Sequence[T],
    *,
    jobs: int | None = 1,
    backend: str = "loky",
    scheduler: str | None = None,
    progress: bool | None = None,
    desc: str = "",
) -> list[R]:
    """Apply ``fn`` to every task and return the results in the tasks' order.

    Parameters
    ----------
    fn : callable
        A module-level function (it is pickled to the workers).
    tasks : sequence
        Its arguments, one per call; each should hold its own seed.
    jobs : int or None, default 1
        Worker processes for the ``"loky"`` backend (``-1`` or ``None``: every core). ``1`` runs
        in this process.
    backend : {"loky", "dask"}, default "loky"
        ``"loky"`` uses joblib's process pool; ``"dask"`` submits the tasks to the Dask
        scheduler at ``scheduler``.
    scheduler : str, optional
        Address of a Dask scheduler (``"tcp://host:8786"``); required with ``backend="dask"``.
    progress : bool or None, default None
        Show a progress bar; ``None`` shows it when standard error is a terminal.
    desc : str
        Label of the progress bar.

    Returns
    -------
    list
        ``[fn(t) for t in tasks]``.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}; got {backend!r}")
    if backend == "dask" and not scheduler:
        raise ValueError("backend='dask' needs scheduler=ADDRESS (e.g. 'tcp://127.0.0.1:8786')")
    n_jobs = resolve_jobs(jobs)
    tasks = list(tasks)
    with _progress(len(tasks), desc, progress) as bar:
        if backend == "dask":
            return _run_dask(fn, tasks, str(scheduler), bar)
        if n_jobs == 1 or len(tasks) <= 1:
            out = []
            for t in tasks:
                out.append(_single_threaded(fn, t))
                bar.update()
            return out
        from joblib import Parallel, delayed

        parallel = Parallel(n_jobs=min(n_jobs, len(tasks)), return_as="generator")
        results: Iterator[R] = parallel(delayed(_single_threaded)(fn, t) for t in tasks)
        out = []
        for r in results:
            out.append(r)
            bar.update()
        return out


def _run_dask(fn: Callable[[T], R], tasks: list[T], scheduler: str, bar: Any) -> list[R]:
    try:
        from distributed import Client
    except ImportError as exc:  # pragma: no cover - only without the extra
        raise ImportError("backend='dask' needs dask: pip install 'choicelfd[dask]'") from exc
    logger.info("submitting %d tasks to the Dask scheduler at %s", len(tasks), scheduler)
    with Client(scheduler, set_as_default=False) as client:
        futures = [client.submit(_single_threaded, fn, t, pure=False) for t in tasks]
        out = []
        for future in futures:  # in order; the cluster runs them all meanwhile
            out.append(future.result())
            bar.update()
        return out
