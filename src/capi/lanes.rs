//! Lanes and location queries on a map: lane facts and topology, the
//! nearest lane to a pose, the on-road test of the step, and where the
//! lights are.

use std::ffi::c_char;

use super::ffi::{boundary, copy_string, finite, handle, non_null, read_in, string, write_out, CResult};
use super::sized::{copy_items, write_sized};
use super::map::{citra_map, citra_point};
use super::status::{citra_status, CError};
use crate::geometry::{OrientedBox, Vec2};
use crate::map::Map;
use crate::scene::infractions::OFF_ROAD_TOLERANCE;

/// A position and heading in the map frame.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct citra_pose {
    /// Metres east.
    pub x: f64,
    /// Metres north.
    pub y: f64,
    /// Radians counter-clockwise from +x (east).
    pub heading: f64,
}

/// An oriented box (an agent's footprint): centre, heading, size.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct citra_box {
    /// Centre, metres east.
    pub x: f64,
    /// Centre, metres north.
    pub y: f64,
    /// Radians counter-clockwise from +x (east).
    pub heading: f64,
    /// Along the heading, metres (> 0).
    pub length: f64,
    /// Across the heading, metres (> 0).
    pub width: f64,
}

/// Facts about one lane, filled by citra_map_lane_info. This struct may
/// grow in later versions: set `size` to `sizeof(citra_lane_info)` before
/// the call; the library fills only the fields that fit in `size` bytes.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct citra_lane_info {
    /// Set by the caller to sizeof(citra_lane_info).
    pub size: usize,
    /// Width, metres (a lanelet's mean width).
    pub width: f64,
    /// Centre-line length, metres.
    pub length: f64,
    /// Speed limit, m/s; NaN where the source has none.
    pub speed_limit: f64,
    /// Points of the centre line (citra_map_lane_points), 2 or more.
    pub point_count: usize,
    /// Lanes one may drive into from this lane's end (citra_map_lane_successors).
    pub successor_count: usize,
    /// Lanes that lead into this one (citra_map_lane_predecessors).
    pub predecessor_count: usize,
    /// Whether `left` holds a lane.
    pub has_left: bool,
    /// The neighbour on the left with the same direction (when has_left).
    pub left: usize,
    /// Whether `right` holds a lane.
    pub has_right: bool,
    /// The neighbour on the right with the same direction (when has_right).
    pub right: usize,
}

/// Where a pose lies relative to a lane (citra_map_nearest_lane).
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct citra_lane_position {
    /// The lane's index (0 .. citra_map_lane_count - 1).
    pub lane: usize,
    /// Arc length along the centre line to the nearest point, metres.
    pub s: f64,
    /// Distance from the centre line, metres; positive left of the lane's direction.
    pub lateral_offset: f64,
    /// The pose's heading minus the lane's direction there, radians in (-pi, pi].
    pub heading_difference: f64,
}

/// One stop line of a traffic light.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct citra_light_stop_line {
    /// One end.
    pub a: citra_point,
    /// The other end.
    pub b: citra_point,
    /// Unit travel direction through the line.
    pub direction: citra_point,
}

fn point(v: Vec2) -> citra_point {
    citra_point { x: v.x, y: v.y }
}

fn lane_of(map: &Map, lane: usize) -> CResult<&crate::map::Lane> {
    map.lanes.get(lane).ok_or_else(|| CError::new(citra_status::InvalidArgument, format!("lane index {lane} >= {} (the lane count)", map.lanes.len())))
}

/// The number of lanes (0 for maps from host geometry, which has none).
///
/// # Safety
/// `map` is live; `out` is writable.
#[no_mangle]
pub unsafe extern "C" fn citra_map_lane_count(map: *const citra_map, out: *mut usize) -> citra_status {
    boundary(|| write_out(out, handle(map, "map")?.inner.lanes.len(), "out"))
}

/// Facts about lane `lane`: width, length, speed limit, the lengths of its
/// lists, its neighbours. Set `out->size = sizeof(citra_lane_info)` first;
/// a smaller size is CITRA_STATUS_INVALID_ARGUMENT. An index out of range
/// is CITRA_STATUS_INVALID_ARGUMENT; on error `*out` is unchanged.
///
/// # Safety
/// `map` is live; `out` points to a citra_lane_info (at least `out->size`
/// bytes) whose `size` is set.
#[no_mangle]
pub unsafe extern "C" fn citra_map_lane_info(map: *const citra_map, lane: usize, out: *mut citra_lane_info) -> citra_status {
    boundary(|| {
        let m = &handle(map, "map")?.inner;
        let l = lane_of(m, lane)?;
        let info = citra_lane_info {
            size: 0,
            width: l.width,
            length: m.lane_length(lane),
            speed_limit: l.speed_limit.unwrap_or(f64::NAN),
            point_count: l.centre.len(),
            successor_count: l.successors.len(),
            predecessor_count: m.lane_predecessors(lane).len(),
            has_left: l.left.is_some(),
            left: l.left.unwrap_or(0),
            has_right: l.right.is_some(),
            right: l.right.unwrap_or(0),
        };
        write_sized(out, info, std::mem::size_of::<citra_lane_info>(), "out")
    })
}

/// Copies lane `lane`'s centre line (in the travel direction) into `buf`,
/// `capacity` points. `*out_len` (may be NULL) gets the number of points,
/// also when `buf` is too small (CITRA_STATUS_BUFFER_TOO_SMALL; `buf` NULL
/// with capacity 0 asks for the number).
///
/// # Safety
/// `map` is live; `buf` has `capacity` writable points; `out_len` NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn citra_map_lane_points(map: *const citra_map, lane: usize, buf: *mut citra_point, capacity: usize, out_len: *mut usize) -> citra_status {
    boundary(|| {
        let m = &handle(map, "map")?.inner;
        let pts: Vec<citra_point> = lane_of(m, lane)?.centre.iter().map(|p| point(*p)).collect();
        copy_items(&pts, buf, capacity, out_len)
    })
}

/// Copies the indices of the lanes one may drive into from lane `lane`'s
/// end into `buf`. Buffer rules as citra_map_lane_points.
///
/// # Safety
/// `map` is live; `buf` has `capacity` writable elements; `out_len` NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn citra_map_lane_successors(map: *const citra_map, lane: usize, buf: *mut usize, capacity: usize, out_len: *mut usize) -> citra_status {
    boundary(|| {
        let m = &handle(map, "map")?.inner;
        copy_items(&lane_of(m, lane)?.successors, buf, capacity, out_len)
    })
}

/// Copies the indices of the lanes that lead into lane `lane` into `buf`.
/// Buffer rules as citra_map_lane_points.
///
/// # Safety
/// As citra_map_lane_successors.
#[no_mangle]
pub unsafe extern "C" fn citra_map_lane_predecessors(map: *const citra_map, lane: usize, buf: *mut usize, capacity: usize, out_len: *mut usize) -> citra_status {
    boundary(|| {
        let m = &handle(map, "map")?.inner;
        lane_of(m, lane)?;
        copy_items(m.lane_predecessors(lane), buf, capacity, out_len)
    })
}

/// Copies lane `lane`'s id in its source (SUMO lane id, lanelet id, JSON
/// id) into `buf`, NUL-terminated; `*out_len` (may be NULL) gets its
/// length without the NUL, also when `buf` is too small.
///
/// # Safety
/// `map` is live; `buf` has `capacity` writable bytes; `out_len` NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn citra_map_lane_id(map: *const citra_map, lane: usize, buf: *mut c_char, capacity: usize, out_len: *mut usize) -> citra_status {
    boundary(|| {
        let m = &handle(map, "map")?.inner;
        copy_string(&lane_of(m, lane)?.id, buf, capacity, out_len)
    })
}

/// The index of the lane whose source id is `id`; CITRA_STATUS_NOT_FOUND
/// when the map has none.
///
/// # Safety
/// `map` is live; `id` is NUL-terminated; `out` is writable.
#[no_mangle]
pub unsafe extern "C" fn citra_map_lane_find(map: *const citra_map, id: *const c_char, out: *mut usize) -> citra_status {
    boundary(|| {
        let m = &handle(map, "map")?.inner;
        let id = string(id, "id")?;
        let i = m.lane_index(id).ok_or_else(|| CError::new(citra_status::NotFound, format!("the map has no lane '{id}'")))?;
        write_out(out, i, "out")
    })
}

/// The centre-line point of lane `lane` at arc length `s` metres (clamped
/// to 0 ..= the lane's length), with the lane's direction there as heading.
///
/// # Safety
/// `map` is live; `out` is writable.
#[no_mangle]
pub unsafe extern "C" fn citra_map_lane_pose_at(map: *const citra_map, lane: usize, s: f64, out: *mut citra_pose) -> citra_status {
    boundary(|| {
        let m = &handle(map, "map")?.inner;
        lane_of(m, lane)?;
        let s = finite("s", s)?;
        let (p, heading) = m.lane_pose_at(lane, s).ok_or_else(|| CError::new(citra_status::InvalidArgument, "lane out of range"))?;
        write_out(out, citra_pose { x: p.x, y: p.y, heading }, "out")
    })
}

/// The lane whose centre line is nearest to `pose`, among the lanes whose
/// direction at the nearest point differs from `pose->heading` by at most
/// `max_heading_difference` radians (>= 0; pi or more: any direction).
/// Lanes within 1 cm of equally near count as equally near, and the one
/// with the smaller heading difference wins (a junction's lanes start at
/// the same point). CITRA_STATUS_NOT_FOUND when no lane qualifies (or the
/// map has no lanes); `*out` is unchanged then. Fast enough to call for
/// every agent every step (about a microsecond on a CARLA town).
///
/// # Safety
/// `map` is live; `pose` is readable; `out` is writable.
#[no_mangle]
pub unsafe extern "C" fn citra_map_nearest_lane(map: *const citra_map, pose: *const citra_pose, max_heading_difference: f64, out: *mut citra_lane_position) -> citra_status {
    boundary(|| {
        let m = &handle(map, "map")?.inner;
        let p = read_in(pose, "pose")?;
        let (x, y, heading) = (finite("pose.x", p.x)?, finite("pose.y", p.y)?, finite("pose.heading", p.heading)?);
        let max = finite("max_heading_difference", max_heading_difference)?;
        if max < 0.0 {
            return Err(CError::new(citra_status::InvalidArgument, format!("max_heading_difference is {max}; it must be >= 0")));
        }
        non_null(out, "out")?;
        let found = m.nearest_lane(Vec2::new(x, y), heading, max).ok_or_else(|| {
            let why = if m.lanes.is_empty() { "the map has no lanes" } else { "no lane runs within max_heading_difference of the pose's heading" };
            CError::new(citra_status::NotFound, why)
        })?;
        write_out(
            out,
            citra_lane_position { lane: found.lane, s: found.s, lateral_offset: found.lateral, heading_difference: found.heading_difference },
            "out",
        )
    })
}

/// Whether the point (x, y) is on the drivable area by the test the step
/// makes of each point of an agent's box: no farther than 0.5 m from
/// drivable ground (TorchDriveEnv's threshold).
///
/// # Safety
/// `map` is live; `out` is writable.
#[no_mangle]
pub unsafe extern "C" fn citra_map_point_on_road(map: *const citra_map, x: f64, y: f64, out: *mut bool) -> citra_status {
    boundary(|| {
        let m = &handle(map, "map")?.inner;
        let p = Vec2::new(finite("x", x)?, finite("y", y)?);
        write_out(out, !m.is_point_off_road(p, OFF_ROAD_TOLERANCE), "out")
    })
}

/// Whether an agent with this box would be on road by exactly the step's
/// off-road test: false when a corner or edge midpoint lies more than
/// 0.5 m outside the drivable area.
///
/// # Safety
/// `map` is live; `shape` is readable; `out` is writable.
#[no_mangle]
pub unsafe extern "C" fn citra_map_box_on_road(map: *const citra_map, shape: *const citra_box, out: *mut bool) -> citra_status {
    boundary(|| {
        let m = &handle(map, "map")?.inner;
        let b = read_in(shape, "shape")?;
        let (length, width) = (finite("shape.length", b.length)?, finite("shape.width", b.width)?);
        if !(length > 0.0 && width > 0.0) {
            return Err(CError::new(citra_status::InvalidArgument, format!("shape is {length} x {width} m; both must be > 0")));
        }
        let center = Vec2::new(finite("shape.x", b.x)?, finite("shape.y", b.y)?);
        let ob = OrientedBox { center, heading: finite("shape.heading", b.heading)?, length, width };
        write_out(out, !m.is_off_road(&ob, OFF_ROAD_TOLERANCE), "out")
    })
}

/// Copies the stop lines of light `light` (0-based, as citra_map_light_id)
/// into `buf`. Buffer rules as citra_map_lane_points. A light may have
/// several stop lines (one per incoming lane, SUMO), or none (a Lanelet2
/// light without `ref_line`).
///
/// # Safety
/// `map` is live; `buf` has `capacity` writable elements; `out_len` NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn citra_map_light_stop_lines(map: *const citra_map, light: usize, buf: *mut citra_light_stop_line, capacity: usize, out_len: *mut usize) -> citra_status {
    boundary(|| {
        let m = &handle(map, "map")?.inner;
        light_of(m, light)?;
        let lines: Vec<citra_light_stop_line> =
            m.light_stop_lines(light).map(|s| citra_light_stop_line { a: point(s.a), b: point(s.b), direction: point(s.direction) }).collect();
        copy_items(&lines, buf, capacity, out_len)
    })
}

/// Light `light`'s position: the mean of its stop lines' middle points.
/// CITRA_STATUS_NOT_FOUND for a light without stop lines.
///
/// # Safety
/// `map` is live; `out` is writable.
#[no_mangle]
pub unsafe extern "C" fn citra_map_light_position(map: *const citra_map, light: usize, out: *mut citra_point) -> citra_status {
    boundary(|| {
        let m = &handle(map, "map")?.inner;
        light_of(m, light)?;
        let p = m.light_position(light).ok_or_else(|| CError::new(citra_status::NotFound, format!("light '{}' has no stop line", m.light_ids[light])))?;
        write_out(out, point(p), "out")
    })
}

fn light_of(map: &Map, light: usize) -> CResult<()> {
    if light < map.light_ids.len() {
        Ok(())
    } else {
        Err(CError::new(citra_status::InvalidArgument, format!("light index {light} >= {} (the light count)", map.light_ids.len())))
    }
}
