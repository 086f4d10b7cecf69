"""Values passed to and returned by the library, as plain Python types."""
from __future__ import annotations

import ctypes as C
import dataclasses
import enum
from typing import NamedTuple, Sequence

import numpy as np

from . import _cdefs, _library
from .contract import contract


class ControlMode(enum.IntEnum):
    """Who drives an agent (citra_control_mode)."""

    MODEL = 0
    HOST = 1
    #: The host sets acceleration and steering (Scene.set_action); the step
    #: moves the agent with the library's kinematics and the model's limits.
    HOST_ACTION = 2


class LightState(enum.IntEnum):
    """A traffic light's state (citra_light_state)."""

    OFF = 0
    RED = 1
    YELLOW = 2
    GREEN = 3


class BoundaryKind(enum.IntEnum):
    """A lane boundary's paint (citra_boundary_kind)."""

    SOLID = 0
    DASHED = 1
    ROAD_EDGE = 2
    VIRTUAL = 3


class EventKind(enum.IntEnum):
    """What a step event says happened (citra_event_kind)."""

    #: The agent's box began to overlap `other_agent`'s (each of the two gets one).
    COLLISION = 0
    #: The agent's box left the drivable area (its first step off road).
    OFF_ROAD = 1
    #: The agent entered a stop line of light `index` (map order) on red.
    RED_LIGHT = 2
    #: The agent passed waypoint `index` of its list.
    WAYPOINT_REACHED = 3
    #: The agent's speed came within the tolerance of its target speed.
    TARGET_SPEED_REACHED = 4


class OptimizationLevel(enum.IntEnum):
    """ONNX Runtime's graph optimisation level (citra_optimization_level)."""

    DISABLE = 0
    BASIC = 1
    EXTENDED = 2
    ALL = 3


@dataclasses.dataclass(frozen=True)
class ModelOptions:
    """ONNX Runtime settings given when a model is loaded (citra_model_options);
    the defaults are the library's (citra_model_options_default)."""

    intra_op_threads: int = 1
    inter_op_threads: int = 1
    parallel_execution: bool = False
    optimization_level: OptimizationLevel = OptimizationLevel.ALL
    allow_spinning: bool = True

    def to_c(self) -> "_cdefs.citra_model_options":
        return _cdefs.citra_model_options(C.sizeof(_cdefs.citra_model_options), int(self.intra_op_threads),
                                          int(self.inter_op_threads), bool(self.parallel_execution),
                                          int(self.optimization_level), bool(self.allow_spinning))

    @classmethod
    def from_c(cls, o) -> "ModelOptions":
        return cls(o.intra_op_threads, o.inter_op_threads, bool(o.parallel_execution),
                   OptimizationLevel(o.optimization_level), bool(o.allow_spinning))


class AgentState(NamedTuple):
    """Box centre (m, map frame), heading (rad, counter-clockwise from +x), speed (m/s, >= 0)."""

    x: float
    y: float
    heading: float
    speed: float


class AgentBody(NamedTuple):
    """Box length and width and the rear axle's distance behind the box centre (m)."""

    length: float
    width: float
    rear_axle_offset: float

    @classmethod
    def default(cls) -> "AgentBody":
        """The library's default car (what add_agent uses without a body)."""
        out = _cdefs.sized(_cdefs.citra_agent_config)
        _library.check(_library.library().citra_agent_config_default(C.byref(out)), "default agent body")
        return cls(out.length, out.width, out.rear_axle_offset)


class Bounds(NamedTuple):
    """A map's bounding box (m)."""

    min_x: float
    min_y: float
    max_x: float
    max_y: float


class StepTimings(NamedTuple):
    """Seconds the last step spent rendering, in the model, and in kinematics and checks."""

    render: float
    model: float
    kinematics_and_checks: float


class StepRules(NamedTuple):
    """What a scene applies: seconds per step, the waypoint radius (m) and the
    target-speed tolerance (m/s); its model's, or the contract's defaults."""

    dt: float
    waypoint_radius: float
    target_speed_tolerance: float


class StepProfile(NamedTuple):
    """The last step's parts in seconds, wall clock and the stepping thread's
    CPU time (citra_step_profile, without its size): CPU time well below wall
    time means the thread waited for a core."""

    step: int
    model_agents: int
    render: float
    model: float
    kinematics_and_checks: float
    total: float
    render_cpu: float
    model_cpu: float
    kinematics_and_checks_cpu: float
    total_cpu: float


class StopLine(NamedTuple):
    """A stop line from `a` to `b`, crossed along `direction`, governed by light `light_id`."""

    a: tuple[float, float]
    b: tuple[float, float]
    direction: tuple[float, float]
    light_id: str


class YieldLine(NamedTuple):
    """A give-way line from `a` to `b`, crossed along `direction`, where a lane enters a junction without
    the right of way and no light governs it; `share`: the share of the lane's links that yield, in (0, 1]."""

    a: tuple[float, float]
    b: tuple[float, float]
    direction: tuple[float, float]
    share: float = 1.0


class LaneGeometry(NamedTuple):
    """A lane handed over with host geometry (Map.from_geometry): its centre line `points` [n >= 2, 2] in
    the travel direction, `width` in metres, the lanes one may drive into from its end (`successors`,
    indices into the same list), its same-direction neighbours left and right of travel (indices or
    None), a speed limit in m/s (None: none) and an id (None: its index)."""

    points: "object"
    width: float
    successors: tuple = ()
    left: int | None = None
    right: int | None = None
    speed_limit: float | None = None
    id: str | None = None


@dataclasses.dataclass(frozen=True)
class Lane:
    """One lane of a map (citra_map_lane_info and friends): its centre line
    `points` [n >= 2, 2] in the travel direction, width and length in
    metres, speed limit in m/s (NaN where the source has none), the lanes
    one may drive into from its end (`successors`) and that lead into it
    (`predecessors`), its same-direction neighbours (None where there is none)."""

    index: int
    id: str
    width: float
    length: float
    speed_limit: float
    points: "object"            # numpy float64 [n, 2]
    successors: tuple
    predecessors: tuple
    left: int | None
    right: int | None


class LanePosition(NamedTuple):
    """Where a pose lies relative to its nearest lane (citra_map_nearest_lane):
    arc length `s` along the lane, `lateral_offset` (m, positive left of the
    lane's direction), `heading_difference` (the pose's heading minus the lane's, rad)."""

    lane: int
    s: float
    lateral_offset: float
    heading_difference: float


@dataclasses.dataclass(frozen=True)
class Raster:
    """A birdview raster: size, resolution, the ego's pixel, channels in plane order."""

    width: int
    height: int
    meters_per_pixel: float
    ego_col: float
    ego_row: float
    channels: tuple[str, ...]

    @classmethod
    def standard(cls) -> "Raster":
        """The runtime's standard raster (from the library's contract)."""
        r = contract()["standard_raster"]
        return cls(r["width"], r["height"], r["meters_per_pixel"], r["ego_col"], r["ego_row"], tuple(r["channels"]))

    @property
    def shape(self) -> tuple[int, int, int]:
        """(channels, height, width) of one birdview."""
        return (len(self.channels), self.height, self.width)

    def to_c(self) -> _cdefs.citra_raster_spec:
        return _cdefs.sized(_cdefs.citra_raster_spec, width=self.width, height=self.height,
                            meters_per_pixel=self.meters_per_pixel, ego_col=self.ego_col, ego_row=self.ego_row,
                            channels=",".join(self.channels).encode())


@dataclasses.dataclass(frozen=True)
class ModelInfo:
    """What a model expects and produces (citra_model_info plus channel names)."""

    raster: Raster
    recurrent_size: int
    latent_size: int
    max_acceleration: float
    max_deceleration: float
    max_steering: float
    max_speed: float


@dataclasses.dataclass(frozen=True)
class AgentReport:
    """Everything about one agent after the last step (citra_agent_report)."""

    id: int
    state: AgentState
    mode: ControlMode
    waypoints_total: int
    waypoints_reached: int
    has_target_speed: bool
    target_speed: float
    target_speed_reached: bool
    target_speed_ever_reached: bool
    collision: bool
    collided_with: int
    off_road: bool
    red_light: bool
    collision_steps: int
    off_road_steps: int
    red_light_violations: int
    #: Collisions begun since it was added (one per other agent per overlap).
    collision_events: int
    #: Times it left the road since it was added.
    off_road_events: int

    @classmethod
    def from_c(cls, r: _cdefs.citra_agent_report) -> "AgentReport":
        s = r.state
        return cls(r.id, AgentState(s.x, s.y, s.heading, s.speed), ControlMode(r.mode), r.waypoints_total,
                   r.waypoints_reached, r.has_target_speed, r.target_speed, r.target_speed_reached,
                   r.target_speed_ever_reached, r.collision, r.collided_with, r.off_road, r.red_light,
                   r.collision_steps, r.off_road_steps, r.red_light_violations, r.collision_events,
                   r.off_road_events)


class Event(NamedTuple):
    """One thing that happened to an agent at a step (citra_event, without
    its size). `other_agent`: the other agent of a COLLISION (0 otherwise);
    `index`: the light of a RED_LIGHT (map order, Map.light_ids) or the
    waypoint of a WAYPOINT_REACHED (0 otherwise). `kind` is an EventKind, or
    the plain number of a kind this binding does not know (a newer library)."""

    step: int
    agent: int
    kind: EventKind | int
    other_agent: int
    index: int

    @classmethod
    def from_c(cls, e: _cdefs.citra_event) -> "Event":
        try:
            kind: EventKind | int = EventKind(e.kind)
        except ValueError:
            kind = int(e.kind)
        return cls(e.step, e.agent, kind, e.other_agent, e.index)


# citra_agent_report as a numpy structured dtype (same offsets and size, the
# leading `size` included), for reading all agents into one array:
# Scene.agent_reports().
REPORT_DTYPE = np.dtype(_cdefs.citra_agent_report)


def agent_state_c(state: Sequence[float]) -> _cdefs.citra_agent_state:
    x, y, heading, speed = state
    return _cdefs.citra_agent_state(float(x), float(y), float(heading), float(speed))


def agent_config_c(body: Sequence[float] | None) -> _cdefs.citra_agent_config | None:
    if body is None:
        return None
    length, width, rear_axle_offset = body
    return _cdefs.sized(_cdefs.citra_agent_config, length=float(length), width=float(width),
                        rear_axle_offset=float(rear_axle_offset))
