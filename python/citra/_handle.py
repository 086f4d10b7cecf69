"""Ownership of one library handle (a model, map or scene pointer)."""
from __future__ import annotations

import ctypes as C

from . import _library
from .errors import CitraError, Status


class Handle:
    """Owns a handle and frees it once: close(), the end of a `with` block,
    or garbage collection, whichever comes first. A closed object refuses
    further calls with INVALID_HANDLE instead of passing a dead pointer on."""

    _free_function = ""       # the citra_*_free that releases this kind of handle
    _ptr: C.c_void_p | None = None   # until a constructor succeeds: nothing to free

    def __init__(self, ptr: C.c_void_p, what: str):
        self._ptr = ptr
        self._what = what

    @property
    def _handle(self) -> C.c_void_p:
        if self._ptr is None:
            raise CitraError(Status.INVALID_HANDLE, "already closed", self._what)
        return self._ptr

    @property
    def closed(self) -> bool:
        return self._ptr is None

    def close(self) -> None:
        """Releases the handle (idempotent). Scenes keep their map and model alive in the library."""
        ptr, self._ptr = self._ptr, None
        if ptr is not None:
            _library.check(getattr(_library.library(), self._free_function)(ptr), f"freeing {self._what}")

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:       # at interpreter exit the library may already be gone
            pass
