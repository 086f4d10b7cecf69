//! A uniform grid over the agents' positions, made once per step: which
//! other agents may appear in a birdview, and which pairs of boxes may
//! overlap, come from the few cells around an agent instead of from every
//! agent of the scene. A step costs O(N) in these lookups, not O(N^2), so the
//! cost per agent stays flat as scenes grow (issue 15).

use crate::geometry::{Aabb, Vec2};

/// Agents (by their index in the slice the grid was made from) bucketed by
/// cell, counting-sorted into one array: no allocation per cell.
#[derive(Debug, Default)]
pub struct AgentGrid {
    cell: f64,
    origin: Vec2,
    cols: usize,
    rows: usize,
    /// Items of cell c are `items[start[c]..start[c + 1]]`.
    start: Vec<u32>,
    items: Vec<u32>,
}

impl AgentGrid {
    /// The grid of `points` with cells of at least `cell` metres; the
    /// cells are made larger when the points are so spread out that there
    /// would be more than a few cells per point (memory stays O(N)).
    pub fn new(points: &[Vec2], cell: f64) -> AgentGrid {
        let mut g = AgentGrid::default();
        g.rebuild(points, cell);
        g
    }

    /// [`AgentGrid::new`] reusing this grid's buffers.
    pub fn rebuild(&mut self, points: &[Vec2], cell: f64) {
        self.start.clear();
        self.items.clear();
        (self.cols, self.rows) = (0, 0);
        let Some(bounds) = points.iter().filter(|p| p.is_finite()).fold(None::<Aabb>, |b, p| {
            Some(match b {
                None => Aabb { min: *p, max: *p },
                Some(mut b) => {
                    b.include(*p);
                    b
                }
            })
        }) else {
            return;
        };
        let max_cells = (4 * points.len()).max(64) as f64;
        let (w, h) = (bounds.max.x - bounds.min.x, bounds.max.y - bounds.min.y);
        let mut cell = if cell.is_finite() && cell > 0.0 { cell } else { 1.0 };
        while (w / cell + 1.0) * (h / cell + 1.0) > max_cells {
            cell *= 2.0;
        }
        self.cell = cell;
        self.origin = bounds.min;
        self.cols = (w / cell) as usize + 1;
        self.rows = (h / cell) as usize + 1;
        self.start.resize(self.cols * self.rows + 1, 0);
        let cells: Vec<u32> = points.iter().map(|p| self.cell_of(*p).map_or(u32::MAX, |c| c as u32)).collect();
        for &c in &cells {
            if c != u32::MAX {
                self.start[c as usize + 1] += 1;
            }
        }
        for c in 0..self.cols * self.rows {
            self.start[c + 1] += self.start[c];
        }
        self.items.resize(self.start[self.cols * self.rows] as usize, 0);
        let mut fill = self.start.clone();
        for (i, &c) in cells.iter().enumerate() {
            if c != u32::MAX {
                self.items[fill[c as usize] as usize] = i as u32;
                fill[c as usize] += 1;
            }
        }
    }

    fn cell_of(&self, p: Vec2) -> Option<usize> {
        if !p.is_finite() || self.cols == 0 {
            return None;
        }
        let cx = ((p.x - self.origin.x) / self.cell) as usize;
        let cy = ((p.y - self.origin.y) / self.cell) as usize;
        Some(cy.min(self.rows - 1) * self.cols + cx.min(self.cols - 1))
    }

    /// Calls `f` with every point within the box `area` (and some near it:
    /// callers test the exact condition), each once.
    pub fn for_each_in(&self, area: &Aabb, mut f: impl FnMut(usize)) {
        if self.cols == 0 || !(area.min.is_finite() && area.max.is_finite()) {
            return;
        }
        // `as` saturates: left of the origin is cell 0.
        let to_cell = |v: f64, o: f64, n: usize| (((v - o) / self.cell) as usize).min(n - 1);
        if area.max.x < self.origin.x || area.max.y < self.origin.y {
            return;
        }
        let (x0, x1) = (to_cell(area.min.x, self.origin.x, self.cols), to_cell(area.max.x, self.origin.x, self.cols));
        let (y0, y1) = (to_cell(area.min.y, self.origin.y, self.rows), to_cell(area.max.y, self.origin.y, self.rows));
        for cy in y0..=y1 {
            let row = cy * self.cols;
            let (a, b) = (self.start[row + x0] as usize, self.start[row + x1 + 1] as usize);
            // Cells x0..=x1 of one row are contiguous in `items`.
            for &i in &self.items[a..b] {
                f(i as usize);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_exactly_what_a_scan_finds() {
        let mut x = 9u64;
        let mut next = || {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (x >> 11) as f64 / (1u64 << 53) as f64
        };
        for (n, spread) in [(0usize, 10.0), (1, 1.0), (50, 30.0), (2000, 400.0), (500, 1.0e6), (300, 0.0)] {
            let mut pts: Vec<Vec2> = (0..n).map(|_| Vec2::new(next() * spread - 7.0, next() * spread * 0.5 + 3.0)).collect();
            if n > 10 {
                pts[3] = Vec2::new(f64::NAN, 1.0); // never found, never breaks the grid
            }
            let g = AgentGrid::new(&pts, 16.0);
            assert!(g.start.len() <= (4 * n).max(64) + 1);
            for _ in 0..50 {
                let c = Vec2::new(next() * spread * 1.2 - 10.0, next() * spread * 0.6);
                let r = next() * 50.0;
                let area = Aabb { min: c, max: c }.expanded(r);
                let mut got = Vec::new();
                g.for_each_in(&area, |i| got.push(i));
                let mut seen = got.clone();
                seen.sort_unstable();
                seen.dedup();
                assert_eq!(seen.len(), got.len(), "each once");
                let want: Vec<usize> = (0..n).filter(|&i| area.contains(pts[i])).collect();
                for i in &want {
                    assert!(got.contains(i), "n {n} spread {spread}: point {i} missed");
                }
                assert!(!got.iter().any(|&i| !pts[i].is_finite()));
            }
        }
    }
}
