//! Colour top-down pictures of a scene, for people (debugging, demos, docs).

use tiny_skia::{Color, FillRule, Paint, PathBuilder, Pixmap, Stroke, StrokeDash, Transform};

use crate::error::{Error, ErrorKind, Result};
use crate::geometry::{OrientedBox, Vec2};
use crate::map::{BoundaryKind, LightState, Map};

/// A window of the world: centre, scale and image size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TopdownView {
    pub center: Vec2,
    pub meters_per_pixel: f64,
    pub width: u32,
    pub height: u32,
}

/// How an agent is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AgentStyle {
    /// Driven by the model.
    Model,
    /// Driven by the host.
    Host,
    /// Had an infraction at the last step.
    Infraction,
}

/// One agent in the picture.
pub struct TopdownAgent<'a> {
    pub shape: OrientedBox,
    pub style: AgentStyle,
    /// Its remaining waypoints; the first is the current one.
    pub waypoints: &'a [Vec2],
}

/// The largest picture side accepted, pixels.
pub const MAX_SIDE: u32 = 8192;

fn color(r: u8, g: u8, b: u8, a: u8) -> Paint<'static> {
    let mut p = Paint::default();
    p.set_color(Color::from_rgba8(r, g, b, a));
    p.anti_alias = true;
    p
}

/// Draws the map, stop lines, agents and waypoints into a new pixmap.
pub fn render_topdown(map: &Map, lights: &[LightState], agents: &[TopdownAgent], view: &TopdownView) -> Result<Pixmap> {
    if view.width == 0 || view.height == 0 || view.width > MAX_SIDE || view.height > MAX_SIDE {
        return Err(Error::invalid(format!("picture size {}x{} is outside 1..={MAX_SIDE}", view.width, view.height)));
    }
    if !(view.center.is_finite() && view.meters_per_pixel.is_finite() && view.meters_per_pixel > 0.0) {
        return Err(Error::invalid("view centre and meters_per_pixel must be finite, meters_per_pixel > 0"));
    }
    let mut pm = Pixmap::new(view.width, view.height).ok_or_else(|| Error::new(ErrorKind::InvalidArgument, "cannot allocate picture"))?;
    pm.fill(Color::from_rgba8(34, 40, 34, 255));
    let inv = 1.0 / view.meters_per_pixel;
    let (cx, cy) = (view.width as f64 * 0.5, view.height as f64 * 0.5);
    // North up: world y grows upwards, image rows grow downwards.
    let px = |p: Vec2| (((p.x - view.center.x) * inv + cx) as f32, (cy - (p.y - view.center.y) * inv) as f32);
    let half = Vec2::new(cx * view.meters_per_pixel, cy * view.meters_per_pixel);
    let area = crate::geometry::Aabb { min: view.center - half, max: view.center + half };
    let id = Transform::identity();

    let mut pb = PathBuilder::new();
    for poly in map.drivable_near(&area) {
        let p0 = px(poly[0]);
        pb.move_to(p0.0, p0.1);
        for p in &poly[1..] {
            let q = px(*p);
            pb.line_to(q.0, q.1);
        }
        pb.close();
    }
    if let Some(path) = pb.finish() {
        pm.fill_path(&path, &color(92, 92, 96, 255), FillRule::Winding, id, None);
    }
    let line_w = (0.2 * inv).max(1.0) as f32;
    for b in map.boundaries_near(&area) {
        let (paint, dash) = match b.kind {
            BoundaryKind::Virtual => continue,
            BoundaryKind::Dashed => (color(235, 235, 235, 255), StrokeDash::new(vec![(3.0 * inv) as f32, (3.0 * inv) as f32], 0.0)),
            BoundaryKind::Solid => (color(245, 245, 245, 255), None),
            BoundaryKind::RoadEdge => (color(250, 210, 60, 255), None),
        };
        let mut lb = PathBuilder::new();
        let p0 = px(b.points[0]);
        lb.move_to(p0.0, p0.1);
        for p in &b.points[1..] {
            let q = px(*p);
            lb.line_to(q.0, q.1);
        }
        if let Some(path) = lb.finish() {
            let stroke = Stroke { width: line_w, dash, ..Stroke::default() };
            pm.stroke_path(&path, &paint, &stroke, id, None);
        }
    }
    for s in map.stop_lines_near(&area) {
        let paint = match lights.get(s.light).copied().unwrap_or_default() {
            LightState::Red => color(230, 40, 40, 255),
            LightState::Yellow => color(240, 200, 30, 255),
            LightState::Green => color(40, 210, 70, 255),
            LightState::Off => continue,
        };
        let mut lb = PathBuilder::new();
        let (a, b) = (px(s.a), px(s.b));
        lb.move_to(a.0, a.1);
        lb.line_to(b.0, b.1);
        if let Some(path) = lb.finish() {
            let stroke = Stroke { width: (1.0 * inv).max(2.0) as f32, ..Stroke::default() };
            pm.stroke_path(&path, &paint, &stroke, id, None);
        }
    }
    for a in agents {
        for (k, w) in a.waypoints.iter().enumerate() {
            let (x, y) = px(*w);
            let paint = if k == 0 { color(255, 120, 230, 230) } else { color(255, 120, 230, 90) };
            if let Some(path) = PathBuilder::from_circle(x, y, (2.0 * inv).max(2.0) as f32) {
                pm.fill_path(&path, &paint, FillRule::Winding, id, None);
            }
        }
    }
    for a in agents {
        let body = match a.style {
            AgentStyle::Model => color(60, 140, 255, 255),
            AgentStyle::Host => color(190, 190, 190, 255),
            AgentStyle::Infraction => color(255, 60, 60, 255),
        };
        let c = a.shape.corners();
        fill_quad(&mut pm, c.map(px), &body);
        let t = super::birdview::FRONT_FRACTION;
        let front = [c[0], c[1], c[1] + (c[2] - c[1]) * t, c[0] + (c[3] - c[0]) * t];
        fill_quad(&mut pm, front.map(px), &color(20, 30, 60, 200));
    }
    Ok(pm)
}

fn fill_quad(pm: &mut Pixmap, q: [(f32, f32); 4], paint: &Paint) {
    let mut pb = PathBuilder::new();
    pb.move_to(q[0].0, q[0].1);
    for p in &q[1..] {
        pb.line_to(p.0, p.1);
    }
    pb.close();
    if let Some(path) = pb.finish() {
        pm.fill_path(&path, paint, FillRule::Winding, Transform::identity(), None);
    }
}

/// Straight (not premultiplied) RGBA8 rows of `stride` bytes.
pub fn copy_rgba(pm: &Pixmap, out: &mut [u8], stride: usize) {
    let w = pm.width() as usize;
    for (row, chunk) in pm.pixels().chunks(w).enumerate() {
        let dst = &mut out[row * stride..row * stride + w * 4];
        for (d, p) in dst.chunks_mut(4).zip(chunk) {
            let c = p.demultiply();
            d.copy_from_slice(&[c.red(), c.green(), c.blue(), c.alpha()]);
        }
    }
}
