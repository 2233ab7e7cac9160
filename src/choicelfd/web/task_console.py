"""Former names of the one console (:mod:`choicelfd.web.console`), kept for old imports.

Every domain is taught by :class:`~choicelfd.web.console.TeachingConsole` now; ``TaskConsole``
is that class.
"""

from __future__ import annotations

from choicelfd.web._tasks import DOMAINS, make_policy
from choicelfd.web._tasks import domain_task as console_task
from choicelfd.web._views import action_keys
from choicelfd.web.console import TeachingConsole as TaskConsole
from choicelfd.web.launch import console_for, open_console, open_store

__all__ = [
    "DOMAINS",
    "TaskConsole",
    "action_keys",
    "console_for",
    "console_task",
    "make_policy",
    "open_console",
    "open_store",
]
