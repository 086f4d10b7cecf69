//! Routes over the lane graph: the shortest way from one lane position to
//! another (driving on along successors, changing to a same-direction
//! neighbour where that helps), a seeded random drive of a given length,
//! and either as waypoints every so many metres for the scene's waypoint
//! condition.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use super::Map;
use crate::geometry::Vec2;

/// What a lane change costs in the search, metres of driving: routes take
/// a change only when it saves more than this (or is the only way).
pub const LANE_CHANGE_COST: f64 = 25.0;

/// A stretch of one lane, driven from arc position `s0` to `s1` (s0 <= s1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Leg {
    pub lane: usize,
    pub s0: f64,
    pub s1: f64,
}

/// Legs in driving order. Consecutive legs either follow (the next lane is
/// a successor, entered at 0) or change lanes (the next lane is a
/// neighbour, entered beside where the last leg ended).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Route {
    pub legs: Vec<Leg>,
}

impl Route {
    /// Metres driven along the lanes (lane changes count their lanes' stretches).
    pub fn length(&self) -> f64 {
        self.legs.iter().map(|l| l.s1 - l.s0).sum()
    }

    /// How many points [`Route::waypoints`] gives for `spacing` (at most;
    /// f64::INFINITY for a spacing that is not > 0): hosts check it first,
    /// as a tiny spacing on a long route would be billions of points.
    pub fn waypoint_count(&self, spacing: f64) -> f64 {
        if spacing > 0.0 {
            (self.length() / spacing).floor() + 1.0
        } else {
            f64::INFINITY
        }
    }

    /// Points every `spacing` metres along the route from its start (the
    /// start itself left out), then its end. A lane change shows as a step
    /// sideways between two consecutive points. About
    /// [`Route::waypoint_count`] points: check it before a tiny spacing.
    pub fn waypoints(&self, map: &Map, spacing: f64) -> Vec<Vec2> {
        let mut out = Vec::new();
        // The k-th point at k * spacing (not a running sum, which stops
        // growing once spacing is below an ulp of it).
        let mut k = 1.0f64;
        let mut next = spacing;
        let mut travelled = 0.0;
        for leg in &self.legs {
            let len = leg.s1 - leg.s0;
            while next <= travelled + len && next.is_finite() && spacing > 0.0 {
                if let Some((p, _)) = map.lane_pose_at(leg.lane, leg.s0 + (next - travelled)) {
                    out.push(p);
                }
                k += 1.0;
                next = k * spacing;
            }
            travelled += len;
        }
        if let Some(last) = self.legs.last() {
            if let Some((end, _)) = map.lane_pose_at(last.lane, last.s1) {
                // The end once: a point a few centimetres before it adds nothing.
                if out.last().map_or(true, |p| (*p - end).norm() > 0.01 * spacing.min(1.0)) {
                    out.push(end);
                }
            }
        }
        out
    }
}

/// A search state: a lane entered either at the start's fraction of its
/// length (the start lane and neighbours reached by changing from it) or
/// at 0 (reached through a successor).
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
struct Node {
    lane: usize,
    at_start_fraction: bool,
}

impl Node {
    fn index(self) -> usize {
        self.lane * 2 + self.at_start_fraction as usize
    }
}

#[derive(PartialEq)]
struct Queued {
    cost: f64,
    /// None: the target reached.
    node: Option<Node>,
}

impl Eq for Queued {}
impl Ord for Queued {
    fn cmp(&self, o: &Self) -> Ordering {
        // A min-heap on cost; costs are finite.
        o.cost.total_cmp(&self.cost)
    }
}
impl PartialOrd for Queued {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

#[derive(Clone, Copy, PartialEq)]
enum Step {
    Follow,
    Change,
}

/// The cheapest route from arc position `from.1` of lane `from.0` to
/// `to.1` of lane `to.0` (positions are clamped to their lanes); None when
/// the lane graph has no way there. Cost: metres driven plus
/// [`LANE_CHANGE_COST`] per lane change.
pub fn shortest(map: &Map, from: (usize, f64), to: (usize, f64)) -> Option<Route> {
    let n = map.lanes.len();
    if from.0 >= n || to.0 >= n {
        return None;
    }
    let clamp = |lane: usize, s: f64| s.clamp(0.0, map.lane_length(lane));
    let (s_from, s_to) = (clamp(from.0, from.1), clamp(to.0, to.1));
    let len0 = map.lane_length(from.0);
    let f0 = if len0 > 0.0 { s_from / len0 } else { 0.0 };
    let entry = |node: Node| if node.at_start_fraction { f0 * map.lane_length(node.lane) } else { 0.0 };

    let mut best = vec![f64::INFINITY; 2 * n];
    let mut parent: Vec<Option<(Node, Step)>> = vec![None; 2 * n];
    let mut heap = BinaryHeap::new();
    let start = Node { lane: from.0, at_start_fraction: true };
    best[start.index()] = 0.0;
    heap.push(Queued { cost: 0.0, node: Some(start) });
    let mut reached: Option<Node> = None;
    let mut target_cost = f64::INFINITY;
    while let Some(Queued { cost, node }) = heap.pop() {
        let Some(node) = node else { break }; // the target, at its best cost
        if cost > best[node.index()] {
            continue;
        }
        let e = entry(node);
        if node.lane == to.0 && s_to >= e && cost + (s_to - e) < target_cost {
            target_cost = cost + (s_to - e);
            reached = Some(node);
            heap.push(Queued { cost: target_cost, node: None });
        }
        let lane = &map.lanes[node.lane];
        let along = map.lane_length(node.lane) - e;
        let follows = lane.successors.iter().map(|&s| (Node { lane: s, at_start_fraction: false }, cost + along, Step::Follow));
        let changes = [lane.left, lane.right]
            .into_iter()
            .flatten()
            .map(|s| (Node { lane: s, at_start_fraction: node.at_start_fraction }, cost + LANE_CHANGE_COST, Step::Change));
        for (next, c, step) in follows.chain(changes) {
            if c < best[next.index()] {
                best[next.index()] = c;
                parent[next.index()] = Some((node, step));
                heap.push(Queued { cost: c, node: Some(next) });
            }
        }
    }
    let last = reached?;
    // The nodes from the start to the last, and how each was entered.
    let mut chain = vec![(last, Step::Follow)];
    let mut at = last;
    while at != start {
        let (prev, step) = parent[at.index()]?;
        chain.last_mut()?.1 = step;
        chain.push((prev, Step::Follow));
        at = prev;
    }
    chain.reverse();
    // chain[i].1: how chain[i] was entered (the start: Follow, unused).
    Some(Route { legs: legs(map, &chain, f0, s_to) })
}

/// Legs for a chain of nodes. A run of lane changes shares its lanes'
/// stretch: the fraction range from the run's entry to its exit (the lane
/// end, or the target) is split evenly among the lanes of the run.
fn legs(map: &Map, chain: &[(Node, Step)], f0: f64, s_to: f64) -> Vec<Leg> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < chain.len() {
        // The run chain[i..j]: chain[i] entered by following (or the start), the rest by changing.
        let mut j = i + 1;
        while j < chain.len() && chain[j].1 == Step::Change {
            j += 1;
        }
        let first = chain[i].0;
        let f_in = if first.at_start_fraction { f0 } else { 0.0 };
        let final_run = j == chain.len();
        let last_lane = chain[j - 1].0.lane;
        let last_len = map.lane_length(last_lane);
        let f_out = if final_run { if last_len > 0.0 { s_to / last_len } else { 0.0 } } else { 1.0 };
        let k = (j - i) as f64;
        for (m, (node, _)) in chain[i..j].iter().enumerate() {
            let len = map.lane_length(node.lane);
            let a = f_in + (f_out - f_in) * m as f64 / k;
            let b = f_in + (f_out - f_in) * (m + 1) as f64 / k;
            out.push(Leg { lane: node.lane, s0: (a * len).clamp(0.0, len), s1: (b * len).clamp(0.0, len) });
        }
        i = j;
    }
    out
}

/// The most lanes a random drive enters: a drive of 1e300 m round a loop
/// of lanes used to run (and grow) until memory ran out.
pub const MAX_RANDOM_LEGS: usize = 100_000;

/// A random drive of `length` metres from arc position `from.1` of lane
/// `from.0`: along the lane, then into a successor picked uniformly at
/// random (seeded), and so on. Shorter when it meets a dead end or has
/// entered [`MAX_RANDOM_LEGS`] lanes. No lane changes.
pub fn random(map: &Map, from: (usize, f64), length: f64, seed: u64) -> Route {
    let mut route = Route::default();
    if from.0 >= map.lanes.len() || !(length > 0.0) {
        return route;
    }
    let mut state = seed;
    let mut pick = |n: usize| {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) % n as u64) as usize
    };
    let (mut lane, mut s) = (from.0, from.1.clamp(0.0, map.lane_length(from.0)));
    let mut left = length;
    // A cycle of zero-length lanes cannot stall the walk: lanes are longer than zero.
    loop {
        let len = map.lane_length(lane);
        let s1 = (s + left).min(len);
        route.legs.push(Leg { lane, s0: s, s1 });
        left -= s1 - s;
        let succ = &map.lanes[lane].successors;
        if left <= 0.0 || succ.is_empty() || route.legs.len() >= MAX_RANDOM_LEGS {
            break;
        }
        lane = succ[pick(succ.len())];
        s = 0.0;
    }
    route
}
