"""Data: recorded demonstration trials (steps, trials, libraries), their storage and export."""

from __future__ import annotations

from choicelfd.data.library import (
    FORMAT_NAME,
    FORMAT_VERSION,
    Step,
    Trial,
    TrialLibrary,
    record_library,
)
from choicelfd.data.records import Source, StepRecord

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "Source",
    "Step",
    "StepRecord",
    "Trial",
    "TrialLibrary",
    "record_library",
]
