//! Anti-aliased coverage of the small moving shapes (agent boxes, waypoint
//! discs, stop lines) straight into a birdview plane. A box spans only a few
//! dozen pixels, so evaluating a signed distance per pixel of its bounding
//! box is several times cheaper than building a tiny-skia path per shape,
//! and gives the same pixels in every caller (the Python pipeline included).
//!
//! Coverage of a pixel = clamp(0.5 - d, 0, 1), d the signed distance in
//! pixels from the pixel centre to the shape (negative inside). Planes
//! combine shapes with max, so overlapping agents do not sum above 1.

/// The most edges a convex polygon may have (more are ignored).
pub(crate) const MAX_EDGES: usize = 8;

/// Coverage of column `col` in a row with edge functions nx_k px + b_k:
/// clamp(0.5 - max_k d_k, 0, 1), in f64 like the fill always was, with the
/// operations [`crate::render::simd::edge_fill_rows`] does per lane (multiply,
/// then add: no fused multiply-add), so both give the same floats.
#[inline]
pub(crate) fn edge_coverage(col: usize, nx: &[f64], b: &[f64]) -> f32 {
    let px = col as f64 + 0.5;
    let mut worst = f64::NEG_INFINITY;
    for k in 0..nx.len() {
        worst = worst.max(nx[k] * px + b[k]);
    }
    (0.5 - worst).clamp(0.0, 1.0) as f32
}

/// A convex polygon's edge functions d_k(px, py) = nx_k px + (ny_k py - off_k)
/// (see [`Plane::fill_convex`]).
pub(crate) struct EdgeRows {
    pub n: usize,
    pub nx: [f64; MAX_EDGES],
    pub ny: [f64; MAX_EDGES],
    pub off: [f64; MAX_EDGES],
}

impl EdgeRows {
    /// The per-row offsets b_k of pixel row `row` (its centre line).
    #[inline]
    pub fn row_offsets(&self, row: usize) -> [f64; MAX_EDGES] {
        let py = row as f64 + 0.5;
        let mut b = [0.0f64; MAX_EDGES];
        for k in 0..self.n {
            b[k] = self.ny[k] * py - self.off[k];
        }
        b
    }
}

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
    ///
    /// Edge functions: d_i(px, py) = nx_i px + b_i(py) is the signed distance
    /// to edge i, affine along a row, so each row of the shape's bounding
    /// rows is done four columns at a time (AVX2 when the CPU has it, else
    /// the same f64 operations one column at a time: equal results).
    ///
    /// All in f64, as before issue 15: the model was trained on these
    /// pixels. The one change is that d is evaluated at each column
    /// (nx px + b) instead of stepped along the row (d += nx), which moves d
    /// by ~1e-14 of a pixel; a pixel's f32 value changes only where that
    /// crosses an f32 rounding boundary, by one f32 ulp (< 6e-8); 1,200
    /// Town03 views came out bit for bit equal. (An f32 evaluation, eight
    /// columns at a time, was tried: a little cheaper, but edge pixels
    /// moved by up to 5e-6.)
    pub fn fill_convex(&mut self, pts: &[(f64, f64)], value: f32) {
        self.fill_convex_with(pts, value, true);
    }

    /// [`Plane::fill_convex`], on AVX2 only when `allow_simd` (tests compare both).
    fn fill_convex_with(&mut self, pts: &[(f64, f64)], value: f32, allow_simd: bool) {
        let n = pts.len();
        if n < 3 || pts.iter().any(|p| !(p.0.is_finite() && p.1.is_finite())) {
            return;
        }
        let lo = pts.iter().fold((f64::INFINITY, f64::INFINITY), |m, p| (m.0.min(p.0), m.1.min(p.1)));
        let hi = pts.iter().fold((f64::NEG_INFINITY, f64::NEG_INFINITY), |m, p| (m.0.max(p.0), m.1.max(p.1)));
        let Some((c0, r0, c1, r1)) = self.span(lo, hi) else { return };
        // Signed area decides which side of each edge is inside.
        let area: f64 = (0..n).map(|i| {
            let (a, b) = (pts[i], pts[(i + 1) % n]);
            a.0 * b.1 - b.0 * a.1
        }).sum();
        let sign = if area >= 0.0 { 1.0 } else { -1.0 };
        // Outward unit normals and offsets: d(p) = n . p - off.
        let mut edges = [(0.0f64, 0.0f64, 0.0f64); MAX_EDGES];
        let n = n.min(MAX_EDGES);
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
        let mut e = EdgeRows { n, nx: [0.0; MAX_EDGES], ny: [0.0; MAX_EDGES], off: [0.0; MAX_EDGES] };
        for (k, ed) in edges[..n].iter().enumerate() {
            (e.nx[k], e.ny[k], e.off[k]) = *ed;
        }
        let w = self.width;
        #[cfg(target_arch = "x86_64")]
        if allow_simd && crate::render::simd::avx2() && w >= 4 {
            // SAFETY: AVX2 is there; the span lies within the plane (span()).
            unsafe { crate::render::simd::edge_fill_rows(self.data, w, (c0, r0, c1, r1), &e, value) };
            return;
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = allow_simd;
        for row in r0..r1 {
            let b = e.row_offsets(row);
            let line = &mut self.data[row * w..(row + 1) * w];
            for col in c0..c1 {
                let v = edge_coverage(col, &e.nx[..n], &b[..n]) * value;
                if line[col] < v {
                    line[col] = v;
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
    fn simd_and_scalar_fills_agree() {
        let mut x = 5u64;
        let mut next = || {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (x >> 11) as f64 / (1u64 << 53) as f64
        };
        for (w, h) in [(64usize, 64usize), (9, 40), (8, 8), (5, 7), (100, 3)] {
            let mut a = vec![0.0f32; w * h];
            let mut b = vec![0.0f32; w * h];
            for case in 0..400 {
                // Boxes, triangles and slivers, in and across the image's edges.
                let (cx, cy) = (next() * (w as f64 + 20.0) - 10.0, next() * (h as f64 + 20.0) - 10.0);
                let (l, wd, t) = (0.2 + next() * 12.0, 0.1 + next() * 5.0, next() * 6.3);
                let (f, s) = ((t.cos(), t.sin()), (-t.sin(), t.cos()));
                let corner = |u: f64, v: f64| (cx + f.0 * u + s.0 * v, cy + f.1 * u + s.1 * v);
                let pts: Vec<(f64, f64)> = if case % 3 == 0 {
                    vec![corner(l, 0.0), corner(-l, wd), corner(-l, -wd)]
                } else {
                    vec![corner(l, -wd), corner(l, wd), corner(-l, wd), corner(-l, -wd)]
                };
                let v = if case % 5 == 0 { 0.5 } else { 1.0 };
                Plane { data: &mut a, width: w, height: h }.fill_convex_with(&pts, v, true);
                Plane { data: &mut b, width: w, height: h }.fill_convex_with(&pts, v, false);
                assert!(a.iter().zip(&b).all(|(p, q)| p.to_bits() == q.to_bits()), "{w}x{h} case {case}");
            }
            assert!(a.iter().any(|v| *v > 0.0), "{w}x{h}: something drawn");
        }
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
