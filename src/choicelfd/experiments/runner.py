"""Run independent, seeded tasks in order: one process, joblib workers, or a Dask cluster.

Every task carries its own seed, so its result does not depend on which worker ran it, nor on how
many workers there were: ``jobs=1``, ``jobs=8`` and a Dask cluster give the same list.
"""

from __future__ import annotations

import logging
import os
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any, TypeVar

from choicelfd._extras import available, install_hint, require

__all__ = ["BACKENDS", "PROGRESS_INTERVAL", "progress_bar", "resolve_jobs", "run_tasks"]

logger = logging.getLogger(__name__)

T = TypeVar("T")
R = TypeVar("R")

#: The accepted values of ``backend``.
BACKENDS: tuple[str, ...] = ("loky", "dask")

#: Seconds between two progress lines when no bar can be drawn.
PROGRESS_INTERVAL: float = 20.0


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
    more time waking its threads than computing (measured: docs/performance.md). Parallelism
    comes from running tasks side by side instead.
    """
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        return fn(task)


class _NoProgress:
    """A progress report that says nothing."""

    def update(self, n: int = 1) -> None:
        """Count ``n`` more tasks done."""

    def close(self) -> None:
        """End the report."""

    def __enter__(self) -> _NoProgress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class _LineProgress(_NoProgress):
    """Progress as a plain line on standard error, at most every ``interval`` seconds.

    Used where a bar cannot be drawn: without tqdm, or when standard error is not a terminal
    (a log file, a CI job).
    """

    def __init__(self, total: int, desc: str, interval: float | None = None) -> None:
        self.total, self.desc = total, desc or "progress"
        self.interval = PROGRESS_INTERVAL if interval is None else interval
        self.done = 0
        self._start = self._last = time.monotonic()
        self._emit(self._start)

    def update(self, n: int = 1) -> None:
        """Count ``n`` more tasks done; write a line when ``interval`` has passed or at the end."""
        self.done += n
        now = time.monotonic()
        if now - self._last >= self.interval or self.done >= self.total:
            self._emit(now)

    def _emit(self, now: float) -> None:
        self._last = now
        elapsed = now - self._start
        line = f"{self.desc}: {self.done}/{self.total} done, {_duration(elapsed)} elapsed"
        if 0 < self.done < self.total:
            line += f", about {_duration(elapsed * (self.total - self.done) / self.done)} left"
        print(line, file=sys.stderr, flush=True)


def _duration(seconds: float) -> str:
    seconds = round(seconds)
    if seconds < 60:
        return f"{seconds} s"
    minutes, seconds = divmod(seconds, 60)
    if minutes < 60:
        return f"{minutes} min {seconds:02d} s"
    hours, minutes = divmod(minutes, 60)
    return f"{hours} h {minutes:02d} min"


def progress_bar(total: int, desc: str = "", progress: bool | None = None) -> Any:
    """A progress report over ``total`` tasks: ``update()`` per task, usable as a context manager.

    Parameters
    ----------
    total : int
        Tasks to be done.
    desc : str
        What is running, the start of every line.
    progress : bool or None, default None
        ``False``: none. ``True``: a tqdm bar when tqdm is installed and standard error is a
        terminal, else a line on standard error every :data:`PROGRESS_INTERVAL` seconds.
        ``None``: the same, but only when standard error is a terminal.
    """
    if progress is False:
        return _NoProgress()
    tty = sys.stderr.isatty()
    if progress is None and not tty:
        return _NoProgress()
    if tty:
        try:
            from tqdm.auto import tqdm
        except ImportError:
            pass
        else:
            return tqdm(total=total, desc=desc, leave=False, unit="task")
    return _LineProgress(total, desc)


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
        Report progress on standard error (see :func:`progress_bar`); ``None`` reports only
        when standard error is a terminal.
    desc : str
        Label of the progress report.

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
    if backend == "loky" and n_jobs > 1 and len(tasks) > 1 and not available("joblib"):
        logger.warning(
            "joblib is not installed (%s): running the %d tasks in this process",
            install_hint("joblib"),
            len(tasks),
        )
        n_jobs = 1
    with progress_bar(len(tasks), desc, progress) as bar:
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
    require("distributed", "backend='dask'")
    from distributed import Client

    logger.info("submitting %d tasks to the Dask scheduler at %s", len(tasks), scheduler)
    with Client(scheduler, set_as_default=False) as client:
        futures = [client.submit(_single_threaded, fn, t, pure=False) for t in tasks]
        out = []
        for future in futures:  # in order; the cluster runs them all meanwhile
            out.append(future.result())
            bar.update()
        return out
