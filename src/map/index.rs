//! A uniform grid over item bounding boxes: the spatial index behind map
//! queries. Simple, and fast enough for maps of tens of thousands of polygons.
//! Items spanning very many cells (a huge junction polygon, garbage
//! coordinates) are kept in a short list every query returns, so one such
//! item cannot make the grid explode in memory.

use std::collections::HashMap;

use crate::geometry::{Aabb, Vec2};

/// An item covering more cells than this goes to the `large` list.
const MAX_CELLS_PER_ITEM: i64 = 1024;

#[derive(Debug, Default)]
pub struct GridIndex {
    cell: f64,
    cells: HashMap<(i64, i64), Vec<usize>, BuildCellHasher>,
    large: Vec<usize>,
}

/// A multiply-rotate hash (FxHash's) for integer cell keys. Queries hash
/// dozens of cells each (a birdview's stop lines, every agent's off-road
/// check), and SipHash cost more than the rest of the lookup; the keys are
/// cells of the map's own geometry, not strings an attacker chooses.
#[derive(Debug, Default, Clone, Copy)]
pub struct BuildCellHasher;

#[derive(Default)]
pub struct CellHasher(u64);

impl std::hash::Hasher for CellHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.write_u64(*b as u64);
        }
    }
    fn write_u64(&mut self, v: u64) {
        self.0 = (self.0.rotate_left(5) ^ v).wrapping_mul(0x517c_c1b7_2722_0a95);
    }
    fn write_i64(&mut self, v: i64) {
        self.write_u64(v as u64);
    }
}

impl std::hash::BuildHasher for BuildCellHasher {
    type Hasher = CellHasher;
    fn build_hasher(&self) -> CellHasher {
        CellHasher::default()
    }
}

impl GridIndex {
    pub fn build(cell: f64, boxes: impl Iterator<Item = Aabb>) -> GridIndex {
        let mut idx = GridIndex { cell, cells: HashMap::default(), large: Vec::new() };
        for (i, b) in boxes.enumerate() {
            if b.is_empty() {
                continue;
            }
            let (x0, y0, x1, y1) = idx.cell_range(&b);
            let count = span(x0, x1).saturating_mul(span(y0, y1));
            if !(1..=MAX_CELLS_PER_ITEM as i128).contains(&count) {
                idx.large.push(i);
                continue;
            }
            for cx in x0..=x1 {
                for cy in y0..=y1 {
                    idx.cells.entry((cx, cy)).or_default().push(i);
                }
            }
        }
        idx
    }

    fn cell_of(&self, v: f64) -> i64 {
        // `as` saturates: NaN -> 0, huge -> i64 limits; callers pass finite values.
        (v / self.cell).floor() as i64
    }

    fn cell_range(&self, b: &Aabb) -> (i64, i64, i64, i64) {
        (self.cell_of(b.min.x), self.cell_of(b.min.y), self.cell_of(b.max.x), self.cell_of(b.max.y))
    }

    /// Items whose box may contain the point.
    pub fn query_point(&self, p: Vec2) -> impl Iterator<Item = usize> + '_ {
        let key = (self.cell_of(p.x), self.cell_of(p.y));
        self.cells.get(&key).into_iter().flatten().copied().chain(self.large.iter().copied())
    }

    /// Calls f with every item whose box may touch `area`, without
    /// allocating: an item may come more than once. For small areas (a few
    /// cells); a huge one visits every cell's items.
    pub fn for_each_near(&self, area: &Aabb, mut f: impl FnMut(usize) -> bool) -> bool {
        for &i in &self.large {
            if f(i) {
                return true;
            }
        }
        if area.is_empty() || !area.min.is_finite() || !area.max.is_finite() {
            return false;
        }
        let (x0, y0, x1, y1) = self.cell_range(area);
        if span(x0, x1).saturating_mul(span(y0, y1)) > self.cells.len() as i128 * 4 + 64 {
            return self.cells.values().flatten().any(|&i| f(i));
        }
        for cx in x0..=x1 {
            for cy in y0..=y1 {
                if self.cells.get(&(cx, cy)).is_some_and(|v| v.iter().any(|&i| f(i))) {
                    return true;
                }
            }
        }
        false
    }

    /// Items whose box may touch `area`, each once, in ascending order.
    pub fn query(&self, area: &Aabb) -> impl Iterator<Item = usize> {
        let mut out: Vec<usize> = self.large.clone();
        if !area.is_empty() && area.min.is_finite() && area.max.is_finite() {
            let (x0, y0, x1, y1) = self.cell_range(area);
            // A query area wider than the whole grid scans the cells instead.
            // i128: a huge finite area spans i64::MIN..=i64::MAX cells, whose
            // count overflows i64 (a debug panic, and in release a wrap to a
            // small number that made this loop run practically forever).
            if span(x0, x1).saturating_mul(span(y0, y1)) <= self.cells.len() as i128 * 4 + 64 {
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

/// The number of cells from `a` to `b` inclusive, without overflow.
fn span(a: i64, b: i64) -> i128 {
    b as i128 - a as i128 + 1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn huge_items_do_not_fill_the_grid() {
        let big = Aabb { min: Vec2::new(-1.0e5, -1.0e5), max: Vec2::new(1.0e5, 1.0e5) };
        let small = Aabb { min: Vec2::new(1.0, 1.0), max: Vec2::new(2.0, 2.0) };
        let idx = GridIndex::build(16.0, [big, small].into_iter());
        assert_eq!(idx.cells.len(), 1);
        assert_eq!(idx.query_point(Vec2::new(1.5, 1.5)).collect::<Vec<_>>(), vec![1, 0]);
        assert_eq!(idx.query(&small).collect::<Vec<_>>(), vec![0, 1]);
        assert_eq!(idx.query(&Aabb { min: Vec2::new(500.0, 500.0), max: Vec2::new(501.0, 501.0) }).collect::<Vec<_>>(), vec![0]);
    }
}
