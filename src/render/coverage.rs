//! Anti-aliased coverage of the small moving shapes (agent boxes, waypoint
//! discs, stop lines) straight into a birdview plane. A box spans only a few
//! dozen pixels, so evaluating a signed distance per pixel of its bounding
//! box is several times cheaper than building a tiny-skia path per shape,
//! and gives the same pixels in every caller (the Python pipeline included).
//!
//! Coverage of a pixel = clamp(0.5 - d, 0, 1), d the signed distance in
//! pixels from the pixel centre to the shape (negative inside). Planes
//! combine shapes with max, so overlapping agents do not sum above 1.

/// A float plane of `width` x `height`, row-major.
pub struct Plane<'a> {
    pub data: &'a mut [f32],
    pub width: usize,
    pub height: usize,
}

impl Plane<'_> {
    fn put(&mut self, col: usize, row: usize, v: f32) {
        let i = row * self.width + col;
        if self.data[i] < v {
            self.data[i] = v;
        }
    }

    /// The pixel rows and columns a shape with pixel bounds lo..hi can touch.
    fn span(&self, lo: (f64, f64), hi: (f64, f64)) -> Option<(usize, usize, usize, usize)> {
        let c0 = (lo.0 - 1.0).floor().max(0.0);
        let r0 = (lo.1 - 1.0).floor().max(0.0);
        let c1 = (hi.0 + 1.0).ceil().min(self.width as f64);
        let r1 = (hi.1 + 1.0).ceil().min(self.height as f64);
        if !(c0 < c1 && r0 < r1) {
            return None;
        }
        Some((c0 as usize, r0 as usize, c1 as usize, r1 as usize))
    }

    /// Fills a convex polygon given in pixel coordinates, counter-clockwise
    /// or clockwise (either works), with `value` times its coverage.
    pub fn fill_convex(&mut self, pts: &[(f64, f64)], value: f32) {
        let n = pts.len();
        if n < 3 || pts.iter().any(|p| !(p.0.is_finite() && p.1.is_finite())) {
            return;
        }
        // Signed area decides which side of each edge is inside.
        let area: f64 = (0..n).map(|i| {
            let (a, b) = (pts[i], pts[(i + 1) % n]);
            a.0 * b.1 - b.0 * a.1
        }).sum();
        let sign = if area >= 0.0 { 1.0 } else { -1.0 };
        // Outward unit normals and offsets: d(p) = n . p - off.
        let mut edges = [(0.0f64, 0.0f64, 0.0f64); 8];
        let n = n.min(edges.len());
        for i in 0..n {
            let (a, b) = (pts[i], pts[(i + 1) % n]);
            let (ex, ey) = (b.0 - a.0, b.1 - a.1);
            let len = ex.hypot(ey);
            if len == 0.0 {
                edges[i] = (0.0, 0.0, -1e9);
                continue;
            }
            let (nx, ny) = (sign * ey / len, -sign * ex / len);
            edges[i] = (nx, ny, nx * a.0 + ny * a.1);
        }
        let lo = pts.iter().fold((f64::INFINITY, f64::INFINITY), |m, p| (m.0.min(p.0), m.1.min(p.1)));
        let hi = pts.iter().fold((f64::NEG_INFINITY, f64::NEG_INFINITY), |m, p| (m.0.max(p.0), m.1.max(p.1)));
        let Some((c0, r0, c1, r1)) = self.span(lo, hi) else { return };
        // d_i(px, py) = nx_i px + ny_i py - off_i is affine: evaluate it at the
        // row's first pixel and step by nx_i per column.
        let px0 = c0 as f64 + 0.5;
        for row in r0..r1 {
            let py = row as f64 + 0.5;
            let mut d = [0.0f64; 8];
            for (k, e) in edges[..n].iter().enumerate() {
                d[k] = e.0 * px0 + e.1 * py - e.2;
            }
            for col in c0..c1 {
                let mut worst = f64::NEG_INFINITY;
                for k in 0..n {
                    worst = worst.max(d[k]);
                    d[k] += edges[k].0;
                }
                let cov = (0.5 - worst).clamp(0.0, 1.0) as f32;
                if cov > 0.0 {
                    self.put(col, row, cov * value);
                }
            }
        }
    }

    /// Fills a disc of `radius` pixels around (cx, cy).
    pub fn fill_disc(&mut self, cx: f64, cy: f64, radius: f64, value: f32) {
        if !(cx.is_finite() && cy.is_finite() && radius.is_finite() && radius > 0.0) {
            return;
        }
        let Some((c0, r0, c1, r1)) = self.span((cx - radius, cy - radius), (cx + radius, cy + radius)) else { return };
        for row in r0..r1 {
            let dy = row as f64 + 0.5 - cy;
            for col in c0..c1 {
                let dx = col as f64 + 0.5 - cx;
                let cov = (radius - dx.hypot(dy) + 0.5).clamp(0.0, 1.0) as f32;
                if cov > 0.0 {
                    self.put(col, row, cov * value);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axis_aligned_square_is_exact() {
        let mut buf = vec![0.0f32; 100];
        let mut p = Plane { data: &mut buf, width: 10, height: 10 };
        p.fill_convex(&[(2.0, 2.0), (5.0, 2.0), (5.0, 4.0), (2.0, 4.0)], 1.0);
        let total: f32 = buf.iter().sum();
        assert!((total - 6.0).abs() < 1e-6, "{total}");
        assert_eq!(buf[2 * 10 + 2], 1.0);
        assert_eq!(buf[4 * 10 + 2], 0.0);
    }

    #[test]
    fn half_pixel_edge_gives_half_coverage() {
        let mut buf = vec![0.0f32; 100];
        let mut p = Plane { data: &mut buf, width: 10, height: 10 };
        p.fill_convex(&[(2.0, 2.0), (4.5, 2.0), (4.5, 3.0), (2.0, 3.0)], 1.0);
        assert!((buf[2 * 10 + 4] - 0.5).abs() < 1e-6);
    }

    #[test]
    fn disc_area_is_close() {
        let mut buf = vec![0.0f32; 400];
        let mut p = Plane { data: &mut buf, width: 20, height: 20 };
        p.fill_disc(10.0, 10.0, 4.0, 1.0);
        let total: f32 = buf.iter().sum();
        assert!((total as f64 - std::f64::consts::PI * 16.0).abs() < 0.5, "{total}");
    }

    #[test]
    fn off_image_shapes_are_clipped() {
        let mut buf = vec![0.0f32; 16];
        let mut p = Plane { data: &mut buf, width: 4, height: 4 };
        p.fill_convex(&[(-10.0, -10.0), (-5.0, -10.0), (-5.0, -5.0)], 1.0);
        p.fill_disc(1e9, 1e9, 3.0, 1.0);
        p.fill_convex(&[(f64::NAN, 0.0), (1.0, 0.0), (1.0, 1.0)], 1.0);
        assert!(buf.iter().all(|v| *v == 0.0));
    }
}
