"""Teachers: the :class:`Teacher` protocol, simulated and replayed teachers, and recording."""

from __future__ import annotations

from choicelfd.teachers.base import Teacher
from choicelfd.teachers.recording import record_library, record_task_library
from choicelfd.teachers.replay import ReplayTeacher
from choicelfd.teachers.simulated import SimulatedTeacher

__all__ = ["ReplayTeacher", "SimulatedTeacher", "Teacher", "record_library", "record_task_library"]
