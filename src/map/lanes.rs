//! Lanes: centre lines to drive along, and the topology between them
//! (successors, same-direction neighbours). Loaders describe lanes in
//! [`MapParts::lanes`](super::MapParts); [`LaneGraph::build`] checks them and
//! derives what the queries need (predecessors, arc lengths, the segment
//! index behind [`Map::nearest_lane`](super::Map::nearest_lane)).

use std::collections::HashMap;

use super::lane_index::SegmentGrid;
use crate::geometry::Vec2;

/// One lane as its source describes it.
#[derive(Debug, Clone, PartialEq)]
pub struct Lane {
    /// The source's own id: SUMO lane id, lanelet id, the JSON `id`.
    /// Unique within a map.
    pub id: String,
    /// The centre line in the travel direction, 2 or more distinct points.
    pub centre: Vec<Vec2>,
    /// Width, metres (a lanelet's mean width).
    pub width: f64,
    /// Speed limit, m/s, where the source gives one.
    pub speed_limit: Option<f64>,
    /// Lanes one may drive into from this lane's end (indices into the lanes).
    pub successors: Vec<usize>,
    /// The neighbour on the left with the same direction, if any. Loaders
    /// judge sides in the source's frame; `Map::new` swaps left and right
    /// when it mirrors a left-handed source, so that in a [`Map`](super::Map)
    /// the left neighbour lies left of the travel direction in the map's
    /// right-handed frame.
    pub left: Option<usize>,
    /// The neighbour on the right with the same direction, if any.
    pub right: Option<usize>,
}

/// Consecutive centre-line points closer than this are one point (metres):
/// a zero-length segment has no direction.
const SAME_POINT: f64 = 1e-6;

/// Where a point lies relative to a lane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LanePosition {
    /// Index into [`Map::lanes`](super::Map::lanes).
    pub lane: usize,
    /// Arc length along the centre line from its start to the point's
    /// projection, metres (0 ..= the lane's length).
    pub s: f64,
    /// Distance from the centre line, metres, positive when the point lies
    /// left of the travel direction.
    pub lateral: f64,
    /// The pose's heading minus the lane's direction at `s`, wrapped to (-pi, pi].
    pub heading_difference: f64,
}

/// What the queries need beyond the lanes themselves.
#[derive(Debug, Default)]
pub(crate) struct LaneGraph {
    /// Per lane, the arc length at each centre-line point (first 0, last the length).
    arc: Vec<Vec<f64>>,
    predecessors: Vec<Vec<usize>>,
    by_id: HashMap<String, usize>,
    pub(crate) grid: SegmentGrid,
}

impl LaneGraph {
    /// Cleans the lanes (repeated points dropped, successor lists without
    /// repeats), checks them, and derives the graph. The message of an error
    /// names the lane.
    pub(crate) fn build(lanes: &mut [Lane]) -> Result<LaneGraph, String> {
        let n = lanes.len();
        let mut by_id = HashMap::with_capacity(n);
        for (i, lane) in lanes.iter_mut().enumerate() {
            let what = || format!("lane {i} ('{}')", lane.id);
            if lane.centre.iter().any(|p| !p.is_finite()) {
                return Err(format!("{} has a non-finite centre-line coordinate", what()));
            }
            lane.centre.dedup_by(|b, a| (*b - *a).norm() <= SAME_POINT);
            if lane.centre.len() < 2 {
                return Err(format!("{} has a centre line of fewer than 2 distinct points", what()));
            }
            if !(lane.width.is_finite() && lane.width > 0.0) {
                return Err(format!("{} has width {}; it must be finite and positive", what(), lane.width));
            }
            if let Some(v) = lane.speed_limit {
                if !(v.is_finite() && v > 0.0) {
                    return Err(format!("{} has speed limit {v}; it must be finite and positive", what()));
                }
            }
            let refs = lane.successors.iter().copied().chain(lane.left).chain(lane.right);
            if let Some(bad) = refs.clone().find(|&j| j >= n) {
                return Err(format!("{} refers to lane {bad} of {n}", what()));
            }
            if lane.left == Some(i) || lane.right == Some(i) {
                return Err(format!("{} is its own neighbour", what()));
            }
            let mut seen = Vec::with_capacity(lane.successors.len());
            lane.successors.retain(|s| if seen.contains(s) { false } else { seen.push(*s); true });
            if by_id.insert(lane.id.clone(), i).is_some() {
                return Err(format!("lane id '{}' appears twice", lane.id));
            }
        }
        let mut predecessors = vec![Vec::new(); n];
        for (i, lane) in lanes.iter().enumerate() {
            for &s in &lane.successors {
                predecessors[s].push(i);
            }
        }
        let arc = lanes.iter().map(|l| arc_lengths(&l.centre)).collect();
        let grid = SegmentGrid::build(lanes);
        Ok(LaneGraph { arc, predecessors, by_id, grid })
    }

    pub(crate) fn length(&self, lane: usize) -> f64 {
        self.arc.get(lane).and_then(|a| a.last()).copied().unwrap_or(0.0)
    }

    pub(crate) fn predecessors(&self, lane: usize) -> &[usize] {
        self.predecessors.get(lane).map_or(&[], Vec::as_slice)
    }

    pub(crate) fn index_of(&self, id: &str) -> Option<usize> {
        self.by_id.get(id).copied()
    }

    /// The point at arc length `s` (clamped to the lane) and the lane's
    /// direction there, radians.
    pub(crate) fn pose_at(&self, lane: &Lane, index: usize, s: f64) -> (Vec2, f64) {
        let arc = &self.arc[index];
        let s = s.clamp(0.0, *arc.last().unwrap_or(&0.0));
        // The segment k with arc[k] <= s <= arc[k + 1].
        let k = arc.partition_point(|&a| a <= s).saturating_sub(1).min(arc.len().saturating_sub(2));
        let (a, b) = (lane.centre[k], lane.centre[k + 1]);
        let seg = arc[k + 1] - arc[k];
        let t = if seg > 0.0 { (s - arc[k]) / seg } else { 0.0 };
        let d = b - a;
        (a + d * t, d.y.atan2(d.x))
    }
}

/// Cumulative arc length at each point of a polyline.
fn arc_lengths(line: &[Vec2]) -> Vec<f64> {
    let mut out = Vec::with_capacity(line.len());
    let mut s = 0.0;
    out.push(0.0);
    for w in line.windows(2) {
        s += (w[1] - w[0]).norm();
        out.push(s);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lane(id: &str, pts: &[(f64, f64)]) -> Lane {
        Lane {
            id: id.into(),
            centre: pts.iter().map(|&(x, y)| Vec2::new(x, y)).collect(),
            width: 3.5,
            speed_limit: None,
            successors: vec![],
            left: None,
            right: None,
        }
    }

    #[test]
    fn derives_predecessors_and_lengths() {
        let mut lanes = vec![lane("a", &[(0.0, 0.0), (3.0, 4.0), (3.0, 4.0), (6.0, 8.0)]), lane("b", &[(6.0, 8.0), (6.0, 18.0)])];
        lanes[0].successors = vec![1, 1];
        let g = LaneGraph::build(&mut lanes).unwrap();
        assert_eq!(lanes[0].centre.len(), 3, "the repeated point is dropped");
        assert_eq!(lanes[0].successors, [1]);
        assert_eq!(g.predecessors(1), [0]);
        assert!((g.length(0) - 10.0).abs() < 1e-12);
        let (p, h) = g.pose_at(&lanes[0], 0, 7.5);
        assert!((p - Vec2::new(4.5, 6.0)).norm() < 1e-12 && (h - (4.0f64).atan2(3.0)).abs() < 1e-12);
        let (p, _) = g.pose_at(&lanes[1], 1, 99.0);
        assert_eq!(p, Vec2::new(6.0, 18.0));
        assert_eq!(g.index_of("b"), Some(1));
    }

    #[test]
    fn refuses_bad_lanes() {
        let err = |mut lanes: Vec<Lane>| LaneGraph::build(&mut lanes).unwrap_err();
        assert!(err(vec![lane("a", &[(0.0, 0.0), (0.0, 0.0)])]).contains("fewer than 2 distinct points"));
        let mut l = lane("a", &[(0.0, 0.0), (1.0, 0.0)]);
        l.successors = vec![4];
        assert!(err(vec![l.clone()]).contains("refers to lane 4 of 1"));
        l.successors.clear();
        l.left = Some(0);
        assert!(err(vec![l.clone()]).contains("its own neighbour"));
        l.left = None;
        l.width = f64::NAN;
        assert!(err(vec![l.clone()]).contains("width NaN"));
        l.width = 3.0;
        l.speed_limit = Some(-1.0);
        assert!(err(vec![l.clone()]).contains("speed limit -1"));
        l.speed_limit = None;
        assert!(err(vec![l.clone(), l]).contains("'a' appears twice"));
    }
}
