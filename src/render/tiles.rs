//! The static map layers (drivable area, lane boundaries) rasterised once with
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
use crate::map::{BoundaryKind, Map};

/// Tile side in texels (a power of two: texel -> tile is a shift).
pub const TILE_SHIFT: u32 = 7;
pub const TILE: usize = 1 << TILE_SHIFT;
/// Texels per birdview pixel along each axis: bilinear sampling of a 2x
/// texture at pixel centres averages 2x2 texels, a box filter.
pub const SUPERSAMPLE: f64 = 2.0;
/// Painted dashes: 3 m of paint, 3 m gap.
const DASH_ON_M: f32 = 3.0;
const DASH_OFF_M: f32 = 3.0;
/// Above this many tiles (32 KiB each) the cache is emptied and refilled on
/// demand, bounding memory on huge maps.
const MAX_TILES: usize = 4096;

/// Stored tile side: one extra texel row and column (the neighbour's first)
/// so that every bilinear footprint lies within one tile.
const STORED: usize = TILE + 1;

/// Two 8-bit layers per texel packed in a u16 (drivable area in the low
/// byte, lane boundaries in the high byte), STORED x STORED texels.
#[derive(Debug)]
pub struct Tile {
    /// Empty for a tile with nothing drawn (most of a large map's bounding box).
    pub texels: Vec<u16>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
struct TileKey {
    texel_bits: u64,
    line_bits: u64,
    i: i64,
    j: i64,
}

/// One map's rendered tiles, keyed by resolution. A cache holds tiles of
/// one map only: pass it the same map every time (scenes get theirs from
/// [`TileCache::for_map`]).
#[derive(Debug, Default)]
pub struct TileCache {
    tiles: RwLock<HashMap<TileKey, Arc<Tile>>>,
}

/// The shared cache of every map that a scene has rendered: one entry per
/// map, dropped once the map is gone (see [`TileCache::release_unused`]).
/// The `Weak` keeps the map's allocation, so its address cannot be reused
/// by another map while the entry exists.
static SHARED: Mutex<Vec<(Weak<Map>, Arc<TileCache>)>> = Mutex::new(Vec::new());

fn shared() -> std::sync::MutexGuard<'static, Vec<(Weak<Map>, Arc<TileCache>)>> {
    SHARED.lock().unwrap_or_else(|e| e.into_inner())
}

/// Texel size and line width of one raster resolution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TileStyle {
    /// Metres per texel.
    pub texel: f64,
    /// Lane-boundary line width, metres.
    pub line_width: f64,
}

impl TileStyle {
    /// The style for birdviews of `meters_per_pixel`: lines one pixel wide,
    /// so that they survive downsampling.
    pub fn for_birdview(meters_per_pixel: f64) -> TileStyle {
        TileStyle { texel: meters_per_pixel / SUPERSAMPLE, line_width: meters_per_pixel }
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
        let key = TileKey { texel_bits: style.texel.to_bits(), line_bits: style.line_width.to_bits(), i, j };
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
    /// (each only when given).
    /// Fixed-point texel coordinates (16 fractional bits) keep the inner loop
    /// free of divisions and float rounding calls.
    pub fn sample_row(&self, start: Vec2, step: Vec2, out: &mut [f32], drivable_at: Option<usize>, lines_at: Option<usize>, len: usize) {
        const FRAC: f64 = 65536.0;
        const TO_UNIT: f32 = 1.0 / 255.0;
        let inv = 1.0 / self.style.texel;
        let mut u = ((start.x * inv - 0.5) * FRAC).round() as i64;
        let mut v = ((start.y * inv - 0.5) * FRAC).round() as i64;
        let du = (step.x * inv * FRAC).round() as i64;
        let dv = (step.y * inv * FRAC).round() as i64;
        // Consecutive pixels mostly stay in one tile: look it up only on change.
        let mask = TILE as i64 - 1;
        let mut cur_tile = (i64::MIN, i64::MIN);
        let mut cur: Option<&[u16]> = None;
        for k in 0..len {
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
            u += du;
            v += dv;
        }
    }
}
