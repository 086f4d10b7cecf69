"""Scenes: agents on a map, stepped by a model or only rendered."""
from __future__ import annotations

import ctypes as C
import os
from typing import Sequence

import numpy as np

from . import _cdefs, _library
from ._handle import Handle
from .errors import CitraError, Status
from .map import Map, _point_ptr, _points
from .model import Model
from .types import (REPORT_DTYPE, AgentReport, ControlMode, Event, EventKind, LightState, Raster, StepProfile,
                    StepRules, StepTimings, agent_config_c, agent_state_c)

_U64 = C.POINTER(C.c_uint64)
_F32 = C.POINTER(C.c_float)


def _out_array(out: np.ndarray, dtype, what: str) -> np.ndarray:
    """Checks a caller's output array: the library writes straight into it."""
    if not isinstance(out, np.ndarray) or out.dtype != dtype or not out.flags.c_contiguous or not out.flags.writeable:
        raise CitraError(Status.INVALID_ARGUMENT, f"`out` must be a writeable C-contiguous {np.dtype(dtype)} array",
                         what)
    return out


def _ids(ids) -> np.ndarray:
    return np.ascontiguousarray(ids, dtype=np.uint64).reshape(-1)


class Scene(Handle):
    """Agents on a map: stepped by `model`, or render-only when model is None.

        with Scene(m, model, seed=7) as sc:
            ego = sc.add_agent((x, y, heading, speed))
            sc.set_waypoints(ego, [(x1, y1), (x2, y2)]); sc.set_target_speed(ego, 8.0)
            sc.step()
            sc.agent(ego).state, sc.agent(ego).off_road

    A render-only scene (the training pipeline's) renders birdviews of
    `raster` (default: the runtime's standard raster); its agents must be
    host-driven. One thread at a time may use a scene (others get BUSY).
    `record_events`: the EventKinds its steps record (Scene.events); None
    (the default) records every kind.
    """

    _free_function = "citra_scene_free"

    def __init__(self, map: Map, model: Model | None = None, *, raster: Raster | None = None, seed: int = 0,
                 record_events: Sequence[EventKind] | None = None):
        if not 0 <= int(seed) < 2 ** 64:
            raise CitraError(Status.INVALID_ARGUMENT, f"seed {seed} is not an unsigned 64-bit integer", "new scene")
        if model is not None and raster is not None:
            raise CitraError(Status.INVALID_ARGUMENT, "a scene with a model renders the model's raster", "new scene")
        lib = _library.library()
        cfg = _cdefs.sized(_cdefs.citra_scene_config)
        _library.check(lib.citra_scene_config_default(C.byref(cfg)), "scene config")
        cfg.seed = int(seed)
        if record_events is not None:
            cfg.event_mask = sum(1 << int(EventKind(k)) for k in set(record_events))
        out = C.c_void_p()
        if model is not None:
            _library.check(lib.citra_scene_new(model._handle, map._handle, C.byref(cfg), C.byref(out)),
                           f"new scene on {map.path}")
            self.raster = model.info.raster
        else:
            self.raster = raster or Raster.standard()
            spec = self.raster.to_c()
            _library.check(lib.citra_scene_new_render_only(map._handle, C.byref(spec), C.byref(cfg), C.byref(out)),
                           f"render-only scene on {map.path}")
        super().__init__(out, f"scene on {map.path}")
        self.map, self.model = map, model
        self.birdview_shape: tuple[int, int, int] = self.raster.shape
        n = C.c_size_t()
        _library.check(lib.citra_scene_birdview_len(out, C.byref(n)), "birdview length")
        if n.value != int(np.prod(self.birdview_shape)):
            raise CitraError(Status.INVALID_ARGUMENT, f"the library renders {n.value} floats per birdview, the raster "
                             f"{self.birdview_shape} says {int(np.prod(self.birdview_shape))}", "new scene")
        self._lib = lib

    # -- agents ------------------------------------------------------------

    def add_agent(self, state: Sequence[float], *, body: Sequence[float] | None = None,
                  mode: ControlMode = ControlMode.MODEL) -> int:
        """Adds an agent at `state` (x, y, heading, speed) with `body`
        (length, width, rear_axle_offset; None = the default car). Returns its id."""
        st, cfg = agent_state_c(state), agent_config_c(body)
        out = C.c_uint64()
        _library.check(self._lib.citra_scene_add_agent(self._handle, None if cfg is None else C.byref(cfg), C.byref(st),
                                                       int(mode), C.byref(out)),
                       f"add agent (state {tuple(state)}, body {None if body is None else tuple(body)})")
        return out.value

    def remove_agent(self, agent_id: int) -> None:
        _library.check(self._lib.citra_scene_remove_agent(self._handle, int(agent_id)), f"remove agent {agent_id}")

    def set_agent_state(self, agent_id: int, state: Sequence[float]) -> None:
        """Moves one agent (host agents every step; a teleport for model agents)."""
        st = agent_state_c(state)
        _library.check(self._lib.citra_scene_set_agent_state(self._handle, int(agent_id), C.byref(st)),
                       f"set state of agent {agent_id}")

    def set_agent_states(self, ids, states) -> None:
        """Sets `states` [n, 4] (x, y, heading, speed; float64) of agents `ids` [n].
        All are checked first: on error none changes. Contiguous float64 input is passed without a copy."""
        ids = _ids(ids)
        st = np.ascontiguousarray(states, dtype=np.float64)
        if st.shape != (len(ids), 4):
            raise CitraError(Status.INVALID_ARGUMENT, f"{len(ids)} ids need states of shape ({len(ids)}, 4), "
                             f"got {st.shape}", "set agent states")
        _library.check(self._lib.citra_scene_set_agent_states(
            self._handle, ids.ctypes.data_as(_U64), st.ctypes.data_as(C.POINTER(_cdefs.citra_agent_state)), len(ids)),
            "set agent states")

    def set_control_mode(self, agent_id: int, mode: ControlMode) -> None:
        """Switches who drives an agent; one entering HOST_ACTION starts with the zero action."""
        _library.check(self._lib.citra_scene_set_control_mode(self._handle, int(agent_id), int(mode)),
                       f"set control mode of agent {agent_id}")

    # -- host actions ------------------------------------------------------

    def set_action(self, agent_id: int, acceleration: float, steering: float) -> None:
        """Sets the action the next steps apply to a HOST_ACTION agent:
        acceleration (m/s^2) and steering (the slip angle at the box centre,
        radians, positive to the left), as the model outputs them. The step
        clamps it into the model's limits (ModelInfo.max_*) and integrates it
        with the library's kinematic bicycle; it is held until set again."""
        a = _cdefs.citra_agent_action(float(acceleration), float(steering))
        _library.check(self._lib.citra_scene_set_agent_action(self._handle, int(agent_id), C.byref(a)),
                       f"set action of agent {agent_id}")

    def set_actions(self, ids, actions) -> None:
        """Sets `actions` [n, 2] (acceleration, steering; float64) of HOST_ACTION
        agents `ids` [n]. All are checked first: on error none changes."""
        ids = _ids(ids)
        act = np.ascontiguousarray(actions, dtype=np.float64)
        if act.shape != (len(ids), 2):
            raise CitraError(Status.INVALID_ARGUMENT, f"{len(ids)} ids need actions of shape ({len(ids)}, 2), "
                             f"got {act.shape}", "set agent actions")
        _library.check(self._lib.citra_scene_set_agent_actions(
            self._handle, ids.ctypes.data_as(_U64), act.ctypes.data_as(C.POINTER(_cdefs.citra_agent_action)),
            len(ids)), "set agent actions")

    def action(self, agent_id: int) -> tuple[float, float]:
        """(acceleration, steering) the next step applies to a HOST_ACTION
        agent: the one set, clamped into the limits."""
        a = _cdefs.citra_agent_action()
        _library.check(self._lib.citra_scene_get_agent_action(self._handle, int(agent_id), C.byref(a)),
                       f"action of agent {agent_id}")
        return a.acceleration, a.steering

    # -- conditions --------------------------------------------------------

    def set_waypoints(self, agent_id: int, points) -> None:
        """Replaces the agent's waypoints with `points` [n, 2] (empty clears them)."""
        if len(points) == 0:
            ptr, n = None, 0
        else:
            pts = _points(points, "waypoints")
            ptr, n = _point_ptr(pts), len(pts)
        _library.check(self._lib.citra_scene_set_waypoints(self._handle, int(agent_id), ptr, n),
                       f"set waypoints of agent {agent_id}")

    def set_target_speed(self, agent_id: int, speed: float) -> None:
        _library.check(self._lib.citra_scene_set_target_speed(self._handle, int(agent_id), float(speed)),
                       f"set target speed of agent {agent_id}")

    def clear_target_speed(self, agent_id: int) -> None:
        _library.check(self._lib.citra_scene_clear_target_speed(self._handle, int(agent_id)),
                       f"clear target speed of agent {agent_id}")

    # -- traffic lights ----------------------------------------------------

    def set_light_state(self, light_id: str, state: LightState) -> None:
        """Sets one light; this hands every light to the host (stops the map's programs)."""
        _library.check(self._lib.citra_scene_set_light_state(self._handle, light_id.encode(), int(state)),
                       f"set light {light_id}")

    def set_light_states(self, states) -> None:
        """Sets every light at once: `states[k]` (a LightState) for map light k (Map.light_ids)."""
        s = np.ascontiguousarray(states, dtype=np.uint32).reshape(-1)
        _library.check(self._lib.citra_scene_set_light_states(self._handle, s.ctypes.data_as(C.POINTER(C.c_uint32)),
                                                              len(s)), "set light states")

    def run_light_programs(self, on: bool = True) -> None:
        """Lets the map's own light programs run the lights (or hands them back to the host)."""
        _library.check(self._lib.citra_scene_run_light_programs(self._handle, bool(on)), "run light programs")

    # -- stepping and reports ----------------------------------------------

    @property
    def step_rules(self) -> StepRules:
        """dt, waypoint radius and target-speed tolerance: the model's (from its
        metadata), or the contract's defaults for a scene without a model."""
        r = _cdefs.citra_step_rules(size=C.sizeof(_cdefs.citra_step_rules))
        _library.check(self._lib.citra_scene_get_step_rules(self._handle, C.byref(r)), "step rules")
        return StepRules(r.dt, r.waypoint_radius, r.target_speed_tolerance)

    @property
    def latent_scale(self) -> float:
        """The scale of the latent noise model-driven agents draw (z = scale x N(0, I)):
        1 (default) samples the model's prior as trained; 0 its mean (deterministic given
        the states); in [0, 4], anything else raises and changes nothing."""
        v = C.c_double()
        _library.check(self._lib.citra_scene_get_latent_scale(self._handle, C.byref(v)), "latent scale")
        return v.value

    @latent_scale.setter
    def latent_scale(self, scale: float) -> None:
        _library.check(self._lib.citra_scene_set_latent_scale(self._handle, float(scale)), "set latent scale")

    def step(self) -> StepTimings:
        """Advances one step of `step_rules.dt` seconds (the model's dt; 0.1 s, the
        contract's, for the shipped models). On any error the scene is unchanged."""
        t = _cdefs.sized(_cdefs.citra_step_timings)
        _library.check(self._lib.citra_scene_step(self._handle, C.byref(t)), "step")
        return StepTimings(t.render, t.model, t.kinematics_and_checks)

    def events(self) -> list[Event]:
        """What happened at the last step: collisions begun (one event per
        agent of each pair, at the first step of the overlap), agents leaving
        the road, red lights run, waypoints and target speeds reached; by
        agent id, then kind. Each step replaces them (none before the first)."""
        size = C.sizeof(_cdefs.citra_event)
        n = C.c_size_t()
        st = self._lib.citra_scene_events(self._handle, None, size, 0, C.byref(n))
        if st != Status.BUFFER_TOO_SMALL:
            _library.check(st, "events")
            return []
        arr = (_cdefs.citra_event * n.value)()
        _library.check(self._lib.citra_scene_events(self._handle, arr, size, n.value, C.byref(n)), "events")
        return [Event.from_c(e) for e in arr[:n.value]]

    def last_step_profile(self) -> StepProfile:
        """The last successful step's timings, wall clock and thread CPU time."""
        p = _cdefs.citra_step_profile(C.sizeof(_cdefs.citra_step_profile))
        _library.check(self._lib.citra_scene_last_step_profile(self._handle, C.byref(p)), "step profile")
        return StepProfile(*(getattr(p, f) for f in StepProfile._fields))

    def _counts(self) -> tuple[int, int]:
        steps, agents = C.c_uint64(), C.c_size_t()
        _library.check(self._lib.citra_scene_counts(self._handle, C.byref(steps), C.byref(agents)), "counts")
        return steps.value, agents.value

    @property
    def steps(self) -> int:
        """Steps taken."""
        return self._counts()[0]

    @property
    def agent_count(self) -> int:
        return self._counts()[1]

    def agent(self, agent_id: int) -> AgentReport:
        """One agent's report after the last step."""
        r = _cdefs.sized(_cdefs.citra_agent_report)
        _library.check(self._lib.citra_scene_get_agent(self._handle, int(agent_id), C.byref(r)),
                       f"report of agent {agent_id}")
        return AgentReport.from_c(r)

    def agents(self) -> list[AgentReport]:
        """Reports of all agents, in ascending id order."""
        n = self.agent_count
        arr = (_cdefs.citra_agent_report * n)()
        got = C.c_size_t()
        _library.check(self._lib.citra_scene_get_agents(self._handle, arr, C.sizeof(_cdefs.citra_agent_report), n,
                                                        C.byref(got)), "agent reports")
        return [AgentReport.from_c(r) for r in arr[:got.value]]

    def agent_reports(self, out: np.ndarray | None = None) -> np.ndarray:
        """All reports as one structured array (REPORT_DTYPE, the C layout),
        written into `out` when given (room for at least every agent).
        Returns the filled rows."""
        if out is None:
            out = np.empty(self.agent_count, dtype=REPORT_DTYPE)
        _out_array(out, REPORT_DTYPE, "agent reports")
        got = C.c_size_t()
        _library.check(self._lib.citra_scene_get_agents(
            self._handle, out.ctypes.data_as(C.POINTER(_cdefs.citra_agent_report)), REPORT_DTYPE.itemsize, len(out),
            C.byref(got)),
            "agent reports")
        return out[:got.value]

    def agent_states(self) -> tuple[np.ndarray, np.ndarray]:
        """ids [n] uint64 and states [n, 4] float64 (x, y, heading, speed) of
        every agent in id order: views into one report array, no copies."""
        reps = self.agent_reports()
        return reps["id"], reps["state"].view(np.dtype((np.float64, (4,))))

    # -- recurrent state ---------------------------------------------------

    def _recurrent_size(self) -> int:
        if self.model is None:
            raise CitraError(Status.NO_MODEL, "a render-only scene has no recurrent state", "recurrent state")
        return self.model.info.recurrent_size

    def get_recurrent_state(self, agent_id: int, out: np.ndarray | None = None) -> np.ndarray:
        """The agent's recurrent state [R] float32 (into `out` when given), for checkpoints."""
        out = np.empty(self._recurrent_size(), np.float32) if out is None else _out_array(out, np.float32, "recurrent")
        _library.check(self._lib.citra_scene_get_recurrent_state(self._handle, int(agent_id), out.ctypes.data_as(_F32),
                                                                 out.size), f"recurrent state of agent {agent_id}")
        return out

    def set_recurrent_state(self, agent_id: int, values) -> None:
        v = np.ascontiguousarray(values, dtype=np.float32).reshape(-1)
        _library.check(self._lib.citra_scene_set_recurrent_state(self._handle, int(agent_id), v.ctypes.data_as(_F32),
                                                                 v.size), f"set recurrent state of agent {agent_id}")

    # -- pictures ----------------------------------------------------------

    def render_birdview(self, agent_id: int, out: np.ndarray | None = None) -> np.ndarray:
        """Agent `agent_id`'s birdview as the model sees it now: [C, H, W]
        float32 in [0, 1], row 0 ahead of the ego; written into `out` when given."""
        out = np.empty(self.birdview_shape, np.float32) if out is None else _out_array(out, np.float32, "birdview")
        _library.check(self._lib.citra_scene_render_birdview(self._handle, int(agent_id), out.ctypes.data_as(_F32),
                                                             out.size), f"birdview of agent {agent_id}")
        return out

    def render_birdviews(self, ids, out: np.ndarray | None = None) -> np.ndarray:
        """Birdviews of agents `ids` one after the other: [n, C, H, W] float32,
        written into `out` when given (any shape of exactly that many floats)."""
        ids = _ids(ids)
        if out is None:
            out = np.empty((len(ids),) + self.birdview_shape, np.float32)
        _out_array(out, np.float32, "birdviews")
        _library.check(self._lib.citra_scene_render_birdviews(
            self._handle, ids.ctypes.data_as(_U64), len(ids), out.ctypes.data_as(_F32), out.size), "birdviews")
        return out

    def render_topdown(self, center: Sequence[float], *, meters_per_pixel: float = 0.25, width: int = 640,
                       height: int = 640, out: np.ndarray | None = None) -> np.ndarray:
        """A colour picture of the scene, north up, centred on `center`:
        [height, width, 4] uint8 RGBA. `out` may be a view into a larger image
        (rows at any stride, pixels contiguous)."""
        if out is None:
            out = np.zeros((height, width, 4), np.uint8)
        if (out.dtype != np.uint8 or out.shape != (height, width, 4) or out.strides[1:] != (4, 1)
                or out.strides[0] < 4 * width or not out.flags.writeable):
            raise CitraError(Status.INVALID_ARGUMENT, f"`out` must be a writeable uint8 array of shape "
                             f"({height}, {width}, 4) with contiguous pixels", "top-down picture")
        view = _view(center, meters_per_pixel, width, height)
        _library.check(self._lib.citra_scene_render_topdown(
            self._handle, C.byref(view), out.ctypes.data_as(C.POINTER(C.c_uint8)), out.strides[0]), "top-down picture")
        return out

    def write_png(self, path: str | os.PathLike, center: Sequence[float], *, meters_per_pixel: float = 0.25,
                  width: int = 640, height: int = 640) -> None:
        """Writes the top-down picture to a PNG file."""
        view = _view(center, meters_per_pixel, width, height)
        _library.check(self._lib.citra_scene_write_png(self._handle, C.byref(view), os.fsencode(path)),
                       f"writing {path}")

    def __repr__(self) -> str:
        kind = "render-only" if self.model is None else f"model {self.model.variant!r}"
        return f"Scene({self.map.path!r}, {kind}, closed={self.closed})"


def step_scenes(scenes: Sequence[Scene], threads: int = 0) -> None:
    """Steps every scene once in one library call (citra_scene_step_many),
    on up to `threads` threads: 0 (the default) one per core this process
    may use, 1 the calling thread alone; the calling thread is one of them
    and the GIL is released meanwhile. Each scene ends exactly as
    `scene.step()` leaves it (its seed decides, not the thread); scenes may
    share maps and models, but a scene may appear once only.

    Raises CitraError: a refused call (a closed scene, one listed twice,
    one in use by another thread) steps none of them; a scene whose own
    step fails (say NO_MODEL) is left unchanged while the others step, and
    the error (the first failing scene's) has `statuses`, every scene's
    Status in order (OK for the scenes that stepped)."""
    scenes = list(scenes)
    n = len(scenes)
    if n == 0:
        return
    handles = (_cdefs.handle_t * n)(*(s._handle for s in scenes))
    statuses = (_cdefs.status_t * n)()
    lib = _library.library()
    t = int(threads)
    st = lib.citra_scene_step_many(handles, n, t if t >= 0 else 2 ** 32, statuses)   # negative: refused as too many
    if st != Status.OK:
        err = CitraError(st, lib.citra_last_error_message().decode(errors="replace"), "step scenes")
        err.statuses = [_status(v) for v in statuses]
        raise err


def _status(v: int) -> Status | int:
    try:
        return Status(v)
    except ValueError:          # a status newer than this binding
        return v


def _view(center: Sequence[float], meters_per_pixel: float, width: int, height: int) -> _cdefs.citra_view:
    return _cdefs.citra_view(float(center[0]), float(center[1]), float(meters_per_pixel), int(width), int(height))
