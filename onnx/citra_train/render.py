"""ctypes binding to libcitra's renderer: the one source of truth for birdviews.

Training renders every birdview through the same Rust code the runtime uses
(`citra_scene_new_render_only` + `citra_scene_render_birdviews`), so the model
sees at training time exactly the pixels it sees in the library.

    lib = Citra()                          # finds target/release/libcitra.so
    m = lib.load_map("maps/x.net.xml")     # keep one handle per location alive
    sc = RenderScene(m)                    # raster = RasterSpec::standard()
    ids = sc.add_agents(length, width, lr, states)
    sc.set_states(ids, states)             # [n, 4] x, y, heading, speed
    sc.set_lights(states_in_map_order)
    sc.set_waypoint(ego_id, (x, y)) / sc.set_waypoint(ego_id, None)
    bv = sc.render([ego_id])               # [n, 9, 64, 64] float32

Every failing call raises CitraError with the library's status and message.
"""
from __future__ import annotations

import ctypes as C
import os
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]

CHANNELS = ["drivable_area", "lane_boundaries", "other_agents", "agent_fronts", "ego",
            "waypoint", "light_red", "light_yellow", "light_green"]
WIDTH = HEIGHT = 64
METERS_PER_PIXEL = 0.6
EGO_COL, EGO_ROW = 32.0, 44.0
WAYPOINT_CH = CHANNELS.index("waypoint")

MODE_MODEL, MODE_HOST = 0, 1
# Where agents absent at a frame are parked: far from every map, inside the
# library's coordinate range (|x| <= 1e7), never in any view.
PARK_X, PARK_Y = 5.0e6, 5.0e6


class CitraError(RuntimeError):
    pass


class _MapOptions(C.Structure):
    _fields_ = [("left_handed", C.c_bool), ("origin_lat", C.c_double), ("origin_lon", C.c_double)]


class _Raster(C.Structure):
    _fields_ = [("width", C.c_uint32), ("height", C.c_uint32), ("meters_per_pixel", C.c_double),
                ("ego_col", C.c_double), ("ego_row", C.c_double), ("channels", C.c_char_p)]


class _SceneConfig(C.Structure):
    _fields_ = [("seed", C.c_uint64)]


class _AgentConfig(C.Structure):
    _fields_ = [("length", C.c_double), ("width", C.c_double), ("rear_axle_offset", C.c_double)]


class _AgentState(C.Structure):
    _fields_ = [("x", C.c_double), ("y", C.c_double), ("heading", C.c_double), ("speed", C.c_double)]


class _Point(C.Structure):
    _fields_ = [("x", C.c_double), ("y", C.c_double)]


def _default_lib_path() -> Path:
    env = os.environ.get("CITRA_LIB")
    if env:
        return Path(env)
    return ROOT / "target" / "release" / "libcitra.so"


class Citra:
    """The loaded library (one per process is enough)."""

    _instance = None

    def __new__(cls, path=None):
        if cls._instance is not None and path is None:
            return cls._instance
        self = super().__new__(cls)
        p = Path(path) if path else _default_lib_path()
        if not p.exists():
            raise CitraError(f"{p} not found: build it with `make lib` in {ROOT} (or set CITRA_LIB)")
        try:
            self.lib = C.CDLL(str(p))
        except OSError as e:
            raise CitraError(f"cannot load {p}: {e} (is libonnxruntime.so next to it? `make lib` puts it there)") from e
        self._declare()
        if path is None:
            cls._instance = self
        return self

    def _declare(self):
        L = self.lib
        P = C.c_void_p
        sig = {
            "citra_map_load_sumo": [C.c_char_p, C.POINTER(_MapOptions), C.POINTER(P)],
            "citra_map_load_lanelet2": [C.c_char_p, C.POINTER(_MapOptions), C.POINTER(P)],
            "citra_map_load_json": [C.c_char_p, C.POINTER(_MapOptions), C.POINTER(P)],
            "citra_map_free": [P],
            "citra_map_light_count": [P, C.POINTER(C.c_size_t)],
            "citra_map_light_id": [P, C.c_size_t, C.c_char_p, C.c_size_t, C.POINTER(C.c_size_t)],
            "citra_scene_new_render_only": [P, C.POINTER(_Raster), C.POINTER(_SceneConfig), C.POINTER(P)],
            "citra_scene_free": [P],
            "citra_scene_add_agent": [P, C.POINTER(_AgentConfig), C.POINTER(_AgentState), C.c_uint32, C.POINTER(C.c_uint64)],
            "citra_scene_remove_agent": [P, C.c_uint64],
            "citra_scene_set_agent_states": [P, C.POINTER(C.c_uint64), C.POINTER(_AgentState), C.c_size_t],
            "citra_scene_set_light_states": [P, C.POINTER(C.c_uint32), C.c_size_t],
            "citra_scene_set_waypoints": [P, C.c_uint64, C.POINTER(_Point), C.c_size_t],
            "citra_scene_render_birdviews": [P, C.POINTER(C.c_uint64), C.c_size_t, C.POINTER(C.c_float), C.c_size_t],
            "citra_scene_birdview_len": [P, C.POINTER(C.c_size_t)],
        }
        for name, args in sig.items():
            f = getattr(L, name)
            f.argtypes = args
            f.restype = C.c_uint32
        L.citra_last_error_message.restype = C.c_char_p
        L.citra_last_error_message.argtypes = []
        L.citra_status_str.restype = C.c_char_p
        L.citra_status_str.argtypes = [C.c_uint32]
        L.citra_version.restype = C.c_char_p

    def check(self, status: int, what: str):
        if status != 0:
            name = self.lib.citra_status_str(status).decode()
            msg = self.lib.citra_last_error_message().decode(errors="replace")
            raise CitraError(f"{what}: {name} ({status}): {msg}")

    def version(self) -> str:
        return self.lib.citra_version().decode()

    def load_map(self, path, left_handed=False) -> "Map":
        path = Path(path)
        if not path.exists():
            raise CitraError(f"map file {path} does not exist")
        name = path.name
        if name.endswith(".net.xml"):
            fn = self.lib.citra_map_load_sumo
        elif name.endswith(".osm"):
            fn = self.lib.citra_map_load_lanelet2
        elif name.endswith(".json"):
            fn = self.lib.citra_map_load_json
        else:
            raise CitraError(f"{path}: unknown map format (expected .net.xml, .osm or .json)")
        opts = _MapOptions(left_handed, 0.0, 0.0)
        out = C.c_void_p()
        self.check(fn(str(path).encode(), C.byref(opts), C.byref(out)), f"loading map {path}")
        return Map(self, out, str(path))


class Map:
    def __init__(self, citra: Citra, handle, path):
        self.citra, self.handle, self.path = citra, handle, path
        n = C.c_size_t()
        citra.check(citra.lib.citra_map_light_count(handle, C.byref(n)), f"{path}: light count")
        buf = C.create_string_buffer(512)
        ids = []
        for i in range(n.value):
            ln = C.c_size_t()
            citra.check(citra.lib.citra_map_light_id(handle, i, buf, 512, C.byref(ln)), f"{path}: light id {i}")
            ids.append(buf.value.decode())
        self.light_ids = ids
        self._light_index = {k: i for i, k in enumerate(ids)}

    def light_mapping(self, data_light_ids) -> np.ndarray:
        """For each map light, the column in a dataset light-state array with
        the same id, or -1 (that light stays off)."""
        pos = {str(k): j for j, k in enumerate(data_light_ids)}
        return np.array([pos.get(k, -1) for k in self.light_ids], dtype=np.int64)

    def __del__(self):
        try:
            if self.handle:
                self.citra.lib.citra_map_free(self.handle)
                self.handle = None
        except Exception:
            pass


class RenderScene:
    """A render-only scene of host-driven agents on one map."""

    def __init__(self, m: Map, channels=CHANNELS, width=WIDTH, height=HEIGHT,
                 meters_per_pixel=METERS_PER_PIXEL, ego_col=EGO_COL, ego_row=EGO_ROW):
        self.citra, self.map = m.citra, m
        self.lib = m.citra.lib
        self._chan = ",".join(channels).encode()
        r = _Raster(width, height, meters_per_pixel, ego_col, ego_row, self._chan)
        out = C.c_void_p()
        self.citra.check(self.lib.citra_scene_new_render_only(m.handle, C.byref(r), None, C.byref(out)),
                         f"render-only scene on {m.path}")
        self.handle = out
        n = C.c_size_t()
        self.citra.check(self.lib.citra_scene_birdview_len(out, C.byref(n)), "birdview length")
        self.bv_len = n.value
        self.shape = (len(channels), height, width)
        assert self.bv_len == int(np.prod(self.shape))
        self.num_lights = len(m.light_ids)

    def add_agent(self, length, width, lr, state) -> int:
        cfg = _AgentConfig(float(length), float(width), float(lr))
        st = _AgentState(*[float(v) for v in state])
        out = C.c_uint64()
        self.citra.check(self.lib.citra_scene_add_agent(self.handle, C.byref(cfg), C.byref(st), MODE_HOST, C.byref(out)),
                         f"add agent (L={length}, W={width}, lr={lr}, state={list(state)})")
        return out.value

    def add_agents(self, length, width, lr, states) -> np.ndarray:
        return np.array([self.add_agent(l, w, r, s) for l, w, r, s in zip(length, width, lr, states)], dtype=np.uint64)

    def remove_agent(self, agent_id: int):
        self.citra.check(self.lib.citra_scene_remove_agent(self.handle, int(agent_id)), f"remove agent {agent_id}")

    def set_states(self, ids, states):
        """states: [n, 4] (x, y, heading, speed); speed is clipped at 0."""
        ids = np.ascontiguousarray(ids, dtype=np.uint64)
        st = np.ascontiguousarray(states, dtype=np.float64).reshape(-1, 4).copy()
        st[:, 3] = np.clip(st[:, 3], 0.0, 200.0)
        n = len(ids)
        if st.shape[0] != n:
            raise CitraError(f"set_states: {n} ids but {st.shape[0]} states")
        self.citra.check(self.lib.citra_scene_set_agent_states(
            self.handle, ids.ctypes.data_as(C.POINTER(C.c_uint64)),
            st.ctypes.data_as(C.POINTER(_AgentState)), n), "set agent states")

    def set_lights(self, states_map_order):
        s = np.ascontiguousarray(states_map_order, dtype=np.uint32)
        if len(s) != self.num_lights:
            raise CitraError(f"set_lights: {len(s)} states for a map with {self.num_lights} lights")
        if self.num_lights == 0:
            return
        self.citra.check(self.lib.citra_scene_set_light_states(
            self.handle, s.ctypes.data_as(C.POINTER(C.c_uint32)), len(s)), "set light states")

    def set_waypoint(self, agent_id, point):
        """Shows one waypoint (x, y) to the agent, or none (point None)."""
        if point is None:
            self.citra.check(self.lib.citra_scene_set_waypoints(self.handle, int(agent_id), None, 0), "clear waypoints")
        else:
            p = _Point(float(point[0]), float(point[1]))
            self.citra.check(self.lib.citra_scene_set_waypoints(self.handle, int(agent_id), C.byref(p), 1), "set waypoint")

    def render(self, ids, out=None) -> np.ndarray:
        ids = np.ascontiguousarray(ids, dtype=np.uint64)
        n = len(ids)
        if out is None:
            out = np.empty((n,) + self.shape, dtype=np.float32)
        assert out.dtype == np.float32 and out.flags.c_contiguous and out.size == n * self.bv_len
        self.citra.check(self.lib.citra_scene_render_birdviews(
            self.handle, ids.ctypes.data_as(C.POINTER(C.c_uint64)), n,
            out.ctypes.data_as(C.POINTER(C.c_float)), out.size), "render birdviews")
        return out

    def __del__(self):
        try:
            if self.handle:
                self.lib.citra_scene_free(self.handle)
                self.handle = None
        except Exception:
            pass


class MapCache:
    """One map handle per location (tile rasterisation is cached per handle)."""

    def __init__(self, root, citra: Citra | None = None):
        self.root = Path(root)
        self.citra = citra or Citra()
        self.maps = {}

    def get(self, map_path) -> Map:
        key = str(map_path)
        if key not in self.maps:
            self.maps[key] = self.citra.load_map(self.root / map_path)
        return self.maps[key]
