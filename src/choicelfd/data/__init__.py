"""Data: recorded demonstration trials of any task (steps, trials, libraries), storage, export.

:class:`TrialLibrary` is the one library: the obstacle domain's and any task's.
:class:`TaskLibrary` reads one back as :class:`TaskTrial` records. Recording a library needs a
teacher: :func:`choicelfd.teachers.record_library`, :func:`choicelfd.teachers.record_task_library`.
"""

from __future__ import annotations

from typing import Any

from choicelfd.data.library import (
    FORMAT_NAME,
    FORMAT_VERSION,
    READ_VERSIONS,
    Step,
    Trial,
    TrialLibrary,
)
from choicelfd.data.records import Source, StepRecord
from choicelfd.data.task_library import TaskLibrary, TaskTrial

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "READ_VERSIONS",
    "Source",
    "Step",
    "StepRecord",
    "TaskLibrary",
    "TaskTrial",
    "Trial",
    "TrialLibrary",
]


def __getattr__(name: str) -> Any:
    if name == "record_library":
        # data does not import the teachers; say where recording lives instead of a bare error
        raise ImportError(
            "record_library records with the simulated teacher and lives in choicelfd.teachers: "
            "from choicelfd.teachers import record_library"
        )
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
