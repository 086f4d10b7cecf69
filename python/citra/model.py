"""Models: the embedded default, an ONNX file, or ONNX bytes."""
from __future__ import annotations

import ctypes as C
import os

import numpy as np

from . import _cdefs, _library
from ._handle import Handle
from .types import ModelInfo, ModelOptions, Raster


class Model(Handle):
    """A loaded model, checked against the runtime's contract: immutable,
    shareable between scenes and threads.

        model = Model.default()               # the shipped Control-ITRA
        model = Model.load("x.onnx")
        model.variant, model.info.raster, model.info.recurrent_size

    Loading needs ONNX Runtime (see citra.init_runtime).
    """

    _free_function = "citra_model_free"

    def __init__(self, ptr: C.c_void_p, source: str):
        super().__init__(ptr, f"model {source}")
        self.source = source
        lib = _library.library()
        info = _cdefs.sized(_cdefs.citra_model_info)
        _library.check(lib.citra_model_get_info(ptr, C.byref(info)), f"{source}: info")
        channels = tuple(_library.read_string(lib.citra_model_channel_name, ptr, i, context=f"{source}: channel {i}")
                         for i in range(info.raster_channels))
        raster = Raster(info.raster_width, info.raster_height, info.meters_per_pixel, info.ego_col, info.ego_row,
                        channels)
        self.info = ModelInfo(raster, info.recurrent_size, info.latent_size, info.max_acceleration,
                              info.max_deceleration, info.max_steering, info.max_speed)
        self.variant: str = _library.read_string(lib.citra_model_variant, ptr, context=f"{source}: variant")
        opts = _cdefs.citra_model_options(C.sizeof(_cdefs.citra_model_options))
        _library.check(lib.citra_model_get_options(ptr, C.byref(opts)), f"{source}: options")
        self.options = ModelOptions.from_c(opts)

    @classmethod
    def default(cls, options: ModelOptions | None = None) -> "Model":
        """The model embedded in the library (the shipped default).
        `options`: ONNX Runtime settings (threads, optimisation level)."""
        _library.init_runtime()
        out = C.c_void_p()
        opts = (options or ModelOptions()).to_c()
        _library.check(_library.library().citra_model_load_default_with_options(C.byref(opts), C.byref(out)),
                       "loading the default model")
        return cls(out, "default")

    @classmethod
    def load(cls, path: str | os.PathLike, options: ModelOptions | None = None) -> "Model":
        """Loads an ONNX file; a contract mismatch is MODEL_MISMATCH naming the field."""
        _library.init_runtime()
        out = C.c_void_p()
        opts = (options or ModelOptions()).to_c()
        _library.check(_library.library().citra_model_load_file_with_options(os.fsencode(path), C.byref(opts),
                                                                             C.byref(out)),
                       f"loading model {path}")
        return cls(out, str(path))

    @classmethod
    def from_bytes(cls, data: bytes | bytearray | memoryview, options: ModelOptions | None = None) -> "Model":
        """Loads ONNX from memory (the library copies it)."""
        _library.init_runtime()
        buf = np.frombuffer(data, dtype=np.uint8)
        out = C.c_void_p()
        opts = (options or ModelOptions()).to_c()
        _library.check(_library.library().citra_model_load_bytes_with_options(
            buf.ctypes.data_as(C.POINTER(C.c_uint8)), buf.size, C.byref(opts), C.byref(out)),
            "loading a model from bytes")
        return cls(out, f"<{buf.size} bytes>")

    def __repr__(self) -> str:
        return f"Model({self.source!r}, variant={self.variant!r})"
