//! Loading maps from files or from geometry passed by the host.

use std::ffi::c_char;
use std::path::Path;
use std::sync::Arc;

use super::ffi::{boundary, copy_string, finite, free_handle, handle, into_handle, slice, string, write_out, CResult};
use super::sized::{read_sized, read_sized_or, sized_prefix, write_sized};
use super::status::{citra_status, CError};
use crate::geometry::Vec2;
use crate::map::{BoundaryKind, Lane, LaneBoundary, LoadOptions, Map, MapParts, StopLine, YieldLine};

/// A loaded map. Immutable and thread-safe: any number of scenes on any
/// threads may share it. Scenes keep it alive, so it may be freed while
/// scenes use it.
pub struct citra_map {
    pub(crate) inner: Arc<Map>,
}

/// A point in the map frame (metres, x east, y north).
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct citra_point {
    /// Metres east.
    pub x: f64,
    /// Metres north.
    pub y: f64,
}

/// Options for every map loader (NULL: the defaults). This struct may
/// grow in later versions: set `size = sizeof(citra_map_options)`, fill it
/// with citra_map_options_default, then change what you need; fields past
/// an older host's `size` keep their defaults.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct citra_map_options {
    /// Set by the caller to sizeof(citra_map_options).
    pub size: usize,
    /// The source is left-handed (CARLA: y south): mirror y. The host then
    /// mirrors its own states the same way (y -> -y, heading -> -heading).
    pub left_handed: bool,
    /// Lanelet2: projection origin latitude (degrees) for lat/lon nodes.
    pub origin_lat: f64,
    /// Lanelet2: projection origin longitude (degrees) for lat/lon nodes.
    pub origin_lon: f64,
    /// SUMO: draw a junction that has internal car lanes by those lanes
    /// only, not by its `shape` polygon (which also covers the gores between
    /// them, where Lanelet2 and OpenDRIVE maps have no road). Default false.
    pub junctions_from_lanes: bool,
}

/// Lane boundary kinds (values of citra_polyline.kind).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum citra_boundary_kind {
    /// Solid paint.
    Solid = 0,
    /// Dashed paint.
    Dashed = 1,
    /// Curb or road border.
    RoadEdge = 2,
    /// Not painted (not drawn).
    Virtual = 3,
}

c_enum!(citra_boundary_kind <=> BoundaryKind { Solid => "solid", Dashed => "dashed", RoadEdge => "road edge", Virtual => "virtual" });

/// A polygon (the drivable area is the union of such polygons).
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct citra_polygon {
    /// `len` points, borrowed for the call; closed implicitly.
    pub points: *const citra_point,
    /// Number of points (3 or more).
    pub len: usize,
}

/// A lane boundary polyline.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct citra_polyline {
    /// `len` points, borrowed for the call.
    pub points: *const citra_point,
    /// Number of points (2 or more).
    pub len: usize,
    /// A citra_boundary_kind value.
    pub kind: u32,
}

/// A stop line governed by a traffic light.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct citra_stop_line {
    /// One end.
    pub a: citra_point,
    /// The other end.
    pub b: citra_point,
    /// Travel direction through the line (any length but zero).
    pub direction: citra_point,
    /// The light's id (NUL-terminated); stop lines may share a light.
    pub light_id: *const c_char,
}

/// A lane to drive along: routes (citra_map_route_poses), lane queries and
/// the birdview planes that read lanes (lane_centres, oncoming_lanes: the
/// default model reads lane directions, and sees none on a map without lanes).
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct citra_lane {
    /// Unique id (NUL-terminated, borrowed for the call), or NULL for the
    /// lane's index as a string ("0", "1", ...).
    pub id: *const c_char,
    /// The centre line in the travel direction, `len` points (2 or more
    /// distinct), borrowed for the call.
    pub points: *const citra_point,
    /// Number of points.
    pub len: usize,
    /// Width, metres (finite, > 0).
    pub width: f64,
    /// Speed limit, m/s (finite, > 0), or 0 for none.
    pub speed_limit: f64,
    /// Lanes one may drive into from this lane's end: indices into
    /// citra_map_geometry's `lanes`, `successor_count` of them, borrowed.
    pub successors: *const usize,
    /// Number of successors.
    pub successor_count: usize,
    /// The neighbour with the same direction on the left of travel: an
    /// index into `lanes`, or -1 for none.
    pub left: i64,
    /// The same on the right, or -1.
    pub right: i64,
}

/// A give-way line: where a lane enters a junction without the right of way
/// and no light governs it (the yield_lines birdview plane).
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct citra_yield_line {
    /// One end.
    pub a: citra_point,
    /// The other end.
    pub b: citra_point,
    /// Travel direction through the line (any length but zero).
    pub direction: citra_point,
    /// Share of the lane's links that yield, in (0, 1]: 1 for a minor road,
    /// 0.5 for a lane whose straight link has priority and whose turn does not.
    pub share: f64,
}

/// Map geometry handed over by a host (a game engine, say). Arrays are
/// borrowed for the call only; NULL is fine where the count is 0. This
/// struct may grow in later versions: set
/// `size = sizeof(citra_map_geometry)` and zero what you do not use
/// (`citra_map_geometry g = {sizeof g}`); parts past an older host's
/// `size` are empty.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct citra_map_geometry {
    /// Set by the caller to sizeof(citra_map_geometry).
    pub size: usize,
    /// Drivable polygons.
    pub polygons: *const citra_polygon,
    /// Number of polygons.
    pub polygon_count: usize,
    /// Drivable triangles as 3 * triangle_count points (a render mesh).
    pub triangles: *const citra_point,
    /// Number of triangles.
    pub triangle_count: usize,
    /// Lane boundaries.
    pub boundaries: *const citra_polyline,
    /// Number of boundaries.
    pub boundary_count: usize,
    /// Stop lines.
    pub stop_lines: *const citra_stop_line,
    /// Number of stop lines.
    pub stop_line_count: usize,
    /// Lanes (added after the first layout: a host compiled before them
    /// declares a smaller `size` and gives none).
    pub lanes: *const citra_lane,
    /// Number of lanes.
    pub lane_count: usize,
    /// Give-way lines.
    pub yield_lines: *const citra_yield_line,
    /// Number of give-way lines.
    pub yield_line_count: usize,
}

/// The geometry struct as hosts compiled before lanes knew it.
const GEOMETRY_MIN_SIZE: usize = sized_prefix!(citra_map_geometry, lanes);

/// Rust hosts and tests: an empty geometry with `size` set, so a literal
/// names only what it gives (`citra_map_geometry { polygons, polygon_count, ..Default::default() }`).
impl Default for citra_map_geometry {
    fn default() -> Self {
        citra_map_geometry {
            size: std::mem::size_of::<citra_map_geometry>(),
            polygons: std::ptr::null(),
            polygon_count: 0,
            triangles: std::ptr::null(),
            triangle_count: 0,
            boundaries: std::ptr::null(),
            boundary_count: 0,
            stop_lines: std::ptr::null(),
            stop_line_count: 0,
            lanes: std::ptr::null(),
            lane_count: 0,
            yield_lines: std::ptr::null(),
            yield_line_count: 0,
        }
    }
}

/// A map's bounding box.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct citra_bounds {
    /// Smallest x, metres.
    pub min_x: f64,
    /// Smallest y, metres.
    pub min_y: f64,
    /// Largest x, metres.
    pub max_x: f64,
    /// Largest y, metres.
    pub max_y: f64,
}

/// The first published layout ends after `origin_lon` (hosts built before
/// `junctions_from_lanes` pass 32 bytes and get its default).
const OPTIONS_MIN_SIZE: usize = sized_prefix!(citra_map_options, origin_lon);

fn default_options() -> citra_map_options {
    let d = LoadOptions::default();
    citra_map_options {
        size: std::mem::size_of::<citra_map_options>(),
        left_handed: d.left_handed,
        origin_lat: d.origin_lat,
        origin_lon: d.origin_lon,
        junctions_from_lanes: d.junctions_from_lanes,
    }
}

/// Fills `*out` with the loaders' defaults (right-handed, projection
/// origin 0, 0). Set `out->size = sizeof *out` first.
///
/// # Safety
/// `out` points to a citra_map_options whose `size` is set.
#[no_mangle]
pub unsafe extern "C" fn citra_map_options_default(out: *mut citra_map_options) -> citra_status {
    boundary(|| write_sized(out, default_options(), OPTIONS_MIN_SIZE, "out"))
}

fn options(opts: *const citra_map_options) -> CResult<LoadOptions> {
    let o = read_sized_or(opts, default_options(), OPTIONS_MIN_SIZE, "options")?;
    Ok(LoadOptions {
        left_handed: o.left_handed,
        origin_lat: finite("origin_lat", o.origin_lat)?,
        origin_lon: finite("origin_lon", o.origin_lon)?,
        junctions_from_lanes: o.junctions_from_lanes,
    })
}

type Loader = fn(&Path, &LoadOptions) -> crate::error::Result<Map>;

fn load(path: *const c_char, opts: *const citra_map_options, out: *mut *mut citra_map, loader: Loader) -> citra_status {
    boundary(|| {
        let p = string(path, "path")?;
        super::ffi::non_null(out, "out")?;
        let o = options(opts)?;
        let map = loader(Path::new(p), &o)?;
        write_out(out, into_handle(citra_map { inner: Arc::new(map) }), "out")
    })
}

/// Loads a Lanelet2 `.osm` map: lanelets become lane polygons (drivable area
/// = their union), their bounds lane boundaries, traffic-light regulatory
/// elements lights with stop lines. Nodes with `local_x`/`local_y` tags use
/// them; others are projected from lat/lon like lanelet2's UtmProjector with
/// the origin in `opts` (NULL = defaults: origin 0,0, right-handed).
/// Lanelet2 has no light timing: the lights show CITRA_LIGHT_STATE_OFF (not
/// drawn, never run) until the host sets them or light programs are loaded
/// onto the map (citra_map_load_light_programs: torchdrivesim's CARLA
/// controllers or our program file).
///
/// Every file loader reads gzipped files too (`.osm.gz`, `.net.xml.gz`,
/// `.json.gz`; found by the gzip magic bytes, whatever the name), with the
/// same 1 GiB cap on what they decompress to as on plain files: past it,
/// CITRA_STATUS_IO (a gzip bomb stops there); corrupt or truncated gzip
/// data gives CITRA_STATUS_MAP_FORMAT.
/// On success the caller owns `*out` (release with citra_map_free); on error
/// CITRA_STATUS_IO (missing, not a regular file, over 1 GiB) or
/// CITRA_STATUS_MAP_FORMAT with a message naming the file and the fault,
/// and `*out` is unchanged.
///
/// # Safety
/// `path` is NUL-terminated; `opts` is NULL or a readable citra_map_options with `size` set; `out` is writable.
#[no_mangle]
pub unsafe extern "C" fn citra_map_load_lanelet2(path: *const c_char, opts: *const citra_map_options, out: *mut *mut citra_map) -> citra_status {
    load(path, opts, out, crate::map::lanelet2::load_file)
}

/// Loads a SUMO `.net.xml`: lanes (shape and width) and junction shapes are
/// the drivable area, lane borders the boundaries, each controlled link
/// (`tl`, `linkIndex`) a light with id "TLID:INDEX" and a stop line at the
/// end of its incoming lane, `tlLogic` programs the light programs.
/// Coordinates stay SUMO's network coordinates (as TraCI and FCD output use).
/// Gzipped nets (`.net.xml.gz`) load as they are. Ownership and errors as
/// citra_map_load_lanelet2.
///
/// # Safety
/// As citra_map_load_lanelet2.
#[no_mangle]
pub unsafe extern "C" fn citra_map_load_sumo(path: *const c_char, opts: *const citra_map_options, out: *mut *mut citra_map) -> citra_status {
    load(path, opts, out, crate::map::sumo::load_file)
}

/// Loads a map in control-itra's own JSON format (docs/map-json.md).
/// Ownership and errors as citra_map_load_lanelet2.
///
/// # Safety
/// As citra_map_load_lanelet2.
#[no_mangle]
pub unsafe extern "C" fn citra_map_load_json(path: *const c_char, opts: *const citra_map_options, out: *mut *mut citra_map) -> citra_status {
    load(path, opts, out, crate::map::json::load_file)
}

fn points(p: *const citra_point, len: usize, what: &str) -> CResult<Vec<Vec2>> {
    Ok(slice(p, len, what)?.iter().map(|q| Vec2::new(q.x, q.y)).collect())
}

/// A line's travel direction, normalised; a zero one would never flag a crossing.
fn unit_direction(d: citra_point, what: &str) -> CResult<Vec2> {
    let dir = Vec2::new(d.x, d.y);
    if !(dir.is_finite() && dir.norm() > 0.0) {
        return Err(CError::new(citra_status::InvalidArgument, format!("{what} direction must be finite and non-zero")));
    }
    Ok(dir.normalized())
}

fn parts_from_geometry(g: &citra_map_geometry) -> CResult<MapParts> {
    let mut parts = MapParts::default();
    for (k, poly) in slice(g.polygons, g.polygon_count, "polygons")?.iter().enumerate() {
        if poly.len < 3 {
            return Err(CError::new(citra_status::InvalidArgument, format!("polygon {k} has {} points, 3 or more needed", poly.len)));
        }
        parts.drivable.push(points(poly.points, poly.len, &format!("polygon {k} points"))?);
    }
    let tri = points(g.triangles, g.triangle_count.checked_mul(3).ok_or_else(|| CError::new(citra_status::InvalidArgument, "triangle_count too large"))?, "triangles")?;
    parts.drivable.extend(tri.chunks(3).map(|t| t.to_vec()));
    for (k, line) in slice(g.boundaries, g.boundary_count, "boundaries")?.iter().enumerate() {
        let kind: BoundaryKind = citra_boundary_kind::parse(line.kind, &format!("boundary {k}: kind"))?.into();
        if line.len < 2 {
            return Err(CError::new(citra_status::InvalidArgument, format!("boundary {k} has {} points, 2 or more needed", line.len)));
        }
        parts.boundaries.push(LaneBoundary { points: points(line.points, line.len, &format!("boundary {k} points"))?, kind });
    }
    for (k, s) in slice(g.stop_lines, g.stop_line_count, "stop_lines")?.iter().enumerate() {
        let id = string(s.light_id, &format!("stop line {k} light_id"))?;
        let light = match parts.light_ids.iter().position(|l| l == id) {
            Some(i) => i,
            None => {
                parts.light_ids.push(id.to_string());
                parts.light_ids.len() - 1
            }
        };
        let direction = unit_direction(s.direction, &format!("stop line {k}"))?;
        parts.stop_lines.push(StopLine { a: Vec2::new(s.a.x, s.a.y), b: Vec2::new(s.b.x, s.b.y), direction, light });
    }
    for (k, y) in slice(g.yield_lines, g.yield_line_count, "yield_lines")?.iter().enumerate() {
        let direction = unit_direction(y.direction, &format!("yield line {k}"))?;
        // Map::new checks the ends and the share (in (0, 1]); an f64 share
        // outside f32's range would not survive the cast, so check it here.
        if !(y.share > 0.0 && y.share <= 1.0) {
            return Err(CError::new(citra_status::InvalidArgument, format!("yield line {k} share is {}, not in (0, 1]", y.share)));
        }
        parts.yield_lines.push(YieldLine { a: Vec2::new(y.a.x, y.a.y), b: Vec2::new(y.b.x, y.b.y), direction, share: y.share as f32 });
    }
    let lanes = slice(g.lanes, g.lane_count, "lanes")?;
    // Indices are checked against the count by the lane graph (Map::new), whose errors name the lane.
    let index = |v: i64, k: usize, side: &str| -> CResult<Option<usize>> {
        match v {
            -1 => Ok(None),
            v if v >= 0 => Ok(Some(usize::try_from(v).unwrap_or(usize::MAX))),
            v => Err(CError::new(citra_status::InvalidArgument, format!("lane {k} {side} is {v}: an index into lanes, or -1 for none"))),
        }
    };
    for (k, l) in lanes.iter().enumerate() {
        let id = if l.id.is_null() { k.to_string() } else { string(l.id, &format!("lane {k} id"))?.to_string() };
        if !(l.speed_limit == 0.0 || (l.speed_limit.is_finite() && l.speed_limit > 0.0)) {
            return Err(CError::new(citra_status::InvalidArgument, format!("lane {k} speed_limit is {}: finite and > 0, or 0 for none", l.speed_limit)));
        }
        parts.lanes.push(Lane {
            id,
            centre: points(l.points, l.len, &format!("lane {k} points"))?,
            width: l.width,
            speed_limit: (l.speed_limit > 0.0).then_some(l.speed_limit),
            successors: slice(l.successors, l.successor_count, &format!("lane {k} successors"))?.to_vec(),
            left: index(l.left, k, "left")?,
            right: index(l.right, k, "right")?,
        });
    }
    Ok(parts)
}

/// Builds a map from host geometry (polygons and/or triangles, polylines,
/// stop lines), for game engines. Geometry errors give
/// CITRA_STATUS_INVALID_ARGUMENT or CITRA_STATUS_MAP_FORMAT naming the
/// element. Ownership as citra_map_load_lanelet2.
///
/// # Safety
/// `geometry` is readable with `size` set and its arrays hold the counts
/// they claim; `opts` is NULL or readable with `size` set; `out` is writable.
#[no_mangle]
pub unsafe extern "C" fn citra_map_from_geometry(geometry: *const citra_map_geometry, opts: *const citra_map_options, out: *mut *mut citra_map) -> citra_status {
    boundary(|| {
        let g = read_sized(geometry, citra_map_geometry::default(), GEOMETRY_MIN_SIZE, "geometry")?;
        super::ffi::non_null(out, "out")?;
        let o = options(opts)?;
        let parts = parts_from_geometry(&g)?;
        let map = Map::new(parts, "geometry", &o)?;
        write_out(out, into_handle(citra_map { inner: Arc::new(map) }), "out")
    })
}

/// Releases a map. NULL is a no-op. Scenes made with it keep working.
/// CITRA_STATUS_INVALID_HANDLE for a pointer that is not a live map.
///
/// # Safety
/// No other thread may be using this handle during the call.
#[no_mangle]
pub unsafe extern "C" fn citra_map_free(map: *mut citra_map) -> citra_status {
    boundary(|| {
        if free_handle(map) {
            // The renderer's tiles of a map no scene holds go with it.
            crate::render::tiles::TileCache::release_unused();
            Ok(())
        } else {
            Err(CError::new(citra_status::InvalidHandle, "map is not a live handle (freed already?)"))
        }
    })
}

/// The map's bounding box.
///
/// # Safety
/// `map` is live; `out` is writable.
#[no_mangle]
pub unsafe extern "C" fn citra_map_bounds(map: *const citra_map, out: *mut citra_bounds) -> citra_status {
    boundary(|| {
        let b = handle(map, "map")?.inner.bounds;
        write_out(out, citra_bounds { min_x: b.min.x, min_y: b.min.y, max_x: b.max.x, max_y: b.max.y }, "out")
    })
}

/// The number of traffic lights in the map.
///
/// # Safety
/// `map` is live; `out` is writable.
#[no_mangle]
pub unsafe extern "C" fn citra_map_light_count(map: *const citra_map, out: *mut usize) -> citra_status {
    boundary(|| write_out(out, handle(map, "map")?.inner.light_ids.len(), "out"))
}

/// Copies the id of light `index` (0-based) into `buf`.
///
/// # Safety
/// `map` is live; `buf` has `capacity` writable bytes; `out_len` NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn citra_map_light_id(map: *const citra_map, index: usize, buf: *mut c_char, capacity: usize, out_len: *mut usize) -> citra_status {
    boundary(|| {
        let m = handle(map, "map")?;
        let id = m.inner.light_ids.get(index).ok_or_else(|| CError::new(citra_status::InvalidArgument, format!("light index {index} >= {}", m.inner.light_ids.len())))?;
        copy_string(id, buf, capacity, out_len)
    })
}

/// Saves the map in control-itra's JSON format (any loaded map can be
/// converted this way).
///
/// # Safety
/// `map` is live; `path` is NUL-terminated.
#[no_mangle]
pub unsafe extern "C" fn citra_map_save_json(map: *const citra_map, path: *const c_char) -> citra_status {
    boundary(|| {
        let m = handle(map, "map")?;
        let p = string(path, "path")?;
        std::fs::write(p, crate::map::json::to_string(&m.inner)).map_err(|e| CError::new(citra_status::Io, format!("{p}: {e}")))
    })
}
