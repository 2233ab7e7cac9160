"""Opening a console on a session file: the file, its domain's task, then the console.

:func:`open_console` is what ``choicelfd teach`` does before it serves the page; the server does
it in two halves (:func:`open_store`, then :func:`console_for`), so that the page is served while
the console is built.
"""

from __future__ import annotations

import os

from choicelfd.tasks.base import Task
from choicelfd.web._files import SessionError
from choicelfd.web._tasks import DOMAINS, domain_task
from choicelfd.web.console import TeachingConsole
from choicelfd.web.session import SessionStore, resolve_domain

__all__ = ["console_for", "open_console", "open_store"]


def open_console(
    session: str | os.PathLike[str],
    *,
    domain: str | None = None,
    task: Task | None = None,
    seed: int | None = None,
) -> TeachingConsole:
    """The console of a session file: resumed in its own domain, or created for ``domain``.

    A new session is the obstacle domain's unless ``domain`` names another of
    :data:`~choicelfd.web._tasks.DOMAINS`, or ``task`` is a :class:`~choicelfd.tasks.Task` of your
    own (the session's domain is ``task.name``). The domain's task is built before the file is
    created, so a missing extra leaves no file behind. Close the console (it closes its
    environment, and stores a trial left running as interrupted), then its ``store``.

    Raises
    ------
    SessionError
        If the file holds a session of another domain, or of a task the command line does not
        know, or cannot be used (see :class:`~choicelfd.web.session.SessionStore`).
    ValueError
        For an unknown ``domain``.
    choicelfd._extras.MissingExtraError
        When the domain's simulator is not installed.
    """
    store, chosen = open_store(session, domain=domain, task=task, seed=seed)
    try:
        return console_for(store, chosen)
    except BaseException:
        store.close()
        raise


def open_store(
    session: str | os.PathLike[str],
    *,
    domain: str | None = None,
    task: Task | None = None,
    seed: int | None = None,
) -> tuple[SessionStore, Task]:
    """The first half of :func:`open_console`: the session file opened, and its task.

    Everything that can refuse a session is checked here; :func:`console_for` then builds the
    console (its environment, its learner).
    """
    if task is not None:
        if not isinstance(task, Task):
            raise TypeError(f"task must be a choicelfd.tasks.Task; got {type(task).__name__}")
        if domain is not None and domain != task.name:
            raise ValueError(f"domain {domain!r} is not the task's name {task.name!r}")
        domain = task.name
    elif domain is not None and domain not in DOMAINS:
        raise ValueError(
            f"unknown domain {domain!r}; expected one of {', '.join(repr(d) for d in DOMAINS)}"
        )
    chosen = resolve_domain(session, domain)
    if task is None and chosen not in DOMAINS:
        raise SessionError(
            f"session file {session} was taught on the task {chosen!r}, which choicelfd teach "
            "does not know; serve it from Python with that task: "
            "choicelfd.web.app.serve(path, task=task)"
        )
    if task is None:
        task = domain_task(chosen)
    store = SessionStore(session, task=task, seed=seed)
    if chosen == "obstacle" and store.env_kwargs:
        task = domain_task(chosen, store.env_kwargs)  # the session's own obstacle environment
    return store, task


def console_for(store: SessionStore, task: Task) -> TeachingConsole:
    """The console over an open session ``store`` (see :func:`open_store`)."""
    return TeachingConsole(store, task)
