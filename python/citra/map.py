"""Maps: SUMO, Lanelet2 and JSON files, or geometry handed over by a host."""
from __future__ import annotations

import ctypes as C
import math
import os
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from . import _cdefs, _library
from ._handle import Handle
from .errors import CitraError, Status
from .types import BoundaryKind, Bounds, Lane, LaneGeometry, LanePosition, StopLine, YieldLine

# File name endings and their loaders.
_FORMATS = {"sumo": ".net.xml", "lanelet2": ".osm", "json": ".json"}


def _format_of(path: Path) -> str:
    # A gzipped file (x.net.xml.gz) is read as it is: the library finds gzip
    # by its magic bytes, so only the ending before ".gz" names the format.
    name = path.name[:-3] if path.name.endswith(".gz") else path.name
    for fmt, ending in _FORMATS.items():
        if name.endswith(ending):
            return fmt
    raise CitraError(Status.INVALID_ARGUMENT, f"{path}: unknown map format (expected .net.xml, .osm or .json, "
                     "each optionally gzipped (.gz), or pass format=)", "loading a map")


def _points(points, what: str) -> np.ndarray:
    """[n, 2] float64, C-contiguous: the memory layout of citra_point[n]."""
    arr = np.ascontiguousarray(points, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise CitraError(Status.INVALID_ARGUMENT, f"{what}: expected [n, 2] points, got shape {arr.shape}", what)
    return arr


def _point_ptr(arr: np.ndarray):
    return arr.ctypes.data_as(C.POINTER(_cdefs.citra_point))


def _map_options(left_handed: bool, origin_lat: float, origin_lon: float,
                 junctions_from_lanes: bool = False) -> _cdefs.citra_map_options:
    """The loaders' defaults (citra_map_options_default) with these set."""
    opts = _cdefs.sized(_cdefs.citra_map_options)
    _library.check(_library.library().citra_map_options_default(C.byref(opts)), "map options")
    opts.left_handed, opts.origin_lat, opts.origin_lon = bool(left_handed), float(origin_lat), float(origin_lon)
    opts.junctions_from_lanes = bool(junctions_from_lanes)
    return opts


class Map(Handle):
    """A loaded map: immutable, shareable between scenes and threads.

        m = Map.load("city.net.xml")          # or .osm (Lanelet2), .json
        m.bounds, m.light_ids

    Scenes keep the map alive in the library, so closing it while scenes
    use it is fine.
    """

    _free_function = "citra_map_free"

    def __init__(self, ptr: C.c_void_p, source: str):
        super().__init__(ptr, f"map {source}")
        self.path = source
        lib = _library.library()
        n = C.c_size_t()
        _library.check(lib.citra_map_light_count(ptr, C.byref(n)), f"{source}: light count")
        self.light_ids: list[str] = [
            _library.read_string(lib.citra_map_light_id, ptr, i, context=f"{source}: light id {i}")
            for i in range(n.value)]
        b = _cdefs.citra_bounds()
        _library.check(lib.citra_map_bounds(ptr, C.byref(b)), f"{source}: bounds")
        self.bounds = Bounds(b.min_x, b.min_y, b.max_x, b.max_y)

    @classmethod
    def load(cls, path: str | os.PathLike, *, format: str | None = None, left_handed: bool = False,
             origin_lat: float = 0.0, origin_lon: float = 0.0, junctions_from_lanes: bool = False) -> "Map":
        """Loads a map file, plain or gzipped. `format` ("sumo", "lanelet2" or
        "json") defaults to the file name's ending (".gz" aside). `left_handed`: the source has y south (CARLA);
        y is mirrored. `origin_lat`/`origin_lon`: Lanelet2's projection origin
        for nodes without local coordinates. `junctions_from_lanes` (SUMO):
        a junction with internal car lanes is drawn by them, not by its
        polygon (citra_map_options.junctions_from_lanes)."""
        path = Path(path)
        fmt = format or _format_of(path)
        if fmt not in _FORMATS:
            raise CitraError(Status.INVALID_ARGUMENT, f"unknown map format {fmt!r} (one of {sorted(_FORMATS)})",
                             f"loading map {path}")
        lib = _library.library()
        loader = getattr(lib, f"citra_map_load_{fmt}")
        opts = _map_options(left_handed, origin_lat, origin_lon, junctions_from_lanes)
        out = C.c_void_p()
        _library.check(loader(os.fsencode(path), C.byref(opts), C.byref(out)), f"loading map {path}")
        return cls(out, str(path))

    @classmethod
    def from_geometry(cls, polygons: Iterable[Sequence] = (), *, triangles=None,
                      boundaries: Iterable[tuple[Sequence, BoundaryKind]] = (),
                      stop_lines: Iterable[StopLine] = (), lanes: Iterable[LaneGeometry] = (),
                      yield_lines: Iterable[YieldLine] = (), left_handed: bool = False) -> "Map":
        """Builds a map from host geometry (a game engine's, say).

        polygons: drivable polygons, each [n >= 3, 2] points.
        triangles: drivable triangles, [3 t, 2] or [t, 3, 2] points (a render mesh).
        boundaries: (points [n >= 2, 2], BoundaryKind) lane boundaries.
        stop_lines: StopLine(a, b, direction, light_id); lines may share a light.
        lanes: LaneGeometry(points, width, successors, left, right, speed_limit, id): routes and lane
            queries use them, and so do the birdview planes that read lanes (the default model's
            oncoming_lanes plane is empty on a map without lanes).
        yield_lines: YieldLine(a, b, direction, share): give-way lines (the yield_lines plane).
        """
        polys = [_points(p, "polygon") for p in polygons]
        lines = [(_points(p, "boundary"), BoundaryKind(k)) for p, k in boundaries]
        stops = [StopLine(*s) for s in stop_lines]
        tri = _points(np.reshape(triangles, (-1, 2)), "triangles") if triangles is not None else np.zeros((0, 2))
        if len(tri) % 3:
            raise CitraError(Status.INVALID_ARGUMENT, f"{len(tri)} triangle points is not a multiple of 3", "triangles")
        c_polys = (_cdefs.citra_polygon * len(polys))(*[_cdefs.citra_polygon(_point_ptr(p), len(p)) for p in polys])
        c_lines = (_cdefs.citra_polyline * len(lines))(
            *[_cdefs.citra_polyline(_point_ptr(p), len(p), int(k)) for p, k in lines])
        c_stops = (_cdefs.citra_stop_line * len(stops))(
            *[_cdefs.citra_stop_line(_cdefs.citra_point(*s.a), _cdefs.citra_point(*s.b),
                                     _cdefs.citra_point(*s.direction), s.light_id.encode()) for s in stops])
        lane_list = [LaneGeometry(*ln) if not isinstance(ln, LaneGeometry) else ln for ln in lanes]
        centres = [_points(ln.points, f"lane {k} points") for k, ln in enumerate(lane_list)]
        succs = [np.ascontiguousarray(ln.successors, dtype=np.uintp) for ln in lane_list]

        def side(v, k, name):
            if v is None:
                return -1
            if int(v) < 0:
                raise CitraError(Status.INVALID_ARGUMENT, f"lane {k} {name} is {v}: an index into lanes, or None",
                                 "map from geometry")
            return int(v)
        c_lanes = (_cdefs.citra_lane * len(lane_list))(*[
            _cdefs.citra_lane(None if ln.id is None else str(ln.id).encode(), _point_ptr(c), len(c), float(ln.width),
                              0.0 if ln.speed_limit is None else float(ln.speed_limit),
                              s.ctypes.data_as(C.POINTER(C.c_size_t)) if len(s) else None, len(s),
                              side(ln.left, k, "left"), side(ln.right, k, "right"))
            for k, (ln, c, s) in enumerate(zip(lane_list, centres, succs))])
        ylist = [YieldLine(*y) for y in yield_lines]
        c_yields = (_cdefs.citra_yield_line * len(ylist))(
            *[_cdefs.citra_yield_line(_cdefs.citra_point(*y.a), _cdefs.citra_point(*y.b),
                                      _cdefs.citra_point(*y.direction), float(y.share)) for y in ylist])
        geometry = _cdefs.sized(_cdefs.citra_map_geometry, polygons=c_polys, polygon_count=len(polys),
                                triangles=_point_ptr(tri) if len(tri) else None, triangle_count=len(tri) // 3,
                                boundaries=c_lines, boundary_count=len(lines), stop_lines=c_stops,
                                stop_line_count=len(stops), lanes=c_lanes, lane_count=len(lane_list),
                                yield_lines=c_yields, yield_line_count=len(ylist))
        opts = _map_options(left_handed, 0.0, 0.0)
        out = C.c_void_p()
        _library.check(_library.library().citra_map_from_geometry(C.byref(geometry), C.byref(opts), C.byref(out)),
                       "map from geometry")
        return cls(out, "from geometry")

    def save_json(self, path: str | os.PathLike) -> None:
        """Writes the map in control-itra's JSON format (docs/map-json.md)."""
        _library.check(_library.library().citra_map_save_json(self._handle, os.fsencode(path)), f"saving {path}")

    def fit_view(self, width: int, height: int, *, region: Sequence[float] | None = None, margin: int = 0) -> dict:
        """The north-up view of a `width` x `height` picture that shows the
        whole map, or `region` (min_x, min_y, max_x, max_y), with `margin`
        blank pixels at least on every side: a dict of center,
        meters_per_pixel, width and height, ready for
        `Scene.render_topdown(**view)` and `Scene.write_png(path, **view)`."""
        r = None if region is None else _cdefs.citra_bounds(*(float(v) for v in region))
        v = _cdefs.citra_view()
        _library.check(_library.library().citra_map_fit_view(self._handle, C.byref(r) if r is not None else None,
                                                             int(width), int(height), int(margin), C.byref(v)),
                       f"{self.path}: fit view")
        return {"center": (v.center_x, v.center_y), "meters_per_pixel": v.meters_per_pixel,
                "width": v.width, "height": v.height}

    def load_light_programs(self, path: str | os.PathLike, *, format: str | None = None,
                            stop_lines: str | os.PathLike | None = None, left_handed: bool = False,
                            match_radius: float = 3.0, offsets: Sequence[float] | None = None,
                            random_start: bool = False, seed: int = 0) -> "Map":
        """A new map, this one with the light programs of `path` in place of
        its own (citra_map_load_light_programs); this map is unchanged.
        `format`: "citra" (our program file) or "torchdrivesim" (a CARLA
        `*_traffic_light_controller.json`, matched to the map's lights through
        `stop_lines`, by default its `*_stoplines.json` sibling; `left_handed`
        as the map was loaded); by default from the name. `offsets`: seconds
        into each program's cycle at time 0, one per program in file order."""
        path = Path(path)
        if format is None:
            name = path.name[:-3] if path.name.endswith(".gz") else path.name
            format = "torchdrivesim" if name.endswith("_traffic_light_controller.json") else "citra"
        formats = {"citra": 0, "torchdrivesim": 1}
        if format not in formats:
            raise CitraError(Status.INVALID_ARGUMENT, f"unknown light-program format {format!r} (one of "
                             f"{sorted(formats)})", f"loading light programs {path}")
        lib = _library.library()
        opts = _cdefs.citra_light_program_options(C.sizeof(_cdefs.citra_light_program_options))
        _library.check(lib.citra_light_program_options_default(C.byref(opts)), "light-program options")
        opts.format = formats[format]
        stop = os.fsencode(stop_lines) if stop_lines is not None else None
        opts.stop_lines_path = stop
        opts.left_handed = bool(left_handed)
        opts.match_radius = float(match_radius)
        offs = None
        if offsets is not None:
            offs = np.ascontiguousarray(offsets, dtype=np.float64)
            opts.offsets = offs.ctypes.data_as(C.POINTER(C.c_double))
            opts.offset_count = offs.size
        opts.random_start = bool(random_start)
        opts.seed = int(seed)
        out = C.c_void_p()
        _library.check(lib.citra_map_load_light_programs(self._handle, os.fsencode(path), C.byref(opts), C.byref(out)),
                       f"loading light programs {path}")
        return Map(out, f"{self.path} + {path}")

    @property
    def light_program_count(self) -> int:
        n = C.c_size_t()
        _library.check(_library.library().citra_map_light_program_count(self._handle, C.byref(n)), "light programs")
        return n.value

    def light_program_of(self, light: int) -> int | None:
        """The program that sets light index `light` when programs run, or
        None when no program does (it shows what the host sets, OFF until then)."""
        n = C.c_size_t()
        st = _library.library().citra_map_light_program_of(self._handle, int(light), C.byref(n))
        if st == Status.NOT_FOUND:
            return None
        _library.check(st, f"program of light {light}")
        return n.value

    def light_states_at(self, time: float) -> np.ndarray:
        """uint32 [lights] (LightState values): what each light shows at scene
        time `time` when the map's programs run; OFF where no program sets it."""
        out = np.zeros(len(self.light_ids), dtype=np.uint32)
        _library.check(_library.library().citra_map_light_states_at(
            self._handle, float(time), out.ctypes.data_as(C.POINTER(C.c_uint32)), out.size), f"light states at {time}")
        return out

    def save_light_programs(self, path: str | os.PathLike) -> None:
        """Writes the map's light programs as our light-program file."""
        _library.check(_library.library().citra_map_save_light_programs(self._handle, os.fsencode(path)),
                       f"saving {path}")

    def light_mapping(self, other_ids: Sequence) -> np.ndarray:
        """For each of this map's lights (in map order), the position of the
        same id in `other_ids` (a dataset's or a host's light list), or -1.
        Ids compare as strings."""
        pos = {str(k): j for j, k in enumerate(other_ids)}
        return np.array([pos.get(k, -1) for k in self.light_ids], dtype=np.int64)

    # -- lanes (maps from SUMO, Lanelet2 and JSON have them; host geometry has those it was given) --

    @property
    def lane_count(self) -> int:
        n = C.c_size_t()
        _library.check(_library.library().citra_map_lane_count(self._handle, C.byref(n)), "lane count")
        return n.value

    def lane(self, index: int) -> Lane:
        """Lane `index` (0 .. lane_count - 1): centre line, width, length,
        speed limit, successors, predecessors, neighbours."""
        lib = _library.library()
        i = int(index)
        info = _cdefs.sized(_cdefs.citra_lane_info)
        _library.check(lib.citra_map_lane_info(self._handle, i, C.byref(info)), f"lane {i}")
        pts = (_cdefs.citra_point * info.point_count)()
        n = C.c_size_t()
        _library.check(lib.citra_map_lane_points(self._handle, i, pts, info.point_count, C.byref(n)), f"lane {i} points")
        succ = (C.c_size_t * max(info.successor_count, 1))()
        _library.check(lib.citra_map_lane_successors(self._handle, i, succ, info.successor_count, C.byref(n)),
                       f"lane {i} successors")
        pred = (C.c_size_t * max(info.predecessor_count, 1))()
        _library.check(lib.citra_map_lane_predecessors(self._handle, i, pred, info.predecessor_count, C.byref(n)),
                       f"lane {i} predecessors")
        return Lane(index=i, id=_library.read_string(lib.citra_map_lane_id, self._handle, i, context=f"lane {i} id"),
                    width=info.width, length=info.length, speed_limit=info.speed_limit,
                    points=np.array([(p.x, p.y) for p in pts], dtype=np.float64).reshape(-1, 2),
                    successors=tuple(succ[k] for k in range(info.successor_count)),
                    predecessors=tuple(pred[k] for k in range(info.predecessor_count)),
                    left=info.left if info.has_left else None, right=info.right if info.has_right else None)

    def lane_pose_at(self, lane: int, s: float) -> tuple[float, float, float]:
        """(x, y, heading) of lane `lane`'s centre line at arc length `s` m
        (clamped to the lane), the heading being the lane's direction there."""
        out = _cdefs.citra_pose()
        _library.check(_library.library().citra_map_lane_pose_at(self._handle, int(lane), float(s), C.byref(out)),
                       f"lane {lane} pose at {s}")
        return out.x, out.y, out.heading

    def nearest_lane(self, x: float, y: float, heading: float,
                     max_heading_difference: float = math.pi) -> LanePosition | None:
        """The lane nearest to the pose among those whose direction differs
        from `heading` by at most `max_heading_difference` (rad), or None."""
        pose = _cdefs.citra_pose(float(x), float(y), float(heading))
        out = _cdefs.citra_lane_position()
        st = _library.library().citra_map_nearest_lane(self._handle, C.byref(pose), float(max_heading_difference),
                                                       C.byref(out))
        if st == Status.NOT_FOUND:
            return None
        _library.check(st, "nearest lane")
        return LanePosition(out.lane, out.s, out.lateral_offset, out.heading_difference)

    def point_on_road(self, x: float, y: float) -> bool:
        """Whether (x, y) lies on the drivable area."""
        out = C.c_bool()
        _library.check(_library.library().citra_map_point_on_road(self._handle, float(x), float(y), C.byref(out)),
                       "point on road")
        return bool(out.value)

    def light_stop_lines(self, light: int) -> list[StopLine]:
        """The stop lines of light index `light` (as `light_ids`): none for a
        Lanelet2 light without `ref_line`, one per incoming lane in SUMO."""
        lib = _library.library()
        i = int(light)
        n = C.c_size_t()
        st = lib.citra_map_light_stop_lines(self._handle, i, None, 0, C.byref(n))
        if st not in (Status.OK, Status.BUFFER_TOO_SMALL):
            _library.check(st, f"stop lines of light {i}")
        buf = (_cdefs.citra_light_stop_line * max(n.value, 1))()
        _library.check(lib.citra_map_light_stop_lines(self._handle, i, buf, n.value, C.byref(n)),
                       f"stop lines of light {i}")
        return [StopLine((b.a.x, b.a.y), (b.b.x, b.b.y), (b.direction.x, b.direction.y), self.light_ids[i])
                for b in buf[:n.value]]

    def __repr__(self) -> str:
        return f"Map({self.path!r}, lights={len(self.light_ids)}, bounds={tuple(self.bounds)})"
