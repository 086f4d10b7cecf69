//! The lane graph of a SUMO network (see the module docs of `sumo`):
//! every kept lane, normal and internal, is a lane; each `<connection>`
//! links its from-lane to its `via` lane when it has one (the internal lane
//! crossing the junction), else to its to-lane, so that a normal lane leads
//! into the junction's internal lanes and those lead on, possibly through
//! further internal lanes, to the next normal lane. Neighbours are the lanes
//! with the next index on the same normal edge (index grows leftwards,
//! rightwards on `lefthand` nets).

use std::collections::HashMap;

use super::Lane;
use crate::geometry::Vec2;

/// One `<lane>` of an edge, as the loader read it.
pub(super) struct EdgeLane<'a> {
    pub id: &'a str,
    pub index: i64,
    pub shape: &'a [Vec2],
    pub width: f64,
    pub speed: Option<f64>,
    /// For road vehicles on a road edge (see `allows_road_vehicles`).
    pub road: bool,
    /// Road, and long enough to drive on.
    pub kept: bool,
}

/// A road lane; zero-length ones stay until [`SumoLanes::finish`] bridges
/// them, so that connections through them are not lost.
struct Node {
    lane: Lane,
    degenerate: bool,
}

#[derive(Default)]
pub(super) struct SumoLanes {
    nodes: Vec<Node>,
    by_id: HashMap<String, usize>,
}

impl SumoLanes {
    /// Adds an edge's road lanes. `side` is +1 when the index grows
    /// leftwards (right-hand traffic), -1 on lefthand nets. `internal`: a
    /// junction's edge, whose lanes are numbered in the order of their
    /// connections, not side by side (they may diverge or cross): no
    /// neighbours there.
    pub(super) fn add_edge(&mut self, lanes: &[EdgeLane], side: f64, internal: bool) {
        let first = self.nodes.len();
        let road: Vec<&EdgeLane> = lanes.iter().filter(|l| l.road).collect();
        for l in &road {
            self.by_id.insert(l.id.to_string(), self.nodes.len());
            self.nodes.push(Node {
                lane: Lane {
                    id: l.id.to_string(),
                    centre: l.shape.to_vec(),
                    width: l.width,
                    speed_limit: l.speed,
                    successors: Vec::new(),
                    left: None,
                    right: None,
                },
                degenerate: !l.kept,
            });
        }
        let kept_with_index = |index: i64| road.iter().position(|l| l.kept && l.index == index).map(|k| first + k);
        for (k, l) in road.iter().enumerate().filter(|(_, l)| l.kept && !internal) {
            let (towards_left, towards_right) = if side > 0.0 { (1, -1) } else { (-1, 1) };
            let node = &mut self.nodes[first + k];
            node.lane.left = l.index.checked_add(towards_left).and_then(kept_with_index);
            node.lane.right = l.index.checked_add(towards_right).and_then(kept_with_index);
        }
    }

    /// Links lane `from` to lane `to`; ignored when either is not a road
    /// lane (a sidewalk, a bike lane, a crossing).
    pub(super) fn connect(&mut self, from: &str, to: &str) {
        if let (Some(&a), Some(&b)) = (self.by_id.get(from), self.by_id.get(to)) {
            if a != b && !self.nodes[a].lane.successors.contains(&b) {
                self.nodes[a].lane.successors.push(b);
            }
        }
    }

    /// The lanes, with every zero-length lane replaced by links from its
    /// predecessors to its successors.
    pub(super) fn finish(mut self) -> Vec<Lane> {
        let n = self.nodes.len();
        let mut preds: Vec<Vec<usize>> = vec![Vec::new(); n];
        for (i, node) in self.nodes.iter().enumerate() {
            for &s in &node.lane.successors {
                preds[s].push(i);
            }
        }
        let degenerate: Vec<usize> = (0..n).filter(|&d| self.nodes[d].degenerate).collect();
        for d in degenerate {
            let succs = std::mem::take(&mut self.nodes[d].lane.successors);
            for p in std::mem::take(&mut preds[d]) {
                let p_succ = &mut self.nodes[p].lane.successors;
                p_succ.retain(|&s| s != d);
                for &s in succs.iter().filter(|&&s| s != p) {
                    if !p_succ.contains(&s) {
                        p_succ.push(s);
                    }
                    if !preds[s].contains(&p) {
                        preds[s].push(p);
                    }
                }
            }
            for &s in &succs {
                preds[s].retain(|&q| q != d);
            }
        }
        // Compact: old index -> new index over the lanes that stay.
        let mut new_index = vec![usize::MAX; n];
        let mut next = 0;
        for (i, node) in self.nodes.iter().enumerate() {
            if !node.degenerate {
                new_index[i] = next;
                next += 1;
            }
        }
        let remap = |i: usize| Some(new_index[i]).filter(|&j| j != usize::MAX);
        self.nodes
            .into_iter()
            .filter(|node| !node.degenerate)
            .map(|node| {
                let mut lane = node.lane;
                lane.successors = lane.successors.iter().filter_map(|&s| remap(s)).collect();
                lane.left = lane.left.and_then(remap);
                lane.right = lane.right.and_then(remap);
                lane
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn edge_lane<'a>(id: &'a str, index: i64, shape: &'a [Vec2], kept: bool) -> EdgeLane<'a> {
        EdgeLane { id, index, shape, width: 3.2, speed: Some(13.9), road: true, kept }
    }

    #[test]
    fn zero_length_lanes_are_bridged() {
        let line = [Vec2::new(0.0, 0.0), Vec2::new(10.0, 0.0)];
        let dot = [Vec2::new(10.0, 0.0)];
        let mut g = SumoLanes::default();
        g.add_edge(&[edge_lane("a_0", 0, &line, true), edge_lane("a_1", 1, &line, true)], 1.0, false);
        g.add_edge(&[edge_lane(":j_0", 0, &dot, false)], 1.0, true);
        g.add_edge(&[edge_lane(":j_1", 0, &dot, false)], 1.0, true);
        g.add_edge(&[edge_lane("b_0", 0, &line, true)], 1.0, false);
        g.connect("a_0", ":j_0");
        g.connect(":j_0", ":j_1");
        g.connect(":j_1", "b_0");
        g.connect("a_1", "nowhere");
        let lanes = g.finish();
        let ids: Vec<&str> = lanes.iter().map(|l| l.id.as_str()).collect();
        assert_eq!(ids, ["a_0", "a_1", "b_0"]);
        assert_eq!(lanes[0].successors, [2]);
        assert_eq!((lanes[0].left, lanes[0].right), (Some(1), None));
        assert_eq!((lanes[1].left, lanes[1].right), (None, Some(0)));
    }

    #[test]
    fn lefthand_nets_count_indices_rightwards() {
        let line = [Vec2::new(0.0, 0.0), Vec2::new(10.0, 0.0)];
        let mut g = SumoLanes::default();
        g.add_edge(&[edge_lane("a_0", 0, &line, true), edge_lane("a_1", 1, &line, true)], -1.0, false);
        let lanes = g.finish();
        assert_eq!((lanes[0].left, lanes[0].right), (None, Some(1)));
        let mut g = SumoLanes::default();
        g.add_edge(&[edge_lane(":j_0", 0, &line, true), edge_lane(":j_1", 1, &line, true)], 1.0, true);
        assert!(g.finish().iter().all(|l| l.left.is_none() && l.right.is_none()), "none inside junctions");
    }
}
