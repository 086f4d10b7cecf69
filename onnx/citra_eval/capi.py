"""Evaluation's view of libcitra, through the `citra` package (python/citra).

Everything the evaluation measures goes through the library: the exported
ONNX model is loaded by it, scenes are stepped by it, infractions are its
own checks. Nothing here imports torch or onnxruntime.

    lib = Citra()                                   # target/release/libcitra.so (or $CITRA_LIB)
    model = lib.load_model("onnx/models/control_itra.onnx")
    m = lib.load_map("onnx/datasets/v2/maps/sumo_cross.net.xml")
    sc = Scene(model, m, seed=7)
    ego = sc.add_agent((4.5, 1.9, 1.75), (x, y, h, v), MODE_MODEL)
    sc.set_waypoints(ego, [(x1, y1)]); sc.set_target_speed(ego, 8.0)
    sc.step(); r = sc.report(ego)                   # r.state.x, r.collision, r.off_road, ...
"""
from __future__ import annotations

import dataclasses
import os

import numpy as np

import citra
from citra import AgentReport, CitraError, ControlMode, LightState, Map, Model
from citra_data.conventions import PARK_X, PARK_Y

__all__ = ["AgentReport", "Citra", "CitraError", "LIGHT_GREEN", "LIGHT_OFF", "LIGHT_RED", "LIGHT_YELLOW", "MODE_HOST",
           "MODE_HOST_ACTION", "MODE_MODEL", "Map", "Model", "PARK_X", "PARK_Y", "Scene", "default_lib_path", "library_available"]

MODE_MODEL, MODE_HOST, MODE_HOST_ACTION = ControlMode.MODEL, ControlMode.HOST, ControlMode.HOST_ACTION
LIGHT_OFF, LIGHT_RED, LIGHT_YELLOW, LIGHT_GREEN = LightState.OFF, LightState.RED, LightState.YELLOW, LightState.GREEN


def default_lib_path():
    """The libcitra.so the package would load (None when there is none)."""
    return citra.find_library()


def library_available() -> bool:
    p = citra.find_library()
    return p is not None and p.is_file()


class Citra:
    """The loaded library; raises CitraError when libcitra.so is missing."""

    def __init__(self):
        self.path = citra.library_path()

    def version(self) -> str:
        return citra.version()

    def load_model(self, path) -> Model:
        return Model.load(path)

    def load_map(self, path, left_handed=False, junctions_from_lanes=False) -> Map:
        return Map.load(path, left_handed=left_handed, junctions_from_lanes=junctions_from_lanes)


def latent_scale() -> float:
    """The latent scale every evaluation scene with a model uses: evaluate.py
    --latent-scale, passed to its worker processes as CITRA_EVAL_LATENT_SCALE."""
    return float(os.environ.get("CITRA_EVAL_LATENT_SCALE", "1"))


class Scene:
    """A scene stepped by `model`, or replay-only when model is None (host
    agents only: infraction checks, pictures; two cheap birdview channels)."""

    def __init__(self, model: Model | None, m: Map, seed: int = 0):
        raster = None
        if model is None:
            raster = dataclasses.replace(citra.Raster.standard(), channels=("drivable_area", "ego"))
        self.scene = citra.Scene(m, model, raster=raster, seed=int(seed) & 0xFFFFFFFFFFFFFFFF)
        if model is not None and latent_scale() != 1.0:
            self.scene.latent_scale = latent_scale()
        self.map, self.model = m, model

    def add_agent(self, body, state, mode) -> int:
        """body (length, width, rear axle offset), state (x, y, heading, speed; speed clipped at 0)."""
        st = (*[float(v) for v in state[:3]], max(0.0, float(state[3])))
        return self.scene.add_agent(st, body=body, mode=ControlMode(int(mode)))

    def remove_agent(self, agent_id):
        self.scene.remove_agent(agent_id)

    def set_states(self, ids: np.ndarray, states: np.ndarray):
        """ids: [n]; states: float64 [n, 4] (speed >= 0)."""
        if len(ids):
            self.scene.set_agent_states(ids, states)

    def set_lights(self, states: np.ndarray):
        """states: [number of map lights] LightState values."""
        if len(states):
            self.scene.set_light_states(states)

    def run_light_programs(self, on=True):
        self.scene.run_light_programs(on)

    def set_waypoints(self, agent_id, points):
        self.scene.set_waypoints(agent_id, list(points))

    def set_target_speed(self, agent_id, speed):
        self.scene.set_target_speed(agent_id, speed)

    def clear_target_speed(self, agent_id):
        self.scene.clear_target_speed(agent_id)

    def step(self):
        self.scene.step()

    def report(self, agent_id) -> AgentReport:
        return self.scene.agent(agent_id)

    def reports(self) -> list[AgentReport]:
        """Every agent's report, in id order."""
        return self.scene.agents()

    def write_png(self, path, center, meters_per_pixel=0.25, width=640, height=640):
        self.scene.write_png(path, center, meters_per_pixel=meters_per_pixel, width=width, height=height)

    def topdown(self, center, meters_per_pixel=0.25, width=480, height=480) -> np.ndarray:
        return self.scene.render_topdown(center, meters_per_pixel=meters_per_pixel, width=width, height=height)
