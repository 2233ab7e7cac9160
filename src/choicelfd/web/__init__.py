"""The teaching console: teach a robot yourself, in a browser (``choicelfd teach``).

:mod:`~choicelfd.web.session` stores a session durably in SQLite, :mod:`~choicelfd.web.console`
runs the robot's turns over a :class:`~choicelfd.CBALearner`, and :mod:`~choicelfd.web.app` serves
them to the page (needs the ``web`` extra: FastAPI and uvicorn). One store and one console serve
every domain: the obstacle domain (its page draws the world and the policy map), highway
driving, MiniGrid, or a :class:`~choicelfd.tasks.Task` of your own (the page shows the
environment's own frames).
"""

from __future__ import annotations

from choicelfd.web.console import BadInput, ConsoleError, OutOfTurn, TeachingConsole
from choicelfd.web.launch import open_console
from choicelfd.web.session import SessionStore, open_session
from choicelfd.web.task_console import TaskConsole
from choicelfd.web.task_session import TaskSessionStore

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
