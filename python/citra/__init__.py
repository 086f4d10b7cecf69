"""control-itra from Python: a ctypes binding of libcitra (include/citra.h).

    import citra

    model = citra.Model.default()                      # the embedded Control-ITRA
    m = citra.Map.load("city.net.xml")                 # or .osm (Lanelet2), .json, Map.from_geometry
    with citra.Scene(m, model, seed=42) as sc:
        ego = sc.add_agent((10.0, -3.5, 0.0, 8.0))     # x, y, heading, speed
        sc.set_waypoints(ego, [(40.0, -3.5), (60.0, 10.0)])
        sc.set_target_speed(ego, 12.0)
        for _ in range(100):
            sc.step()                                  # 0.1 s (sc.step_rules.dt)
        print(sc.agent(ego))                           # AgentReport: state, waypoints, infractions
        sc.write_png("scene.png", center=(30.0, 0.0))

citra.step_scenes([scene_a, scene_b, ...], threads=0) steps many scenes in one
call across threads (citra_scene_step_many), as a vector of environments needs.

Every failing call raises CitraError (`.status`, `.message`). citra.contract()
is the runtime's model contract (dt, waypoint radius, raster, channels,
input and output names) for training pipelines.
"""
from ._cdefs import HEADER_VERSION
from ._library import find_library, init_runtime, library_path, runtime_path, version
from .contract import contract
from .errors import CitraError, Status
from .map import Map
from .model import Model
from .scene import Scene, step_scenes
from .types import (REPORT_DTYPE, AgentBody, AgentReport, AgentState, BoundaryKind, Bounds, ControlMode, Event,
                    EventKind, Lane, LanePosition, LightState, ModelInfo, ModelOptions, OptimizationLevel, Raster, StepProfile, StepRules,
                    StepTimings, StopLine, LaneGeometry, YieldLine)

__version__ = "0.1.0"

__all__ = [
    "AgentBody", "AgentReport", "AgentState", "BoundaryKind", "Bounds", "CitraError", "ControlMode", "Event",
    "EventKind", "HEADER_VERSION",
    "Lane", "LanePosition", "LightState", "Map", "Model", "ModelInfo", "ModelOptions", "OptimizationLevel", "REPORT_DTYPE", "Raster", "Scene",
    "Status", "StepProfile", "StepRules", "StepTimings", "StopLine", "LaneGeometry", "YieldLine", "contract", "find_library", "init_runtime", "library_path",
    "runtime_path", "step_scenes", "version",
]
