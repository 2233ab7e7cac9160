"""Former names of the one session store (:mod:`choicelfd.web.session`), kept for old imports.

Sessions of every domain are kept by :class:`~choicelfd.web.session.SessionStore` now.
:class:`TaskSessionStore` is that store as the task consoles used it: a new file needs its domain
and the task's action names, and actions come back as their names.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

from choicelfd.web._layouts import OUTCOMES as TASK_OUTCOMES
from choicelfd.web.session import (
    SESSION_VERSION as TASK_SESSION_VERSION,
)
from choicelfd.web.session import (
    SessionError,
    SessionStore,
    default_session,
    open_session,
    resolve_domain,
    session_domain,
)

__all__ = [
    "TASK_OUTCOMES",
    "TASK_SESSION_VERSION",
    "TaskSessionStore",
    "default_session",
    "open_session",
    "resolve_domain",
    "session_domain",
]


class TaskSessionStore(SessionStore):
    """A :class:`~choicelfd.web.session.SessionStore` whose actions are their names.

    A new file needs ``domain`` and ``actions`` (no domain is assumed).
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        domain: str | None = None,
        actions: Sequence[str] | None = None,
        seed: int | None = None,
        options: bool = True,
    ) -> None:
        if domain is None and not (os.path.isfile(path) and os.path.getsize(path) > 0):
            raise SessionError(
                f"a new session file {path} needs its domain and the task's action names"
            )
        super().__init__(path, domain=domain, actions=actions, seed=seed, options=options)
        self._values = self.action_names
