//! Placing and routing traffic on a map of any format: sampled spawn
//! states ready for citra_scene_add_agent, and routes as waypoints ready
//! for citra_scene_set_waypoints.

use super::ffi::{boundary, finite, handle, non_null, read_in, slice_mut, CResult};
use super::lanes::citra_pose;
use super::map::{citra_bounds, citra_map, citra_point};
use super::agents::citra_agent_state;
use super::sized::{copy_items, read_sized, write_sized};
use super::status::{citra_status, CError};
use crate::geometry::{Aabb, Vec2};
use crate::map::route::{self, Route};
use crate::map::spawn::{self, SpawnOptions};
use crate::map::Map;
use crate::scene::MAX_WAYPOINTS;

/// What citra_map_sample_spawns places. This struct may grow in later
/// versions: set `size = sizeof(citra_spawn_options)`, then fill it with
/// citra_spawn_options_default and change what you need.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct citra_spawn_options {
    /// Set by the caller to sizeof(citra_spawn_options).
    pub size: usize,
    /// How many agents (default 1).
    pub count: usize,
    /// The same seed, map and options give the same states (default 0).
    pub seed: u64,
    /// The room each agent keeps clear ahead of and behind its box, metres
    /// (default 2): cars in a lane are at least this far apart, bumper to
    /// bumper; side by side (neighbouring lanes) boxes keep 0.3 m.
    pub min_gap: f64,
    /// Only centres inside `region` (default false: anywhere).
    pub use_region: bool,
    /// The region, when use_region.
    pub region: citra_bounds,
    /// One speed for every agent, m/s; NaN (the default): each lane's speed limit.
    pub speed: f64,
    /// The speed on lanes without a limit when `speed` is NaN, m/s (default 0).
    pub speed_without_limit: f64,
    /// Every agent's box length, metres (default 4.5, the default car's).
    pub length: f64,
    /// Every agent's box width, metres (default 1.9).
    pub width: f64,
}

fn default_spawn_options() -> citra_spawn_options {
    let d = SpawnOptions::default();
    citra_spawn_options {
        size: std::mem::size_of::<citra_spawn_options>(),
        count: d.count,
        seed: d.seed,
        min_gap: d.min_gap,
        use_region: false,
        region: citra_bounds { min_x: 0.0, min_y: 0.0, max_x: 0.0, max_y: 0.0 },
        speed: f64::NAN,
        speed_without_limit: d.speed_without_limit,
        length: d.length,
        width: d.width,
    }
}

/// Fills `*out` with the defaults. Set `out->size = sizeof *out` first.
///
/// # Safety
/// `out` points to a citra_spawn_options whose `size` is set.
#[no_mangle]
pub unsafe extern "C" fn citra_spawn_options_default(out: *mut citra_spawn_options) -> citra_status {
    boundary(|| write_sized(out, default_spawn_options(), std::mem::size_of::<citra_spawn_options>(), "out"))
}

fn spawn_options(o: &citra_spawn_options) -> CResult<SpawnOptions> {
    let region = if o.use_region {
        let r = o.region;
        Some(Aabb { min: Vec2::new(finite("region.min_x", r.min_x)?, finite("region.min_y", r.min_y)?), max: Vec2::new(finite("region.max_x", r.max_x)?, finite("region.max_y", r.max_y)?) })
    } else {
        None
    };
    Ok(SpawnOptions {
        count: o.count,
        seed: o.seed,
        min_gap: finite("min_gap", o.min_gap)?,
        region,
        speed: if o.speed.is_nan() { None } else { Some(finite("speed", o.speed)?) },
        speed_without_limit: finite("speed_without_limit", o.speed_without_limit)?,
        length: finite("length", o.length)?,
        width: finite("width", o.width)?,
    })
}

/// Samples up to `opts->count` agent states on the map's lanes (NULL opts:
/// the defaults): a random lane position by length, heading along the
/// lane, each box on road by the step's test, `min_gap` clear ahead and
/// behind and 0.3 m beside, none overlapping, seeded. Writes them to `states` and, when `lanes` is not
/// NULL, each one's lane index to `lanes`; `*out_len` gets how many. Fewer
/// than asked come back when the lanes (or the region) have no more room,
/// none on a map without lanes. `capacity` (of both arrays) below
/// `opts->count` is CITRA_STATUS_BUFFER_TOO_SMALL with `*out_len` set to
/// the count. States are in the map's frame (mirrored for left-handed
/// sources, like everything else).
///
/// # Safety
/// `map` is live; `opts` NULL or a readable citra_spawn_options with `size`
/// set; `states` (and `lanes` unless NULL) hold `capacity` writable
/// elements; `out_len` is writable.
#[no_mangle]
pub unsafe extern "C" fn citra_map_sample_spawns(
    map: *const citra_map,
    opts: *const citra_spawn_options,
    states: *mut citra_agent_state,
    lanes: *mut usize,
    capacity: usize,
    out_len: *mut usize,
) -> citra_status {
    boundary(|| {
        let m = &handle(map, "map")?.inner;
        let o = if opts.is_null() { default_spawn_options() } else { read_sized(opts, default_spawn_options(), std::mem::size_of::<citra_spawn_options>(), "opts")? };
        let options = spawn_options(&o)?;
        non_null(out_len, "out_len")?;
        if capacity < options.count {
            // SAFETY: checked non-NULL.
            unsafe { *out_len = options.count };
            return Err(CError::new(citra_status::BufferTooSmall, format!("room for {capacity} states, count is {}", options.count)));
        }
        let spawns = spawn::sample(m, &options)?;
        let out_states = slice_mut(states, spawns.len(), "states")?;
        for (o, s) in out_states.iter_mut().zip(&spawns) {
            *o = citra_agent_state { x: s.state.x, y: s.state.y, heading: s.state.heading, speed: s.state.speed };
        }
        if !lanes.is_null() {
            for (o, s) in slice_mut(lanes, spawns.len(), "lanes")?.iter_mut().zip(&spawns) {
                *o = s.lane;
            }
        }
        // SAFETY: checked non-NULL.
        unsafe { *out_len = spawns.len() };
        Ok(())
    })
}

fn waypoints(m: &Map, route: &Route, spacing: f64, buf: *mut citra_point, capacity: usize, out_len: *mut usize) -> CResult<()> {
    // A tiny spacing on a long route was billions of points (memory ran
    // out); a scene takes at most MAX_WAYPOINTS per agent anyway.
    let n = route.waypoint_count(spacing);
    if n > MAX_WAYPOINTS as f64 {
        return Err(CError::new(
            citra_status::InvalidArgument,
            format!("a waypoint every {spacing} m of this {:.1} m route is {n:.0} waypoints, more than the {MAX_WAYPOINTS} a scene takes: use a larger spacing", route.length()),
        ));
    }
    let pts: Vec<citra_point> = route.waypoints(m, spacing).into_iter().map(|p| citra_point { x: p.x, y: p.y }).collect();
    copy_items(&pts, buf, capacity, out_len)
}

fn spacing_of(spacing: f64) -> CResult<f64> {
    let d = finite("spacing", spacing)?;
    if d > 0.0 {
        Ok(d)
    } else {
        Err(CError::new(citra_status::InvalidArgument, format!("spacing is {d}; it must be > 0")))
    }
}

fn lane_index(m: &Map, lane: usize, what: &str) -> CResult<usize> {
    if lane < m.lanes.len() {
        Ok(lane)
    } else {
        Err(CError::new(citra_status::InvalidArgument, format!("{what} {lane} >= {} (the lane count)", m.lanes.len())))
    }
}

/// The lane position under a pose: the nearest lane heading within 90
/// degrees of it.
fn snap(m: &Map, pose: *const citra_pose, what: &str) -> CResult<(usize, f64)> {
    let p = read_in(pose, what)?;
    let at = Vec2::new(finite(&format!("{what}.x"), p.x)?, finite(&format!("{what}.y"), p.y)?);
    let heading = finite(&format!("{what}.heading"), p.heading)?;
    let found = m
        .nearest_lane(at, heading, std::f64::consts::FRAC_PI_2)
        .ok_or_else(|| CError::new(citra_status::NotFound, format!("no lane under {what} runs within 90 degrees of its heading")))?;
    Ok((found.lane, found.s))
}

/// The shortest route over the lanes from arc position `from_s` of lane
/// `from_lane` to `to_s` of lane `to_lane` (positions clamped to their
/// lanes), driving on through successors and changing to a same-direction
/// neighbour where that saves more than 25 m (a change is spread over the
/// lanes' shared stretch). Copies waypoints every `spacing` metres (> 0;
/// the scene counts a waypoint reached within 2 m, so a few metres or more;
/// 5-10 m for the shipped model, which at 20 m heads for a waypoint round
/// a junction turn across the corner)
/// from the start, then the end, into `buf`. CITRA_STATUS_NOT_FOUND when
/// the lane graph has no way there; CITRA_STATUS_INVALID_ARGUMENT when the
/// spacing would give more than 100,000 waypoints (what a scene takes per
/// agent). Buffer rules as citra_map_lane_points:
/// call with `buf` NULL and capacity 0 to learn the number.
///
/// # Safety
/// `map` is live; `buf` has `capacity` writable points; `out_len` NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn citra_map_route_lanes(
    map: *const citra_map,
    from_lane: usize,
    from_s: f64,
    to_lane: usize,
    to_s: f64,
    spacing: f64,
    buf: *mut citra_point,
    capacity: usize,
    out_len: *mut usize,
) -> citra_status {
    boundary(|| {
        let m = &handle(map, "map")?.inner;
        let from = (lane_index(m, from_lane, "from_lane")?, finite("from_s", from_s)?);
        let to = (lane_index(m, to_lane, "to_lane")?, finite("to_s", to_s)?);
        let d = spacing_of(spacing)?;
        let r = route::shortest(m, from, to).ok_or_else(|| CError::new(citra_status::NotFound, "no route over the lanes between these positions"))?;
        waypoints(m, &r, d, buf, capacity, out_len)
    })
}

/// As citra_map_route_lanes between two poses, each placed on the nearest
/// lane whose direction is within 90 degrees of its heading
/// (CITRA_STATUS_NOT_FOUND when there is none, or no route).
///
/// # Safety
/// `map` is live; `from` and `to` are readable; buffers as citra_map_route_lanes.
#[no_mangle]
pub unsafe extern "C" fn citra_map_route_poses(
    map: *const citra_map,
    from: *const citra_pose,
    to: *const citra_pose,
    spacing: f64,
    buf: *mut citra_point,
    capacity: usize,
    out_len: *mut usize,
) -> citra_status {
    boundary(|| {
        let m = &handle(map, "map")?.inner;
        let (a, b) = (snap(m, from, "from")?, snap(m, to, "to")?);
        let d = spacing_of(spacing)?;
        let r = route::shortest(m, a, b).ok_or_else(|| CError::new(citra_status::NotFound, "no route over the lanes between these poses"))?;
        waypoints(m, &r, d, buf, capacity, out_len)
    })
}

/// A random drive of `length` metres (> 0) from a pose (placed as in
/// citra_map_route_poses): along its lane, then into a successor picked at
/// random (the same `seed` gives the same drive), and so on; shorter where
/// it meets a dead end (or after 100,000 lanes). Waypoints, the waypoint
/// limit and buffer rules as citra_map_route_lanes.
///
/// # Safety
/// `map` is live; `from` is readable; buffers as citra_map_route_lanes.
#[no_mangle]
pub unsafe extern "C" fn citra_map_route_random(
    map: *const citra_map,
    from: *const citra_pose,
    length: f64,
    seed: u64,
    spacing: f64,
    buf: *mut citra_point,
    capacity: usize,
    out_len: *mut usize,
) -> citra_status {
    boundary(|| {
        let m = &handle(map, "map")?.inner;
        let a = snap(m, from, "from")?;
        let len = finite("length", length)?;
        if len <= 0.0 {
            return Err(CError::new(citra_status::InvalidArgument, format!("length is {len}; it must be > 0")));
        }
        let d = spacing_of(spacing)?;
        waypoints(m, &route::random(m, a, len, seed), d, buf, capacity, out_len)
    })
}
