//! The index behind the nearest-lane query, a per-step tool for hosts (the
//! target is 2 us per query on a CARLA town): every centre-line segment in
//! a dense grid of small cells stored as one flat array (no hashing, no
//! allocation per query), searched in rings of cells around the query point
//! until no unsearched cell can hold anything closer.

use super::lanes::{Lane, LanePosition};
use crate::geometry::{wrap_angle, Aabb, Vec2};

/// Cell size, metres: about a lane and a half, so that the 3 x 3 cells
/// around a point on a lane hold a few lanes' segments.
const CELL: f64 = 5.0;
/// The most cells the grid may have (4 MiB of offsets); larger maps get
/// larger cells.
const MAX_CELLS: f64 = (1 << 20) as f64;
/// Two lanes closer to the point than this apart count as equally close,
/// and the one with the smaller heading difference wins (at a junction the
/// straight lane and the turns start at the same point).
const TIE: f64 = 0.01;

#[derive(Debug, Clone, Copy)]
struct Segment {
    a: Vec2,
    /// b - a.
    d: Vec2,
    /// 1 / |d|^2.
    inv_len2: f64,
    /// Direction of d, radians.
    heading: f64,
    /// Arc length at a.
    s0: f64,
    lane: u32,
}

/// Centre-line segments in a dense grid (CSR layout: the segments of cell c
/// are `items[starts[c]..starts[c + 1]]`).
#[derive(Debug, Default)]
pub(crate) struct SegmentGrid {
    origin: Vec2,
    cell: f64,
    nx: i64,
    ny: i64,
    starts: Vec<u32>,
    items: Vec<u32>,
    segments: Vec<Segment>,
}

impl SegmentGrid {
    pub(crate) fn build(lanes: &[Lane]) -> SegmentGrid {
        let mut segments = Vec::new();
        let mut bounds = Aabb::EMPTY;
        for (l, lane) in lanes.iter().enumerate() {
            let mut s0 = 0.0;
            for w in lane.centre.windows(2) {
                let d = w[1] - w[0];
                let len2 = d.dot(d);
                bounds.include(w[0]);
                bounds.include(w[1]);
                segments.push(Segment { a: w[0], d, inv_len2: 1.0 / len2, heading: d.y.atan2(d.x), s0, lane: l as u32 });
                s0 += len2.sqrt();
            }
        }
        if segments.is_empty() {
            return SegmentGrid::default();
        }
        let (w, h) = (bounds.max.x - bounds.min.x, bounds.max.y - bounds.min.y);
        // Both terms bound the cell count (w/c + 1)(h/c + 1) = wh/c^2 +
        // (w + h)/c + 1 by about 2 MAX_CELLS: the area term alone let a long,
        // thin map (one lane 1e12 m long) ask for 4.5e8 cells before the
        // map's extent check refused it.
        let cell = CELL.max(((w + CELL) * (h + CELL) / MAX_CELLS).sqrt()).max((w + h) / MAX_CELLS);
        let nx = (w / cell).floor() as i64 + 1;
        let ny = (h / cell).floor() as i64 + 1;
        let mut grid = SegmentGrid { origin: bounds.min, cell, nx, ny, starts: Vec::new(), items: Vec::new(), segments };
        // Two passes over the same cells: count, then fill.
        let mut counts = vec![0u32; (nx * ny) as usize + 1];
        grid.for_each_cell_of_segments(|c, _| counts[c + 1] += 1);
        for c in 1..counts.len() {
            counts[c] += counts[c - 1];
        }
        let mut fill = counts.clone();
        let mut items = vec![0u32; *counts.last().unwrap_or(&0) as usize];
        grid.for_each_cell_of_segments(|c, seg| {
            items[fill[c] as usize] = seg as u32;
            fill[c] += 1;
        });
        grid.starts = counts;
        grid.items = items;
        grid
    }

    /// Calls f(cell, segment) for every cell a segment passes through: the
    /// cells of its bounding box whose centre lies within half a cell
    /// diagonal of it (any point of a cell does).
    fn for_each_cell_of_segments(&self, mut f: impl FnMut(usize, usize)) {
        let reach = self.cell * std::f64::consts::FRAC_1_SQRT_2;
        for (k, seg) in self.segments.iter().enumerate() {
            let b = seg.a + seg.d;
            let (x0, y0) = self.cell_of(Vec2::new(seg.a.x.min(b.x), seg.a.y.min(b.y)));
            let (x1, y1) = self.cell_of(Vec2::new(seg.a.x.max(b.x), seg.a.y.max(b.y)));
            for cy in y0.max(0)..=y1.min(self.ny - 1) {
                for cx in x0.max(0)..=x1.min(self.nx - 1) {
                    let centre = self.origin + Vec2::new((cx as f64 + 0.5) * self.cell, (cy as f64 + 0.5) * self.cell);
                    if distance_to(seg, centre).0 <= reach + 1e-9 {
                        f((cy * self.nx + cx) as usize, k);
                    }
                }
            }
        }
    }

    fn cell_of(&self, p: Vec2) -> (i64, i64) {
        // `as` saturates (and NaN gives 0): callers pass finite points.
        (((p.x - self.origin.x) / self.cell).floor() as i64, ((p.y - self.origin.y) / self.cell).floor() as i64)
    }

    /// The lane nearest to `p` among those whose direction at the nearest
    /// point differs from `heading` by at most `max_heading_difference`
    /// radians; None when there is none.
    pub(crate) fn nearest(&self, p: Vec2, heading: f64, max_heading_difference: f64) -> Option<LanePosition> {
        if self.segments.is_empty() {
            return None;
        }
        // A point outside the grid searches from the nearest cell just
        // outside it: the cell of a far point (|x| ~ 1e300 saturates to
        // i64::MAX) made `cx + r` overflow (a panic with overflow checks, a
        // wrapped, wrong search without). Rings around the clamped cell still
        // cover the grid, and the early stop below never fires for a point
        // outside the searched box, so the answer is the same.
        let (cx, cy) = self.cell_of(p);
        let (cx, cy) = (cx.clamp(-1, self.nx), cy.clamp(-1, self.ny));
        // Rings closer to p than r0 lie wholly outside the grid.
        let r0 = 0.max(-cx).max(cx - (self.nx - 1)).max(-cy).max(cy - (self.ny - 1));
        let r_all = r0.max(cx).max(self.nx - 1 - cx).max(cy).max(self.ny - 1 - cy);
        let mut best: Option<(f64, f64, &Segment, f64, f64)> = None; // (distance, |dh|, segment, t, dh)
        for r in r0..=r_all {
            self.for_each_cell_on_ring(cx, cy, r, |items| {
                for &k in items {
                    let seg = &self.segments[k as usize];
                    let (dist, t) = distance_to(seg, p);
                    if let Some((bd, _, _, _, _)) = best {
                        if dist > bd + TIE {
                            continue;
                        }
                    }
                    let dh = wrap_angle(heading - seg.heading);
                    if dh.abs() > max_heading_difference {
                        continue;
                    }
                    let better = match best {
                        None => true,
                        Some((bd, bh, ..)) => dist < bd - TIE || (dist <= bd + TIE && (dh.abs() < bh || (dh.abs() == bh && dist < bd))),
                    };
                    if better {
                        best = Some((dist, dh.abs(), seg, t, dh));
                    }
                }
            });
            // Everything not searched yet lies outside cells cx-r..=cx+r, cy-r..=cy+r.
            if let Some((bd, ..)) = best {
                let lo = self.origin + Vec2::new((cx - r) as f64 * self.cell, (cy - r) as f64 * self.cell);
                let hi = self.origin + Vec2::new((cx + r + 1) as f64 * self.cell, (cy + r + 1) as f64 * self.cell);
                let clearance = (p.x - lo.x).min(hi.x - p.x).min(p.y - lo.y).min(hi.y - p.y);
                if bd + TIE < clearance {
                    break;
                }
            }
        }
        let (dist, _, seg, t, dh) = best?;
        let side = seg.d.cross(p - seg.a);
        let len = seg.d.norm();
        Some(LanePosition {
            lane: seg.lane as usize,
            s: seg.s0 + t * len,
            lateral: if side < 0.0 { -dist } else { dist },
            heading_difference: dh,
        })
    }

    /// Calls f with the items of every in-grid cell at Chebyshev distance r
    /// from (cx, cy).
    fn for_each_cell_on_ring(&self, cx: i64, cy: i64, r: i64, mut f: impl FnMut(&[u32])) {
        let mut cell = |x: i64, y: i64| {
            if (0..self.nx).contains(&x) && (0..self.ny).contains(&y) {
                let c = (y * self.nx + x) as usize;
                f(&self.items[self.starts[c] as usize..self.starts[c + 1] as usize]);
            }
        };
        if r == 0 {
            cell(cx, cy);
            return;
        }
        let (x0, x1) = ((cx - r).max(0), (cx + r).min(self.nx - 1));
        for x in x0..=x1 {
            cell(x, cy - r);
            cell(x, cy + r);
        }
        let (y0, y1) = ((cy - r + 1).max(0), (cy + r - 1).min(self.ny - 1));
        for y in y0..=y1 {
            cell(cx - r, y);
            cell(cx + r, y);
        }
    }
}

/// Distance from p to the segment, and the parameter (0..=1) of the nearest point.
fn distance_to(seg: &Segment, p: Vec2) -> (f64, f64) {
    let t = ((p - seg.a).dot(seg.d) * seg.inv_len2).clamp(0.0, 1.0);
    ((p - (seg.a + seg.d * t)).norm(), t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn lane(pts: &[(f64, f64)]) -> Lane {
        Lane {
            id: String::new(),
            centre: pts.iter().map(|&(x, y)| Vec2::new(x, y)).collect(),
            width: 3.0,
            speed_limit: None,
            successors: vec![],
            left: None,
            right: None,
        }
    }

    /// The grid search gives what a scan of every segment gives.
    #[test]
    fn matches_brute_force() {
        let mut lanes = Vec::new();
        let mut seed = 12345u64;
        let mut rnd = move || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..60 {
            let mut pts = vec![(rnd() * 300.0, rnd() * 200.0)];
            for _ in 0..(1 + (rnd() * 6.0) as usize) {
                let &(x, y) = pts.last().unwrap();
                pts.push((x + rnd() * 40.0 - 20.0, y + rnd() * 40.0 - 20.0));
            }
            lanes.push(lane(&pts));
        }
        let grid = SegmentGrid::build(&lanes);
        for _ in 0..2000 {
            let p = Vec2::new(rnd() * 500.0 - 100.0, rnd() * 400.0 - 100.0);
            let got = grid.nearest(p, 0.0, 4.0).unwrap();
            let want = grid
                .segments
                .iter()
                .map(|s| distance_to(s, p).0)
                .fold(f64::INFINITY, f64::min);
            assert!((got.lateral.abs() - want).abs() <= TIE, "{p:?}: {} vs {want}", got.lateral);
        }
    }

    #[test]
    fn position_and_heading_filter() {
        // An eastbound lane at y = 0 and a westbound one at y = 3.
        let lanes = [lane(&[(0.0, 0.0), (10.0, 0.0), (20.0, 0.0)]), lane(&[(20.0, 3.0), (0.0, 3.0)])];
        let grid = SegmentGrid::build(&lanes);
        let east = grid.nearest(Vec2::new(12.0, 1.0), 0.1, PI).unwrap();
        assert_eq!(east.lane, 0);
        assert!((east.s - 12.0).abs() < 1e-12 && (east.lateral - 1.0).abs() < 1e-12 && (east.heading_difference - 0.1).abs() < 1e-12);
        // Nearer the westbound lane, but heading east: the eastbound one when headings count.
        assert_eq!(grid.nearest(Vec2::new(5.0, 2.0), 0.0, PI).unwrap().lane, 1);
        let p = grid.nearest(Vec2::new(5.0, 2.0), 0.0, PI / 2.0).unwrap();
        assert_eq!(p.lane, 0);
        assert!((p.lateral - 2.0).abs() < 1e-12);
        let west = grid.nearest(Vec2::new(5.0, 2.0), PI, 0.5).unwrap();
        assert!((west.s - 15.0).abs() < 1e-12 && (west.lateral - 1.0).abs() < 1e-12, "{west:?}");
        // Far outside the grid still finds the nearest.
        assert_eq!(grid.nearest(Vec2::new(5000.0, -4000.0), 0.0, PI).unwrap().lane, 0);
        assert!(grid.nearest(Vec2::new(5.0, 2.0), PI / 2.0, 0.1).is_none());
        assert!(SegmentGrid::build(&[]).nearest(Vec2::new(0.0, 0.0), 0.0, PI).is_none());
    }
}
