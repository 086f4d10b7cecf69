//! The ego-centric, ego-rotated birdview: what the model sees.

use crate::geometry::{Aabb, OrientedBox, Vec2};
use crate::map::{LightState, Map};
use crate::render::coverage::Plane;
use crate::render::spec::{Channel, RasterSpec};
use crate::render::tiles::{Against, PixelGrid, TileCache, TileStyle, DIRECTION_ZERO};

/// Stop lines are drawn as bars this thick (metres) across the lane.
pub const STOP_LINE_THICKNESS_M: f64 = 1.0;
/// The front part of a box drawn into `agent_fronts`.
pub const FRONT_FRACTION: f64 = 1.0 / 3.0;

/// The footprint of an agent as drawn: its box.
pub type AgentShape = OrientedBox;

/// Everything one birdview shows.
pub struct BirdviewInput<'a> {
    pub map: &'a Map,
    /// The map's tile cache (scenes share [`TileCache::for_map`]'s).
    pub tiles: &'a TileCache,
    pub ego: OrientedBox,
    /// Other agents; those out of view are skipped cheaply.
    pub others: &'a [AgentShape],
    /// The ego's current waypoint, if it has one.
    pub waypoint: Option<Vec2>,
    pub waypoint_radius: f64,
    /// State of every map light, indexed like `Map::light_ids`.
    pub light_states: &'a [LightState],
}

/// Maps world points into birdview pixel coordinates.
#[derive(Clone, Copy)]
struct EgoFrame {
    center: Vec2,
    forward: Vec2,
    left: Vec2,
    inv_mpp: f64,
    ego_col: f64,
    ego_row: f64,
}

impl EgoFrame {
    fn new(spec: &RasterSpec, ego: &OrientedBox) -> EgoFrame {
        let forward = Vec2::from_angle(ego.heading);
        EgoFrame {
            center: ego.center,
            forward,
            left: forward.perp(),
            inv_mpp: 1.0 / spec.meters_per_pixel,
            ego_col: spec.ego_col,
            ego_row: spec.ego_row,
        }
    }
    fn to_px(&self, p: Vec2) -> (f64, f64) {
        let d = p - self.center;
        (self.ego_col - d.dot(self.left) * self.inv_mpp, self.ego_row - d.dot(self.forward) * self.inv_mpp)
    }
    fn quad(&self, pts: [Vec2; 4]) -> [(f64, f64); 4] {
        pts.map(|p| self.to_px(p))
    }
    /// Whether a shape within `reach` pixels of world point `p` can touch a
    /// `w` x `h` image.
    fn touches_image(&self, p: Vec2, reach: f64, w: usize, h: usize) -> bool {
        let (x, y) = self.to_px(p);
        x + reach > 0.0 && x - reach < w as f64 && y + reach > 0.0 && y - reach < h as f64
    }
}

/// A stop or give-way line from `a` to `b`, STOP_LINE_THICKNESS_M thick, as
/// pixel corners; None when it cannot touch the `w` x `h` image.
fn line_quad(frame: &EgoFrame, a: Vec2, b: Vec2, w: usize, h: usize) -> Option<[(f64, f64); 4]> {
    let reach = 0.5 * ((b - a).norm() + STOP_LINE_THICKNESS_M) * frame.inv_mpp + 1.0;
    if !frame.touches_image((a + b) * 0.5, reach, w, h) {
        return None;
    }
    let across = (b - a).normalized().perp() * (STOP_LINE_THICKNESS_M * 0.5);
    Some(frame.quad([a - across, b - across, b + across, a + across]))
}

/// The front part of a box given its corners (front-right, front-left,
/// rear-left, rear-right).
fn front_part(c: &[Vec2; 4]) -> [Vec2; 4] {
    let t = FRONT_FRACTION;
    [c[0], c[1], c[1] + (c[2] - c[1]) * t, c[0] + (c[3] - c[0]) * t]
}

/// Renders one birdview into `out` (channels x height x width floats in
/// [0, 1], channel order as in `spec`). `out.len()` must be `spec.len()`.
///
/// The static planes are written whole by the resampling, so only the
/// other planes are cleared first. Shapes are culled against the image
/// before any work (an agent's box is turned into corners only when its
/// circle touches the image), each other agent's corners are made once
/// for both its box and its front, and the stop lines near the view are
/// looked up once for the three light planes.
pub fn render_birdview(spec: &RasterSpec, input: &BirdviewInput, out: &mut [f32]) {
    assert_eq!(out.len(), spec.len(), "birdview buffer size");
    let frame = EgoFrame::new(spec, &input.ego);
    let radius = spec.view_radius();
    let view = Aabb { min: input.ego.center, max: input.ego.center }.expanded(radius);
    let (w, h) = (spec.width as usize, spec.height as usize);
    let plane_len = w * h;
    let index_of = |want: Channel| spec.channels.iter().position(|c| *c == want);

    let mut static_planes: [Option<usize>; 2] = [None, None];
    let mut centres_plane = None;
    let mut oncoming_planes = [None, None]; // last drawn shows, net
    for (k, ch) in spec.channels.iter().enumerate() {
        match ch {
            Channel::DrivableArea => static_planes[0] = Some(k * plane_len),
            Channel::LaneBoundaries => static_planes[1] = Some(k * plane_len),
            Channel::LaneCentres => centres_plane = Some(k * plane_len),
            Channel::OncomingLanes => oncoming_planes[0] = Some(k * plane_len),
            Channel::OncomingLanesNet => oncoming_planes[1] = Some(k * plane_len),
            _ => crate::render::simd::clear(&mut out[k * plane_len..(k + 1) * plane_len]),
        }
    }
    fn plane_at(out: &mut [f32], k: usize, w: usize, h: usize) -> Plane<'_> {
        Plane { data: &mut out[k * w * h..(k + 1) * w * h], width: w, height: h }
    }
    macro_rules! plane {
        ($k:expr) => {
            plane_at(out, $k, w, h)
        };
    }
    let (ego_k, fronts_k, others_k) = (index_of(Channel::Ego), index_of(Channel::AgentFronts), index_of(Channel::OtherAgents));
    if let Some(k) = ego_k {
        plane!(k).fill_convex(&frame.quad(input.ego.corners()), 1.0);
    }
    if let Some(k) = fronts_k {
        plane!(k).fill_convex(&frame.quad(front_part(&input.ego.corners())), 1.0);
    }
    if others_k.is_some() || fronts_k.is_some() {
        // The box lies within half its diagonal of its centre; coverage
        // reaches half a pixel beyond it.
        let in_view = |o: &AgentShape| {
            let reach = 0.5 * (o.length * o.length + o.width * o.width).sqrt() * frame.inv_mpp + 1.0;
            frame.touches_image(o.center, reach, w, h)
        };
        let crowded = nearest_in_view(input.ego.center, input.others, &in_view);
        for (i, o) in input.others.iter().enumerate() {
            let drawn = match &crowded {
                Some(keep) => keep.binary_search(&i).is_ok(),
                None => in_view(o),
            };
            if !drawn {
                continue;
            }
            let corners = o.corners();
            if let Some(k) = others_k {
                plane!(k).fill_convex(&frame.quad(corners), 1.0);
            }
            if let Some(k) = fronts_k {
                plane!(k).fill_convex(&frame.quad(front_part(&corners)), 1.0);
            }
        }
    }
    if let Some(k) = index_of(Channel::Waypoint) {
        if let Some(wp) = input.waypoint {
            let (cx, cy) = frame.to_px(wp);
            plane!(k).fill_disc(cx, cy, input.waypoint_radius * frame.inv_mpp, 1.0);
        }
    }
    let lights = [(LightState::Red, index_of(Channel::LightRed)), (LightState::Yellow, index_of(Channel::LightYellow)), (LightState::Green, index_of(Channel::LightGreen))];
    if lights.iter().any(|(_, k)| k.is_some()) {
        for s in input.map.stop_lines_near(&view) {
            let state = input.light_states.get(s.light).copied().unwrap_or_default();
            let Some(k) = lights.iter().find(|(want, _)| *want == state).and_then(|(_, k)| *k) else { continue };
            if let Some(quad) = line_quad(&frame, s.a, s.b, w, h) {
                plane!(k).fill_convex(&quad, 1.0);
            }
        }
    }
    if let Some(k) = index_of(Channel::YieldLines) {
        for y in input.map.yield_lines_near(&view) {
            if let Some(quad) = line_quad(&frame, y.a, y.b, w, h) {
                plane!(k).fill_convex(&quad, y.share);
            }
        }
    }
    let style = TileStyle::for_birdview(spec);
    let oncoming = [false, true].into_iter().zip(oncoming_planes);
    // The map's layers and the first oncoming plane in one pass over both tiles.
    let mut done_with_map = None;
    if static_planes.iter().any(|p| p.is_some()) {
        match oncoming.clone().find_map(|(net, at)| Some((net, at?))) {
            Some((net, at)) => {
                static_and_oncoming(spec, &frame, input, style, out, static_planes, (net, at));
                done_with_map = Some(at);
            }
            None => sample_static(spec, &frame, input.map, input.tiles, style, out, static_planes),
        }
    }
    if let Some(c) = centres_plane {
        // The centre lines live in tiles of their own (low byte), resampled the same way.
        sample_static(spec, &frame, input.map, input.tiles, style.lane_centres(), out, [Some(c), None]);
    }
    for (net, at) in oncoming {
        if let Some(at) = at.filter(|at| Some(*at) != done_with_map) {
            oncoming_lanes(spec, &frame, input, style, net, &mut out[at..at + plane_len]);
        }
    }
}

thread_local! {
    /// Where oncoming_lanes resamples the two direction components first
    /// when it cannot in one pass (no AVX2, a grid no birdview makes), kept
    /// per thread so that a view allocates nothing.
    static DIRECTION: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// The oncoming_lanes plane: the lane-direction field (x and y components
/// times coverage, the two layers of one tile style) resampled under every
/// pixel, then against the ego's heading: max(0, -(direction . forward)),
/// clamped to 1; on AVX2 in one pass ([`crate::render::tiles::sample_view_against`]).
/// `net`: of the net direction (Channel::OncomingLanesNet).
fn oncoming_lanes(spec: &RasterSpec, frame: &EgoFrame, input: &BirdviewInput, style: TileStyle, net: bool, plane: &mut [f32]) {
    let against = against_heading(frame);
    let style = style.lane_direction(net);
    let Some(grid) = view_grid(spec, frame, style) else {
        // An ego no map reaches: the direction is 0 everywhere.
        plane.fill(against.apply(style.empty_value(), style.empty_value()));
        return;
    };
    DIRECTION.with(|xy| crate::render::tiles::sample_view_against(input.map, input.tiles, style, &grid, plane, &mut xy.borrow_mut(), against));
}

/// How a direction sample turns into the oncoming_lanes value against the
/// ego's heading: a sample s in [0, 1] is (DIRECTION_ZERO + 127 c) / 255
/// for the component c.
fn against_heading(frame: &EgoFrame) -> Against {
    let (scale, zero) = (255.0 / 127.0, DIRECTION_ZERO as f32 / 127.0);
    Against {
        fx: frame.forward.x as f32 * scale,
        fy: frame.forward.y as f32 * scale,
        offset: zero * (frame.forward.x + frame.forward.y) as f32,
    }
}

/// [`sample_static`] of the map's layers and [`oncoming_lanes`] into the
/// plane at `at`, in one pass ([`crate::render::tiles::sample_view_and_against`]):
/// the same values as the two, for less work.
fn static_and_oncoming(spec: &RasterSpec, frame: &EgoFrame, input: &BirdviewInput, style: TileStyle, out: &mut [f32], planes: [Option<usize>; 2], (net, at): (bool, usize)) {
    let Some(grid) = view_grid(spec, frame, style) else {
        sample_static(spec, frame, input.map, input.tiles, style, out, planes);
        let n = spec.plane_len();
        return oncoming_lanes(spec, frame, input, style, net, &mut out[at..at + n]);
    };
    let against = against_heading(frame);
    let styles = (style, style.lane_direction(net));
    DIRECTION.with(|xy| crate::render::tiles::sample_view_and_against(input.map, input.tiles, styles, &grid, out, (planes[0], planes[1]), at, &mut xy.borrow_mut(), against));
}

/// The grid of pixel centres of a view in `style`'s texels (None for an ego
/// at a position no map reaches, beyond 2^40 texels).
fn view_grid(spec: &RasterSpec, frame: &EgoFrame, style: TileStyle) -> Option<PixelGrid> {
    let mpp = spec.meters_per_pixel;
    // World position of pixel (0, 0)'s centre, and the steps along a row and down a column.
    let l0 = (frame.ego_col - 0.5) * mpp;
    let f0 = (frame.ego_row - 0.5) * mpp;
    let start = frame.center + frame.forward * f0 + frame.left * l0;
    PixelGrid::new(style, start, frame.left * -mpp, frame.forward * -mpp, spec.width as usize, spec.height as usize)
}

/// Resamples the map tiles of `style` under every pixel centre: their low
/// layer into plane `planes[0]`, their high layer into `planes[1]`.
fn sample_static(spec: &RasterSpec, frame: &EgoFrame, map: &Map, tiles: &TileCache, style: TileStyle, out: &mut [f32], planes: [Option<usize>; 2]) {
    match view_grid(spec, frame, style) {
        Some(grid) => crate::render::tiles::sample_view(map, tiles, style, &grid, out, planes[0], planes[1]),
        None => crate::render::tiles::empty_planes(out, planes, spec.plane_len(), style),
    }
}

/// The most other agents one view draws: the training data never shows more
/// (a segment holds at most 64 agents within 50 m of its ego, the ego
/// included). A view with more in it (cars overlapping by the hundred, as
/// in a benchmark crowd) draws the nearest MAX_DRAWN_AGENTS; every other
/// view is drawn exactly as without the cap.
pub const MAX_DRAWN_AGENTS: usize = 64;

/// None when `others` are too few to need the cap (draw those in view);
/// else the indices, ascending, of those in view, or of the
/// MAX_DRAWN_AGENTS in view nearest to `ego` when there are more. Ties in
/// distance are broken by the boxes themselves (centre, heading, size), not
/// by their place in `others`, so the same boxes are drawn whatever order
/// they come in (a batch gathers them from a grid, a single view by id);
/// boxes equal in all of that draw the same pixels.
fn nearest_in_view(ego: Vec2, others: &[AgentShape], in_view: &dyn Fn(&AgentShape) -> bool) -> Option<Vec<usize>> {
    if others.len() <= MAX_DRAWN_AGENTS {
        return None;
    }
    let mut seen: Vec<(f64, usize)> = others
        .iter()
        .enumerate()
        .filter(|(_, o)| in_view(o))
        .map(|(i, o)| {
            let d = o.center - ego;
            (d.x * d.x + d.y * d.y, i)
        })
        .collect();
    if seen.len() > MAX_DRAWN_AGENTS {
        let key = |i: usize| {
            let o = &others[i];
            [o.center.x, o.center.y, o.heading, o.length, o.width]
        };
        let order = |a: &(f64, usize), b: &(f64, usize)| {
            let by_box = key(a.1).iter().zip(key(b.1)).map(|(p, q)| p.total_cmp(&q)).find(|o| o.is_ne());
            a.0.total_cmp(&b.0).then(by_box.unwrap_or(std::cmp::Ordering::Equal))
        };
        seen.select_nth_unstable_by(MAX_DRAWN_AGENTS - 1, order);
        seen.truncate(MAX_DRAWN_AGENTS);
    }
    let mut keep: Vec<usize> = seen.iter().map(|p| p.1).collect();
    keep.sort_unstable();
    Some(keep)
}
