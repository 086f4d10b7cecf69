//! The lanes of a Lanelet2 map (see the module docs of `lanelet2`): one per
//! drivable lanelet, its bounds already aligned with the travel direction.
//!
//! - Centre line: the lanelet's `centerline` way when it has one (turned to
//!   run from the lanelet's start to its end), else the mean of the left and
//!   right bounds, both sampled at the same fractions of their length (every
//!   vertex of either bound gives a fraction).
//! - Width: the mean distance between the bounds at those fractions.
//! - Successors: the lanelets whose bounds start where this one's end (left
//!   with left, right with right, within 5 cm), as lanelet2's routing graph
//!   sees following lanelets.
//! - Neighbours: the lanelet whose right bound runs along this one's left
//!   bound in the same direction (same end points within 5 cm, in order) is
//!   the left neighbour; likewise on the right. Lanelets meeting along a
//!   bound in opposite directions are not neighbours.

use std::collections::HashMap;

use super::Lane;
use crate::geometry::Vec2;

/// End points closer than this are the same point, metres (CARLA's files
/// give neighbouring lanelets their own copies of a shared border).
const SAME_END: f64 = 0.05;

/// What a lane needs of one drivable lanelet.
pub(super) struct LaneletShape<'a> {
    pub id: i64,
    pub left: &'a [Vec2],
    pub right: &'a [Vec2],
    pub centerline: Option<&'a [Vec2]>,
    /// m/s.
    pub speed_limit: Option<f64>,
}

/// The lanes of these lanelets, in their order. `left_handed`: the bounds
/// were judged in the mirrored frame (see `lanelet2::align`), so left and
/// right are handed over swapped, to be swapped back by the mirror in
/// `Map::new`, which expects sides judged in the source's frame.
pub(super) fn lanes(lanelets: &[LaneletShape], left_handed: bool) -> Vec<Lane> {
    let starts = EndGrid::new(lanelets.iter().map(|l| (l.left[0], l.right[0])));
    let right_bounds = EndGrid::new(lanelets.iter().map(|l| ends(l.right)));
    let left_bounds = EndGrid::new(lanelets.iter().map(|l| ends(l.left)));
    let lanes = lanelets
        .iter()
        .enumerate()
        .map(|(i, ll)| {
            let (l_end, r_end) = (*ll.left.last().unwrap_or(&ll.left[0]), *ll.right.last().unwrap_or(&ll.right[0]));
            let successors = starts.matching((l_end, r_end)).filter(|&j| j != i).collect();
            let left = right_bounds.matching(ends(ll.left)).find(|&j| j != i);
            let right = left_bounds.matching(ends(ll.right)).find(|&j| j != i);
            let (left, right) = if left_handed { (right, left) } else { (left, right) };
            let (centre, width) = centre_and_width(ll);
            Lane { id: ll.id.to_string(), centre, width, speed_limit: ll.speed_limit, successors, left, right }
        })
        .collect();
    drop_degenerate(lanes)
}

/// Lanelets whose centre line collapses to one point (CARLA Town07 has one,
/// lanelet 11507) carry no lane: they are dropped, and references to them
/// are bridged to their own successors (followed through chains of dropped
/// lanes), so the map still loads and routes still pass there.
fn drop_degenerate(lanes: Vec<Lane>) -> Vec<Lane> {
    let keep: Vec<bool> = lanes.iter().map(|l| l.centre.windows(2).any(|w| (w[1] - w[0]).norm() > 1e-6)).collect();
    if keep.iter().all(|&k| k) {
        return lanes;
    }
    let mut new_index = vec![None; lanes.len()];
    let mut k = 0;
    for (i, &kept) in keep.iter().enumerate() {
        if kept {
            new_index[i] = Some(k);
            k += 1;
        }
    }
    let resolve = |start: usize| -> Vec<usize> {
        let (mut out, mut stack, mut seen) = (Vec::new(), vec![start], vec![false; lanes.len()]);
        while let Some(j) = stack.pop() {
            if std::mem::replace(&mut seen[j], true) {
                continue;
            }
            match new_index[j] {
                Some(n) => out.push(n),
                None => stack.extend(lanes[j].successors.iter().copied()),
            }
        }
        out
    };
    let one = |j: Option<usize>| j.and_then(|j| new_index[j]);
    lanes
        .iter()
        .zip(&keep)
        .filter(|(_, &kept)| kept)
        .map(|(l, _)| {
            let mut successors: Vec<usize> = l.successors.iter().flat_map(|&s| resolve(s)).collect();
            successors.dedup();
            Lane { successors, left: one(l.left), right: one(l.right), ..l.clone() }
        })
        .collect()
}

fn ends(line: &[Vec2]) -> (Vec2, Vec2) {
    (line[0], *line.last().unwrap_or(&line[0]))
}

/// Pairs of points, found by both points within [`SAME_END`], through a
/// grid of 1 m cells on the first point.
struct EndGrid {
    pairs: Vec<(Vec2, Vec2)>,
    cells: HashMap<(i64, i64), Vec<usize>>,
}

impl EndGrid {
    fn cell(p: Vec2) -> (i64, i64) {
        (p.x.floor() as i64, p.y.floor() as i64)
    }

    fn new(pairs: impl Iterator<Item = (Vec2, Vec2)>) -> EndGrid {
        let pairs: Vec<(Vec2, Vec2)> = pairs.collect();
        let mut cells: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
        for (i, p) in pairs.iter().enumerate() {
            cells.entry(Self::cell(p.0)).or_default().push(i);
        }
        EndGrid { pairs, cells }
    }

    /// Indices of the pairs matching `q` in order, ascending.
    fn matching(&self, q: (Vec2, Vec2)) -> impl Iterator<Item = usize> + '_ {
        let (cx, cy) = Self::cell(q.0);
        let near = |a: Vec2, b: Vec2| (a - b).norm() <= SAME_END;
        let mut found: Vec<usize> = (cx.saturating_sub(1)..=cx.saturating_add(1))
            .flat_map(|x| (cy.saturating_sub(1)..=cy.saturating_add(1)).map(move |y| (x, y)))
            .filter_map(|c| self.cells.get(&c))
            .flatten()
            .copied()
            .filter(|&i| near(self.pairs[i].0, q.0) && near(self.pairs[i].1, q.1))
            .collect();
        found.sort_unstable();
        found.into_iter()
    }
}

fn centre_and_width(ll: &LaneletShape) -> (Vec<Vec2>, f64) {
    let (fl, fr) = (fractions(ll.left), fractions(ll.right));
    let mut at: Vec<f64> = fl.iter().chain(&fr).copied().collect();
    at.sort_by(f64::total_cmp);
    at.dedup_by(|b, a| *b - *a < 1e-9);
    let samples: Vec<(Vec2, Vec2)> = at.iter().map(|&f| (point_at(ll.left, &fl, f), point_at(ll.right, &fr, f))).collect();
    let width = samples.iter().map(|(l, r)| (*l - *r).norm()).sum::<f64>() / samples.len().max(1) as f64;
    let centre = match ll.centerline.filter(|c| c.len() >= 2) {
        Some(c) => {
            let start = (ll.left[0] + ll.right[0]) * 0.5;
            let (first, last) = ends(c);
            let mut c = c.to_vec();
            if (last - start).norm() < (first - start).norm() {
                c.reverse();
            }
            c
        }
        None => samples.iter().map(|(l, r)| (*l + *r) * 0.5).collect(),
    };
    (centre, width)
}

/// Each vertex's arc length as a fraction of the polyline's length.
fn fractions(line: &[Vec2]) -> Vec<f64> {
    let mut s = vec![0.0];
    for w in line.windows(2) {
        s.push(s.last().unwrap_or(&0.0) + (w[1] - w[0]).norm());
    }
    let total = *s.last().unwrap_or(&0.0);
    if total > 0.0 {
        s.iter_mut().for_each(|v| *v /= total);
    } else {
        // A bound of one repeated point: spread evenly, all at the same place.
        let n = (s.len() - 1).max(1) as f64;
        s.iter_mut().enumerate().for_each(|(i, v)| *v = i as f64 / n);
    }
    s
}

/// The point at fraction f of a polyline whose vertex fractions are `fr`.
fn point_at(line: &[Vec2], fr: &[f64], f: f64) -> Vec2 {
    let k = fr.partition_point(|&v| v <= f).saturating_sub(1).min(line.len().saturating_sub(2));
    let (Some(&a), Some(&b)) = (line.get(k), line.get(k + 1)) else { return line[0] };
    let span = fr[k + 1] - fr[k];
    let t = if span > 0.0 { ((f - fr[k]) / span).clamp(0.0, 1.0) } else { 0.0 };
    a + (b - a) * t
}

/// A lanelet2 speed (the `speed_limit` tag): a number in km/h (lanelet2's
/// default unit) or with a unit: km/h, kmh, mph, m/s, mps. In m/s.
pub(super) fn parse_speed(value: &str) -> Option<f64> {
    let v = value.trim();
    let split = v.find(|c: char| !(c.is_ascii_digit() || c == '.' || c == '-' || c == '+' || c == 'e' || c == 'E')).unwrap_or(v.len());
    let (number, unit) = v.split_at(split);
    let x: f64 = number.trim().parse().ok()?;
    let factor = match unit.trim() {
        "" | "km/h" | "kmh" | "kph" => 1.0 / 3.6,
        "mph" => 0.44704,
        "m/s" | "mps" => 1.0,
        _ => return None,
    };
    Some(x * factor).filter(|s| s.is_finite() && *s > 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(pts: &[(f64, f64)]) -> Vec<Vec2> {
        pts.iter().map(|&(x, y)| Vec2::new(x, y)).collect()
    }

    #[test]
    fn a_lanelet_collapsed_to_a_point_is_dropped_and_bridged() {
        let lane = |id: &str, pts: &[(f64, f64)], succ: Vec<usize>| Lane {
            id: id.into(), centre: line(pts), width: 3.0, speed_limit: None, successors: succ, left: None, right: None,
        };
        // a -> b (a point) -> c, and d's left neighbour is c
        let lanes = vec![
            lane("a", &[(0.0, 0.0), (10.0, 0.0)], vec![1]),
            lane("b", &[(10.0, 0.0), (10.0, 0.0)], vec![2]),
            lane("c", &[(10.0, 0.0), (20.0, 0.0)], vec![]),
            Lane { left: Some(2), ..lane("d", &[(10.0, -3.0), (20.0, -3.0)], vec![]) },
        ];
        let out = drop_degenerate(lanes);
        assert_eq!(out.iter().map(|l| l.id.as_str()).collect::<Vec<_>>(), ["a", "c", "d"]);
        assert_eq!(out[0].successors, vec![1]);
        assert_eq!(out[2].left, Some(1));
    }

    #[test]
    fn centre_from_bounds_with_different_vertices() {
        let left = line(&[(0.0, 4.0), (10.0, 4.0)]);
        let right = line(&[(0.0, 0.0), (5.0, 0.0), (10.0, 0.0)]);
        let ll = LaneletShape { id: 1, left: &left, right: &right, centerline: None, speed_limit: None };
        let (c, w) = centre_and_width(&ll);
        assert_eq!(c, line(&[(0.0, 2.0), (5.0, 2.0), (10.0, 2.0)]));
        assert!((w - 4.0).abs() < 1e-12);
        // A given centre line stored backwards is turned round.
        let given = line(&[(10.0, 2.5), (0.0, 2.5)]);
        let ll = LaneletShape { centerline: Some(&given), ..ll };
        assert_eq!(centre_and_width(&ll).0, line(&[(0.0, 2.5), (10.0, 2.5)]));
    }

    #[test]
    fn speeds() {
        assert!((parse_speed("36").unwrap() - 10.0).abs() < 1e-12);
        assert!((parse_speed("36 km/h").unwrap() - 10.0).abs() < 1e-12);
        assert!((parse_speed("10mps").unwrap() - 10.0).abs() < 1e-12);
        assert!((parse_speed("25 mph").unwrap() - 11.176).abs() < 1e-9);
        assert_eq!(parse_speed("fast"), None);
        assert_eq!(parse_speed("30 knots"), None);
        assert_eq!(parse_speed("0"), None);
    }
}
