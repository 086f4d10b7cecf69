"""control-itra inside a SUMO simulation, for Python `traci` / `libsumo` users.

The same component as the C++ one (include/citra_sumo.hpp, docs/sumo.md),
over a TraCI-style module or connection: `traci`, a `traci.Connection`, or
`libsumo` (all three have `.vehicle`, `.lane`, `.simulation`, ...).

    import traci, citra.sumo
    traci.start(["sumo", "-c", "scenario.sumocfg", "--step-length", "0.1"])   # or sumo-gui
    cosim = citra.sumo.CoSim(traci, select=citra.sumo.Selection(vclasses=("passenger",), share=0.5))
    while traci.simulation.getMinExpectedNumber() > 0:
        cosim.step()               # traci.simulationStep() + update(); or call update() after your own step
    traci.close()

What it does where SUMO and the model differ (step length, selection,
hand-back, reroutes and stops, minor green, marking) is the C++ component's,
described in docs/sumo.md; the names match (Selection, Options fields as
keyword arguments, HandBack reasons, Stats counters).
"""
from __future__ import annotations

import dataclasses
import enum
import math
import os
import re
import sys
from typing import Callable, Iterable, Sequence

from .map import Map
from .model import Model
from .scene import Scene
from .types import ControlMode, LightState


def import_traci():
    """`traci` from the environment, else from $SUMO_HOME/tools or the
    eclipse-sumo wheel's tools (the wheel ships it there)."""
    try:
        import traci  # noqa: F401
        return traci
    except ImportError:
        pass
    homes = [os.environ.get("SUMO_HOME", "")]
    try:
        import sumo as _sumo_wheel
        homes.append(os.path.dirname(_sumo_wheel.__file__))
    except ImportError:
        pass
    for home in homes:
        tools = os.path.join(home, "tools")
        if home and os.path.isdir(os.path.join(tools, "traci")):
            sys.path.append(tools)
            import traci
            return traci
    raise ImportError("no traci: pip install traci (or eclipse-sumo), or set SUMO_HOME")


class MinorGreen(enum.Enum):
    """How SUMO's minor green ('g': go, but yield) reaches the model."""
    GREEN = "green"
    YELLOW = "yellow"
    RED = "red"


class HandBack(enum.Enum):
    """Why a car went back to SUMO (the value of its `citra.handBack` parameter)."""
    REQUESTED = "requested"
    OFF_ROAD = "off_road"
    UNPLACEABLE = "unplaceable"
    STOP = "stop"
    ROUTE_END = "route_end"


@dataclasses.dataclass
class VehicleInfo:
    id: str
    vtype: str
    vclass: str
    x: float
    y: float
    length: float
    width: float
    time: float


@dataclasses.dataclass
class Selection:
    """Which vehicles control-itra drives (see citra::sumo::Selection)."""
    vclasses: Sequence[str] = ("passenger",)
    vtypes: Sequence[str] = ()
    id_regex: str = ""
    region: tuple[float, float, float, float] | None = None  # min_x, min_y, max_x, max_y
    begin: float = 0.0
    end: float = math.inf
    share: float = 1.0
    max_controlled: int = -1
    predicate: Callable[[VehicleInfo], bool] | None = None
    use_param: bool = True


@dataclasses.dataclass
class Stats:
    citra_vehicles: int = 0
    sumo_vehicles: int = 0
    citra_collisions: int = 0
    sumo_collisions: int = 0
    citra_off_road: int = 0
    sumo_off_road: int = 0
    citra_red_lights: int = 0
    sumo_red_lights: int = 0
    citra_reached_end: int = 0
    sumo_arrived: int = 0
    handed_back: int = 0
    handed_back_off_road: int = 0
    handed_back_unplaceable: int = 0
    handed_back_requested: int = 0
    handed_back_stop: int = 0
    retaken: int = 0
    removed_by_sumo: int = 0
    rerouted: int = 0
    missed_turns: int = 0
    waypoints_skipped: int = 0
    stops_dropped: int = 0
    steps: int = 0
    model_steps: int = 0
    sumo_teleports: int = 0
    sumo_collisions_reported: int = 0


def stable_hash(s: str, seed: int) -> int:
    """FNV-1a plus a finaliser: the C++ component's hash (the same share picks the same cars)."""
    m = (1 << 64) - 1
    h = (1469598103934665603 ^ ((seed * 0x9E3779B97F4A7C15) & m)) & m
    for c in s.encode():
        h = ((h ^ c) * 1099511628211) & m
    h ^= h >> 33
    h = (h * 0xff51afd7ed558ccd) & m
    h ^= h >> 33
    return h


def _tristate(v: str) -> int:
    v = (v or "").strip().lower()
    if v in ("1", "true", "yes", "on"):
        return 1
    if v in ("0", "false", "no", "off"):
        return 0
    return -1


def state_from_sumo(x, y, angle_deg, speed, length):
    """SUMO front bumper + navigational degrees -> box centre, radians CCW from +x."""
    a = math.radians(angle_deg)
    h = math.remainder(math.pi / 2 - a, 2 * math.pi)
    return (x - 0.5 * length * math.sin(a), y - 0.5 * length * math.cos(a), h, max(0.0, speed))


def front_from_state(s, length):
    """Box centre state -> SUMO front bumper (x, y) and navigational degrees."""
    x, y, h = s[0], s[1], s[2]
    return x + 0.5 * length * math.cos(h), y + 0.5 * length * math.sin(h), (90.0 - math.degrees(h)) % 360.0


def _light(c: str, minor: MinorGreen) -> LightState:
    if c == "g":
        return {MinorGreen.GREEN: LightState.GREEN, MinorGreen.YELLOW: LightState.YELLOW,
                MinorGreen.RED: LightState.RED}[minor]
    if c == "G":
        return LightState.GREEN
    if c in "yu":
        return LightState.YELLOW
    if c in "oO":
        return LightState.OFF
    return LightState.RED


def _link(link):
    """(approached lane, approached internal lane) of a Lane.getLinks entry (tuple or object)."""
    if isinstance(link, tuple):
        return link[0], link[4] if len(link) > 4 else ""
    return link.approachedLane, link.approachedInternal


# sumo/route.hpp's kStopDecel and kStopRoom: the deceleration the speed limits
# before a stop allow for, and the room left before the stop (see there).
STOP_DECEL = 2.0
STOP_ROOM = 3.0
# m: how far before a stop its brake gap is checked (CoSim::Impl's kStopLookout).
STOP_LOOKOUT = 100.0


def plan_route(conn, veh: str, spacing: float, stop=None, half_length: float = 2.5, radius: float = 2.0):
    """Waypoints (x, y, speed limit, path length to the plan's end) along `veh`'s route from where it is, to
    1 m before its end or towards `stop` (lane, endPos), ending
    `half_length + radius + STOP_ROOM` before the stop with speed limits that
    allow braking at STOP_DECEL to it; and whether it ends at the stop; and
    the route's edges the points run along. The C++ component's
    sumo/route.hpp, line for line."""
    route = list(conn.vehicle.getRoute(veh))
    idx = max(0, conn.vehicle.getRouteIndex(veh))
    lane = conn.vehicle.getLaneID(veh)
    pos = max(0.0, conn.vehicle.getLanePosition(veh))
    if lane.startswith(":"):  # on a junction: start on the next edge, not back on this one
        lane = ""
        if idx + 1 < len(route):
            idx += 1
    stop_edge = conn.lane.getEdgeID(stop.lane) if stop is not None and stop.lane else ""
    dense: list[tuple[float, float, float]] = []
    edges: list[str] = []

    def append(ln, frm, to=1e18):
        limit = conn.lane.getMaxSpeed(ln)
        shape = conn.lane.getShape(ln)
        s = 0.0
        for i, p in enumerate(shape):
            seg = math.dist(p, shape[i - 1]) if i > 0 else 0.0
            if i > 0 and s + seg > to:
                u = (to - s) / seg if seg > 0 else 0.0
                if to >= frm:
                    q = shape[i - 1]
                    dense.append((q[0] + u * (p[0] - q[0]), q[1] + u * (p[1] - q[1]), limit))
                return
            s += seg
            if s >= frm:
                dense.append((p[0], p[1], limit))

    at_stop = False
    for k in range(idx, len(route)):
        edge = route[k]
        edges.append(edge)
        if not lane or conn.lane.getEdgeID(lane) != edge:
            lane, pos = f"{edge}_0", 0.0
        if edge == stop_edge and stop.endPos >= pos:
            if stop.lane != lane:
                pos += 0.5 * max(0.0, stop.endPos - pos)
            append(stop.lane, pos, stop.endPos)
            at_stop = True
            break
        via = to = ""
        if k + 1 < len(route):
            prefer = int(lane.rsplit("_", 1)[1])
            best = -1
            for j in range(conn.edge.getLaneNumber(edge)):
                for link in conn.lane.getLinks(f"{edge}_{j}"):
                    approached, internal = _link(link)
                    if conn.lane.getEdgeID(approached) == route[k + 1] and (best < 0 or abs(j - prefer) < abs(best - prefer)):
                        best, via, to = j, internal, approached
            if best < 0:
                break
            pick = f"{edge}_{best}"
            if pick != lane:
                pos += 0.5 * max(0.0, conn.lane.getLength(pick) - pos)
            lane = pick
        append(lane, pos)
        guard = 0
        while via.startswith(":") and guard < 8:
            append(via, 0.0)
            nxt = ""
            for link in conn.lane.getLinks(via):
                approached, _ = _link(link)
                if approached.startswith(":"):
                    nxt = approached
            via, guard = nxt, guard + 1
        lane, pos = to, 0.0
    if len(dense) < 2:
        return [], False, edges
    total = sum(math.dist(dense[i][:2], dense[i - 1][:2]) for i in range(1, len(dense)))
    end = total - (half_length + radius + STOP_ROOM if at_stop else 1.0)
    if end <= 0:
        return [], at_stop, edges  # already (nearly) there: nothing to follow
    out, nxt, s = [], min(spacing, end), 0.0
    for i in range(1, len(dense)):
        if nxt > end + 1e-9:
            break
        (x0, y0, _), (x1, y1, lim) = dense[i - 1], dense[i]
        seg = math.hypot(x1 - x0, y1 - y0)
        while seg > 0 and nxt <= s + seg and nxt <= end + 1e-9:
            u = (nxt - s) / seg
            if at_stop:
                lim = min(lim, math.sqrt(2.0 * STOP_DECEL * max(0.0, total - nxt - half_length)))
            out.append((x0 + u * (x1 - x0), y0 + u * (y1 - y0), lim, total - nxt))
            nxt = end + 1 if nxt >= end else min(nxt + spacing, end)
        s += seg
    return out, at_stop, edges


@dataclasses.dataclass
class _Car:
    agent: int
    length: float
    driven: bool = False
    ever_driven: bool = False
    wps: list = dataclasses.field(default_factory=list)
    plan_edges: list = dataclasses.field(default_factory=list)
    off_plan_run: int = 0
    ends_at_stop: bool = False
    tau: float = 1.0    # SUMO's headway time and deceleration for the car: its brake gap
    decel: float = 4.5
    stop_key: str = ""
    wp_base: int = 0
    wp_shown: int = -1
    max_speed: float = 0.0
    speed_factor: float = 1.0
    route_seen: tuple = ()
    destination: str = ""
    speed_mode: int = 31
    lane_change_mode: int = 1621
    color: tuple = (255, 255, 0, 255)
    off_road_run: int = 0
    colliding: bool = False
    off_road: bool = False
    red_lights: int = 0


class CoSim:
    """control-itra in the simulation `conn` (traci, a traci.Connection, or libsumo) has loaded.

    Keyword options are those of citra::sumo::Options: model (an ONNX path or a
    citra.Model; None = the embedded one), seed, net_file (None: SUMO's
    net-file), select (a Selection), waypoint_spacing, waypoint_skip_radius,
    off_road_hand_back_s, match_radius, minor_green, retake_after_stop, mark,
    color. Raises ValueError when SUMO's step length is not a whole multiple of
    the model's dt.
    """

    def __init__(self, conn, *, model: str | os.PathLike | Model | None = None, seed: int = 1,
                 net_file: str | None = None, select: Selection | None = None, waypoint_spacing: float = 8.0,
                 waypoint_skip_radius: float = 6.0, off_road_hand_back_s: float = 5.0, match_radius: float = 15.0,
                 minor_green: MinorGreen = MinorGreen.GREEN, retake_after_stop: bool = True, mark: bool = True,
                 color: tuple[int, int, int, int] = (255, 0, 255, 255)):
        self.conn = conn
        self.select = select or Selection()
        self.seed, self.spacing, self.skip_radius = int(seed), waypoint_spacing, waypoint_skip_radius
        self.off_road_s, self.match_radius, self.minor_green = off_road_hand_back_s, match_radius, minor_green
        self.retake_after_stop, self.mark, self.color = retake_after_stop, mark, tuple(color)
        self.model = model if isinstance(model, Model) else (Model.default() if model is None else Model.load(model))
        self.map = Map.load(net_file or self._net_file())
        self.scene = Scene(self.map, self.model, seed=self.seed)
        self.dt_model = self.scene.step_rules.dt
        self.dt_sumo = conn.simulation.getDeltaT()
        ratio = self.dt_sumo / self.dt_model
        self.substeps = round(ratio)
        if self.substeps < 1 or abs(ratio - self.substeps) > 1e-6:
            raise ValueError(f"SUMO's step length is {self.dt_sumo:g} s, but the model steps {self.dt_model:g} s at a "
                             f"time: run SUMO with --step-length {self.dt_model:g} (or a whole multiple of it)")
        self._re = re.compile(self.select.id_regex) if self.select.id_regex else None
        self._links = []
        for lid in self.map.light_ids:
            tls, _, k = lid.rpartition(":")
            self._links.append((tls, int(k) if k.isdigit() else -1))
        self.cars: dict[str, _Car] = {}
        self._by_agent: dict[int, str] = {}
        self._offered: set[str] = set()
        self._waiting_stop: dict[str, int] = {}
        self._pending_target: dict[str, str] = {}
        self._vtype_param: dict[str, int] = {}
        self._sumo_colliding: set = set()
        self._driven_now = 0
        self._host_ids: list[int] = []
        self._host_states: list = []
        self.stats = Stats()
        self.on_hand_back: Callable[[str, HandBack], None] | None = None

    def _net_file(self) -> str:
        sim = self.conn.simulation
        net = sim.getOption("net-file")
        if not net:
            raise ValueError("SUMO has no net-file option: pass net_file")
        if not os.path.isabs(net) and not os.path.exists(net):
            cfg = sim.getOption("configuration-file")
            if cfg:
                net = os.path.join(os.path.dirname(cfg), net)
        return net

    # -- public -------------------------------------------------------------

    def step(self) -> None:
        """One SUMO step, then update()."""
        self.conn.simulationStep()
        self.update()

    def driven(self) -> list[str]:
        return sorted(i for i, c in self.cars.items() if c.driven)

    def is_driven(self, vid: str) -> bool:
        c = self.cars.get(vid)
        return c is not None and c.driven

    def take(self, vid: str) -> bool:
        """Takes vehicle `vid` now, whatever the selection says."""
        if vid not in self.cars:
            if vid not in self.conn.vehicle.getIDList():
                return False
            self._offered.add(vid)
            self._add_agent(vid)
        c = self.cars[vid]
        if c.driven:
            return False
        self._waiting_stop.pop(vid, None)
        return self._drive(vid, c)

    def hand_back(self, vid: str) -> bool:
        c = self.cars.get(vid)
        if c is None or not c.driven:
            return False
        self._give_back(vid, c, HandBack.REQUESTED)
        return True

    def hand_back_all(self) -> None:
        """Gives every driven car back (before detaching from a simulation that goes on)."""
        for vid in self.driven():
            self.hand_back(vid)

    def update(self) -> None:
        """After each SUMO step: new and gone vehicles, mirrored states and
        lights, the model's step(s), driven cars written back."""
        sim = self.conn.simulation
        self.stats.sumo_teleports += sim.getStartingTeleportNumber()
        now = set()
        for col in sim.getCollisions():
            now.add(tuple(sorted((col.collider, col.victim))))
        self.stats.sumo_collisions_reported += len(now - self._sumo_colliding)
        self._sumo_colliding = now
        self._sync()
        self._mirror_lights()
        for j in range(self.substeps):
            if j > 0 and self._host_ids:
                t = j * self.dt_model
                self.scene.set_agent_states(self._host_ids, [(x + t * v * math.cos(h), y + t * v * math.sin(h), h, v)
                                                             for x, y, h, v in self._host_states])
            self.scene.step()
            self.stats.model_steps += 1
            self._count_events()
        self._write_back()
        self.stats.steps += 1

    # -- internals ----------------------------------------------------------

    def _sumo_state(self, vid, length):
        v = self.conn.vehicle
        x, y = v.getPosition(vid)
        return state_from_sumo(x, y, v.getAngle(vid), v.getSpeed(vid), length)

    def _add_agent(self, vid):
        v = self.conn.vehicle
        length = v.getLength(vid)
        vtype = v.getTypeID(vid)
        rear = self.conn.vehicletype.getParameter(vtype, "citra.rearAxleOffset")
        try:
            rear = float(rear)
        except ValueError:
            rear = -1.0
        if not 0 < rear < length:
            rear = 0.3 * length
        agent = self.scene.add_agent(self._sumo_state(vid, length), body=(length, v.getWidth(vid), rear),
                                     mode=ControlMode.HOST)
        self.cars[vid] = _Car(agent, length)
        self._by_agent[agent] = vid
        return vtype

    def _wanted(self, vid, vtype) -> bool:
        s, v = self.select, self.conn.vehicle
        if s.max_controlled >= 0 and self._driven_now >= s.max_controlled:
            return False
        if s.use_param:
            p = _tristate(v.getParameter(vid, "citra.control"))
            if p < 0:
                if vtype not in self._vtype_param:
                    self._vtype_param[vtype] = _tristate(self.conn.vehicletype.getParameter(vtype, "citra.control"))
                p = self._vtype_param[vtype]
            if p >= 0:
                return p == 1
        vclass = v.getVehicleClass(vid)
        t = self.conn.simulation.getTime()
        if s.vclasses and vclass not in s.vclasses:
            return False
        if s.vtypes and vtype not in s.vtypes:
            return False
        if self._re is not None and not self._re.fullmatch(vid):
            return False
        if not s.begin <= t <= s.end:
            return False
        x, y = v.getPosition(vid)
        if s.region is not None and not (s.region[0] <= x <= s.region[2] and s.region[1] <= y <= s.region[3]):
            return False
        if s.share < 1.0 and not (stable_hash(vid, self.seed) >> 11) / float(1 << 53) < s.share:
            return False
        if s.predicate is not None:
            return bool(s.predicate(VehicleInfo(vid, vtype, vclass, x, y, v.getLength(vid), v.getWidth(vid), t)))
        return True

    def _plan(self, vid, c) -> bool:
        stops = self.conn.vehicle.getStops(vid, 1)
        stop = stops[0] if stops else None
        c.stop_key = f"{stop.lane}@{stop.endPos}" if stop else ""
        wps, at_stop, edges = plan_route(self.conn, vid, self.spacing, stop, 0.5 * c.length,
                                         self.scene.step_rules.waypoint_radius)
        c.ends_at_stop = at_stop
        if len(wps) < 2:
            return False
        c.wps, c.plan_edges, c.off_plan_run, c.wp_base, c.wp_shown = wps, edges, 0, 0, -1
        self.scene.set_waypoints(c.agent, [w[:2] for w in wps])
        return True

    def _missed_turn(self, vid, c) -> bool:
        """A second along an edge the plan does not run on, heading along it (CoSim::Impl::missed_turn)."""
        v = self.conn.vehicle
        road = v.getRoadID(vid)
        off = bool(road) and not road.startswith(":") and road not in c.plan_edges
        if off:
            lane = v.getLaneID(vid)
            d = abs(v.getAngle(vid) - self.conn.lane.getAngle(lane, v.getLanePosition(vid))) % 360.0 if lane else 180.0
            off = min(d, 360.0 - d) < 60.0
        c.off_plan_run = c.off_plan_run + 1 if off else 0
        return c.off_plan_run >= max(1, round(1.0 / self.dt_sumo))

    def _replan_from_here(self, vid, c) -> bool:
        """A route from the car's edge to its destination, and waypoints along it; False: none."""
        self.stats.missed_turns += 1
        if not c.destination:
            return False
        try:
            self.conn.vehicle.changeTarget(vid, c.destination)
        except Exception:  # noqa: BLE001 - no way from here: SUMO drives it to the end of the route it has
            return False
        c.route_seen = tuple(self.conn.vehicle.getRoute(vid))  # our change, not a reroute to follow
        return self._plan(vid, c)

    def _drive(self, vid, c) -> bool:
        v = self.conn.vehicle
        if not self._plan(vid, c):
            return False
        c.driven = True
        c.max_speed, c.speed_factor = v.getMaxSpeed(vid), v.getSpeedFactor(vid)
        c.tau, c.decel = v.getTau(vid), max(0.5, v.getDecel(vid))
        c.route_seen = tuple(v.getRoute(vid))
        c.destination = c.route_seen[-1] if c.route_seen else ""
        c.speed_mode, c.lane_change_mode = v.getSpeedMode(vid), v.getLaneChangeMode(vid)
        c.off_road_run = 0
        self.scene.set_agent_state(c.agent, self._sumo_state(vid, c.length))
        self.scene.set_control_mode(c.agent, ControlMode.MODEL)
        v.setSpeedMode(vid, 0)
        v.setLaneChangeMode(vid, 0)
        if self.mark:
            c.color = tuple(v.getColor(vid))
            v.setParameter(vid, "citra.controlled", "1")
            v.setColor(vid, self.color)
        if not c.ever_driven:
            self.stats.citra_vehicles += 1
        c.ever_driven = True
        self._driven_now += 1
        return True

    def _restore_target(self, vid, dest):
        if not dest:
            return
        r = self.conn.vehicle.getRoute(vid)
        if r and r[-1] == dest:
            return
        try:
            self.conn.vehicle.changeTarget(vid, dest)
        except Exception:  # noqa: BLE001 - no way there: SUMO drives it to its route's end
            pass

    @staticmethod
    def _brake_gap(c, speed: float) -> float:
        """At most SUMO's brake gap (MSCFModel::brakeGap)."""
        return speed * c.tau + speed * speed / (2.0 * c.decel)

    def _drop_unreachable_stop(self, vid, c):
        """A stop that fails SUMO's own test (position + brake gap before its end),
        which SUMO applies again the step after a placement that changed the
        route and then ends the simulation: dropped (CoSim::Impl::drop_unreachable_stop)."""
        v = self.conn.vehicle
        stops, lane = v.getStops(vid, 1), v.getLaneID(vid)
        if not stops or not lane or self.conn.lane.getEdgeID(stops[0].lane) != self.conn.lane.getEdgeID(lane):
            return
        if v.getLanePosition(vid) + self._brake_gap(c, v.getSpeed(vid)) <= stops[0].endPos:
            return
        try:
            v.replaceStop(vid, 0, "")
            self.stats.stops_dropped += 1
        except Exception:  # noqa: BLE001 - SUMO refused: it reports the stop as it would have
            pass

    def _give_back(self, vid, c, why: HandBack):
        v, st = self.conn.vehicle, self.stats
        c.driven = False
        self._driven_now -= 1
        self.scene.set_control_mode(c.agent, ControlMode.HOST)
        self.scene.clear_target_speed(c.agent)
        st.handed_back += 1
        attr = {HandBack.OFF_ROAD: "handed_back_off_road", HandBack.UNPLACEABLE: "handed_back_unplaceable",
                HandBack.REQUESTED: "handed_back_requested", HandBack.STOP: "handed_back_stop"}.get(why)
        if attr:
            setattr(st, attr, getattr(st, attr) + 1)
        v.setSpeedMode(vid, c.speed_mode)
        v.setLaneChangeMode(vid, c.lane_change_mode)
        if not v.getLaneID(vid):  # beside every lane: SUMO cannot drive it until it is put on one
            x, y = v.getPosition(vid)
            try:
                v.moveToXY(vid, "", -1, x, y, v.getAngle(vid), 0, 100.0)
            except Exception:  # noqa: BLE001
                pass
            if c.destination:
                self._pending_target[vid] = c.destination
        else:
            self._restore_target(vid, c.destination)
        if self.mark:
            v.setColor(vid, c.color)
            v.setParameter(vid, "citra.controlled", "0")
            v.setParameter(vid, "citra.handBack", why.value)
        if why is HandBack.STOP:
            self._drop_unreachable_stop(vid, c)
        if why is HandBack.STOP and self.retake_after_stop:
            self._waiting_stop[vid] = len(v.getStops(vid))
        if self.on_hand_back is not None:
            self.on_hand_back(vid, why)

    def _forget(self, vid):
        c = self.cars.pop(vid)
        self.scene.remove_agent(c.agent)
        if c.driven:
            self._driven_now -= 1
        del self._by_agent[c.agent]
        self._waiting_stop.pop(vid, None)
        self._pending_target.pop(vid, None)

    def _sync(self):
        v, st = self.conn.vehicle, self.stats
        ids = v.getIDList()
        present = set(ids)
        arrived = set(self.conn.simulation.getArrivedIDList())
        for vid in [i for i in self.cars if i not in present]:
            c = self.cars[vid]
            if c.driven:
                st.removed_by_sumo += 1
            elif vid in arrived and not c.ever_driven:
                st.sumo_arrived += 1
            self._forget(vid)
        self._host_ids, self._host_states = [], []
        for vid in ids:
            c = self.cars.get(vid)
            if c is None:
                vtype = self._add_agent(vid)
                if vid not in self._offered:
                    self._offered.add(vid)
                    if not (self._wanted(vid, vtype) and self._drive(vid, self.cars[vid])):
                        st.sumo_vehicles += 1
                continue
            if not c.driven:
                self._host_ids.append(c.agent)
                self._host_states.append(self._sumo_state(vid, c.length))
                continue
            r = tuple(v.getRoute(vid))
            if r != c.route_seen:
                road = v.getRoadID(vid)
                ours = bool(r) and len(r) <= 2 and (r[-1] != c.destination or r[-1] == road or road.startswith(":"))
                if not ours:
                    st.rerouted += 1
                    c.destination = r[-1] if r else ""
                    if not self._plan(vid, c):
                        c.route_seen = r
                        self._give_back(vid, c, HandBack.STOP if c.ends_at_stop else HandBack.ROUTE_END)
                        continue
                c.route_seen = r
            stops = v.getStops(vid, 1)
            key = f"{stops[0].lane}@{stops[0].endPos}" if stops else ""
            if key != c.stop_key and not self._plan(vid, c):
                self._give_back(vid, c, HandBack.STOP if c.ends_at_stop else HandBack.ROUTE_END)
                continue
            if self._missed_turn(vid, c) and not self._replan_from_here(vid, c):
                self._give_back(vid, c, HandBack.ROUTE_END)
        if self._host_ids:
            self.scene.set_agent_states(self._host_ids, self._host_states)
        for vid, dest in list(self._pending_target.items()):
            if v.getLaneID(vid):
                self._restore_target(vid, dest)
                del self._pending_target[vid]
        for vid, n in list(self._waiting_stop.items()):
            c = self.cars.get(vid)
            if c is None or c.driven:
                continue
            if not v.getStopState(vid) & 1 and len(v.getStops(vid)) < n:
                del self._waiting_stop[vid]
                if self._drive(vid, c):
                    st.retaken += 1

    def _mirror_lights(self):
        if not self._links:
            return
        states, out = {}, []
        for tls, k in self._links:
            if tls not in states:
                states[tls] = self.conn.trafficlight.getRedYellowGreenState(tls)
            s = states[tls]
            out.append(_light(s[k], self.minor_green) if 0 <= k < len(s) else LightState.OFF)
        self.scene.set_light_states(out)

    def _count_events(self):
        st = self.stats
        self._reports = self.scene.agents()
        for r in self._reports:
            c = self.cars[self._by_agent[r.id]]
            if r.collision and not c.colliding:
                if c.driven:
                    st.citra_collisions += 1
                else:
                    st.sumo_collisions += 1
            if r.off_road and not c.off_road:
                if c.driven:
                    st.citra_off_road += 1
                else:
                    st.sumo_off_road += 1
            if r.red_light_violations > c.red_lights:
                if c.driven:
                    st.citra_red_lights += r.red_light_violations - c.red_lights
                else:
                    st.sumo_red_lights += r.red_light_violations - c.red_lights
            c.colliding, c.off_road, c.red_lights = r.collision, r.off_road, r.red_light_violations
            if c.driven:
                c.off_road_run = c.off_road_run + 1 if r.off_road else 0

    def _write_back(self):
        limit = math.ceil(self.off_road_s / self.dt_model) if self.off_road_s > 0 else -1
        back = []
        for r in self._reports:
            vid = self._by_agent[r.id]
            c = self.cars[vid]
            if not c.driven:
                continue
            cur = c.wp_base + r.waypoints_reached
            # The last waypoint passed within the skip radius without being reached counts as reached.
            if cur + 1 == len(c.wps) and cur > 0:
                (ax, ay), (bx, by) = c.wps[cur - 1][:2], c.wps[cur][:2]
                ex, ey = r.state.x - bx, r.state.y - by
                if ex * (bx - ax) + ey * (by - ay) > 0 and math.hypot(ex, ey) < self.skip_radius:
                    cur += 1
            # Near a stop: SUMO takes the car back while it can still brake for it by its own
            # rule, 2 m to spare, at the faster of the model's speed and SUMO's (which SUMO
            # derives from the last placement's displacement).
            if c.ends_at_stop and cur < len(c.wps):
                left = c.wps[cur][3] + math.hypot(r.state.x - c.wps[cur][0], r.state.y - c.wps[cur][1])
                if left < STOP_LOOKOUT and left <= self._brake_gap(
                        c, max(r.state.speed, self.conn.vehicle.getSpeed(vid))) + 2.0:
                    cur = len(c.wps)
            if cur >= len(c.wps):
                if not c.ends_at_stop:
                    self.stats.citra_reached_end += 1
                back.append((vid, HandBack.STOP if c.ends_at_stop else HandBack.ROUTE_END))
                continue
            if limit >= 0 and c.off_road_run > limit:
                back.append((vid, HandBack.OFF_ROAD))
                continue
            if cur + 1 < len(c.wps):
                (ax, ay), (bx, by) = c.wps[cur][:2], c.wps[cur + 1][:2]
                ex, ey = r.state.x - ax, r.state.y - ay
                if ex * (bx - ax) + ey * (by - ay) > 0 and math.hypot(ex, ey) < self.skip_radius:
                    cur += 1
                    c.wp_base = cur
                    self.scene.set_waypoints(r.id, [w[:2] for w in c.wps[cur:]])
                    self.stats.waypoints_skipped += 1
            if cur != c.wp_shown:
                c.wp_shown = cur
                self.scene.set_target_speed(r.id, max(0.0, min(c.max_speed, c.speed_factor * c.wps[cur][2])))
            fx, fy, angle = front_from_state((r.state.x, r.state.y, r.state.heading), c.length)
            try:
                self.conn.vehicle.moveToXY(vid, "", -1, fx, fy, angle, 2, self.match_radius)
            except Exception:  # noqa: BLE001 - TraCIException (traci) or its libsumo twin
                back.append((vid, HandBack.UNPLACEABLE))
        for vid, why in back:
            self._give_back(vid, self.cars[vid], why)


__all__ = ["CoSim", "HandBack", "MinorGreen", "Selection", "Stats", "VehicleInfo", "front_from_state",
           "import_traci", "plan_route", "stable_hash", "state_from_sumo"]
