"""The teaching console: teach the simulated robot yourself, in a browser (``choicelfd teach``).

:mod:`~choicelfd.web.session` stores a session durably in SQLite, :mod:`~choicelfd.web.console`
runs the robot's turns over a :class:`~choicelfd.CBALearner`, and :mod:`~choicelfd.web.app` serves
them to the page (needs the ``web`` extra: FastAPI and uvicorn).
"""

from __future__ import annotations

from choicelfd.web.console import BadInput, ConsoleError, OutOfTurn, TeachingConsole
from choicelfd.web.session import SessionStore

__all__ = ["BadInput", "ConsoleError", "OutOfTurn", "SessionStore", "TeachingConsole"]
