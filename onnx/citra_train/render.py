"""Training's renderer: libcitra through the `citra` package (python/citra).

Training renders every birdview through the same Rust code the runtime uses
(a render-only scene + citra_scene_render_birdviews), so the model sees at
training time exactly the pixels it sees in the library. The raster
constants are the library's standard raster (citra.contract()).

    lib = Citra()                          # finds target/release/libcitra.so
    m = lib.load_map("maps/x.net.xml")     # keep one handle per location alive
    sc = RenderScene(m)                    # the standard raster
    ids = sc.add_agents(length, width, lr, states)
    sc.set_states(ids, states)             # [n, 4] x, y, heading, speed
    sc.set_lights(states_in_map_order)
    sc.set_waypoint(ego_id, (x, y)) / sc.set_waypoint(ego_id, None)
    bv = sc.render([ego_id])               # [n, 9, 64, 64] float32

Every failing call raises CitraError with the library's status and message.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

import citra
from citra import CitraError, ControlMode, Map
from citra_data.conventions import PARK_X, PARK_Y

__all__ = ["CHANNELS", "Citra", "CitraError", "EGO_COL", "EGO_ROW", "HEIGHT", "METERS_PER_PIXEL", "MODE_HOST",
           "MODE_MODEL", "Map", "MapCache", "PARK_X", "PARK_Y", "ROOT", "RenderScene", "WAYPOINT_CH", "WIDTH"]

ROOT = Path(__file__).resolve().parents[2]

_STANDARD = citra.Raster.standard()
CHANNELS = list(_STANDARD.channels)
WIDTH, HEIGHT = _STANDARD.width, _STANDARD.height
METERS_PER_PIXEL = _STANDARD.meters_per_pixel
EGO_COL, EGO_ROW = _STANDARD.ego_col, _STANDARD.ego_row
WAYPOINT_CH = CHANNELS.index("waypoint")

MODE_MODEL, MODE_HOST = ControlMode.MODEL, ControlMode.HOST


class Citra:
    """The loaded library; raises CitraError when libcitra.so is missing."""

    def __init__(self):
        self.path = citra.library_path()

    def version(self) -> str:
        return citra.version()

    def load_map(self, path, left_handed=False, junctions_from_lanes=False) -> Map:
        return Map.load(path, left_handed=left_handed, junctions_from_lanes=junctions_from_lanes)


class RenderScene:
    """A render-only scene of host-driven agents on one map, in training's terms."""

    def __init__(self, m: Map, channels=CHANNELS, width=WIDTH, height=HEIGHT,
                 meters_per_pixel=METERS_PER_PIXEL, ego_col=EGO_COL, ego_row=EGO_ROW):
        self.map = m
        raster = citra.Raster(width, height, meters_per_pixel, ego_col, ego_row, tuple(channels))
        self.scene = citra.Scene(m, raster=raster)
        self.shape = self.scene.birdview_shape
        self.bv_len = int(np.prod(self.shape))
        self.num_lights = len(m.light_ids)

    def add_agent(self, length, width, lr, state) -> int:
        return self.scene.add_agent(state, body=(length, width, lr), mode=MODE_HOST)

    def add_agents(self, length, width, lr, states) -> np.ndarray:
        return np.array([self.add_agent(l, w, r, s) for l, w, r, s in zip(length, width, lr, states)], dtype=np.uint64)

    def remove_agent(self, agent_id: int):
        self.scene.remove_agent(agent_id)

    def set_states(self, ids, states):
        """states: [n, 4] (x, y, heading, speed); speed is clipped to [0, 200]."""
        st = np.ascontiguousarray(states, dtype=np.float64).reshape(-1, 4).copy()
        st[:, 3] = np.clip(st[:, 3], 0.0, 200.0)
        self.scene.set_agent_states(ids, st)

    def set_lights(self, states_map_order):
        s = np.ascontiguousarray(states_map_order, dtype=np.uint32)
        if len(s) != self.num_lights:
            raise CitraError(citra.Status.INVALID_ARGUMENT,
                             f"{len(s)} states for a map with {self.num_lights} lights", "set_lights")
        if self.num_lights:
            self.scene.set_light_states(s)

    def set_waypoint(self, agent_id, point):
        """Shows one waypoint (x, y) to the agent, or none (point None)."""
        self.scene.set_waypoints(agent_id, [] if point is None else [point])

    def render(self, ids, out=None) -> np.ndarray:
        """Birdviews [n, C, H, W] float32 of agents `ids`, into `out` when given."""
        return self.scene.render_birdviews(ids, out=out)


class MapCache:
    """One map handle per location (tile rasterisation is cached per handle)."""

    def __init__(self, root, citra_lib: Citra | None = None, junctions_from_lanes: bool = False, channels=None):
        self.root = Path(root)
        self.citra = citra_lib or Citra()
        self.junctions_from_lanes = junctions_from_lanes   # SUMO nets: junctions drawn by their internal lanes
        self.channels = list(channels or CHANNELS)         # the planes scenes on these maps render (the model's)
        self.maps = {}

    def get(self, map_path) -> Map:
        key = str(map_path)
        if key not in self.maps:
            self.maps[key] = self.citra.load_map(self.root / map_path, junctions_from_lanes=self.junctions_from_lanes)
        return self.maps[key]
