//! The static map layers (drivable area, lane boundaries; lane centre lines
//! in tiles of their own for models that list them) rasterised once with
//! tiny-skia into world-aligned tiles, then resampled per birdview. Drawing
//! hundreds of map polygons for every agent at every step would cost far more
//! than the bilinear lookups that replace it.
//!
//! Tiles are made lazily, the first time a view touches them, and kept per
//! map in a cache the renderer owns: [`TileCache::for_map`] hands every scene
//! and thread on one map the same cache, which lives as long as the map (the
//! map itself knows nothing of rendering).

use std::collections::HashMap;
use std::sync::{Arc, Mutex, RwLock, Weak};

use tiny_skia::{FillRule, Mask, PathBuilder, Stroke, StrokeDash, Transform};

use crate::geometry::{Aabb, Vec2};
use crate::map::index::BuildCellHasher;
use crate::map::{BoundaryKind, Map};

/// Tile side in texels (a power of two: texel -> tile is a shift). 512: a
/// birdview (128 texels square, rotated) then mostly lies in one tile, so
/// its rows are cut at a tile edge about once in three rows; with 128-texel
/// tiles every row was cut about twice and the cuts cost 14% of a view's
/// instructions (83.2 k per view against 71.6 k, Town03, 100 agents). A tile
/// costs ~14 M instructions to draw (a few ms, once, where a view first goes).
pub const TILE_SHIFT: u32 = 9;
pub const TILE: usize = 1 << TILE_SHIFT;
/// Texels per birdview pixel along each axis: bilinear sampling of a 2x
/// texture at pixel centres averages 2x2 texels, a box filter.
pub const SUPERSAMPLE: f64 = 2.0;
/// Painted dashes: 3 m of paint, 3 m gap.
const DASH_ON_M: f32 = 3.0;
const DASH_OFF_M: f32 = 3.0;
/// Above this many tiles (513 x 513 x 2 bytes, ~514 KiB each: 132 MiB in
/// all) the cache is emptied and refilled on demand, bounding memory on huge
/// maps.
const MAX_TILES: usize = 256;

/// Stored tile side: one extra texel row and column (the neighbour's first)
/// so that every bilinear footprint lies within one tile.
const STORED: usize = TILE + 1;

/// Two 8-bit layers per texel packed in a u16, STORED x STORED texels: for
/// [`TileLayers::Map`] the drivable area in the low byte and the lane
/// boundaries in the high byte, for [`TileLayers::LaneCentres`] the centre
/// lines in the low byte.
#[derive(Debug)]
pub struct Tile {
    /// Empty for a tile with nothing drawn (most of a large map's bounding box).
    pub texels: Vec<u16>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
struct TileKey {
    texel_bits: u64,
    line_bits: u64,
    layers: TileLayers,
    i: i64,
    j: i64,
}

/// One map's rendered tiles, keyed by resolution. A cache holds tiles of
/// one map only: pass it the same map every time (scenes get theirs from
/// [`TileCache::for_map`]).
#[derive(Debug, Default)]
pub struct TileCache {
    tiles: RwLock<HashMap<TileKey, Arc<Tile>, BuildCellHasher>>,
}

/// The shared cache of every map that a scene has rendered: one entry per
/// map, dropped once the map is gone (see [`TileCache::release_unused`]).
/// The `Weak` keeps the map's allocation, so its address cannot be reused
/// by another map while the entry exists.
static SHARED: Mutex<Vec<(Weak<Map>, Arc<TileCache>)>> = Mutex::new(Vec::new());

fn shared() -> std::sync::MutexGuard<'static, Vec<(Weak<Map>, Arc<TileCache>)>> {
    SHARED.lock().unwrap_or_else(|e| e.into_inner())
}

/// What a tile holds in its two 8-bit layers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TileLayers {
    /// Drivable area (low byte) and painted lane boundaries (high byte).
    Map,
    /// Lane centre lines (low byte; the high byte stays empty).
    LaneCentres,
}

/// Texel size, line width and layers of one raster resolution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TileStyle {
    /// Metres per texel.
    pub texel: f64,
    /// Line width (lane boundaries, centre lines), metres.
    pub line_width: f64,
    pub layers: TileLayers,
}

impl TileStyle {
    /// The style for birdviews of `meters_per_pixel`: lines one pixel wide,
    /// so that they survive downsampling.
    pub fn for_birdview(meters_per_pixel: f64) -> TileStyle {
        TileStyle { texel: meters_per_pixel / SUPERSAMPLE, line_width: meters_per_pixel, layers: TileLayers::Map }
    }

    /// The same resolution's lane-centre tiles.
    pub fn lane_centres(self) -> TileStyle {
        TileStyle { layers: TileLayers::LaneCentres, ..self }
    }
}

impl TileCache {
    /// The cache of `map` shared by every scene and thread that renders it;
    /// made on first use and kept while the map lives, so that scenes made
    /// one after another on a map find its tiles drawn already.
    pub fn for_map(map: &Arc<Map>) -> Arc<TileCache> {
        let mut all = shared();
        all.retain(|(m, _)| m.strong_count() > 0);
        if let Some((_, cache)) = all.iter().find(|(m, _)| std::ptr::eq(m.as_ptr(), Arc::as_ptr(map))) {
            return cache.clone();
        }
        let cache = Arc::new(TileCache::default());
        all.push((Arc::downgrade(map), cache.clone()));
        cache
    }

    /// Frees the tiles of maps that no longer exist. [`TileCache::for_map`]
    /// does it too; the C API calls it after freeing a map or a scene, so
    /// that a host's freed map takes its tiles with it at once.
    pub fn release_unused() {
        shared().retain(|(m, _)| m.strong_count() > 0);
    }

    /// The tile (i, j) at `style` of `map`, rendering it if needed.
    pub fn get(&self, map: &Map, style: TileStyle, i: i64, j: i64) -> Arc<Tile> {
        let key = TileKey { texel_bits: style.texel.to_bits(), line_bits: style.line_width.to_bits(), layers: style.layers, i, j };
        if let Some(t) = self.tiles.read().unwrap_or_else(|e| e.into_inner()).get(&key) {
            return t.clone();
        }
        let tile = Arc::new(render_tile(map, style, i, j));
        let mut w = self.tiles.write().unwrap_or_else(|e| e.into_inner());
        if w.len() >= MAX_TILES {
            w.clear();
        }
        w.entry(key).or_insert(tile).clone()
    }

    /// Tiles held (all resolutions).
    pub fn len(&self) -> usize {
        self.tiles.read().unwrap_or_else(|e| e.into_inner()).len()
    }

    /// Whether no tile is held.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

fn tile_area(style: TileStyle, i: i64, j: i64) -> Aabb {
    let side = TILE as f64 * style.texel;
    let min = Vec2::new(i as f64 * side, j as f64 * side);
    Aabb { min, max: Vec2::new(min.x + side, min.y + side) }
}

/// Rasterises the static layers of one tile. Texel (u, v) covers world
/// x in [x0 + u t, x0 + (u+1) t), y likewise with v (v grows with y).
fn render_tile(map: &Map, style: TileStyle, i: i64, j: i64) -> Tile {
    if style.layers == TileLayers::LaneCentres {
        return render_centre_tile(map, style, i, j);
    }
    let area = tile_area(style, i, j);
    let origin = area.min;
    // Coordinates relative to the tile in f64 first: tiny-skia works in f32,
    // which would lose centimetres at the 1e5 m coordinates of UTM maps.
    let to_px = |p: Vec2| (((p.x - origin.x) / style.texel) as f32, ((p.y - origin.y) / style.texel) as f32);
    let margin = style.line_width + style.texel * 2.0;
    let query = area.expanded(margin);

    let mut drivable = PathBuilder::new();
    let mut any = false;
    for poly in map.drivable_near(&query) {
        // One winding direction for all polygons, so Winding fill is their union.
        let ccw = signed_area(poly) >= 0.0;
        let mut pts: Vec<(f32, f32)> = poly.iter().map(|p| to_px(*p)).collect();
        if !ccw {
            pts.reverse();
        }
        drivable.move_to(pts[0].0, pts[0].1);
        for p in &pts[1..] {
            drivable.line_to(p.0, p.1);
        }
        drivable.close();
        any = true;
    }
    let mut lines: Vec<(tiny_skia::Path, BoundaryKind)> = Vec::new();
    for b in map.boundaries_near(&query) {
        if b.kind == BoundaryKind::Virtual {
            continue;
        }
        let mut pb = PathBuilder::new();
        let first = to_px(b.points[0]);
        pb.move_to(first.0, first.1);
        for p in &b.points[1..] {
            let q = to_px(*p);
            pb.line_to(q.0, q.1);
        }
        if let Some(path) = pb.finish() {
            lines.push((path, b.kind));
        }
    }
    if !any && lines.is_empty() {
        return Tile { texels: Vec::new() };
    }
    let mut texels = vec![0u16; STORED * STORED];
    if let (true, Some(path)) = (any, drivable.finish()) {
        if let Some(mut mask) = Mask::new(STORED as u32, STORED as u32) {
            mask.fill_path(&path, FillRule::Winding, true, Transform::identity());
            for (t, m) in texels.iter_mut().zip(mask.data()) {
                *t |= *m as u16;
            }
        }
    }
    if !lines.is_empty() {
        if let Some(mut mask) = Mask::new(STORED as u32, STORED as u32) {
            let stroke = Stroke { width: (style.line_width / style.texel) as f32, ..Stroke::default() };
            let per_m = (1.0 / style.texel) as f32;
            for (path, kind) in &lines {
                let dashed = if *kind == BoundaryKind::Dashed {
                    StrokeDash::new(vec![DASH_ON_M * per_m, DASH_OFF_M * per_m], 0.0).and_then(|d| path.dash(&d, 1.0))
                } else {
                    None
                };
                let outline = dashed.as_ref().unwrap_or(path).stroke(&stroke, 1.0);
                if let Some(o) = outline {
                    mask.fill_path(&o, FillRule::Winding, true, Transform::identity());
                }
            }
            for (t, m) in texels.iter_mut().zip(mask.data()) {
                *t |= (*m as u16) << 8;
            }
        }
    }
    Tile { texels }
}

/// Rasterises the lane centre lines near one tile into the low byte (texel
/// (u, v) as in [`render_tile`]), each piece stroked `line_width` wide.
fn render_centre_tile(map: &Map, style: TileStyle, i: i64, j: i64) -> Tile {
    let area = tile_area(style, i, j);
    let origin = area.min;
    let to_px = |p: Vec2| (((p.x - origin.x) / style.texel) as f32, ((p.y - origin.y) / style.texel) as f32);
    let query = area.expanded(style.line_width + style.texel * 2.0);
    let mut pb = PathBuilder::new();
    let mut any = false;
    for piece in map.lane_centres_near(&query) {
        let first = to_px(piece[0]);
        pb.move_to(first.0, first.1);
        for p in &piece[1..] {
            let q = to_px(*p);
            pb.line_to(q.0, q.1);
        }
        any = true;
    }
    let stroke = Stroke { width: (style.line_width / style.texel) as f32, ..Stroke::default() };
    let outline = if any { pb.finish().and_then(|path| path.stroke(&stroke, 1.0)) } else { None };
    let (Some(outline), Some(mut mask)) = (outline, Mask::new(STORED as u32, STORED as u32)) else {
        return Tile { texels: Vec::new() };
    };
    mask.fill_path(&outline, FillRule::Winding, true, Transform::identity());
    if mask.data().iter().all(|m| *m == 0) {
        // Pieces near the tile that do not reach into it.
        return Tile { texels: Vec::new() };
    }
    Tile { texels: mask.data().iter().map(|m| *m as u16).collect() }
}

fn signed_area(poly: &[Vec2]) -> f64 {
    let n = poly.len();
    (0..n).map(|k| poly[k].cross(poly[(k + 1) % n])).sum::<f64>() * 0.5
}

/// The tiles around one view, fetched once, for fast per-pixel lookups.
pub struct TileWindow {
    style: TileStyle,
    i0: i64,
    j0: i64,
    cols: i64,
    rows: i64,
    tiles: Vec<Arc<Tile>>,
}

/// Views wider than this many tiles per side sample nothing (an absurd
/// raster spec or an agent at 1e9 m must not render the world).
const MAX_WINDOW_TILES: i64 = 16;

impl TileWindow {
    /// The tiles of `map` (from `cache`, drawn there if needed) that `area` touches.
    pub fn new(map: &Map, cache: &TileCache, style: TileStyle, area: &Aabb) -> Option<TileWindow> {
        let side = TILE as f64 * style.texel;
        if !(area.min.is_finite() && area.max.is_finite()) || !area.intersects(&map.bounds.expanded(side)) {
            return None;
        }
        let i0 = (area.min.x / side).floor() as i64;
        let j0 = (area.min.y / side).floor() as i64;
        let i1 = (area.max.x / side).floor() as i64;
        let j1 = (area.max.y / side).floor() as i64;
        let (cols, rows) = (i1 - i0 + 1, j1 - j0 + 1);
        if cols > MAX_WINDOW_TILES || rows > MAX_WINDOW_TILES {
            return None;
        }
        let mut tiles = Vec::with_capacity((cols * rows) as usize);
        for j in j0..=j1 {
            for i in i0..=i1 {
                tiles.push(cache.get(map, style, i, j));
            }
        }
        Some(TileWindow { style, i0, j0, cols, rows, tiles })
    }

    /// The texels of the tile holding global texel (u, v), or None outside
    /// the window or for an empty tile.
    #[inline]
    fn tile_at(&self, u: i64, v: i64) -> Option<&[u16]> {
        let ti = (u >> TILE_SHIFT) - self.i0;
        let tj = (v >> TILE_SHIFT) - self.j0;
        if ti < 0 || tj < 0 || ti >= self.cols || tj >= self.rows {
            return None;
        }
        let t = &self.tiles[(tj * self.cols + ti) as usize].texels;
        if t.is_empty() {
            None
        } else {
            Some(t)
        }
    }

    /// Samples both layers along a row of pixels: starts at world point
    /// `start`, moves by `step` per pixel, and writes pixel k of the drivable
    /// and boundary layers to `out[drivable_at + k]` and `out[lines_at + k]`
    /// (each only when given). [`TileWindow::sample_rows`] for one row.
    pub fn sample_row(&self, start: Vec2, step: Vec2, out: &mut [f32], drivable_at: Option<usize>, lines_at: Option<usize>, len: usize) {
        self.sample_rows(start, step, Vec2::default(), out, drivable_at, lines_at, len, 1);
    }

    /// Samples `rows` rows of `len` pixels: row r starts at
    /// `start + step_row * r` and moves by `step` per pixel, and its pixel k
    /// goes to `out[drivable_at + r len + k]` and `out[lines_at + r len + k]`
    /// (each plane only when given).
    ///
    /// Fixed-point texel coordinates (16 fractional bits) keep the inner loop
    /// free of divisions and float rounding calls; pixel k of a row sits at
    /// exactly `u0 + k du`, so the AVX2 path (eight pixels of one tile at a
    /// time, [`crate::render::simd`]) and the scalar path give the same
    /// pixels, bit for bit.
    #[allow(clippy::too_many_arguments)]
    pub fn sample_rows(&self, start: Vec2, step: Vec2, step_row: Vec2, out: &mut [f32], drivable_at: Option<usize>, lines_at: Option<usize>, len: usize, rows: usize) {
        let Some(n) = len.checked_mul(rows) else { panic!("sample_rows size") };
        for at in [drivable_at, lines_at].into_iter().flatten() {
            assert!(at.checked_add(n).is_some_and(|e| e <= out.len()), "sample_rows output range");
        }
        #[cfg(target_arch = "x86_64")]
        if crate::render::simd::avx2() && len >= 8 && self.fixed_row(start, step).fits_lanes() && self.fixed_row(start + step_row * rows as f64, step).fits_lanes() {
            let rows_at = RowsAt { start, step, step_row, drivable_at, lines_at, len, rows };
            // SAFETY: AVX2 is there; the output ranges were checked above.
            unsafe {
                match (drivable_at.is_some(), lines_at.is_some()) {
                    (true, true) => self.sample_rows_avx2::<true, true>(rows_at, out),
                    (true, false) => self.sample_rows_avx2::<true, false>(rows_at, out),
                    (false, true) => self.sample_rows_avx2::<false, true>(rows_at, out),
                    (false, false) => {}
                }
            }
            return;
        }
        self.sample_rows_scalar(start, step, step_row, out, drivable_at, lines_at, len, rows);
    }

    /// The scalar path alone (tests compare it with [`TileWindow::sample_rows`]).
    #[allow(clippy::too_many_arguments)]
    pub fn sample_rows_scalar(&self, start: Vec2, step: Vec2, step_row: Vec2, out: &mut [f32], drivable_at: Option<usize>, lines_at: Option<usize>, len: usize, rows: usize) {
        for r in 0..rows {
            let row = self.fixed_row(start + step_row * r as f64, step);
            let at = |p: Option<usize>| p.map(|b| b + r * len);
            self.sample_scalar(row, out, at(drivable_at), at(lines_at), 0, len);
        }
    }

    fn fixed_row(&self, start: Vec2, step: Vec2) -> FixedRow {
        let inv = 1.0 / self.style.texel;
        FixedRow {
            u0: round_i64((start.x * inv - 0.5) * FRAC),
            v0: round_i64((start.y * inv - 0.5) * FRAC),
            du: round_i64(step.x * inv * FRAC),
            dv: round_i64(step.y * inv * FRAC),
        }
    }

    /// Pixels k0..k1 of the row, one at a time.
    fn sample_scalar(&self, row: FixedRow, out: &mut [f32], drivable_at: Option<usize>, lines_at: Option<usize>, k0: usize, k1: usize) {
        const TO_UNIT: f32 = 1.0 / 255.0;
        let mut u = row.u0.wrapping_add((k0 as i64).wrapping_mul(row.du));
        let mut v = row.v0.wrapping_add((k0 as i64).wrapping_mul(row.dv));
        // Consecutive pixels mostly stay in one tile: look it up only on change.
        let mask = TILE as i64 - 1;
        let mut cur_tile = (i64::MIN, i64::MIN);
        let mut cur: Option<&[u16]> = None;
        for k in k0..k1 {
            let (iu, iv) = (u >> 16, v >> 16);
            let key = (iu >> TILE_SHIFT, iv >> TILE_SHIFT);
            if key != cur_tile {
                cur_tile = key;
                cur = self.tile_at(iu, iv);
            }
            let (a, b) = match cur {
                None => (0.0, 0.0),
                Some(t) => {
                    let i = (iv & mask) as usize * STORED + (iu & mask) as usize;
                    let q = [t[i], t[i + 1], t[i + STORED], t[i + STORED + 1]];
                    if q[0] == q[1] && q[0] == q[2] && q[0] == q[3] {
                        // Inside a uniform region (most of any view): no blending.
                        ((q[0] & 0xFF) as f32 * TO_UNIT, (q[0] >> 8) as f32 * TO_UNIT)
                    } else {
                        let ax = (u & 0xFFFF) as f32 * (1.0 / FRAC as f32);
                        let ay = (v & 0xFFFF) as f32 * (1.0 / FRAC as f32);
                        let w = [(1.0 - ax) * (1.0 - ay), ax * (1.0 - ay), (1.0 - ax) * ay, ax * ay];
                        let mut lo = 0.0;
                        let mut hi = 0.0;
                        for j in 0..4 {
                            lo += (q[j] & 0xFF) as f32 * w[j];
                            hi += (q[j] >> 8) as f32 * w[j];
                        }
                        // Float rounding of the weights can land a hair above 1.
                        ((lo * TO_UNIT).min(1.0), (hi * TO_UNIT).min(1.0))
                    }
                }
            };
            if let Some(d) = drivable_at {
                out[d + k] = a;
            }
            if let Some(l) = lines_at {
                out[l + k] = b;
            }
            u = u.wrapping_add(row.du);
            v = v.wrapping_add(row.dv);
        }
    }

    /// Each row is cut where it crosses a tile edge (tile indices are
    /// monotone along a row, so the crossings follow from one division per
    /// axis); each piece goes through the AVX2 kernel eight pixels at a
    /// time with no checks between, its tile-local coordinates advancing as
    /// vectors. A piece's last block ends at the piece's end, redoing a few
    /// pixels (the same values again); pieces under eight pixels (a row
    /// passing a tile corner) take the scalar path. `LO`/`HI`: whether the
    /// drivable / boundary plane is wanted.
    ///
    /// # Safety
    /// AVX2 must be there; `at + len rows <= out.len()` for each given output;
    /// `len >= 8`; every row's fixed-point coordinates `fits_lanes`.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn sample_rows_avx2<const LO: bool, const HI: bool>(&self, at: RowsAt, out: &mut [f32]) {
        use crate::render::simd;
        use std::arch::x86_64::*;
        const TILE_FIXED: u32 = 16 + TILE_SHIFT; // fixed point -> tile index
        let len = at.len;
        let first = self.fixed_row(at.start, at.step);
        let (du, dv) = (first.du, first.dv); // the same for every row
        // SAFETY (here and below): AVX2 is there (the caller's promise).
        let (lane_du, lane_dv) = unsafe { (simd::lanes(du as i32), simd::lanes(dv as i32)) };
        let (step_u8, step_v8) = (_mm256_set1_epi32((8 * du) as i32), _mm256_set1_epi32((8 * dv) as i32));
        let base = out.as_mut_ptr();
        // The first pixel after k (at fixed-point a + k d) whose tile index
        // along this axis differs from pixel k's, or usize::MAX.
        let next_edge = |a: i64, d: i64, k: usize| -> usize {
            let p = a + k as i64 * d;
            let t = p >> TILE_FIXED;
            let m = match d.signum() {
                1 => (((t + 1) << TILE_FIXED) - a + d - 1) / d, // first k' with a + k' d >= next tile
                -1 => (a - (t << TILE_FIXED)) / -d + 1,         // first k' with a + k' d < this tile
                _ => return usize::MAX,
            };
            m.clamp(k as i64 + 1, i64::MAX) as usize
        };
        for r in 0..at.rows {
            let row = self.fixed_row(at.start + at.step_row * r as f64, at.step);
            let (d_at, l_at) = (at.drivable_at.map(|b| b + r * len), at.lines_at.map(|b| b + r * len));
            let (d0, l0) = (d_at.unwrap_or(0), l_at.unwrap_or(0));
            let mut k = 0;
            while k < len {
                let end = next_edge(row.u0, du, k).min(next_edge(row.v0, dv, k)).min(len);
                if end - k < 8 {
                    // Under eight pixels in this tile (a row passing near a tile
                    // corner, or a row's short end): the scalar path.
                    self.sample_scalar(row, out, d_at, l_at, k, end);
                    k = end;
                    continue;
                }
                // Pixels k..end lie in one tile; blocks start at k, and the last
                // one ends at `end` (moved back over pixels done already: they
                // get the same values again).
                let (ua, va) = (row.u0 + k as i64 * du, row.v0 + k as i64 * dv);
                let (org_u, org_v) = ((ua >> TILE_FIXED) << TILE_FIXED, (va >> TILE_FIXED) << TILE_FIXED);
                let cur = self.tile_at(ua >> 16, va >> 16);
                let (lu0, lv0) = ((ua - org_u) as i32, (va - org_v) as i32);
                let mut lu = _mm256_add_epi32(_mm256_set1_epi32(lu0), lane_du);
                let mut lv = _mm256_add_epi32(_mm256_set1_epi32(lv0), lane_dv);
                let mut lo = base.wrapping_add(d0 + k);
                let mut hi = base.wrapping_add(l0 + k);
                let blocks = (end - k) / 8;
                // SAFETY of every block below: its eight pixels lie in this tile
                // (k <= first, last < end) and in the row: 8 floats at lo and hi.
                let one = |lu: __m256i, lv: __m256i, lo: *mut f32, hi: *mut f32| match cur {
                    Some(t) => unsafe { simd::bilinear8(t, lu, lv, LO.then_some(lo), HI.then_some(hi)) },
                    None => unsafe {
                        let z = _mm256_setzero_ps();
                        if LO {
                            _mm256_storeu_ps(lo, z);
                        }
                        if HI {
                            _mm256_storeu_ps(hi, z);
                        }
                    },
                };
                for _ in 0..blocks {
                    one(lu, lv, lo, hi);
                    lu = _mm256_add_epi32(lu, step_u8);
                    lv = _mm256_add_epi32(lv, step_v8);
                    lo = lo.wrapping_add(8);
                    hi = hi.wrapping_add(8);
                }
                if (end - k) % 8 != 0 {
                    // The last block, ending at `end`.
                    let back = (end - 8 - k) as i32;
                    let lu = _mm256_add_epi32(_mm256_set1_epi32(lu0 + back * du as i32), lane_du);
                    let lv = _mm256_add_epi32(_mm256_set1_epi32(lv0 + back * dv as i32), lane_dv);
                    one(lu, lv, base.wrapping_add(d0 + end - 8), base.wrapping_add(l0 + end - 8));
                }
                k = end;
            }
        }
    }
}

/// The rows [`TileWindow::sample_rows`] samples, and where they go.
#[derive(Clone, Copy)]
#[allow(dead_code)]
struct RowsAt {
    start: Vec2,
    step: Vec2,
    step_row: Vec2,
    drivable_at: Option<usize>,
    lines_at: Option<usize>,
    len: usize,
    rows: usize,
}

/// 16.16 fixed-point texel coordinates of a row's first pixel and the step.
#[derive(Clone, Copy)]
struct FixedRow {
    u0: i64,
    v0: i64,
    du: i64,
    dv: i64,
}

const FRAC: f64 = 65536.0;

impl FixedRow {
    /// Whether eight lanes of steps fit the kernel's 32-bit tile-local
    /// coordinates and no position of the row comes near overflow (true
    /// for any sane raster: a birdview pixel is two texels).
    #[allow(dead_code)]
    fn fits_lanes(&self) -> bool {
        const LIM: i64 = 1 << 24;
        const POS: i64 = 1 << 60;
        self.du.abs() < LIM && self.dv.abs() < LIM && self.u0.abs() < POS && self.v0.abs() < POS
    }
}

/// `x.round() as i64` (half away from zero, saturating, NaN to 0) without a
/// call into libm's `round` (x86-64's baseline has no rounding instruction).
#[inline]
fn round_i64(x: f64) -> i64 {
    let t = x as i64;
    if !(x.abs() < (1u64 << 52) as f64) {
        return t; // an integer already (or NaN, or out of range: saturated)
    }
    let f = x - t as f64; // exact
    if f >= 0.5 {
        t + 1
    } else if f <= -0.5 {
        t - 1
    } else {
        t
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::{LaneBoundary, LoadOptions, MapParts};

    /// A deterministic stream of floats in [0, 1).
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    /// Roads crossing at odd angles, solid and dashed lines, and holes: every
    /// kind of texel neighbourhood, over several tiles.
    fn map() -> Map {
        let mut parts = MapParts::default();
        let mut rng = Lcg(7);
        for _ in 0..12 {
            let (x, y, a) = (rng.next() * 120.0 - 20.0, rng.next() * 120.0 - 20.0, rng.next() * 6.3);
            let (d, n) = (Vec2::from_angle(a) * 60.0, Vec2::from_angle(a).perp() * (2.0 + rng.next() * 6.0));
            let c = Vec2::new(x, y);
            parts.drivable.push(vec![c - d - n, c + d - n, c + d + n, c - d - n * 0.2, c - d + n]);
            let kind = if rng.next() < 0.5 { BoundaryKind::Solid } else { BoundaryKind::Dashed };
            parts.boundaries.push(LaneBoundary { points: vec![c - d, c + d * 0.3 + n * 0.4, c + d], kind });
        }
        Map::new(parts, "test", &LoadOptions::default()).unwrap()
    }

    #[test]
    fn simd_and_scalar_resampling_agree_bit_for_bit() {
        let map = map();
        let cache = TileCache::default();
        let style = TileStyle::for_birdview(0.6);
        let mut rng = Lcg(11);
        let mut checked = 0;
        for case in 0..300 {
            let centre = Vec2::new(rng.next() * 140.0 - 30.0, rng.next() * 140.0 - 30.0);
            let a = rng.next() * std::f64::consts::TAU;
            // The birdview's steps (0.6 m) and odd ones: a long row, a short one.
            let mpp = if case % 3 == 0 { 0.6 } else { 0.05 + rng.next() * 1.2 };
            let (len, rows) = [(64, 64), (13, 5), (8, 3), (5, 2), (100, 7)][case % 5];
            let step = Vec2::from_angle(a) * mpp;
            let step_row = Vec2::from_angle(a).perp() * mpp;
            let start = centre - step * (len as f64 / 2.0) - step_row * (rows as f64 / 2.0);
            let view = Aabb { min: centre, max: centre }.expanded((len + rows) as f64 * mpp);
            let Some(window) = TileWindow::new(&map, &cache, style, &view) else { continue };
            let n = len * rows;
            for (d, l) in [(Some(0), Some(n)), (Some(n), None), (None, Some(0))] {
                let mut fast = vec![-1.0f32; 2 * n];
                let mut slow = vec![-1.0f32; 2 * n];
                window.sample_rows(start, step, step_row, &mut fast, d, l, len, rows);
                window.sample_rows_scalar(start, step, step_row, &mut slow, d, l, len, rows);
                let same = fast.iter().zip(&slow).all(|(x, y)| x.to_bits() == y.to_bits());
                assert!(same, "case {case} ({len}x{rows}, {mpp} m, planes {d:?} {l:?})");
            }
            checked += 1;
        }
        assert!(checked > 200, "{checked}");
        assert!(cache.len() > 4, "the views cross tiles");
        // and the pictures are not trivial
        let window = TileWindow::new(&map, &cache, style, &Aabb { min: Vec2::new(0.0, 0.0), max: Vec2::new(80.0, 80.0) }).unwrap();
        let mut out = vec![0.0f32; 2 * 64 * 64];
        window.sample_rows(Vec2::new(10.0, 10.0), Vec2::new(0.6, 0.0), Vec2::new(0.0, 0.6), &mut out, Some(0), Some(4096), 64, 64);
        let mixed = out.iter().filter(|v| **v > 0.0 && **v < 1.0).count();
        assert!(mixed > 200 && out[..4096].iter().any(|v| *v == 1.0) && out[4096..].iter().any(|v| *v > 0.5), "{mixed}");
    }

    #[test]
    fn round_i64_is_f64_round() {
        let mut rng = Lcg(3);
        let mut xs = vec![0.5, -0.5, 1.5, -1.5, 2.5, 0.49999999999999994, -0.49999999999999994, 4503599627370495.5, 4503599627370497.0, 1e300, -1e300, f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 0.0, -0.0];
        for _ in 0..10_000 {
            let e = (rng.next() * 60.0) as i32;
            xs.push((rng.next() - 0.5) * 2f64.powi(e));
            xs.push(((rng.next() - 0.5) * 2f64.powi(e)).round() + 0.5);
        }
        for x in xs {
            assert_eq!(round_i64(x), x.round() as i64, "{x}");
        }
    }
}
