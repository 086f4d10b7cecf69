//! The canonical map: what the renderer draws and the infraction checks read,
//! and the lanes hosts place and route traffic on. Every loader (Lanelet2,
//! SUMO, our JSON, geometry from C) produces [`MapParts`]; [`Map::new`]
//! validates them and builds the spatial indices. Geometry from C has no
//! lanes: the lane queries then find none.
//!
//! Frame: metres, x east, y north (right-handed). Loaders of left-handed
//! sources mirror y when asked (see [`LoadOptions::left_handed`]).

pub mod json;
pub mod lanelet2;
pub mod lanes;
pub mod light_programs;
pub mod projection;
pub mod route;
pub mod spawn;
pub mod sumo;
pub mod torchdrivesim;

pub(crate) mod index;
mod interior;
mod lane_index;
mod lanelet2_lanes;
mod load_util;
mod sumo_lanes;

use crate::error::{Error, Result};
use crate::geometry::{distance_to_polygon_boundary, distance_to_segment, point_in_polygon, Aabb, OrientedBox, Vec2};
pub use index::GridIndex;
pub use lanes::{Lane, LanePosition};
use interior::InteriorGrid;
use lanes::LaneGraph;

/// How a lane boundary is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BoundaryKind {
    /// A line that must not be crossed (solid paint).
    Solid,
    /// A line that may be crossed (dashed paint).
    Dashed,
    /// The edge of the road (curb, road border).
    RoadEdge,
    /// A boundary with no paint; kept for topology, not drawn.
    Virtual,
}

/// A lane boundary polyline.
#[derive(Debug, Clone, PartialEq)]
pub struct LaneBoundary {
    pub points: Vec<Vec2>,
    pub kind: BoundaryKind,
}

/// State of one traffic light (one controlled movement).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LightState {
    #[default]
    Off,
    Red,
    Yellow,
    Green,
}

/// A stop line governed by a traffic light. `direction` is the unit travel
/// direction through the line; only agents heading that way can run it.
#[derive(Debug, Clone, PartialEq)]
pub struct StopLine {
    pub a: Vec2,
    pub b: Vec2,
    pub direction: Vec2,
    /// Index into [`Map::light_ids`].
    pub light: usize,
}

/// A give-way line: where a lane enters a junction without the right of way
/// and no light governs it (SUMO connection states m, =, s, w: it yields to
/// the junction's priority roads, to the right, or stops; a Lanelet2
/// right_of_way element's yield lanelets). Drawn in the
/// birdview's yield_lines plane at `share`, the share of the lane's links
/// on that yield (1: whichever way a car goes on from the lane).
#[derive(Debug, Clone, PartialEq)]
pub struct YieldLine {
    pub a: Vec2,
    pub b: Vec2,
    /// Unit travel direction through the line.
    pub direction: Vec2,
    /// In (0, 1].
    pub share: f32,
}

/// One phase of a light program: how long, and every light's state in it.
#[derive(Debug, Clone, PartialEq)]
pub struct LightPhase {
    pub duration: f64,
    /// One state per light in [`LightProgram::lights`].
    pub states: Vec<LightState>,
}

/// A cyclic fixed-time program for a group of lights (a SUMO tlLogic, a
/// CARLA controller).
#[derive(Debug, Clone, PartialEq)]
pub struct LightProgram {
    pub name: String,
    /// Indices into [`Map::light_ids`].
    pub lights: Vec<usize>,
    pub phases: Vec<LightPhase>,
    /// Time into the cycle at scene time 0, seconds.
    pub offset: f64,
}

impl LightProgram {
    fn cycle(&self) -> f64 {
        self.phases.iter().map(|p| p.duration).sum()
    }
    /// The phase running at scene time `t`.
    pub fn phase_at(&self, t: f64) -> &LightPhase {
        let cycle = self.cycle();
        let mut u = (t + self.offset).rem_euclid(cycle);
        for p in &self.phases {
            if u < p.duration {
                return p;
            }
            u -= p.duration;
        }
        self.phases.last().expect("validated: programs have phases")
    }
}

/// What a loader produces; validated by [`Map::new`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MapParts {
    /// Polygons whose union is the drivable area (lanes, junctions).
    pub drivable: Vec<Vec<Vec2>>,
    pub boundaries: Vec<LaneBoundary>,
    pub light_ids: Vec<String>,
    pub stop_lines: Vec<StopLine>,
    pub programs: Vec<LightProgram>,
    /// Lanes to drive along (may be empty: geometry from a host has none).
    pub lanes: Vec<Lane>,
    /// Give-way lines (SUMO nets' minor links, Lanelet2's right_of_way
    /// elements, JSON maps' yield_lines).
    pub yield_lines: Vec<YieldLine>,
}

/// Options every loader takes.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LoadOptions {
    /// The source uses a left-handed frame (CARLA: y points south); mirror y
    /// so that the map is right-handed. Hosts then mirror their own states
    /// the same way: y -> -y, heading -> -heading.
    pub left_handed: bool,
    /// Lanelet2 only: the projection origin (latitude, longitude degrees) for
    /// nodes that carry lat/lon, as lanelet2's `UtmProjector(Origin(lat, lon))`.
    pub origin_lat: f64,
    pub origin_lon: f64,
    /// SUMO nets only: a junction's drivable area is its internal lanes
    /// (the lanes vehicles drive through it on), not its `shape` polygon;
    /// junctions without internal lanes keep their polygon. The polygon
    /// also covers the gores between the lanes, which Lanelet2 and
    /// OpenDRIVE maps leave off the road.
    pub junctions_from_lanes: bool,
}

/// A validated map with a spatial index; immutable and shareable across
/// threads and scenes (`Arc<Map>`).
#[derive(Debug)]
pub struct Map {
    /// Where it came from, for messages ("file.net.xml", "geometry").
    pub source: String,
    pub drivable: Vec<Vec<Vec2>>,
    pub boundaries: Vec<LaneBoundary>,
    pub light_ids: Vec<String>,
    pub stop_lines: Vec<StopLine>,
    pub programs: Vec<LightProgram>,
    /// Lanes; successor and neighbour indices point into this list.
    pub lanes: Vec<Lane>,
    pub yield_lines: Vec<YieldLine>,
    pub bounds: Aabb,
    lane_graph: LaneGraph,
    /// Per light, the indices of its stop lines.
    light_stop_lines: Vec<Vec<usize>>,
    drivable_index: GridIndex,
    /// Cells wholly inside a drivable polygon: the fast path of is_drivable.
    interior: InteriorGrid,
    /// Each drivable polygon's bounding box, widened by [`BOX_SLACK`].
    drivable_boxes: Vec<Aabb>,
    boundary_index: GridIndex,
    stop_line_index: GridIndex,
    yield_line_index: GridIndex,
    /// Lane centre lines cut into pieces of at most CENTRE_CHUNK segments
    /// (lane, first point, last point; a piece shares its last point with
    /// the next), and their index: a tile draws the pieces near it, so no
    /// single long lane makes every tile it crosses slow.
    centre_chunks: Vec<(u32, u32, u32)>,
    centre_index: GridIndex,
}

/// Segments per indexed piece of a lane's centre line.
const CENTRE_CHUNK: usize = 64;

/// Index cell size in metres: a few lanes wide, so a query touches few cells.
const INDEX_CELL: f64 = 16.0;
/// Bounding boxes are widened by this (metres) before they are used to skip
/// exact tests, so that rounding in those tests can never matter: far more
/// than an ulp of any coordinate within [`MAX_EXTENT`].
const BOX_SLACK: f64 = 1e-6;
/// The largest map extent accepted, metres (guards against garbage coordinates
/// that would make the index or the tiles explode).
pub const MAX_EXTENT: f64 = 200_000.0;
/// Lane boundaries with more points are split on load, and the SUMO loader
/// makes a lane's drivable polygon per piece of its shape (issue 15: one
/// lane of 1,000,000 points made every tile and check it touched slow).
///
/// Why so many: a seam changes a few pixels of the tiles it crosses (two
/// anti-aliased strokes or fills meeting is not one; on carla_Town11, with
/// 1024, 233 of 13 M lane-boundary values moved by up to 0.24), and the
/// trained model has seen the unsplit maps. No map of the training data
/// has an item above 4,209 points, so all of them render exactly as
/// before; only pathological inputs are split.
pub const MAX_ITEM_POINTS: usize = 8192;
/// A split boundary's pieces begin at multiples of this arc length (metres)
/// from its start, so that dashes (3 m paint, 3 m gap: render::tiles) run on
/// across pieces.
pub const DASH_PERIOD_M: f64 = 6.0;

/// Splits `b` into pieces of about [`MAX_ITEM_POINTS`] points (a dashed one
/// a little more: up to the next multiple of [`DASH_PERIOD_M`]). Pieces meet
/// at a point inserted on a segment, so no piece ends at a bend: the pieces
/// stroke like the whole line. Short boundaries are kept whole.
pub(crate) fn split_boundary(b: LaneBoundary, out: &mut Vec<LaneBoundary>) {
    if b.points.len() <= MAX_ITEM_POINTS {
        out.push(b);
        return;
    }
    let period = if b.kind == BoundaryKind::Dashed { DASH_PERIOD_M } else { 0.0 };
    let mut piece = vec![b.points[0]];
    let mut s = 0.0; // arc length at the piece's last point
    for &q in &b.points[1..] {
        let mut a = *piece.last().expect("a piece has a point");
        let mut len = (q - a).norm();
        if piece.len() >= MAX_ITEM_POINTS - 1 && len > 0.0 {
            // Cut within this segment: at its middle, or (dashed) at the
            // next multiple of the period it holds.
            let at = if period > 0.0 {
                let m = ((s / period).floor() + 1.0) * period;
                // A multiple on the segment's end point (lines sampled at a
                // divisor of the period) cuts there.
                (m <= s + len + 1e-9).then_some((m - s).min(len))
            } else {
                Some(len * 0.5)
            };
            if let Some(t) = at.filter(|t| *t > 0.0) {
                let c = if t < len { a + (q - a) * (t / len) } else { q };
                piece.push(c);
                out.push(LaneBoundary { points: std::mem::replace(&mut piece, vec![c]), kind: b.kind });
                s += t;
                if c == q {
                    continue;
                }
                a = c;
                len = (q - a).norm();
            }
        }
        piece.push(q);
        s += len;
    }
    if piece.len() >= 2 {
        out.push(LaneBoundary { points: piece, kind: b.kind });
    }
}

/// Pieces of a polyline of at most `max` points (`max` >= 3) in which each
/// piece repeats the last segment of the one before: strips drawn along the
/// pieces (each with its own end mitres) cover what the strip along the
/// whole line covers, joins included.
pub(crate) fn overlapping_pieces(line: &[Vec2], max: usize) -> Vec<&[Vec2]> {
    let max = max.max(3);
    if line.len() <= max {
        return vec![line];
    }
    let mut out = Vec::new();
    let mut start = 0;
    loop {
        let end = (start + max).min(line.len());
        out.push(&line[start..end]);
        if end == line.len() {
            return out;
        }
        start = end - 2;
    }
}

impl Map {
    /// Validates the parts and builds the indices. `source` names the origin
    /// in error messages.
    pub fn new(mut parts: MapParts, source: &str, opts: &LoadOptions) -> Result<Map> {
        let err = |msg: String| Error::map_format(format!("{source}: {msg}"));
        if opts.left_handed {
            mirror_y(&mut parts);
        }
        parts.drivable.retain(|p| p.len() >= 3);
        for (i, poly) in parts.drivable.iter().enumerate() {
            if poly.iter().any(|p| !p.is_finite()) {
                return Err(err(format!("drivable polygon {i} has a non-finite coordinate")));
            }
        }
        for (i, b) in parts.boundaries.iter().enumerate() {
            if b.points.iter().any(|p| !p.is_finite()) {
                return Err(err(format!("lane boundary {i} has a non-finite coordinate")));
            }
        }
        parts.boundaries.retain(|b| b.points.len() >= 2);
        if parts.boundaries.iter().any(|b| b.points.len() > MAX_ITEM_POINTS) {
            let mut split = Vec::with_capacity(parts.boundaries.len());
            for b in std::mem::take(&mut parts.boundaries) {
                split_boundary(b, &mut split);
            }
            parts.boundaries = split;
        }
        for (i, s) in parts.stop_lines.iter().enumerate() {
            if !(s.a.is_finite() && s.b.is_finite() && s.direction.is_finite()) {
                return Err(err(format!("stop line {i} has a non-finite coordinate")));
            }
            if s.light >= parts.light_ids.len() {
                return Err(err(format!("stop line {i} refers to light {} of {}", s.light, parts.light_ids.len())));
            }
        }
        for (i, y) in parts.yield_lines.iter().enumerate() {
            if !(y.a.is_finite() && y.b.is_finite() && y.direction.is_finite()) {
                return Err(err(format!("yield line {i} has a non-finite coordinate")));
            }
            if !(y.share > 0.0 && y.share <= 1.0) {
                return Err(err(format!("yield line {i} has share {}, not in (0, 1]", y.share)));
            }
        }
        let mut seen = std::collections::HashSet::new();
        for id in &parts.light_ids {
            if !seen.insert(id.as_str()) {
                return Err(err(format!("light id '{id}' appears twice")));
            }
        }
        for prog in &parts.programs {
            if prog.phases.is_empty() {
                return Err(err(format!("light program '{}' has no phases", prog.name)));
            }
            if !prog.offset.is_finite() {
                return Err(err(format!("light program '{}' has a non-finite offset", prog.name)));
            }
            for (k, ph) in prog.phases.iter().enumerate() {
                if !(ph.duration.is_finite() && ph.duration > 0.0) {
                    return Err(err(format!("light program '{}' phase {k} has duration {}", prog.name, ph.duration)));
                }
                if ph.states.len() != prog.lights.len() {
                    return Err(err(format!(
                        "light program '{}' phase {k} has {} states for {} lights",
                        prog.name,
                        ph.states.len(),
                        prog.lights.len()
                    )));
                }
            }
            if let Some(l) = prog.lights.iter().find(|&&l| l >= parts.light_ids.len()) {
                return Err(err(format!("light program '{}' refers to light {l} of {}", prog.name, parts.light_ids.len())));
            }
        }
        if parts.drivable.is_empty() {
            return Err(err("no drivable area (no lane or junction polygon with 3 or more points)".into()));
        }
        let lane_graph = LaneGraph::build(&mut parts.lanes).map_err(err)?;
        let mut bounds = Aabb::EMPTY;
        for p in parts.drivable.iter().flatten() {
            bounds.include(*p);
        }
        for p in parts.boundaries.iter().flat_map(|b| b.points.iter()) {
            bounds.include(*p);
        }
        // Stop lines too: one far away would make the stop-line index huge.
        for s in &parts.stop_lines {
            bounds.include(s.a);
            bounds.include(s.b);
        }
        for y in &parts.yield_lines {
            bounds.include(y.a);
            bounds.include(y.b);
        }
        for p in parts.lanes.iter().flat_map(|l| l.centre.iter()) {
            bounds.include(*p);
        }
        let extent = (bounds.max.x - bounds.min.x).max(bounds.max.y - bounds.min.y);
        if extent > MAX_EXTENT {
            return Err(err(format!("map spans {extent:.0} m, more than the {MAX_EXTENT:.0} m supported")));
        }
        let drivable_index = GridIndex::build(INDEX_CELL, parts.drivable.iter().map(|p| Aabb::of_points(p)));
        let interior = InteriorGrid::build(&parts.drivable, &bounds);
        let drivable_boxes = parts.drivable.iter().map(|p| Aabb::of_points(p).expanded(BOX_SLACK)).collect();
        let boundary_index = GridIndex::build(INDEX_CELL, parts.boundaries.iter().map(|b| Aabb::of_points(&b.points)));
        let stop_line_index = GridIndex::build(INDEX_CELL, parts.stop_lines.iter().map(|s| Aabb::of_points(&[s.a, s.b])));
        let yield_line_index = GridIndex::build(INDEX_CELL, parts.yield_lines.iter().map(|y| Aabb::of_points(&[y.a, y.b])));
        let mut centre_chunks = Vec::new();
        for (l, lane) in parts.lanes.iter().enumerate() {
            let last = lane.centre.len().saturating_sub(1);
            let mut a = 0;
            while a < last {
                let b = (a + CENTRE_CHUNK).min(last);
                centre_chunks.push((l as u32, a as u32, b as u32));
                a = b;
            }
        }
        let centre_index = GridIndex::build(
            INDEX_CELL,
            centre_chunks.iter().map(|&(l, a, b)| Aabb::of_points(&parts.lanes[l as usize].centre[a as usize..=b as usize])),
        );
        let mut light_stop_lines = vec![Vec::new(); parts.light_ids.len()];
        for (i, s) in parts.stop_lines.iter().enumerate() {
            light_stop_lines[s.light].push(i);
        }
        Ok(Map {
            source: source.to_string(),
            drivable: parts.drivable,
            boundaries: parts.boundaries,
            light_ids: parts.light_ids,
            stop_lines: parts.stop_lines,
            programs: parts.programs,
            lanes: parts.lanes,
            yield_lines: parts.yield_lines,
            bounds,
            lane_graph,
            light_stop_lines,
            drivable_index,
            interior,
            drivable_boxes,
            boundary_index,
            stop_line_index,
            yield_line_index,
            centre_chunks,
            centre_index,
        })
    }

    /// Index of a light id, if the map has it.
    pub fn light_index(&self, id: &str) -> Option<usize> {
        self.light_ids.iter().position(|l| l == id)
    }

    /// Whether a point lies inside the drivable area.
    pub fn is_drivable(&self, p: Vec2) -> bool {
        if self.interior.covers(p) {
            return true;
        }
        self.drivable_index
            .query_point(p)
            .any(|i| self.drivable_boxes[i].contains(p) && point_in_polygon(p, &self.drivable[i]))
    }

    /// Distance from p to the drivable area (0 inside), searched up to
    /// `max_search` metres; returns `max_search` when nothing is that close.
    pub fn distance_to_drivable(&self, p: Vec2, max_search: f64) -> f64 {
        // Most queried points are on the road: one grid cell answers that.
        if self.is_drivable(p) {
            return 0.0;
        }
        let area = Aabb { min: p, max: p }.expanded(max_search);
        let mut best = max_search;
        for i in self.drivable_index.query(&area) {
            best = best.min(distance_to_polygon_boundary(p, &self.drivable[i]));
        }
        best
    }

    /// Whether an agent's box lies outside the drivable area by more than
    /// `tolerance` metres: true when any corner or edge midpoint is farther
    /// than `tolerance` from drivable ground.
    pub fn is_off_road(&self, b: &OrientedBox, tolerance: f64) -> bool {
        let c = b.corners();
        let samples = [c[0], c[1], c[2], c[3], (c[0] + c[1]) * 0.5, (c[1] + c[2]) * 0.5, (c[2] + c[3]) * 0.5, (c[3] + c[0]) * 0.5];
        samples.iter().any(|p| self.is_point_off_road(*p, tolerance))
    }

    /// Whether a point lies farther than `tolerance` metres from drivable
    /// ground: the test [`Map::is_off_road`] makes of each box sample.
    ///
    /// The same answer as `distance_to_drivable(p, tolerance + 1.0) >
    /// tolerance` (tests/lanes.rs checks it), found faster: it stops at the
    /// first polygon edge within `tolerance` and skips polygons and edges
    /// whose (widened) boxes are farther away.
    pub fn is_point_off_road(&self, p: Vec2, tolerance: f64) -> bool {
        if self.is_drivable(p) {
            return false;
        }
        let reach = tolerance + BOX_SLACK;
        let area = Aabb { min: p, max: p }.expanded(reach);
        let near_edge = self.drivable_index.for_each_near(&area, |i| {
            let poly = &self.drivable[i];
            if !self.drivable_boxes[i].intersects(&area) {
                return false;
            }
            let n = poly.len();
            (0..n).any(|k| {
                let (a, b) = (poly[k], poly[(k + 1) % n]);
                let edge_box = Aabb { min: Vec2::new(a.x.min(b.x), a.y.min(b.y)), max: Vec2::new(a.x.max(b.x), a.y.max(b.y)) };
                edge_box.intersects(&area) && distance_to_segment(p, a, b) <= tolerance
            })
        });
        !near_edge
    }

    /// The lane whose centre line is nearest to `p`, among the lanes whose
    /// direction there differs from `heading` by at most
    /// `max_heading_difference` radians (pi or more: any direction). Lanes
    /// within 1 cm of equally near count as equally near; the smaller heading
    /// difference wins then (where a junction's lanes start together). None
    /// when the map has no such lane.
    pub fn nearest_lane(&self, p: Vec2, heading: f64, max_heading_difference: f64) -> Option<LanePosition> {
        self.lane_graph.grid.nearest(p, heading, max_heading_difference)
    }

    /// A lane's centre-line length, metres (0 for an index out of range).
    pub fn lane_length(&self, lane: usize) -> f64 {
        self.lane_graph.length(lane)
    }

    /// The lanes whose successors include `lane`.
    pub fn lane_predecessors(&self, lane: usize) -> &[usize] {
        self.lane_graph.predecessors(lane)
    }

    /// The index of the lane with this source id.
    pub fn lane_index(&self, id: &str) -> Option<usize> {
        self.lane_graph.index_of(id)
    }

    /// The centre-line point at arc length `s` (clamped to the lane) and the
    /// lane's direction there, radians. None for an index out of range.
    pub fn lane_pose_at(&self, lane: usize, s: f64) -> Option<(Vec2, f64)> {
        let l = self.lanes.get(lane)?;
        Some(self.lane_graph.pose_at(l, lane, s))
    }

    /// The stop lines of light `light` (an index into [`Map::light_ids`]).
    pub fn light_stop_lines(&self, light: usize) -> impl Iterator<Item = &StopLine> + '_ {
        self.light_stop_lines.get(light).into_iter().flatten().map(move |&i| &self.stop_lines[i])
    }

    /// A light's position: the mean of its stop lines' middle points. None
    /// for a light without stop lines (or an index out of range).
    pub fn light_position(&self, light: usize) -> Option<Vec2> {
        let mids: Vec<Vec2> = self.light_stop_lines(light).map(|s| (s.a + s.b) * 0.5).collect();
        let n = mids.len();
        (n > 0).then(|| mids.into_iter().fold(Vec2::default(), |acc, p| acc + p) * (1.0 / n as f64))
    }

    /// Polygons of the drivable area that may touch `area`.
    pub fn drivable_near<'a>(&'a self, area: &Aabb) -> impl Iterator<Item = &'a [Vec2]> + 'a {
        self.drivable_index.query(area).map(move |i| self.drivable[i].as_slice())
    }

    /// Lane boundaries that may touch `area`.
    pub fn boundaries_near<'a>(&'a self, area: &Aabb) -> impl Iterator<Item = &'a LaneBoundary> + 'a {
        self.boundary_index.query(area).map(move |i| &self.boundaries[i])
    }

    /// Pieces of lane centre lines (polylines of 2 or more points, in the
    /// travel direction) that may touch `area`.
    pub fn lane_centres_near<'a>(&'a self, area: &Aabb) -> impl Iterator<Item = &'a [Vec2]> + 'a {
        self.centre_index.query(area).map(move |i| {
            let (l, a, b) = self.centre_chunks[i];
            &self.lanes[l as usize].centre[a as usize..=b as usize]
        })
    }

    /// As [`Map::lane_centres_near`], each piece with its lane's width
    /// (metres): the pieces whose centre line may touch `area` (a caller
    /// that draws lanes as wide as they are widens `area` by half the
    /// widest lane first).
    pub fn lane_pieces_near<'a>(&'a self, area: &Aabb) -> impl Iterator<Item = (f64, &'a [Vec2])> + 'a {
        self.centre_index.query(area).map(move |i| {
            let (l, a, b) = self.centre_chunks[i];
            let lane = &self.lanes[l as usize];
            (lane.width, &lane.centre[a as usize..=b as usize])
        })
    }

    /// Stop lines that may touch `area`, with their indices.
    pub fn stop_lines_near_indexed<'a>(&'a self, area: &Aabb) -> impl Iterator<Item = (usize, &'a StopLine)> + 'a {
        self.stop_line_index.query(area).map(move |i| (i, &self.stop_lines[i]))
    }

    /// Stop lines that may touch `area`.
    pub fn stop_lines_near<'a>(&'a self, area: &Aabb) -> impl Iterator<Item = &'a StopLine> + 'a {
        self.stop_line_index.query(area).map(move |i| &self.stop_lines[i])
    }

    /// Give-way lines that may touch `area`.
    pub fn yield_lines_near<'a>(&'a self, area: &Aabb) -> impl Iterator<Item = &'a YieldLine> + 'a {
        self.yield_line_index.query(area).map(move |i| &self.yield_lines[i])
    }
}

fn mirror_y(parts: &mut MapParts) {
    let m = |p: &mut Vec2| p.y = -p.y;
    parts.drivable.iter_mut().flatten().for_each(m);
    parts.boundaries.iter_mut().flat_map(|b| b.points.iter_mut()).for_each(m);
    for s in &mut parts.stop_lines {
        m(&mut s.a);
        m(&mut s.b);
        m(&mut s.direction);
    }
    for y in &mut parts.yield_lines {
        m(&mut y.a);
        m(&mut y.b);
        m(&mut y.direction);
    }
    // A mirror turns left of travel into right (loaders judge sides in the
    // source's frame).
    for lane in &mut parts.lanes {
        lane.centre.iter_mut().for_each(m);
        std::mem::swap(&mut lane.left, &mut lane.right);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn arc(points: &[Vec2]) -> f64 {
        points.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
    }

    #[test]
    fn long_boundaries_split_on_segments_and_dash_periods() {
        // A wiggly line of 5 x MAX_ITEM_POINTS points (0.37 m apart on average).
        let pts: Vec<Vec2> = (0..5 * MAX_ITEM_POINTS).map(|i| Vec2::new(i as f64 * 0.37, (i as f64 * 0.05).sin() * 3.0)).collect();
        for kind in [BoundaryKind::Solid, BoundaryKind::Dashed] {
            let mut out = Vec::new();
            split_boundary(LaneBoundary { points: pts.clone(), kind }, &mut out);
            assert!(out.len() >= 5, "{}", out.len());
            let mut s = 0.0;
            for (k, piece) in out.iter().enumerate() {
                assert!(piece.points.len() <= MAX_ITEM_POINTS + 20, "{}", piece.points.len());
                assert_eq!(piece.kind, kind);
                if k > 0 {
                    // Each piece starts where the one before ended ...
                    assert_eq!(piece.points[0], *out[k - 1].points.last().unwrap());
                    // ... dashed ones at a whole number of dash periods.
                    if kind == BoundaryKind::Dashed {
                        let periods = s / DASH_PERIOD_M;
                        assert!((periods - periods.round()).abs() < 1e-6, "piece {k} starts at {s} m");
                    }
                }
                s += arc(&piece.points);
            }
            assert!((s - arc(&pts)).abs() < 1e-6, "same length");
            // Every original point is in a piece, in order.
            let joined: Vec<Vec2> = out.iter().flat_map(|p| p.points.iter().copied()).collect();
            let mut it = joined.iter();
            assert!(pts.iter().all(|p| it.any(|q| q == p)));
        }
        let mut out = Vec::new();
        split_boundary(LaneBoundary { points: pts[..MAX_ITEM_POINTS].to_vec(), kind: BoundaryKind::Solid }, &mut out);
        assert_eq!(out.len(), 1, "short lines stay whole");
        let fine: Vec<Vec2> = (0..200_000).map(|i| Vec2::new(2000.0 * i as f64 / 199_999.0, 1.6)).collect();
        let mut out = Vec::new();
        split_boundary(LaneBoundary { points: fine, kind: BoundaryKind::Dashed }, &mut out);
        let most = out.iter().map(|p| p.points.len()).max().unwrap();
        assert!(most <= MAX_ITEM_POINTS + 601, "{most} {}", out.len());
    }

    #[test]
    fn overlapping_pieces_share_a_segment() {
        let line: Vec<Vec2> = (0..2500).map(|i| Vec2::new(i as f64, 0.0)).collect();
        let pieces = overlapping_pieces(&line, 1024);
        assert_eq!(pieces.len(), 3);
        for w in pieces.windows(2) {
            let (a, b) = (w[0], w[1]);
            assert_eq!(&a[a.len() - 2..], &b[..2]);
        }
        assert_eq!(pieces[0][0], line[0]);
        assert_eq!(*pieces[2].last().unwrap(), line[2499]);
        assert!(pieces.iter().all(|p| p.len() <= 1024));
        assert_eq!(overlapping_pieces(&line[..10], 1024).len(), 1);
    }

    fn square(x0: f64, y0: f64, s: f64) -> Vec<Vec2> {
        vec![Vec2::new(x0, y0), Vec2::new(x0 + s, y0), Vec2::new(x0 + s, y0 + s), Vec2::new(x0, y0 + s)]
    }

    #[test]
    fn drivable_queries() {
        let parts = MapParts { drivable: vec![square(0.0, 0.0, 20.0), square(20.0, 0.0, 20.0)], ..Default::default() };
        let map = Map::new(parts, "test", &LoadOptions::default()).unwrap();
        assert!(map.is_drivable(Vec2::new(25.0, 5.0)));
        assert!(!map.is_drivable(Vec2::new(45.0, 5.0)));
        assert!((map.distance_to_drivable(Vec2::new(43.0, 5.0), 10.0) - 3.0).abs() < 1e-9);
        let on = OrientedBox { center: Vec2::new(20.0, 10.0), heading: 0.0, length: 4.0, width: 2.0 };
        assert!(!map.is_off_road(&on, 0.5));
        let edge = OrientedBox { center: Vec2::new(39.0, 10.0), heading: 0.0, length: 4.0, width: 2.0 };
        assert!(map.is_off_road(&edge, 0.5)); // front 1 m beyond the edge
        let slight = OrientedBox { center: Vec2::new(38.3, 10.0), heading: 0.0, length: 4.0, width: 2.0 };
        assert!(!map.is_off_road(&slight, 0.5)); // 0.3 m beyond: within tolerance
    }

    #[test]
    fn rejects_bad_parts() {
        let opts = LoadOptions::default();
        assert!(Map::new(MapParts::default(), "empty", &opts).unwrap_err().message.contains("no drivable area"));
        let mut parts = MapParts { drivable: vec![square(0.0, 0.0, 1.0)], ..Default::default() };
        parts.drivable[0][1].x = f64::NAN;
        assert!(Map::new(parts, "nan", &opts).unwrap_err().message.starts_with("nan: drivable polygon 0"));
        let parts = MapParts {
            drivable: vec![square(0.0, 0.0, 1.0)],
            stop_lines: vec![StopLine { a: Vec2::default(), b: Vec2::new(1.0, 0.0), direction: Vec2::new(0.0, 1.0), light: 3 }],
            ..Default::default()
        };
        assert!(Map::new(parts, "sl", &opts).unwrap_err().message.contains("refers to light 3"));
    }

    #[test]
    fn programs_cycle() {
        let prog = LightProgram {
            name: "p".into(),
            lights: vec![0],
            phases: vec![
                LightPhase { duration: 10.0, states: vec![LightState::Green] },
                LightPhase { duration: 3.0, states: vec![LightState::Yellow] },
                LightPhase { duration: 7.0, states: vec![LightState::Red] },
            ],
            offset: 0.0,
        };
        assert_eq!(prog.phase_at(5.0).states[0], LightState::Green);
        assert_eq!(prog.phase_at(11.0).states[0], LightState::Yellow);
        assert_eq!(prog.phase_at(19.9).states[0], LightState::Red);
        assert_eq!(prog.phase_at(20.0).states[0], LightState::Green);
    }

    #[test]
    fn left_handed_mirrors_y() {
        let parts = MapParts { drivable: vec![square(0.0, 0.0, 10.0)], ..Default::default() };
        let map = Map::new(parts, "lh", &LoadOptions { left_handed: true, ..Default::default() }).unwrap();
        assert!(map.is_drivable(Vec2::new(5.0, -5.0)));
        assert!(!map.is_drivable(Vec2::new(5.0, 5.0)));
    }
}
