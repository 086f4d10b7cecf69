//! A uniform grid over item bounding boxes: the spatial index behind map
//! queries. Simple, and fast enough for maps of tens of thousands of polygons.

use std::collections::HashMap;

use crate::geometry::{Aabb, Vec2};

#[derive(Debug, Default)]
pub struct GridIndex {
    cell: f64,
    cells: HashMap<(i64, i64), Vec<usize>>,
}

impl GridIndex {
    pub fn build(cell: f64, boxes: impl Iterator<Item = Aabb>) -> GridIndex {
        let mut idx = GridIndex { cell, cells: HashMap::new() };
        for (i, b) in boxes.enumerate() {
            if b.is_empty() {
                continue;
            }
            let (x0, y0, x1, y1) = idx.cell_range(&b);
            for cx in x0..=x1 {
                for cy in y0..=y1 {
                    idx.cells.entry((cx, cy)).or_default().push(i);
                }
            }
        }
        idx
    }

    fn cell_of(&self, v: f64) -> i64 {
        (v / self.cell).floor() as i64
    }

    fn cell_range(&self, b: &Aabb) -> (i64, i64, i64, i64) {
        (self.cell_of(b.min.x), self.cell_of(b.min.y), self.cell_of(b.max.x), self.cell_of(b.max.y))
    }

    /// Items whose box may contain the point.
    pub fn query_point(&self, p: Vec2) -> impl Iterator<Item = usize> + '_ {
        let key = (self.cell_of(p.x), self.cell_of(p.y));
        self.cells.get(&key).into_iter().flatten().copied()
    }

    /// Items whose box may touch `area`, each once, in ascending order.
    pub fn query(&self, area: &Aabb) -> impl Iterator<Item = usize> {
        let mut out: Vec<usize> = Vec::new();
        if !area.is_empty() && area.min.is_finite() && area.max.is_finite() {
            let (x0, y0, x1, y1) = self.cell_range(area);
            // Far-away queries (an agent 1e9 m off the map) must not loop for ever.
            if (x1 - x0 + 1).saturating_mul(y1 - y0 + 1) <= self.cells.len() as i64 * 4 + 64 {
                for cx in x0..=x1 {
                    for cy in y0..=y1 {
                        if let Some(v) = self.cells.get(&(cx, cy)) {
                            out.extend_from_slice(v);
                        }
                    }
                }
            } else {
                for v in self.cells.values() {
                    out.extend_from_slice(v);
                }
            }
        }
        out.sort_unstable();
        out.dedup();
        out.into_iter()
    }
}
