"""Teachers: the :class:`Teacher` protocol and its simulated, replayed and human implementations."""

from __future__ import annotations

from choicelfd.teachers.base import Teacher

__all__ = ["Teacher"]
