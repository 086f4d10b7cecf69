"""A small ctypes binding to libcitra's C API (include/citra.h) for evaluation.

Everything the evaluation measures goes through these calls: the exported
ONNX model is loaded by the library (citra_model_load_file), scenes are
stepped by the library, infractions are the library's own checks. Nothing
here imports torch or onnxruntime.

    lib = Citra()                                   # target/release/libcitra.so (or $CITRA_LIB)
    model = lib.load_model("onnx/models/control_itra.onnx")
    m = lib.load_map("onnx/datasets/v1/maps/sumo_cross.net.xml")
    sc = Scene(model, m, seed=7)
    ego = sc.add_agent((4.5, 1.9, 1.75), (x, y, h, v), MODE_MODEL)
    sc.set_waypoints(ego, [(x1, y1)]); sc.set_target_speed(ego, 8.0)
    sc.step(); r = sc.report(ego)                   # r.state.x, r.collision, r.off_road, ...
"""
from __future__ import annotations

import ctypes as C
import os
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]

MODE_MODEL, MODE_HOST = 0, 1
LIGHT_OFF, LIGHT_RED, LIGHT_YELLOW, LIGHT_GREEN = 0, 1, 2, 3
# Where agents absent at a frame are parked: far from every map (the library
# accepts |x| <= 1e7), never inside any birdview. Each parked agent gets its
# own spot 20 m apart so parked agents do not pile up on each other.
PARK_X, PARK_Y = 5.0e6, 5.0e6


class CitraError(RuntimeError):
    pass


class MapOptions(C.Structure):
    _fields_ = [("left_handed", C.c_bool), ("origin_lat", C.c_double), ("origin_lon", C.c_double)]


class SceneConfig(C.Structure):
    _fields_ = [("seed", C.c_uint64)]


class AgentConfig(C.Structure):
    _fields_ = [("length", C.c_double), ("width", C.c_double), ("rear_axle_offset", C.c_double)]


class AgentState(C.Structure):
    _fields_ = [("x", C.c_double), ("y", C.c_double), ("heading", C.c_double), ("speed", C.c_double)]


class Point(C.Structure):
    _fields_ = [("x", C.c_double), ("y", C.c_double)]


class View(C.Structure):
    _fields_ = [("center_x", C.c_double), ("center_y", C.c_double), ("meters_per_pixel", C.c_double),
                ("width", C.c_uint32), ("height", C.c_uint32)]


class ModelInfo(C.Structure):
    _fields_ = [("raster_width", C.c_uint32), ("raster_height", C.c_uint32), ("raster_channels", C.c_uint32),
                ("meters_per_pixel", C.c_double), ("ego_col", C.c_double), ("ego_row", C.c_double),
                ("recurrent_size", C.c_size_t), ("latent_size", C.c_size_t),
                ("max_acceleration", C.c_double), ("max_deceleration", C.c_double),
                ("max_steering", C.c_double), ("max_speed", C.c_double)]


class Bounds(C.Structure):
    _fields_ = [("min_x", C.c_double), ("min_y", C.c_double), ("max_x", C.c_double), ("max_y", C.c_double)]


class RasterSpec(C.Structure):
    _fields_ = [("width", C.c_uint32), ("height", C.c_uint32), ("meters_per_pixel", C.c_double),
                ("ego_col", C.c_double), ("ego_row", C.c_double), ("channels", C.c_char_p)]


class AgentReport(C.Structure):
    _fields_ = [("id", C.c_uint64), ("state", AgentState), ("mode", C.c_uint32),
                ("waypoints_total", C.c_uint64), ("waypoints_reached", C.c_uint64),
                ("has_target_speed", C.c_bool), ("target_speed", C.c_double),
                ("target_speed_reached", C.c_bool), ("target_speed_ever_reached", C.c_bool),
                ("collision", C.c_bool), ("collided_with", C.c_uint64), ("off_road", C.c_bool),
                ("red_light", C.c_bool), ("collision_steps", C.c_uint64), ("off_road_steps", C.c_uint64),
                ("red_light_violations", C.c_uint64)]


def default_lib_path() -> Path:
    env = os.environ.get("CITRA_LIB")
    return Path(env) if env else ROOT / "target" / "release" / "libcitra.so"


def library_available() -> bool:
    return default_lib_path().exists()


class Citra:
    """The loaded library (one per process)."""

    _instance = None

    def __new__(cls, path=None):
        if cls._instance is not None and path is None:
            return cls._instance
        self = super().__new__(cls)
        p = Path(path) if path else default_lib_path()
        if not p.exists():
            raise CitraError(f"{p} not found: build it with `make lib` (or set CITRA_LIB)")
        self.lib = C.CDLL(str(p))
        self._declare()
        if path is None:
            cls._instance = self
        return self

    def _declare(self):
        P, U32, U64, SZ, D = C.c_void_p, C.c_uint32, C.c_uint64, C.c_size_t, C.c_double
        sig = {
            "citra_model_load_file": [C.c_char_p, C.POINTER(P)],
            "citra_model_free": [P],
            "citra_model_get_info": [P, C.POINTER(ModelInfo)],
            "citra_model_variant": [P, C.c_char_p, SZ, C.POINTER(SZ)],
            "citra_map_load_sumo": [C.c_char_p, C.POINTER(MapOptions), C.POINTER(P)],
            "citra_map_load_lanelet2": [C.c_char_p, C.POINTER(MapOptions), C.POINTER(P)],
            "citra_map_load_json": [C.c_char_p, C.POINTER(MapOptions), C.POINTER(P)],
            "citra_map_free": [P],
            "citra_map_bounds": [P, C.POINTER(Bounds)],
            "citra_map_light_count": [P, C.POINTER(SZ)],
            "citra_map_light_id": [P, SZ, C.c_char_p, SZ, C.POINTER(SZ)],
            "citra_scene_new": [P, P, C.POINTER(SceneConfig), C.POINTER(P)],
            "citra_scene_new_render_only": [P, C.POINTER(RasterSpec), C.POINTER(SceneConfig), C.POINTER(P)],
            "citra_scene_free": [P],
            "citra_scene_add_agent": [P, C.POINTER(AgentConfig), C.POINTER(AgentState), U32, C.POINTER(U64)],
            "citra_scene_remove_agent": [P, U64],
            "citra_scene_set_agent_states": [P, C.POINTER(U64), C.POINTER(AgentState), SZ],
            "citra_scene_set_light_states": [P, C.POINTER(U32), SZ],
            "citra_scene_run_light_programs": [P, C.c_bool],
            "citra_scene_set_waypoints": [P, U64, C.POINTER(Point), SZ],
            "citra_scene_set_target_speed": [P, U64, D],
            "citra_scene_clear_target_speed": [P, U64],
            "citra_scene_step": [P, P],
            "citra_scene_get_agent": [P, U64, C.POINTER(AgentReport)],
            "citra_scene_get_agents": [P, C.POINTER(AgentReport), SZ, C.POINTER(SZ)],
            "citra_scene_write_png": [P, C.POINTER(View), C.c_char_p],
            "citra_scene_render_topdown": [P, C.POINTER(View), C.POINTER(C.c_uint8), SZ],
        }
        for name, args in sig.items():
            f = getattr(self.lib, name)
            f.argtypes = args
            f.restype = C.c_uint32
        self.lib.citra_last_error_message.restype = C.c_char_p
        self.lib.citra_last_error_message.argtypes = []
        self.lib.citra_status_str.restype = C.c_char_p
        self.lib.citra_status_str.argtypes = [C.c_uint32]
        self.lib.citra_version.restype = C.c_char_p
        self.lib.citra_version.argtypes = []

    def check(self, status: int, what: str):
        if status != 0:
            name = self.lib.citra_status_str(status).decode()
            msg = self.lib.citra_last_error_message().decode(errors="replace")
            raise CitraError(f"{what}: {name} ({status}): {msg}")

    def version(self) -> str:
        return self.lib.citra_version().decode()

    def load_model(self, path) -> "Model":
        out = C.c_void_p()
        self.check(self.lib.citra_model_load_file(str(path).encode(), C.byref(out)), f"loading model {path}")
        return Model(self, out, str(path))

    def load_map(self, path, left_handed=False) -> "Map":
        path = Path(path)
        n = path.name
        fn = (self.lib.citra_map_load_sumo if n.endswith(".net.xml") else
              self.lib.citra_map_load_lanelet2 if n.endswith(".osm") else self.lib.citra_map_load_json)
        opts = MapOptions(left_handed, 0.0, 0.0)
        out = C.c_void_p()
        self.check(fn(str(path).encode(), C.byref(opts), C.byref(out)), f"loading map {path}")
        return Map(self, out, str(path))


class Model:
    def __init__(self, citra, handle, path):
        self.citra, self.handle, self.path = citra, handle, path
        info = ModelInfo()
        citra.check(citra.lib.citra_model_get_info(handle, C.byref(info)), "model info")
        self.info = info
        buf = C.create_string_buffer(256)
        citra.check(citra.lib.citra_model_variant(handle, buf, 256, None), "model variant")
        self.variant = buf.value.decode()

    def __del__(self):
        try:
            if self.handle:
                self.citra.lib.citra_model_free(self.handle)
                self.handle = None
        except Exception:
            pass


class Map:
    def __init__(self, citra, handle, path):
        self.citra, self.handle, self.path = citra, handle, path
        n = C.c_size_t()
        citra.check(citra.lib.citra_map_light_count(handle, C.byref(n)), f"{path}: light count")
        buf = C.create_string_buffer(512)
        self.light_ids = []
        for i in range(n.value):
            citra.check(citra.lib.citra_map_light_id(handle, i, buf, 512, None), f"{path}: light id {i}")
            self.light_ids.append(buf.value.decode())
        b = Bounds()
        citra.check(citra.lib.citra_map_bounds(handle, C.byref(b)), f"{path}: bounds")
        self.bounds = (b.min_x, b.min_y, b.max_x, b.max_y)

    def light_mapping(self, data_light_ids) -> np.ndarray:
        """For each map light, the column of the same id in a dataset light
        array, or -1 (that light is set OFF)."""
        pos = {str(k): j for j, k in enumerate(data_light_ids)}
        return np.array([pos.get(k, -1) for k in self.light_ids], dtype=np.int64)

    def __del__(self):
        try:
            if self.handle:
                self.citra.lib.citra_map_free(self.handle)
                self.handle = None
        except Exception:
            pass


class Scene:
    """A scene stepped by a model (or render/replay-only when model is None)."""

    def __init__(self, model: Model | None, m: Map, seed: int = 0):
        self.citra = m.citra
        self.lib = self.citra.lib
        self.map = m
        self.model = model
        cfg = SceneConfig(int(seed) & 0xFFFFFFFFFFFFFFFF)
        out = C.c_void_p()
        if model is not None:
            self.citra.check(self.lib.citra_scene_new(model.handle, m.handle, C.byref(cfg), C.byref(out)), "scene new")
        else:
            raster = RasterSpec(64, 64, 0.6, 32.0, 44.0, b"drivable_area,ego")
            self.citra.check(self.lib.citra_scene_new_render_only(m.handle, C.byref(raster), C.byref(cfg), C.byref(out)),
                             "render-only scene")
        self.handle = out
        self._rep = AgentReport()

    def add_agent(self, body, state, mode) -> int:
        cfg = AgentConfig(*[float(v) for v in body])
        st = AgentState(*[float(v) for v in state[:3]], max(0.0, float(state[3])))
        out = C.c_uint64()
        self.citra.check(self.lib.citra_scene_add_agent(self.handle, C.byref(cfg), C.byref(st), int(mode), C.byref(out)),
                         f"add agent body={list(body)} state={list(state)}")
        return out.value

    def remove_agent(self, agent_id):
        self.citra.check(self.lib.citra_scene_remove_agent(self.handle, int(agent_id)), f"remove agent {agent_id}")

    def set_states(self, ids: np.ndarray, states: np.ndarray):
        """ids: uint64 [n] (contiguous); states: float64 [n, 4] (contiguous, speed >= 0)."""
        n = len(ids)
        if n == 0:
            return
        self.citra.check(self.lib.citra_scene_set_agent_states(
            self.handle, ids.ctypes.data_as(C.POINTER(C.c_uint64)),
            states.ctypes.data_as(C.POINTER(AgentState)), n), "set agent states")

    def set_lights(self, states: np.ndarray):
        """states: uint32 [num map lights] (contiguous)."""
        if len(states) == 0:
            return
        self.citra.check(self.lib.citra_scene_set_light_states(
            self.handle, states.ctypes.data_as(C.POINTER(C.c_uint32)), len(states)), "set light states")

    def run_light_programs(self, on=True):
        self.citra.check(self.lib.citra_scene_run_light_programs(self.handle, bool(on)), "run light programs")

    def set_waypoints(self, agent_id, points):
        pts = list(points)
        if not pts:
            self.citra.check(self.lib.citra_scene_set_waypoints(self.handle, int(agent_id), None, 0), "clear waypoints")
            return
        arr = (Point * len(pts))(*[Point(float(p[0]), float(p[1])) for p in pts])
        self.citra.check(self.lib.citra_scene_set_waypoints(self.handle, int(agent_id), arr, len(pts)), "set waypoints")

    def set_target_speed(self, agent_id, speed):
        self.citra.check(self.lib.citra_scene_set_target_speed(self.handle, int(agent_id), float(speed)), "set target speed")

    def clear_target_speed(self, agent_id):
        self.citra.check(self.lib.citra_scene_clear_target_speed(self.handle, int(agent_id)), "clear target speed")

    def step(self):
        self.citra.check(self.lib.citra_scene_step(self.handle, None), "scene step")

    def report(self, agent_id) -> AgentReport:
        r = AgentReport()
        self.citra.check(self.lib.citra_scene_get_agent(self.handle, int(agent_id), C.byref(r)), f"report {agent_id}")
        return r

    def reports(self, capacity) -> list:
        arr = (AgentReport * capacity)()
        n = C.c_size_t()
        self.citra.check(self.lib.citra_scene_get_agents(self.handle, arr, capacity, C.byref(n)), "reports")
        return list(arr[:n.value])

    def write_png(self, path, center, meters_per_pixel=0.25, width=640, height=640):
        v = View(float(center[0]), float(center[1]), float(meters_per_pixel), int(width), int(height))
        self.citra.check(self.lib.citra_scene_write_png(self.handle, C.byref(v), str(path).encode()), f"write png {path}")

    def topdown(self, center, meters_per_pixel=0.25, width=480, height=480) -> np.ndarray:
        v = View(float(center[0]), float(center[1]), float(meters_per_pixel), int(width), int(height))
        buf = np.zeros((height, width, 4), dtype=np.uint8)
        self.citra.check(self.lib.citra_scene_render_topdown(
            self.handle, C.byref(v), buf.ctypes.data_as(C.POINTER(C.c_uint8)), width * 4), "render topdown")
        return buf

    def __del__(self):
        try:
            if self.handle:
                self.lib.citra_scene_free(self.handle)
                self.handle = None
        except Exception:
            pass
