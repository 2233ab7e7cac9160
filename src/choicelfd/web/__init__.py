"""The teaching console: teach the simulated robot yourself, in a browser (``choicelfd teach``).

:mod:`~choicelfd.web.session` stores a session durably in SQLite, :mod:`~choicelfd.web.console`
runs the robot's turns over a :class:`~choicelfd.CBALearner`, and :mod:`~choicelfd.web.app` serves
them to the page (needs the ``web`` extra: FastAPI and uvicorn). The obstacle domain has its own
console; any other task (highway driving, MiniGrid, a :class:`~choicelfd.tasks.Task` of your own)
is taught in :class:`~choicelfd.web.task_console.TaskConsole`, which shows the environment's own
frames, over a :class:`~choicelfd.web.task_session.TaskSessionStore` (session format version 2).
"""

from __future__ import annotations

from choicelfd.web.console import BadInput, ConsoleError, OutOfTurn, TeachingConsole
from choicelfd.web.session import SessionStore
from choicelfd.web.task_console import TaskConsole, open_console
from choicelfd.web.task_session import TaskSessionStore, open_session

__all__ = [
    "BadInput",
    "ConsoleError",
    "OutOfTurn",
    "SessionStore",
    "TaskConsole",
    "TaskSessionStore",
    "TeachingConsole",
    "open_console",
    "open_session",
]
