//! The ego-centric, ego-rotated birdview: what the model sees.

use crate::geometry::{Aabb, OrientedBox, Vec2};
use crate::map::{LightState, Map};
use crate::render::coverage::Plane;
use crate::render::spec::{Channel, RasterSpec};
use crate::render::tiles::{TileCache, TileStyle, TileWindow};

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
}

fn front_part(b: &OrientedBox) -> [Vec2; 4] {
    let c = b.corners(); // front-right, front-left, rear-left, rear-right
    let t = FRONT_FRACTION;
    [c[0], c[1], c[1] + (c[2] - c[1]) * t, c[0] + (c[3] - c[0]) * t]
}

/// Renders one birdview into `out` (channels x height x width floats in
/// [0, 1], channel order as in `spec`). `out.len()` must be `spec.len()`.
pub fn render_birdview(spec: &RasterSpec, input: &BirdviewInput, out: &mut [f32]) {
    assert_eq!(out.len(), spec.len(), "birdview buffer size");
    let frame = EgoFrame::new(spec, &input.ego);
    let radius = spec.view_radius();
    let view = Aabb { min: input.ego.center, max: input.ego.center }.expanded(radius);
    let (w, h) = (spec.width as usize, spec.height as usize);
    let plane_len = w * h;

    let mut static_planes: [Option<usize>; 2] = [None, None];
    for (k, ch) in spec.channels.iter().enumerate() {
        let base = k * plane_len;
        let data = &mut out[base..base + plane_len];
        if !matches!(ch, Channel::DrivableArea | Channel::LaneBoundaries) {
            data.iter_mut().for_each(|v| *v = 0.0);
        }
        let mut plane = Plane { data, width: w, height: h };
        match ch {
            Channel::DrivableArea => static_planes[0] = Some(base),
            Channel::LaneBoundaries => static_planes[1] = Some(base),
            Channel::Ego => plane.fill_convex(&frame.quad(input.ego.corners()), 1.0),
            Channel::OtherAgents => {
                for o in input.others.iter().filter(|o| (o.center - input.ego.center).norm() < radius + o.length) {
                    plane.fill_convex(&frame.quad(o.corners()), 1.0);
                }
            }
            Channel::AgentFronts => {
                plane.fill_convex(&frame.quad(front_part(&input.ego)), 1.0);
                for o in input.others.iter().filter(|o| (o.center - input.ego.center).norm() < radius + o.length) {
                    plane.fill_convex(&frame.quad(front_part(o)), 1.0);
                }
            }
            Channel::Waypoint => {
                if let Some(wp) = input.waypoint {
                    let (cx, cy) = frame.to_px(wp);
                    plane.fill_disc(cx, cy, input.waypoint_radius * frame.inv_mpp, 1.0);
                }
            }
            Channel::LightRed | Channel::LightYellow | Channel::LightGreen => {
                let want = match ch {
                    Channel::LightRed => LightState::Red,
                    Channel::LightYellow => LightState::Yellow,
                    _ => LightState::Green,
                };
                for s in input.map.stop_lines_near(&view) {
                    if input.light_states.get(s.light).copied().unwrap_or_default() != want {
                        continue;
                    }
                    let along = (s.b - s.a).normalized();
                    let across = along.perp() * (STOP_LINE_THICKNESS_M * 0.5);
                    plane.fill_convex(&frame.quad([s.a - across, s.b - across, s.b + across, s.a + across]), 1.0);
                }
            }
        }
    }
    if static_planes.iter().any(|p| p.is_some()) {
        sample_static(spec, &frame, input.map, input.tiles, &view, out, static_planes);
    }
}

/// Resamples the map tiles under every pixel centre.
fn sample_static(spec: &RasterSpec, frame: &EgoFrame, map: &Map, tiles: &TileCache, view: &Aabb, out: &mut [f32], planes: [Option<usize>; 2]) {
    let style = TileStyle::for_birdview(spec.meters_per_pixel);
    let Some(window) = TileWindow::new(map, tiles, style, view) else {
        // Nothing of the map in view: the static planes are empty.
        for b in planes.iter().flatten() {
            out[*b..*b + spec.plane_len()].iter_mut().for_each(|v| *v = 0.0);
        }
        return;
    };
    let mpp = spec.meters_per_pixel;
    let (w, h) = (spec.width as usize, spec.height as usize);
    // World position of pixel (0, 0)'s centre, and the steps along a row and down a column.
    let l0 = (frame.ego_col - 0.5) * mpp;
    let f0 = (frame.ego_row - 0.5) * mpp;
    let start = frame.center + frame.forward * f0 + frame.left * l0;
    let step_col = frame.left * -mpp;
    let step_row = frame.forward * -mpp;
    for row in 0..h {
        let at = |plane: Option<usize>| plane.map(|b| b + row * w);
        window.sample_row(start + step_row * row as f64, step_col, out, at(planes[0]), at(planes[1]), w);
    }
}
