"""Teachers: the :class:`Teacher` protocol and its simulated, replayed and human implementations."""

from __future__ import annotations

from choicelfd.teachers.base import Teacher
from choicelfd.teachers.replay import ReplayTeacher
from choicelfd.teachers.simulated import SimulatedTeacher

__all__ = ["ReplayTeacher", "SimulatedTeacher", "Teacher"]
