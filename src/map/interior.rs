//! A fast path for the on-road test the step makes of every agent (eight
//! points of its box): a bitmap of the small square cells that lie wholly
//! inside one drivable polygon. A point in such a cell is drivable, with no
//! polygon test; other points take the exact path. Cells are marked only
//! where no polygon edge comes near, so the answer is exactly the exact
//! test's (see `Map::is_drivable`).

use crate::geometry::{distance_to_segment, Aabb, Vec2};

/// Cell size, metres: a car's corner half a metre inside a lane still
/// finds itself in a marked cell.
const CELL: f64 = 0.5;
/// The most cells (2 MiB of bits); larger maps get larger cells.
const MAX_CELLS: f64 = (1u64 << 24) as f64;

#[derive(Debug, Default)]
pub(crate) struct InteriorGrid {
    origin: Vec2,
    cell: f64,
    nx: i64,
    ny: i64,
    bits: Vec<u64>,
}

impl InteriorGrid {
    pub(crate) fn build(polygons: &[Vec<Vec2>], bounds: &Aabb) -> InteriorGrid {
        if polygons.is_empty() || bounds.is_empty() {
            return InteriorGrid::default();
        }
        let (w, h) = (bounds.max.x - bounds.min.x, bounds.max.y - bounds.min.y);
        let cell = CELL.max(((w + CELL) * (h + CELL) / MAX_CELLS).sqrt());
        let (nx, ny) = ((w / cell).floor() as i64 + 1, (h / cell).floor() as i64 + 1);
        let mut grid = InteriorGrid { origin: bounds.min, cell, nx, ny, bits: vec![0; ((nx * ny) as usize).div_ceil(64)] };
        for poly in polygons {
            grid.mark_interior(poly);
        }
        grid
    }

    fn cell_of(&self, p: Vec2) -> (i64, i64) {
        // `as` saturates (NaN gives 0); callers pass finite points.
        (((p.x - self.origin.x) / self.cell).floor() as i64, ((p.y - self.origin.y) / self.cell).floor() as i64)
    }

    fn centre(&self, cx: i64, cy: i64) -> Vec2 {
        self.origin + Vec2::new((cx as f64 + 0.5) * self.cell, (cy as f64 + 0.5) * self.cell)
    }

    /// Whether p lies in a cell wholly inside a drivable polygon.
    pub(crate) fn covers(&self, p: Vec2) -> bool {
        let (cx, cy) = self.cell_of(p);
        if !(0..self.nx).contains(&cx) || !(0..self.ny).contains(&cy) {
            return false;
        }
        let i = (cy * self.nx + cx) as usize;
        self.bits[i / 64] >> (i % 64) & 1 == 1
    }

    /// Marks the cells of `poly`'s bounding box that no edge comes within
    /// half a cell diagonal of (so the closed cell does not meet the
    /// boundary) and whose centre is inside (then so is the whole cell).
    fn mark_interior(&mut self, poly: &[Vec2]) {
        let b = Aabb::of_points(poly);
        let (x0, y0) = self.cell_of(b.min);
        let (x1, y1) = self.cell_of(b.max);
        let (x0, y0, x1, y1) = (x0.max(0), y0.max(0), x1.min(self.nx - 1), y1.min(self.ny - 1));
        if x0 > x1 || y0 > y1 {
            return;
        }
        let (w, h) = ((x1 - x0 + 1) as usize, (y1 - y0 + 1) as usize);
        let mut near_edge = vec![false; w * h];
        let reach = self.cell * std::f64::consts::FRAC_1_SQRT_2;
        let n = poly.len();
        for k in 0..n {
            let (a, e) = (poly[k], poly[(k + 1) % n]);
            self.for_each_cell_near_segment(a, e, (x0, y0, x1, y1), |cx, cy| {
                if distance_to_segment(self.centre(cx, cy), a, e) <= reach * (1.0 + 1e-9) {
                    near_edge[(cy - y0) as usize * w + (cx - x0) as usize] = true;
                }
            });
        }
        // Row by row, the centres' even-odd count of the crossings to their
        // right (as point_in_polygon counts them).
        let mut crossings = Vec::new();
        for cy in y0..=y1 {
            let yc = self.centre(0, cy).y;
            crossings.clear();
            for k in 0..n {
                let (a, e) = (poly[k], poly[(k + 1) % n]);
                if (a.y > yc) != (e.y > yc) {
                    crossings.push(a.x + (yc - a.y) * (e.x - a.x) / (e.y - a.y));
                }
            }
            crossings.sort_by(f64::total_cmp);
            let mut right_of = crossings.len(); // crossings with x > the current centre
            let mut next = 0;
            for cx in x0..=x1 {
                let xc = self.centre(cx, 0).x;
                while next < crossings.len() && crossings[next] <= xc {
                    next += 1;
                    right_of -= 1;
                }
                if right_of % 2 == 1 && !near_edge[(cy - y0) as usize * w + (cx - x0) as usize] {
                    let i = (cy * self.nx + cx) as usize;
                    self.bits[i / 64] |= 1 << (i % 64);
                }
            }
        }
    }

    /// Calls f(cx, cy) for the cells within `range` that may lie within a
    /// cell of the segment a-e: per row, the segment's x-extent over the
    /// row's band widened by a cell, plus one cell each side.
    fn for_each_cell_near_segment(&self, a: Vec2, e: Vec2, range: (i64, i64, i64, i64), mut f: impl FnMut(i64, i64)) {
        let (x0, y0, x1, y1) = range;
        let (lo, hi) = (self.cell_of(Vec2::new(a.x.min(e.x), a.y.min(e.y))), self.cell_of(Vec2::new(a.x.max(e.x), a.y.max(e.y))));
        for cy in (lo.1 - 1).max(y0)..=(hi.1 + 1).min(y1) {
            let band_lo = self.origin.y + (cy - 1) as f64 * self.cell;
            let band_hi = self.origin.y + (cy + 2) as f64 * self.cell;
            let d = e - a;
            let (t0, t1) = if d.y == 0.0 {
                if a.y < band_lo || a.y > band_hi {
                    continue;
                }
                (0.0, 1.0)
            } else {
                let (ta, tb) = ((band_lo - a.y) / d.y, (band_hi - a.y) / d.y);
                (ta.min(tb).max(0.0), ta.max(tb).min(1.0))
            };
            if t0 > t1 {
                continue;
            }
            let (xa, xb) = (a.x + d.x * t0, a.x + d.x * t1);
            let (ca, cb) = (self.cell_of(Vec2::new(xa.min(xb), 0.0)).0, self.cell_of(Vec2::new(xa.max(xb), 0.0)).0);
            for cx in (ca - 1).max(x0)..=(cb + 1).min(x1) {
                f(cx, cy);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::point_in_polygon;

    /// Every marked cell is inside: random points there pass the exact
    /// test, and most of a polygon's area is marked.
    #[test]
    fn marked_cells_are_inside() {
        let star: Vec<Vec2> = (0..14)
            .map(|k| {
                let a = k as f64 * std::f64::consts::TAU / 14.0;
                let r = if k % 2 == 0 { 30.0 } else { 12.0 };
                Vec2::new(50.0 + r * a.cos(), 40.0 + r * a.sin())
            })
            .collect();
        let road = vec![Vec2::new(0.0, 0.0), Vec2::new(100.0, 3.0), Vec2::new(100.0, 6.5), Vec2::new(0.0, 3.5)];
        let polys = vec![star.clone(), road.clone()];
        let mut bounds = Aabb::EMPTY;
        polys.iter().flatten().for_each(|p| bounds.include(*p));
        let grid = InteriorGrid::build(&polys, &bounds);
        let mut seed = 7u64;
        let mut rnd = move || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let (mut covered, mut inside) = (0, 0);
        for _ in 0..200_000 {
            let p = Vec2::new(bounds.min.x + rnd() * 100.0, bounds.min.y + rnd() * 80.0);
            let exact = polys.iter().any(|poly| point_in_polygon(p, poly));
            if grid.covers(p) {
                assert!(exact, "{p:?} marked but outside");
                covered += 1;
            }
            inside += exact as usize;
        }
        assert!(covered as f64 > 0.6 * inside as f64, "{covered} of {inside}");
    }
}
