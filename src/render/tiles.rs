//! The static map layers (drivable area, lane boundaries; lane centre lines
//! and the lane-direction field in tiles of their own for models that list
//! lane_centres or an oncoming-lanes plane) rasterised once with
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

use tiny_skia::{Color, FillRule, Mask, Paint, PathBuilder, Pixmap, Stroke, StrokeDash, Transform};

use crate::geometry::{Aabb, Vec2};
use crate::map::index::BuildCellHasher;
use crate::map::{BoundaryKind, Map};

/// Tile side in texels (a power of two: texel -> tile is a shift): the
/// world-aligned grid the tiles are laid on. Each tile is stored with an
/// apron beyond this core (see [`TileStyle::apron`]), wide enough that every
/// birdview whose first texel lies in the core lies in the stored tile
/// whole: a view samples one tile, its rows are never cut at a tile edge.
/// (Cut rows cost 14% of a view's instructions with 512-texel tiles that
/// shared one texel row and column with their neighbours, 30% with 128.)
pub const TILE_SHIFT: u32 = 9;
pub const TILE: usize = 1 << TILE_SHIFT;
/// Texels per birdview pixel along each axis: bilinear sampling of a 2x
/// texture at pixel centres averages 2x2 texels, a box filter.
pub const SUPERSAMPLE: f64 = 2.0;
/// Painted dashes: 3 m of paint, 3 m gap.
const DASH_ON_M: f32 = 3.0;
const DASH_OFF_M: f32 = 3.0;
/// Above this many bytes of texels (about 140 tiles of the standard
/// birdview's 693 x 693 texels) or this many tiles (empty ones hold no
/// texels) the cache is emptied and refilled on demand, bounding memory on
/// huge maps.
const MAX_CACHED_BYTES: usize = 132 << 20;
const MAX_CACHED_TILES: usize = 4096;

/// Two 8-bit layers per texel packed in a u16, `style.stored()` texels
/// square: for [`TileLayers::Map`] the drivable area in the low byte and the
/// lane boundaries in the high byte, for [`TileLayers::LaneCentres`] the
/// centre lines in the low byte. Texel (u, v) of tile (i, j) is the map's
/// texel (i TILE + u, j TILE + v).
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
    apron: usize,
    i: i64,
    j: i64,
}

/// One map's rendered tiles, keyed by resolution. A cache holds tiles of
/// one map only: pass it the same map every time (scenes get theirs from
/// [`TileCache::for_map`]).
#[derive(Debug, Default)]
pub struct TileCache {
    tiles: RwLock<Tiles>,
}

#[derive(Debug, Default)]
struct Tiles {
    by_key: HashMap<TileKey, Arc<Tile>, BuildCellHasher>,
    /// Bytes of texels held.
    bytes: usize,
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
    /// The lane direction over each lane's area, times the area's
    /// coverage: its x component in the low byte, its y component in the
    /// high byte, each c in [-1, 1] stored as DIRECTION_ZERO + 127 c (so
    /// 127 is no lane, and the value of a tile with nothing drawn, see
    /// [`TileStyle::empty_value`]). The stored value is linear in what was
    /// drawn, so bilinear sampling gives the direction field exactly (up
    /// to 1/127 steps), and a view turns it into "how much against me"
    /// with its own heading (birdview's oncoming_lanes plane). With `net`,
    /// lanes add up where they overlap (the net direction, each component
    /// clamped to [-1, 1]) instead of the last drawn hiding the others:
    /// the oncoming_lanes_net plane.
    LaneDirection { net: bool },
}

/// The stored byte of a direction component of 0 (see
/// [`TileLayers::LaneDirection`]); 127 + 127 c for a component c.
pub const DIRECTION_ZERO: u16 = 127;

/// Lanes wider than this (metres) are drawn this wide in direction tiles:
/// the tile's lane query is widened by half of it.
pub const MAX_LANE_WIDTH_M: f64 = 8.0;

/// Texel size, line width, layers and apron of one raster.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TileStyle {
    /// Metres per texel.
    pub texel: f64,
    /// Line width (lane boundaries, centre lines), metres.
    pub line_width: f64,
    pub layers: TileLayers,
    /// Texels stored beyond the core on the high side of each axis: the
    /// extent of a view's texel footprint along an axis, and one more for
    /// the bilinear neighbour.
    pub apron: usize,
}

impl TileStyle {
    /// The style for birdviews of `spec`: texels of half a pixel, lines one
    /// pixel wide (so that they survive downsampling), an apron that holds
    /// the view at any heading. Pixel centres span (w - 1, h - 1) pixels;
    /// rotated, their extent along a map axis is at most
    /// hypot(w - 1, h - 1) pixels, SUPERSAMPLE texels each (the fixed-point
    /// steps may round up by 1/65536 texel per pixel: the + 2 covers it and
    /// the bilinear neighbour).
    pub fn for_birdview(spec: &crate::render::spec::RasterSpec) -> TileStyle {
        let (w, h) = (spec.width as f64, spec.height as f64);
        let extent = (w - 1.0).max(0.0).hypot((h - 1.0).max(0.0)) * SUPERSAMPLE;
        TileStyle { texel: spec.meters_per_pixel / SUPERSAMPLE, line_width: spec.meters_per_pixel, layers: TileLayers::Map, apron: extent.ceil() as usize + 2 }
    }

    /// The same raster's lane-centre tiles.
    pub fn lane_centres(self) -> TileStyle {
        TileStyle { layers: TileLayers::LaneCentres, ..self }
    }

    /// The same raster's lane-direction tiles (lanes summed where they
    /// overlap with `net`).
    pub fn lane_direction(self, net: bool) -> TileStyle {
        TileStyle { layers: TileLayers::LaneDirection { net }, ..self }
    }

    /// What both layers read where nothing is drawn (a tile with no
    /// texels, beyond the map): 0, or a direction of 0 in direction tiles.
    pub fn empty_value(&self) -> f32 {
        match self.layers {
            TileLayers::LaneDirection { .. } => DIRECTION_ZERO as f32 / 255.0,
            TileLayers::Map | TileLayers::LaneCentres => 0.0,
        }
    }

    /// Side of a stored tile in texels: the core and the apron.
    pub fn stored(&self) -> usize {
        TILE + self.apron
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
        let key = TileKey { texel_bits: style.texel.to_bits(), line_bits: style.line_width.to_bits(), layers: style.layers, apron: style.apron, i, j };
        if let Some(t) = self.tiles.read().unwrap_or_else(|e| e.into_inner()).by_key.get(&key) {
            return t.clone();
        }
        let tile = Arc::new(render_tile(map, style, i, j));
        let bytes = tile.texels.len() * 2;
        let mut w = self.tiles.write().unwrap_or_else(|e| e.into_inner());
        if let Some(t) = w.by_key.get(&key) {
            return t.clone(); // drawn by another thread meanwhile
        }
        if w.by_key.len() >= MAX_CACHED_TILES || w.bytes + bytes > MAX_CACHED_BYTES {
            w.by_key.clear();
            w.bytes = 0;
        }
        w.bytes += bytes;
        w.by_key.insert(key, tile.clone());
        tile
    }

    /// Tiles held (all resolutions).
    pub fn len(&self) -> usize {
        self.tiles.read().unwrap_or_else(|e| e.into_inner()).by_key.len()
    }

    /// Whether no tile is held.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// The world area of tile (i, j)'s stored texels, its apron included.
fn tile_area(style: TileStyle, i: i64, j: i64) -> Aabb {
    let min = Vec2::new(i as f64 * TILE as f64 * style.texel, j as f64 * TILE as f64 * style.texel);
    let side = style.stored() as f64 * style.texel;
    Aabb { min, max: Vec2::new(min.x + side, min.y + side) }
}

/// Rasterises the static layers of one tile. Texel (u, v) covers world
/// x in [x0 + u t, x0 + (u+1) t), y likewise with v (v grows with y).
fn render_tile(map: &Map, style: TileStyle, i: i64, j: i64) -> Tile {
    match style.layers {
        TileLayers::LaneCentres => return render_centre_tile(map, style, i, j),
        TileLayers::LaneDirection { net } => return render_direction_tile(map, style, i, j, net),
        TileLayers::Map => {}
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
    let stored = style.stored();
    let mut texels = vec![0u16; stored * stored];
    if let (true, Some(path)) = (any, drivable.finish()) {
        if let Some(mut mask) = Mask::new(stored as u32, stored as u32) {
            mask.fill_path(&path, FillRule::Winding, true, Transform::identity());
            for (t, m) in texels.iter_mut().zip(mask.data()) {
                *t |= *m as u16;
            }
        }
    }
    if !lines.is_empty() {
        if let Some(mut mask) = Mask::new(stored as u32, stored as u32) {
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
    // Round caps: a long centre line comes in pieces that share their end
    // vertices, and butt caps would leave a wedge open on the outside of a
    // bend at every joint; a round cap fills it as a round join would.
    let stroke = Stroke { width: (style.line_width / style.texel) as f32, line_cap: tiny_skia::LineCap::Round, ..Stroke::default() };
    let outline = if any { pb.finish().and_then(|path| path.stroke(&stroke, 1.0)) } else { None };
    let stored = style.stored() as u32;
    let (Some(outline), Some(mut mask)) = (outline, Mask::new(stored, stored)) else {
        return Tile { texels: Vec::new() };
    };
    mask.fill_path(&outline, FillRule::Winding, true, Transform::identity());
    if mask.data().iter().all(|m| *m == 0) {
        // Pieces near the tile that do not reach into it.
        return Tile { texels: Vec::new() };
    }
    Tile { texels: mask.data().iter().map(|m| *m as u16).collect() }
}

/// Rasterises the lane direction over the lanes near one tile (texel
/// (u, v) as in [`render_tile`]; layout in [`TileLayers::LaneDirection`]).
/// Each centre-line segment is stroked as wide as its lane with round caps
/// (they close the joints of a bend), opaque. The colour's red carries
/// (1 + x) / 2 and its green (1 + y) / 2, (x, y) the segment's direction;
/// tiny-skia keeps them premultiplied by coverage a, so 2 red - a is
/// coverage times x, in [-a, a], and 2 green - a coverage times y.
///
/// Without `net` every lane is drawn onto one canvas in map order, so where
/// lanes overlap (junctions) the last drawn shows: a car turning through a
/// junction may find its own path valued as an opposite lane drawn over
/// it. With `net` each lane piece is drawn onto a canvas of its own and the
/// pieces are added up, so overlapping lanes give their net direction
/// (opposite ones cancel, and wherever the ego's own lane lies under
/// others, the sum never runs against it by more than those others do
/// together).
fn render_direction_tile(map: &Map, style: TileStyle, i: i64, j: i64, net: bool) -> Tile {
    let area = tile_area(style, i, j);
    let origin = area.min;
    let to_px = |p: Vec2| (((p.x - origin.x) / style.texel) as f32, ((p.y - origin.y) / style.texel) as f32);
    let query = area.expanded(0.5 * MAX_LANE_WIDTH_M + style.texel * 2.0);
    let stored = style.stored();
    // Coverage times (x, y), in 1/255: one canvas's (opaque drawing) or the sum of every piece's.
    let mut field: Option<Vec<(i32, i32)>> = None;
    let mut canvas: Option<Pixmap> = None;
    let mut paint = Paint { anti_alias: true, ..Paint::default() };
    for (width, piece) in map.lane_pieces_near(&query) {
        let half_px = 0.5 * width.clamp(0.5, MAX_LANE_WIDTH_M) / style.texel;
        let stroke = Stroke { width: (2.0 * half_px) as f32, line_cap: tiny_skia::LineCap::Round, ..Stroke::default() };
        // The texels this piece can touch: all of the tile's, or (net) its own box within them.
        let (x0, y0, x1, y1) = if net {
            let (mut lo, mut hi) = ((f32::INFINITY, f32::INFINITY), (f32::NEG_INFINITY, f32::NEG_INFINITY));
            for p in piece {
                let q = to_px(*p);
                lo = (lo.0.min(q.0), lo.1.min(q.1));
                hi = (hi.0.max(q.0), hi.1.max(q.1));
            }
            let reach = half_px as f32 + 2.0;
            let clip = |v: f32| v.clamp(0.0, stored as f32) as usize;
            (clip((lo.0 - reach).floor()), clip((lo.1 - reach).floor()), clip((hi.0 + reach).ceil()), clip((hi.1 + reach).ceil()))
        } else {
            (0, 0, stored, stored)
        };
        if x0 >= x1 || y0 >= y1 {
            continue;
        }
        let shift = Transform::from_translate(-(x0 as f32), -(y0 as f32));
        let mut drawn = false;
        for seg in piece.windows(2) {
            let d = seg[1] - seg[0];
            let len = d.norm();
            if len <= 0.0 {
                continue;
            }
            let (x, y) = (d.x / len, d.y / len);
            let mut pb = PathBuilder::new();
            let (a, b) = (to_px(seg[0]), to_px(seg[1]));
            pb.move_to(a.0, a.1);
            pb.line_to(b.0, b.1);
            let Some(outline) = pb.finish().and_then(|p| p.stroke(&stroke, 1.0)) else { continue };
            if canvas.is_none() {
                canvas = Pixmap::new((x1 - x0) as u32, (y1 - y0) as u32);
            }
            let Some(c) = canvas.as_mut() else { return Tile { texels: Vec::new() } };
            paint.set_color(Color::from_rgba(((1.0 + x) * 0.5) as f32, ((1.0 + y) * 0.5) as f32, 0.0, 1.0).unwrap_or(Color::BLACK));
            c.fill_path(&outline, &paint, FillRule::Winding, shift, None);
            drawn = true;
        }
        if net && drawn {
            // Add this piece's canvas into the field and start the next piece on a fresh one.
            let Some(c) = canvas.take() else { continue };
            let sum = field.get_or_insert_with(|| vec![(0, 0); stored * stored]);
            let w = x1 - x0;
            for (r, row) in c.pixels().chunks_exact(w).enumerate() {
                let at = (y0 + r) * stored + x0;
                for (acc, p) in sum[at..at + w].iter_mut().zip(row) {
                    let (dx, dy) = along(p);
                    *acc = (acc.0 + dx, acc.1 + dy);
                }
            }
        }
    }
    if !net {
        let Some(canvas) = canvas else { return Tile { texels: Vec::new() } };
        field = Some(canvas.pixels().iter().map(along).collect());
    }
    let Some(field) = field else { return Tile { texels: Vec::new() } };
    // 1/255 units -> DIRECTION_ZERO + 127 c, rounded to nearest.
    let byte = |v: i32| (DIRECTION_ZERO as i32 + (v.clamp(-255, 255) * 127 + v.signum() * 127) / 255) as u16;
    let texels: Vec<u16> = field.iter().map(|&(x, y)| byte(x) | (byte(y) << 8)).collect();
    let zero = DIRECTION_ZERO | (DIRECTION_ZERO << 8);
    if texels.iter().all(|t| *t == zero) {
        return Tile { texels: Vec::new() };
    }
    Tile { texels }
}

/// A direction canvas pixel's coverage times (x, y), in 1/255 (see
/// [`render_direction_tile`]).
fn along(p: &tiny_skia::PremultipliedColorU8) -> (i32, i32) {
    (2 * p.red() as i32 - p.alpha() as i32, 2 * p.green() as i32 - p.alpha() as i32)
}

fn signed_area(poly: &[Vec2]) -> f64 {
    let n = poly.len();
    (0..n).map(|k| poly[k].cross(poly[(k + 1) % n])).sum::<f64>() * 0.5
}

/// Where the pixels of a view fall on a style's texel grid, in 16.16 fixed
/// point (16 fractional bits, so the inner loops need no divisions or float
/// rounding): pixel k of row r samples at texel coordinates
/// (u0 + k du + r du_row, v0 + k dv + r dv_row), exactly, in every path.
#[derive(Clone, Copy, Debug)]
pub struct PixelGrid {
    u0: i64,
    v0: i64,
    du: i64,
    dv: i64,
    du_row: i64,
    dv_row: i64,
    /// Pixels per row, rows.
    pub len: usize,
    pub rows: usize,
}

const FRAC: f64 = 65536.0;
/// Fixed point -> tile index.
const TILE_FIXED: u32 = 16 + TILE_SHIFT;

impl PixelGrid {
    /// Row r starts at world point `start + step_row r` and moves by `step`
    /// per pixel. None for grids no birdview makes: non-finite, steps over
    /// 256 texels, positions beyond 2^40 texels (so that no sum below can
    /// overflow), or over 65,536 pixels a side.
    pub fn new(style: TileStyle, start: Vec2, step: Vec2, step_row: Vec2, len: usize, rows: usize) -> Option<PixelGrid> {
        let inv = 1.0 / style.texel;
        let fixed = |x: f64| (x.abs() < (1u64 << 40) as f64).then(|| round_i64(x * FRAC)); // false for NaN too
        let g = PixelGrid {
            u0: fixed(start.x * inv - 0.5)?,
            v0: fixed(start.y * inv - 0.5)?,
            du: fixed(step.x * inv)?,
            dv: fixed(step.y * inv)?,
            du_row: fixed(step_row.x * inv)?,
            dv_row: fixed(step_row.y * inv)?,
            len,
            rows,
        };
        const STEP: i64 = 256 << 16;
        let steps_ok = [g.du, g.dv, g.du_row, g.dv_row].iter().all(|d| d.abs() < STEP);
        (steps_ok && len <= 1 << 16 && rows <= 1 << 16).then_some(g)
    }

    /// The smallest and largest fixed-point coordinate a pixel samples along
    /// one axis (the grid's corners bound it: it is affine in k and r).
    fn range(a0: i64, d: i64, d_row: i64, len: usize, rows: usize) -> (i64, i64) {
        let (along, down) = (d * (len.max(1) - 1) as i64, d_row * (rows.max(1) - 1) as i64);
        (a0 + along.min(0) + down.min(0), a0 + along.max(0) + down.max(0))
    }

    /// The fixed-point box of the texel coordinates the grid samples.
    fn extent(&self) -> FixedBox {
        let (u_lo, u_hi) = Self::range(self.u0, self.du, self.du_row, self.len, self.rows);
        let (v_lo, v_hi) = Self::range(self.v0, self.dv, self.dv_row, self.len, self.rows);
        FixedBox { u_lo, u_hi, v_lo, v_hi }
    }
}

/// The smallest and largest fixed-point texel coordinate a grid samples, per axis.
#[derive(Clone, Copy)]
struct FixedBox {
    u_lo: i64,
    u_hi: i64,
    v_lo: i64,
    v_hi: i64,
}

/// Clears the planes at `planes` (those given), `n` floats each.
pub fn clear_planes(out: &mut [f32], planes: [Option<usize>; 2], n: usize) {
    for at in planes.into_iter().flatten() {
        crate::render::simd::clear(&mut out[at..at + n]);
    }
}

/// The planes given, `n` values each, set to what `style` reads where
/// nothing is drawn ([`TileStyle::empty_value`]).
pub fn empty_planes(out: &mut [f32], planes: [Option<usize>; 2], n: usize, style: TileStyle) {
    match style.empty_value() {
        0.0 => clear_planes(out, planes, n),
        v => planes.into_iter().flatten().for_each(|at| out[at..at + n].fill(v)),
    }
}

/// Writes one pixel's two layers to the planes given, at offset `k` in each.
#[inline]
fn put_pair(out: &mut [f32], lo_at: Option<usize>, hi_at: Option<usize>, k: usize, (a, b): (f32, f32)) {
    if let Some(lo) = lo_at {
        out[lo + k] = a;
    }
    if let Some(hi) = hi_at {
        out[hi + k] = b;
    }
}

/// Resamples the tiles of `style` under every pixel of `grid`: pixel k of
/// row r goes to `out[lo_at + r len + k]` (low layer) and
/// `out[hi_at + r len + k]` (high layer), each plane only when given.
///
/// The view's first texel picks the tile (the one whose core holds it);
/// the style's apron makes the whole view lie in that tile's stored texels,
/// so a view reads one tile, with no checks per row or pixel, eight pixels
/// at a time on AVX2 ([`crate::render::simd::bilinear8`]) and one at a time
/// elsewhere, with the same results. A grid too wide for the apron (not a
/// birdview of this style) takes a pixel-by-pixel path over every tile it
/// touches. Outside the map the planes are zero.
pub fn sample_view(map: &Map, cache: &TileCache, style: TileStyle, grid: &PixelGrid, out: &mut [f32], lo_at: Option<usize>, hi_at: Option<usize>) {
    sample_view_with(map, cache, style, grid, out, lo_at, hi_at, true);
}

/// What a view reads: nothing of the map, tiles pixel by pixel (a grid too
/// wide for the style's apron), or one tile's texels in the tile's own
/// coordinates.
enum ViewTiles {
    Nothing,
    Across,
    One(Arc<Tile>, PixelGrid),
}

fn view_tiles(map: &Map, cache: &TileCache, style: TileStyle, grid: &PixelGrid) -> ViewTiles {
    let ext = grid.extent();
    // The texels the view can read, in metres, against the map's extent.
    let to_m = |f: i64, extra: i64| ((f >> 16) + extra) as f64 * style.texel;
    let reads = Aabb { min: Vec2::new(to_m(ext.u_lo, 0), to_m(ext.v_lo, 0)), max: Vec2::new(to_m(ext.u_hi, 2), to_m(ext.v_hi, 2)) };
    if grid.len == 0 || grid.rows == 0 || !reads.intersects(&map.bounds) {
        return ViewTiles::Nothing;
    }
    let Some((i, j, local)) = one_tile(style, grid, ext) else {
        return ViewTiles::Across;
    };
    let tile = cache.get(map, style, i, j);
    if tile.texels.is_empty() {
        return ViewTiles::Nothing;
    }
    ViewTiles::One(tile, local)
}

/// [`sample_view`], on AVX2 only when `allow_simd` (tests compare both).
#[allow(clippy::too_many_arguments)]
fn sample_view_with(map: &Map, cache: &TileCache, style: TileStyle, grid: &PixelGrid, out: &mut [f32], lo_at: Option<usize>, hi_at: Option<usize>, allow_simd: bool) {
    let n = grid.len.checked_mul(grid.rows).expect("sample_view size");
    for at in [lo_at, hi_at].into_iter().flatten() {
        assert!(at.checked_add(n).is_some_and(|e| e <= out.len()), "sample_view output range");
    }
    let (tile, local) = match view_tiles(map, cache, style, grid) {
        ViewTiles::Nothing => return empty_planes(out, [lo_at, hi_at], n, style),
        ViewTiles::Across => return sample_across_tiles(map, cache, style, grid, out, lo_at, hi_at),
        ViewTiles::One(tile, local) => (tile, local),
    };
    let stride = style.stored();
    #[cfg(target_arch = "x86_64")]
    if allow_simd && crate::render::simd::avx2() && grid.len >= 8 {
        // SAFETY: AVX2 is there; every pixel's footprint lies in the tile
        // (one_tile checked the grid's corners); the output ranges were checked.
        unsafe {
            match (lo_at, hi_at) {
                (Some(lo), Some(hi)) => sample_tile_avx2::<true, true, false>(&tile.texels, &[], stride, &local, out, Planes { lo, hi, against: 0 }, None),
                (Some(lo), None) => sample_tile_avx2::<true, false, false>(&tile.texels, &[], stride, &local, out, Planes { lo, ..Planes::default() }, None),
                (None, Some(hi)) => sample_tile_avx2::<false, true, false>(&tile.texels, &[], stride, &local, out, Planes { hi, ..Planes::default() }, None),
                (None, None) => {}
            }
        }
        return;
    }
    sample_tile_scalar(&tile.texels, stride, &local, out, lo_at, hi_at, 0, grid.len);
}

/// One plane read from both layers of a tile style as a linear form of
/// them, clamped: clamp(-(lo fx + hi fy - offset), 0, 1) (the
/// oncoming_lanes plane: the lane direction against the ego's heading).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Against {
    pub fx: f32,
    pub fy: f32,
    pub offset: f32,
}

impl Against {
    #[inline]
    pub fn apply(&self, lo: f32, hi: f32) -> f32 {
        let along = lo * self.fx + hi * self.fy - self.offset;
        (-along).clamp(0.0, 1.0)
    }
}

/// [`sample_view`] of both layers of `style`, turned pixel by pixel into
/// one plane by `against`: `plane[r len + k]` = `against.apply(lo, hi)`.
/// A view in one tile on AVX2 (every birdview there) does it in one pass,
/// the layers never stored; anything else resamples both layers into
/// `scratch` first. The values are the same either way, bit for bit.
pub fn sample_view_against(map: &Map, cache: &TileCache, style: TileStyle, grid: &PixelGrid, plane: &mut [f32], scratch: &mut Vec<f32>, against: Against) {
    sample_view_against_with(map, cache, style, grid, plane, scratch, against, true);
}

#[allow(clippy::too_many_arguments)]
fn sample_view_against_with(map: &Map, cache: &TileCache, style: TileStyle, grid: &PixelGrid, plane: &mut [f32], scratch: &mut Vec<f32>, against: Against, allow_simd: bool) {
    let n = grid.len.checked_mul(grid.rows).expect("sample_view size");
    assert_eq!(plane.len(), n, "sample_view_against output size");
    #[cfg(target_arch = "x86_64")]
    if allow_simd && crate::render::simd::avx2() && grid.len >= 8 {
        if let ViewTiles::One(tile, local) = view_tiles(map, cache, style, grid) {
            // SAFETY: as in sample_view_with; the plane holds the n pixels (asserted).
            unsafe { sample_tile_avx2::<false, false, true>(&[], &tile.texels, style.stored(), &local, plane, Planes::default(), Some(against)) };
            return;
        }
    }
    scratch.resize(2 * n, 0.0); // every value is written by the resampling
    sample_view_with(map, cache, style, grid, scratch, Some(0), Some(n), allow_simd);
    let (lo, hi) = scratch.split_at(n);
    for k in 0..n {
        plane[k] = against.apply(lo[k], hi[k]);
    }
}

/// [`sample_view`] of `style` into the planes at `lo_at`, `hi_at` and
/// [`sample_view_against`] of `direction` (the same raster's lane-direction
/// style) into the plane at `against_at`, all planes in `out`: on AVX2, when
/// both views lie in one tile each (every birdview over the map), in one
/// pass that reads both tiles at the texels it works out once; otherwise
/// one after the other. The values are the same either way, bit for bit.
#[allow(clippy::too_many_arguments)]
pub fn sample_view_and_against(map: &Map, cache: &TileCache, (style, direction): (TileStyle, TileStyle), grid: &PixelGrid, out: &mut [f32], (lo_at, hi_at): (Option<usize>, Option<usize>), against_at: usize, scratch: &mut Vec<f32>, against: Against) {
    sample_view_and_against_with(map, cache, (style, direction), grid, out, (lo_at, hi_at), against_at, scratch, against, true);
}

#[allow(clippy::too_many_arguments)]
fn sample_view_and_against_with(map: &Map, cache: &TileCache, (style, direction): (TileStyle, TileStyle), grid: &PixelGrid, out: &mut [f32], (lo_at, hi_at): (Option<usize>, Option<usize>), against_at: usize, scratch: &mut Vec<f32>, against: Against, allow_simd: bool) {
    assert!(style.texel == direction.texel && style.apron == direction.apron, "one raster's styles");
    let n = grid.len.checked_mul(grid.rows).expect("sample_view size");
    for at in [lo_at, hi_at, Some(against_at)].into_iter().flatten() {
        assert!(at.checked_add(n).is_some_and(|e| e <= out.len()), "sample_view output range");
    }
    #[cfg(target_arch = "x86_64")]
    if allow_simd && crate::render::simd::avx2() && grid.len >= 8 && (lo_at.is_some() || hi_at.is_some()) {
        if let (ViewTiles::One(t, local), ViewTiles::One(d, _)) = (view_tiles(map, cache, style, grid), view_tiles(map, cache, direction, grid)) {
            // The styles' tiles lie on one grid, so both views are in tile (i, j) and `local` is both's.
            let at = Planes { lo: lo_at.unwrap_or(0), hi: hi_at.unwrap_or(0), against: against_at };
            // SAFETY: as in sample_view_with, for both tiles; the planes were checked above.
            unsafe {
                match (lo_at, hi_at) {
                    (Some(_), Some(_)) => sample_tile_avx2::<true, true, true>(&t.texels, &d.texels, style.stored(), &local, out, at, Some(against)),
                    (Some(_), None) => sample_tile_avx2::<true, false, true>(&t.texels, &d.texels, style.stored(), &local, out, at, Some(against)),
                    _ => sample_tile_avx2::<false, true, true>(&t.texels, &d.texels, style.stored(), &local, out, at, Some(against)),
                }
            }
            return;
        }
    }
    sample_view_with(map, cache, style, grid, out, lo_at, hi_at, allow_simd);
    sample_view_against_with(map, cache, direction, grid, &mut out[against_at..against_at + n], scratch, against, allow_simd);
}

/// The tile whose core holds the grid's first texel, and the grid in that
/// tile's coordinates, when every pixel's footprint lies in its stored
/// texels (always, for a birdview of the style: its apron is made for that).
/// `ext` is the grid's [`PixelGrid::extent`].
fn one_tile(style: TileStyle, grid: &PixelGrid, ext: FixedBox) -> Option<(i64, i64, PixelGrid)> {
    let (i, j) = (ext.u_lo >> TILE_FIXED, ext.v_lo >> TILE_FIXED);
    let (org_u, org_v) = (i << TILE_FIXED, j << TILE_FIXED);
    let last = style.stored() as i64 - 2; // the largest texel index whose neighbour is stored
    let fits = ((ext.u_hi - org_u) >> 16) <= last && ((ext.v_hi - org_v) >> 16) <= last;
    fits.then_some((i, j, PixelGrid { u0: grid.u0 - org_u, v0: grid.v0 - org_v, ..*grid }))
}

/// Both layers at one pixel: tile-local fixed-point coordinates (u, v), the
/// footprint texels (u, v) .. (u + 1, v + 1) in the tile.
#[inline]
fn texel_pair(t: &[u16], stride: usize, u: i64, v: i64) -> (f32, f32) {
    const TO_UNIT: f32 = 1.0 / 255.0;
    let i = (v >> 16) as usize * stride + (u >> 16) as usize;
    let q = [t[i], t[i + 1], t[i + stride], t[i + stride + 1]];
    if q[0] == q[1] && q[0] == q[2] && q[0] == q[3] {
        // Inside a uniform region (most of any view): no blending.
        return ((q[0] & 0xFF) as f32 * TO_UNIT, (q[0] >> 8) as f32 * TO_UNIT);
    }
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

/// Pixels k0..k1 of every row of a tile-local grid, one at a time.
#[allow(clippy::too_many_arguments)]
fn sample_tile_scalar(t: &[u16], stride: usize, g: &PixelGrid, out: &mut [f32], lo_at: Option<usize>, hi_at: Option<usize>, k0: usize, k1: usize) {
    for r in 0..g.rows {
        let (mut u, mut v) = (g.u0 + r as i64 * g.du_row + k0 as i64 * g.du, g.v0 + r as i64 * g.dv_row + k0 as i64 * g.dv);
        for k in k0..k1 {
            put_pair(out, lo_at, hi_at, r * g.len + k, texel_pair(t, stride, u, v));
            u += g.du;
            v += g.dv;
        }
    }
}

/// A grid wider than the style's apron, pixel by pixel: each pixel reads
/// the tile whose core holds its first texel (fetched on change).
fn sample_across_tiles(map: &Map, cache: &TileCache, style: TileStyle, g: &PixelGrid, out: &mut [f32], lo_at: Option<usize>, hi_at: Option<usize>) {
    let stride = style.stored();
    let mut current: Option<((i64, i64), Arc<Tile>)> = None;
    for r in 0..g.rows {
        for k in 0..g.len {
            let u = g.u0 + r as i64 * g.du_row + k as i64 * g.du;
            let v = g.v0 + r as i64 * g.dv_row + k as i64 * g.dv;
            let key = (u >> TILE_FIXED, v >> TILE_FIXED);
            if current.as_ref().is_none_or(|(at, _)| *at != key) {
                current = Some((key, cache.get(map, style, key.0, key.1)));
            }
            let tile = &current.as_ref().expect("fetched above").1;
            let pair = if tile.texels.is_empty() { (style.empty_value(), style.empty_value()) } else { texel_pair(&tile.texels, stride, u - (key.0 << TILE_FIXED), v - (key.1 << TILE_FIXED)) };
            put_pair(out, lo_at, hi_at, r * g.len + k, pair);
        }
    }
}

/// Asks for every cache line of texels under a tile-local grid's bounding
/// box, row of texels by row (into L2, `_MM_HINT_T1`), before the kernel
/// reads them. A view reads ~32 KiB of one tile, along rotated rows that
/// cross a texel row every pixel or two; with 100 views spread over a
/// town's tiles those reads come from memory, and the kernel's gathers wait
/// on them one block at a time. Asked for up front, in address order, the
/// lines stream in together: 100 spread views of the shipped model on
/// Town03 cost 1.2-1.9x (median 1.6x) less CPU time (README, Speed), the
/// same view rendered again (texels in cache) costs the same, for ~5 k
/// instructions a pass.
/// The bounding box is up to twice the footprint (at 45 degrees); bounding
/// each row by the grid's parallelogram cost more in arithmetic than it
/// saved.
///
/// # Safety
/// AVX2 is there (the caller's); the grid's footprint lies in the tile.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn prefetch_footprint<const N: usize>(tiles: [&[u16]; N], stride: usize, g: &PixelGrid) {
    use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T1};
    /// Texels of one 64-byte cache line.
    const LINE: usize = 32;
    let ext = g.extent();
    // The last texel a pixel reads is its first one + 1 along each axis.
    let last = stride - 1;
    let (u_lo, u_hi) = ((ext.u_lo >> 16) as usize & !(LINE - 1), ((ext.u_hi >> 16) as usize + 1).min(last));
    let (v_lo, v_hi) = ((ext.v_lo >> 16) as usize, ((ext.v_hi >> 16) as usize + 1).min(last));
    // A hint: every address lies in the tile (the grid does), and a
    // prefetch never faults anyway.
    let first = 2 * (v_lo * stride + u_lo);
    let firsts = tiles.map(|t| (t.as_ptr() as *const i8).wrapping_add(first));
    let width = 2 * (u_hi - u_lo);
    for v in 0..=(v_hi - v_lo) {
        let row = 2 * v * stride;
        let mut at = 0;
        while at <= width {
            for f in firsts {
                _mm_prefetch::<_MM_HINT_T1>(f.wrapping_add(row + at));
            }
            at += 2 * LINE;
        }
    }
}

/// Where [`sample_tile_avx2`] writes, as offsets into its output: the
/// map tile's low and high layers (when its `LO`, `HI`) and the direction
/// tile's layers turned `against` a heading (when its `AGAINST`).
#[derive(Clone, Copy, Default)]
struct Planes {
    lo: usize,
    hi: usize,
    against: usize,
}

/// Every row of a tile-local grid through the AVX2 kernel, eight pixels at
/// a time, the coordinates advancing as vectors; a row's last block ends at
/// the row's end (moved back over pixels done already: they get the same
/// values again). `LO`/`HI`: whether the low / high plane of tile `t` is
/// wanted; `AGAINST`: whether the plane `against` makes of tile `d`'s two
/// layers is. Both tiles are of one raster (the same size), read at the
/// same texels, so with both the footprints' indices are worked out once
/// and the loop runs once; a tile not wanted may be empty.
///
/// # Safety
/// AVX2 must be there; `g.len >= 8`; every pixel's footprint lies within
/// the `stride` x `stride` texels of each tile wanted; the planes wanted
/// hold `g.len * g.rows` floats within `out`; `against` is given when
/// `AGAINST`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn sample_tile_avx2<const LO: bool, const HI: bool, const AGAINST: bool>(t: &[u16], d: &[u16], stride: usize, g: &PixelGrid, out: &mut [f32], at: Planes, against: Option<Against>) {
    use crate::render::simd;
    use std::arch::x86_64::*;
    let len = g.len;
    let map = LO || HI;
    debug_assert!(len >= 8 && (!map || t.len() == stride * stride) && (!AGAINST || d.len() == stride * stride) && AGAINST == against.is_some());
    // Tile-local coordinates are below stride * 65536 < 2^31 (the apron of
    // a 1024-pixel raster is ~2,900 texels): 32-bit lanes hold them.
    // SAFETY (here and below): AVX2 is there (the caller's promise).
    let (lane_du, lane_dv) = unsafe { (simd::lanes(g.du as i32), simd::lanes(g.dv as i32)) };
    let (step_u8, step_v8) = (_mm256_set1_epi32((8 * g.du) as i32), _mm256_set1_epi32((8 * g.dv) as i32));
    let stride_v = _mm256_set1_epi32(stride as i32);
    let k = against.unwrap_or(Against { fx: 0.0, fy: 0.0, offset: 0.0 });
    let (fx, fy, offset) = (_mm256_set1_ps(k.fx), _mm256_set1_ps(k.fy), _mm256_set1_ps(k.offset));
    let base = out.as_mut_ptr();
    // One block of eight pixels, at pixel index `i` of each plane.
    // SAFETY of every call: the block's pixels lie in the row, so in the
    // planes, and in the tiles.
    let block = |i: usize, lu: __m256i, lv: __m256i| unsafe {
        let idx = simd::texel_index8(stride_v, lu, lv);
        if map {
            let (l, h) = simd::bilinear8(t, stride_v, idx, lu, lv);
            if LO {
                _mm256_storeu_ps(base.wrapping_add(at.lo + i), l);
            }
            if HI {
                _mm256_storeu_ps(base.wrapping_add(at.hi + i), h);
            }
        }
        if AGAINST {
            let (x, y) = simd::bilinear8(d, stride_v, idx, lu, lv);
            _mm256_storeu_ps(base.wrapping_add(at.against + i), simd::against8(x, y, fx, fy, offset));
        }
    };
    // SAFETY: as this function's (the grid lies in the tiles).
    unsafe {
        match (map, AGAINST) {
            (true, true) => prefetch_footprint([t, d], stride, g),
            (true, false) => prefetch_footprint([t], stride, g),
            _ => prefetch_footprint([d], stride, g),
        }
    }
    let tail = (len - 8) as i64; // where a row's last block starts
    for r in 0..g.rows {
        let (u_r, v_r) = (g.u0 + r as i64 * g.du_row, g.v0 + r as i64 * g.dv_row);
        let mut lu = _mm256_add_epi32(_mm256_set1_epi32(u_r as i32), lane_du);
        let mut lv = _mm256_add_epi32(_mm256_set1_epi32(v_r as i32), lane_dv);
        for b in 0..len / 8 {
            block(r * len + 8 * b, lu, lv);
            lu = _mm256_add_epi32(lu, step_u8);
            lv = _mm256_add_epi32(lv, step_v8);
        }
        if !len.is_multiple_of(8) {
            let lu = _mm256_add_epi32(_mm256_set1_epi32((u_r + tail * g.du) as i32), lane_du);
            let lv = _mm256_add_epi32(_mm256_set1_epi32((v_r + tail * g.dv) as i32), lane_dv);
            block(r * len + len - 8, lu, lv);
        }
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

    /// A style of 0.3 m texels whose apron holds grids of up to 100 pixels
    /// of 1.25 m: the test grids below fit one tile.
    fn wide_style() -> TileStyle {
        TileStyle { texel: 0.3, line_width: 0.6, layers: TileLayers::Map, apron: 600 }
    }

    /// A lane of 12 points bending by up to 0.4 rad either way, centred
    /// somewhere in 0..120 m.
    fn bent_lane(rng: &mut Lcg, k: usize) -> crate::map::Lane {
        let (c, a) = (Vec2::new(rng.next() * 120.0, rng.next() * 120.0), rng.next() * 6.3);
        let bend = (rng.next() - 0.5) * 0.8;
        let centre: Vec<Vec2> = (0..12).map(|s| c + Vec2::from_angle(a + bend * s as f64 / 11.0) * (s as f64 * 8.0 - 44.0)).collect();
        crate::map::Lane { id: format!("l{k}"), centre, width: 3.0 + rng.next() * 2.0, speed_limit: None, successors: vec![], left: None, right: None }
    }

    /// A view around `centre` at a random heading: birdview steps (0.6 m)
    /// and others, birdview size and others (`case` picks), and a random
    /// heading's [`Against`].
    fn random_view(rng: &mut Lcg, style: TileStyle, case: usize, centre: Vec2) -> (PixelGrid, Against) {
        let a = rng.next() * std::f64::consts::TAU;
        let mpp = if case % 3 == 0 { 0.6 } else { 0.05 + rng.next() * 1.2 };
        let (len, rows) = [(64, 64), (13, 5), (8, 3), (100, 7)][case % 4];
        let (step, step_row) = (Vec2::from_angle(a) * mpp, Vec2::from_angle(a).perp() * mpp);
        let start = centre - step * (len as f64 / 2.0) - step_row * (rows as f64 / 2.0);
        let grid = PixelGrid::new(style, start, step, step_row, len, rows).unwrap();
        let h = rng.next() * std::f64::consts::TAU;
        let (scale, zero) = (255.0 / 127.0, DIRECTION_ZERO as f32 / 127.0);
        (grid, Against { fx: h.cos() as f32 * scale, fy: h.sin() as f32 * scale, offset: zero * (h.cos() + h.sin()) as f32 })
    }

    #[test]
    fn simd_and_scalar_resampling_agree_bit_for_bit() {
        let map = map();
        let cache = TileCache::default();
        let style = wide_style();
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
            let grid = PixelGrid::new(style, start, step, step_row, len, rows).unwrap();
            assert!(one_tile(style, &grid, grid.extent()).is_some(), "case {case}: the apron holds it");
            let n = len * rows;
            for (d, l) in [(Some(0), Some(n)), (Some(n), None), (None, Some(0))] {
                let mut fast = vec![-1.0f32; 2 * n];
                let mut slow = vec![-1.0f32; 2 * n];
                sample_view_with(&map, &cache, style, &grid, &mut fast, d, l, true);
                sample_view_with(&map, &cache, style, &grid, &mut slow, d, l, false);
                let same = fast.iter().zip(&slow).all(|(x, y)| x.to_bits() == y.to_bits());
                assert!(same, "case {case} ({len}x{rows}, {mpp} m, planes {d:?} {l:?})");
            }
            checked += 1;
        }
        assert!(checked > 200, "{checked}");
        assert!(cache.len() > 1, "the views lie in several tiles");
        // and the pictures are not trivial
        let grid = PixelGrid::new(style, Vec2::new(10.0, 10.0), Vec2::new(0.6, 0.0), Vec2::new(0.0, 0.6), 64, 64).unwrap();
        let mut out = vec![0.0f32; 2 * 64 * 64];
        sample_view(&map, &cache, style, &grid, &mut out, Some(0), Some(4096));
        let mixed = out.iter().filter(|v| **v > 0.0 && **v < 1.0).count();
        assert!(mixed > 200 && out[..4096].iter().any(|v| *v == 1.0) && out[4096..].iter().any(|v| *v > 0.5), "{mixed}");
    }

    /// The oncoming_lanes plane in one pass (AVX2) is the two direction
    /// layers resampled, then turned against a heading (the scalar path),
    /// bit for bit: straight and curved lanes crossing and overlapping, both
    /// direction styles, headings all round, birdview grids and others.
    #[test]
    fn against_in_one_pass_equals_the_layers_then_against() {
        let mut parts = MapParts::default();
        let mut rng = Lcg(23);
        parts.drivable.push(vec![Vec2::new(-40.0, -40.0), Vec2::new(160.0, -40.0), Vec2::new(160.0, 160.0), Vec2::new(-40.0, 160.0)]);
        for k in 0..16 {
            let lane = bent_lane(&mut rng, k);
            parts.lanes.push(lane);
        }
        let map = Map::new(parts, "lanes", &LoadOptions::default()).unwrap();
        let cache = TileCache::default();
        let base = TileStyle { texel: 0.3, line_width: 0.6, layers: TileLayers::Map, apron: 600 };
        let (mut checked, mut nonzero) = (0, 0);
        for case in 0..200 {
            let style = base.lane_direction(case % 2 == 1);
            let centre = Vec2::new(rng.next() * 140.0 - 10.0, rng.next() * 140.0 - 10.0);
            let (grid, against) = random_view(&mut rng, style, case, centre);
            let (len, rows) = (grid.len, grid.rows);
            let n = len * rows;
            let (mut fast, mut slow, mut scratch) = (vec![-1.0f32; n], vec![-1.0f32; n], Vec::new());
            sample_view_against_with(&map, &cache, style, &grid, &mut fast, &mut scratch, against, true);
            sample_view_against_with(&map, &cache, style, &grid, &mut slow, &mut scratch, against, false);
            assert!(fast.iter().zip(&slow).all(|(x, y)| x.to_bits() == y.to_bits()), "case {case} ({len}x{rows})");
            nonzero += fast.iter().filter(|v| **v > 0.0).count();
            checked += 1;
        }
        assert!(checked == 200 && nonzero > 20_000, "{nonzero} pixels against their heading");
    }

    /// The map's layers and an oncoming plane in one pass are what the
    /// separate passes give (AVX2 each, and the scalar path), bit for bit:
    /// both direction styles, each set of map planes, views over roads,
    /// over lanes without road and off the map.
    #[test]
    fn map_and_against_in_one_pass_equal_the_passes_apart() {
        let mut parts = MapParts::default();
        let mut rng = Lcg(31);
        for k in 0..14 {
            let lane = bent_lane(&mut rng, k);
            let (first, last) = (lane.centre[0], lane.centre[11]);
            let n = (last - first).normalized().perp() * 3.0;
            if k % 4 != 0 {
                // Most lanes have road and a boundary; some lie on bare ground.
                parts.drivable.push(vec![first - n, last - n, last + n, first + n]);
                let kind = if k % 2 == 0 { BoundaryKind::Solid } else { BoundaryKind::Dashed };
                parts.boundaries.push(LaneBoundary { points: lane.centre.iter().map(|p| *p + n).collect(), kind });
            }
            parts.lanes.push(lane);
        }
        let map = Map::new(parts, "roads and lanes", &LoadOptions::default()).unwrap();
        let cache = TileCache::default();
        let style = wide_style();
        let (mut fused, mut mixed) = (0, 0);
        for case in 0..240 {
            let direction = style.lane_direction(case % 2 == 1);
            let far = case % 17 == 0;
            let centre = if far { Vec2::new(5e4, -3e4) } else { Vec2::new(rng.next() * 140.0 - 10.0, rng.next() * 140.0 - 10.0) };
            let (grid, against) = random_view(&mut rng, style, case, centre);
            let (len, rows) = (grid.len, grid.rows);
            let n = len * rows;
            let planes = [(Some(0), Some(n)), (Some(n), None), (None, Some(0))][(case / 4) % 3];
            let mut scratch = Vec::new();
            let mut one_pass = vec![-1.0f32; 3 * n];
            sample_view_and_against_with(&map, &cache, (style, direction), &grid, &mut one_pass, planes, 2 * n, &mut scratch, against, true);
            for simd in [true, false] {
                let mut apart = vec![-1.0f32; 3 * n];
                sample_view_with(&map, &cache, style, &grid, &mut apart, planes.0, planes.1, simd);
                sample_view_against_with(&map, &cache, direction, &grid, &mut apart[2 * n..], &mut scratch, against, simd);
                assert!(one_pass.iter().zip(&apart).all(|(x, y)| x.to_bits() == y.to_bits()), "case {case} ({len}x{rows}, planes {planes:?}, simd apart {simd})");
            }
            let both_drawn = matches!((view_tiles(&map, &cache, style, &grid), view_tiles(&map, &cache, direction, &grid)), (ViewTiles::One(..), ViewTiles::One(..)));
            fused += both_drawn as usize;
            mixed += one_pass[2 * n..].iter().filter(|v| **v > 0.0 && **v < 1.0).count();
        }
        assert!(fused > 150 && mixed > 2_000, "{fused} views in one pass, {mixed} oncoming pixels blended");
    }

    /// The apron `for_birdview` gives holds its raster's view at any
    /// heading and place: no birdview takes the pixel-by-pixel path.
    #[test]
    fn a_birdview_lies_in_one_tile() {
        use crate::render::spec::RasterSpec;
        let names: Vec<String> = vec!["drivable_area".into()];
        let mut rng = Lcg(5);
        for (w, h, mpp) in [(64u32, 64u32, 0.6), (128, 32, 0.25), (1, 1, 0.6), (200, 50, 1.7), (1024, 1024, 0.1), (3, 700, 0.33)] {
            let spec = RasterSpec::new(w, h, mpp, w as f64 / 2.0, h as f64 * 0.7, &names).unwrap();
            let style = TileStyle::for_birdview(&spec);
            for _ in 0..2000 {
                // Headings near the diagonals are the widest.
                let a = if rng.next() < 0.3 { std::f64::consts::FRAC_PI_4 * (1 + 2 * (rng.next() * 4.0) as i32) as f64 + (rng.next() - 0.5) * 1e-6 } else { rng.next() * 7.0 };
                let (fwd, left) = (Vec2::from_angle(a), Vec2::from_angle(a).perp());
                let start = Vec2::new((rng.next() - 0.5) * 2e4, (rng.next() - 0.5) * 2e4);
                let grid = PixelGrid::new(style, start, left * -mpp, fwd * -mpp, w as usize, h as usize).unwrap();
                assert!(one_tile(style, &grid, grid.extent()).is_some(), "{w}x{h} at {mpp} m, heading {a}, start {start:?}");
            }
        }
    }

    /// A grid wider than its style's apron reads each pixel from the tile
    /// that holds it: nearly the same picture as from one wide tile (tiles
    /// are drawn one by one: a texel of one tile's apron can differ a hair
    /// from the same texel in its neighbour's core).
    #[test]
    fn a_grid_wider_than_the_apron_reads_across_tiles() {
        let map = map();
        let (wide, narrow) = (wide_style(), TileStyle { apron: 3, ..wide_style() });
        let cache = TileCache::default();
        let a = 0.7f64;
        let (step, step_row) = (Vec2::from_angle(a) * 0.6, Vec2::from_angle(a).perp() * 0.6);
        // Around x = y = 0, where four tiles meet.
        let start = Vec2::new(-15.0, -25.0);
        let grid = PixelGrid::new(wide, start, step, step_row, 64, 64).unwrap();
        assert!(one_tile(narrow, &grid, grid.extent()).is_none());
        let (mut one, mut across) = (vec![0.0f32; 8192], vec![0.0f32; 8192]);
        sample_view(&map, &cache, wide, &grid, &mut one, Some(0), Some(4096));
        sample_view(&map, &cache, narrow, &grid, &mut across, Some(0), Some(4096));
        let worst = one.iter().zip(&across).map(|(p, q)| (p - q).abs()).fold(0.0f32, f32::max);
        assert!(worst < 0.02, "{worst}");
        let drawn = across.iter().filter(|v| **v > 0.0).count();
        assert!(cache.len() >= 4 && drawn > 500, "{} tiles, {drawn} pixels drawn", cache.len());
    }

    #[test]
    fn grids_no_birdview_makes_are_refused_and_far_views_are_empty() {
        let style = wide_style();
        let grid = |start: Vec2, step: Vec2| PixelGrid::new(style, start, step, step.perp(), 64, 64);
        assert!(grid(Vec2::new(1e5, -1e5), Vec2::new(0.6, 0.0)).is_some());
        for (start, step) in [((f64::NAN, 0.0), (0.6, 0.0)), ((-1e15, 0.0), (0.6, 0.0)), ((0.0, 1e15), (0.6, 0.0)), ((0.0, 0.0), (1e3, 0.0)), ((0.0, 0.0), (f64::INFINITY, 0.0))] {
            assert!(grid(Vec2::new(start.0, start.1), Vec2::new(step.0, step.1)).is_none(), "{start:?} {step:?}");
        }
        // Far from the map (but a valid grid): zeros, and no tile is made there.
        let (map, cache) = (map(), TileCache::default());
        let g = grid(Vec2::new(-3e11, 2e11), Vec2::new(0.0, 0.6)).unwrap();
        let mut out = vec![0.5f32; 8192];
        sample_view(&map, &cache, style, &g, &mut out, Some(0), Some(4096));
        assert!(out.iter().all(|v| *v == 0.0) && cache.is_empty());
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
