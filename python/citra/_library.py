"""Finding and loading libcitra.so, calling it, and ONNX Runtime.

Where libcitra.so comes from, first hit wins:
1. the CITRA_LIB environment variable (a path; it must exist);
2. a copy bundled in this package's folder (`pip install ./python` puts
   one there when the library is built);
3. the checkout's own build, <repo>/target/release/libcitra.so (editable
   installs and the repository's own pipeline under onnx/).

ONNX Runtime is found by libcitra itself (CITRA_ONNXRUNTIME, beside
libcitra.so, the loader's path). When none of those has it, the
`onnxruntime` wheel's own library (onnxruntime/capi/libonnxruntime.so.*) is
handed to citra_runtime_init: `pip install onnxruntime` is then enough.
"""
from __future__ import annotations

import ctypes as C
import importlib.util
import os
import threading
from pathlib import Path

from . import _cdefs
from .errors import CitraError, Status

PACKAGE_DIR = Path(__file__).resolve().parent
LIBRARY_NAME = "libcitra.so"

_lock = threading.RLock()
_lib: C.CDLL | None = None
_lib_path: Path | None = None
_runtime_ready = False


def find_library() -> Path | None:
    """The libcitra.so that `library()` would load, or None when there is none."""
    env = os.environ.get("CITRA_LIB")
    if env:
        return Path(env)
    for candidate in (PACKAGE_DIR / LIBRARY_NAME, PACKAGE_DIR.parents[1] / "target" / "release" / LIBRARY_NAME):
        if candidate.is_file():
            return candidate
    return None


def library() -> C.CDLL:
    """The loaded library with every function declared (loaded once per process)."""
    global _lib, _lib_path
    if _lib is not None:
        return _lib
    with _lock:
        if _lib is None:
            path = find_library()
            if path is None or not path.is_file():
                raise CitraError(Status.IO, f"{path or LIBRARY_NAME} not found: build it with `make lib` in the "
                                 "repository, or set CITRA_LIB to its path", "loading libcitra")
            try:
                lib = C.CDLL(str(path))
            except OSError as e:
                raise CitraError(Status.IO, str(e), f"loading {path}") from e
            _cdefs.declare(lib)
            _check_version(lib, path)
            _lib, _lib_path = lib, path
    return _lib


def library_path() -> Path:
    """Where the loaded library came from (loads it if needed)."""
    library()
    assert _lib_path is not None
    return _lib_path


def _check_version(lib: C.CDLL, path: Path) -> None:
    got = lib.citra_version().decode()
    if tuple(int(p) for p in got.split(".")[:2]) != _cdefs.HEADER_VERSION[:2]:
        want = ".".join(map(str, _cdefs.HEADER_VERSION))
        raise CitraError(Status.INVALID_ARGUMENT, f"{path} is version {got}; this package binds the {want} header",
                         "loading libcitra")


def check(status: int, context: str) -> None:
    """Raises CitraError with the library's message unless `status` is OK."""
    if status != Status.OK:
        message = library().citra_last_error_message().decode(errors="replace")
        raise CitraError(status, message, context)


def read_string(fn, *args, context: str) -> str:
    """Calls a `(..., char *buf, size_t capacity, size_t *out_len)` function,
    growing the buffer when the text does not fit."""
    capacity = 256
    while True:
        buf = C.create_string_buffer(capacity)
        n = C.c_size_t()
        status = fn(*args, buf, capacity, C.byref(n))
        if status == Status.BUFFER_TOO_SMALL and n.value + 1 > capacity:
            capacity = n.value + 1
            continue
        check(status, context)
        return buf.raw[:n.value].decode()


def version() -> str:
    """The loaded library's version, "MAJOR.MINOR.PATCH"."""
    return library().citra_version().decode()


def onnxruntime_wheel_library() -> Path | None:
    """libonnxruntime.so.* inside an installed `onnxruntime` wheel, found
    without importing the wheel's Python module."""
    spec = importlib.util.find_spec("onnxruntime")
    if spec is None or not spec.submodule_search_locations:
        return None
    for folder in spec.submodule_search_locations:
        found = sorted(Path(folder, "capi").glob("libonnxruntime.so*"))
        if found:
            return found[-1]
    return None


def init_runtime(path: str | os.PathLike | None = None) -> Path:
    """Loads ONNX Runtime (citra_runtime_init) and returns where it came from.

    With `path` None: libcitra's own search first, then the `onnxruntime`
    wheel. Loading models calls this; call it yourself to choose the file.
    A process loads ONNX Runtime once; another path afterwards is an error.
    """
    global _runtime_ready
    lib = library()
    with _lock:
        if path is not None:
            check(lib.citra_runtime_init(os.fsencode(path)), f"loading ONNX Runtime from {path}")
        elif not _runtime_ready and lib.citra_runtime_init(None) != Status.OK:
            own_search = lib.citra_last_error_message().decode(errors="replace")
            wheel = onnxruntime_wheel_library()
            if wheel is None:
                raise CitraError(Status.RUNTIME, own_search + "; or `pip install onnxruntime`", "loading ONNX Runtime")
            check(lib.citra_runtime_init(os.fsencode(wheel)), f"loading ONNX Runtime from the onnxruntime wheel ({wheel})")
        _runtime_ready = True
    return runtime_path()


def runtime_path() -> Path | None:
    """The file ONNX Runtime was loaded from, or None when it is not loaded yet."""
    lib = library()
    n = C.c_size_t()
    if lib.citra_runtime_path(None, 0, C.byref(n)) == Status.RUNTIME:
        return None
    return Path(read_string(lib.citra_runtime_path, context="ONNX Runtime path"))
