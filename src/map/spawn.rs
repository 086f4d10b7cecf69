//! Placing traffic: agent poses sampled on lane centre lines, seeded, with
//! a minimum gap ahead and behind each box (and a little room beside it),
//! each box on road by the step's own test, optionally inside a region, at
//! the lane's speed limit.

use std::collections::HashMap;

use super::Map;
use crate::error::{Error, Result};
use crate::geometry::{Aabb, OrientedBox, Vec2};
use crate::kinematics::State;
use crate::scene::infractions::OFF_ROAD_TOLERANCE;

/// What to place.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpawnOptions {
    /// How many agents.
    pub count: usize,
    /// The same seed, map and options give the same poses.
    pub seed: u64,
    /// The room each agent keeps clear ahead of and behind its box, metres
    /// (>= 0): two cars in a lane are at least this far apart, bumper to
    /// bumper. Beside the box it keeps [`SIDE_CLEARANCE`] / 2 (cars in
    /// neighbouring lanes may sit side by side).
    pub min_gap: f64,
    /// Only centres inside this box, when given.
    pub region: Option<Aabb>,
    /// One speed for every agent, m/s; None: the lane's speed limit.
    pub speed: Option<f64>,
    /// The speed on lanes without a limit when `speed` is None, m/s.
    pub speed_without_limit: f64,
    /// Every agent's box, metres.
    pub length: f64,
    pub width: f64,
}

impl Default for SpawnOptions {
    fn default() -> Self {
        SpawnOptions {
            count: 1,
            seed: 0,
            min_gap: 2.0,
            region: None,
            speed: None,
            speed_without_limit: 0.0,
            length: 4.5,
            width: 1.9,
        }
    }
}

/// One placed agent: its state and the lane it sits on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spawn {
    pub state: State,
    pub lane: usize,
    /// Arc position on the lane, metres.
    pub s: f64,
}

/// The room between two boxes side by side, metres (the sum of what each
/// keeps beside itself): boxes that touch count as colliding.
pub const SIDE_CLEARANCE: f64 = 0.3;

/// Tries per agent before giving up on a crowded map or region.
const TRIES_PER_AGENT: usize = 200;

/// A stretch of a lane's centre line that may lie in the region.
struct Stretch {
    lane: usize,
    s0: f64,
    len: f64,
}

/// Samples up to `opts.count` poses: a lane stretch by length, a uniform
/// arc position on it, the lane's direction as heading. A candidate is
/// kept when its centre is in the region, its box is on road (the step's
/// test) and, grown by `min_gap` / 2 at front and back and by
/// [`SIDE_CLEARANCE`] / 2 at the sides, it does not overlap any box kept
/// before (grown the same way). Fewer than
/// `count` come back when the lanes have no more room (after
/// [`TRIES_PER_AGENT`] tries per agent asked for).
pub fn sample(map: &Map, opts: &SpawnOptions) -> Result<Vec<Spawn>> {
    let check = |name: &str, v: f64, ok: bool| if v.is_finite() && ok { Ok(()) } else { Err(Error::invalid(format!("{name} is {v}"))) };
    check("min_gap", opts.min_gap, opts.min_gap >= 0.0)?;
    check("length", opts.length, opts.length > 0.0)?;
    check("width", opts.width, opts.width > 0.0)?;
    check("speed_without_limit", opts.speed_without_limit, opts.speed_without_limit >= 0.0)?;
    if let Some(v) = opts.speed {
        check("speed", v, v >= 0.0)?;
    }
    if let Some(r) = &opts.region {
        if !(r.min.is_finite() && r.max.is_finite() && r.min.x <= r.max.x && r.min.y <= r.max.y) {
            return Err(Error::invalid(format!("region {:?}..{:?} is not a box", r.min, r.max)));
        }
    }
    let stretches = stretches(map, opts.region.as_ref());
    let total: f64 = stretches.iter().map(|s| s.len).sum();
    let mut out: Vec<Spawn> = Vec::new();
    if stretches.is_empty() || total <= 0.0 {
        return Ok(out);
    }
    // Cumulative lengths, to pick a stretch in proportion to its length.
    let cumulative: Vec<f64> = stretches.iter().scan(0.0, |acc, s| { *acc += s.len; Some(*acc) }).collect();
    let mut rng = SplitMix64(opts.seed);
    // Two boxes grown so overlap when the room between them is less than
    // what they keep (in a lane: the gap, bumper to bumper).
    let grown = |state: &State| OrientedBox {
        center: Vec2::new(state.x, state.y),
        heading: state.heading,
        length: opts.length + opts.min_gap,
        width: opts.width + SIDE_CLEARANCE,
    };
    // Two grown boxes that overlap have centres less than a grown diagonal apart.
    let mut kept = KeptBoxes::new((opts.length + opts.min_gap).hypot(opts.width + SIDE_CLEARANCE));
    let tries = opts.count.saturating_mul(TRIES_PER_AGENT);
    for _ in 0..tries {
        if out.len() >= opts.count {
            break;
        }
        let u = rng.next_f64() * total;
        let k = cumulative.partition_point(|&c| c <= u).min(stretches.len() - 1);
        let st = &stretches[k];
        let s = st.s0 + rng.next_f64() * st.len;
        let Some((p, heading)) = map.lane_pose_at(st.lane, s) else { continue };
        if opts.region.is_some_and(|r| !r.contains(p)) {
            continue;
        }
        let body = OrientedBox { center: p, heading, length: opts.length, width: opts.width };
        if map.is_off_road(&body, OFF_ROAD_TOLERANCE) {
            continue;
        }
        let speed = opts.speed.unwrap_or_else(|| map.lanes[st.lane].speed_limit.unwrap_or(opts.speed_without_limit));
        let state = State { x: p.x, y: p.y, heading, speed };
        let mine = grown(&state);
        if kept.overlaps(&mine) {
            continue;
        }
        kept.insert(mine);
        out.push(Spawn { state, lane: st.lane, s });
    }
    Ok(out)
}

/// The centre-line segments (as arc-length stretches) whose bounding box
/// meets the region; all lanes whole without a region.
fn stretches(map: &Map, region: Option<&Aabb>) -> Vec<Stretch> {
    let mut out = Vec::new();
    for (lane, l) in map.lanes.iter().enumerate() {
        let Some(r) = region else {
            out.push(Stretch { lane, s0: 0.0, len: map.lane_length(lane) });
            continue;
        };
        let mut s = 0.0;
        for w in l.centre.windows(2) {
            let len = (w[1] - w[0]).norm();
            if Aabb::of_points(w).intersects(r) {
                out.push(Stretch { lane, s0: s, len });
            }
            s += len;
        }
    }
    out
}

/// The boxes kept so far in a grid of cells one grown box across, so that
/// a candidate is tested against the boxes of the 3 x 3 cells around it only.
struct KeptBoxes {
    cell: f64,
    cells: HashMap<(i64, i64), Vec<OrientedBox>>,
}

impl KeptBoxes {
    fn new(cell: f64) -> KeptBoxes {
        KeptBoxes { cell, cells: HashMap::new() }
    }

    fn key(&self, p: Vec2) -> (i64, i64) {
        ((p.x / self.cell).floor() as i64, (p.y / self.cell).floor() as i64)
    }

    fn overlaps(&self, b: &OrientedBox) -> bool {
        let (cx, cy) = self.key(b.center);
        let bb = b.aabb();
        (cx - 1..=cx + 1)
            .flat_map(|x| (cy - 1..=cy + 1).map(move |y| (x, y)))
            .filter_map(|k| self.cells.get(&k))
            .flatten()
            .any(|o| o.aabb().intersects(&bb) && o.overlaps(b))
    }

    fn insert(&mut self, b: OrientedBox) {
        let k = self.key(b.center);
        self.cells.entry(k).or_default().push(b);
    }
}

/// SplitMix64: a small, fast, seedable generator; enough for placing cars.
struct SplitMix64(u64);

impl SplitMix64 {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}
