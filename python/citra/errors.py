"""Statuses and the one exception every failing call raises."""
from __future__ import annotations

import enum


class Status(enum.IntEnum):
    """citra_status: the result of every fallible C call (values fixed by the header)."""

    OK = 0
    INVALID_ARGUMENT = 1
    NULL_POINTER = 2
    NOT_FOUND = 3
    BUFFER_TOO_SMALL = 4
    IO = 5
    MAP_FORMAT = 6
    MODEL_FORMAT = 7
    MODEL_MISMATCH = 8
    RUNTIME = 9
    INFERENCE = 10
    NON_FINITE_OUTPUT = 11
    NO_MODEL = 12
    BUSY = 13
    INVALID_HANDLE = 14
    PANIC = 15


class CitraError(RuntimeError):
    """A call the library (or this binding, before calling it) refused.

    `status` is a Status, `message` the library's message for the failed
    call (citra_last_error_message) and `context` what was being done.
    Like the C API, a failed call changes nothing.
    """

    def __init__(self, status: int, message: str, context: str = ""):
        try:
            self.status: Status | int = Status(status)
        except ValueError:          # a status newer than this binding: keep the number
            self.status = status
        self.message = message
        self.context = context
        name = self.status.name if isinstance(self.status, Status) else "UNKNOWN"
        prefix = f"{context}: " if context else ""
        super().__init__(f"{prefix}{name} ({int(status)}): {message}")
