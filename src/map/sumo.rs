//! SUMO road networks (`.net.xml`, as written by netconvert/netgenerate).
//!
//! - Coordinates are kept as they are in the file (network coordinates,
//!   already shifted by `<location netOffset>`); [`net_offset`] reads the
//!   offset for hosts that need geographic or original coordinates.
//! - Lanes: every `<lane shape width>` (default width 3.2 m) of every
//!   `<edge>`, internal ones (`function="internal"`) included, becomes a
//!   polygon: the centre line offset by +-width/2 with mitre joins (a mitre
//!   is at most 3 half-widths long). Left out: lanes of `crossing`,
//!   `walkingarea` and `connector` edges, and lanes that allow no road motor
//!   vehicle. A class is allowed by `allow` when listed there (or `all`), else
//!   by `disallow` when not listed there (nor `all`), else always; road motor
//!   vehicles are passenger, private, taxi, bus, coach, delivery, truck,
//!   trailer, emergency, authority, army, vip, hov, evehicle, motorcycle. So
//!   sidewalks (`allow="pedestrian"`), bike lanes and rail are left out, and
//!   bus lanes kept (they are road surface).
//! - Lanes to drive along (see `sumo_lanes`): every kept lane, internal
//!   ones included, with its shape as centre line, its width and `speed`
//!   (m/s) and the SUMO lane id; successors from the `<connection>`s (from
//!   lane to `via` lane, or to the to-lane without via), so a normal lane
//!   leads through the junction's internal lanes to the next normal lane;
//!   zero-length internal lanes are bridged; neighbours by index on the same
//!   normal edge.
//! - Junctions: the `shape` of every `<junction>` except `type="internal"`
//!   and `type="district"`, when it encloses an area. With
//!   `LoadOptions::junctions_from_lanes`, a junction whose `intLanes` hold a
//!   kept lane is left to those internal lanes (no polygon), like Lanelet2
//!   and OpenDRIVE maps, whose junctions are their lanes.
//! - Boundaries, normal edges only, over the edge's kept lanes by index: the
//!   outer border of the outermost lanes is RoadEdge, the border between two
//!   lanes with consecutive indices Dashed (a left-out lane in between makes
//!   both sides RoadEdge). `<net lefthand="true">` is honoured.
//! - Traffic lights: each `<connection tl linkIndex>` from a kept lane is the
//!   light `"{tl}:{linkIndex}"` (connections sharing tl and linkIndex share
//!   it), with a stop line across the end of the lane `{from}_{fromLane}`:
//!   perpendicular to its last segment, one lane width long, centred on its
//!   last point, direction along the last segment. Connections from
//!   left-out lanes (bike lanes, crossings) make no light.
//! - Give-way lines: a normal lane whose `<connection>`s without `tl` include
//!   some with `state` m (minor), = (right before left), s (stop) or w
//!   (all-way stop) gets a yield line where a light's stop line would be,
//!   valued by the share of its links that yield (a lane whose straight link
//!   is major and left turn minor: 0.5). Links from internal lanes (waiting
//!   points inside a junction) are not counted.
//! - Programs: the first `<tlLogic>` of each id (the first programID in the
//!   file). Its lights are `"{id}:{i}"` for every index i that is a light,
//!   in index order; state characters r, s -> Red; y, u -> Yellow; G, g ->
//!   Green; o, O -> Off. Actuated and delay-based programs run as fixed-time
//!   with their phases' `duration`. SUMO's `offset` delays the cycle (the
//!   first phase starts at time `offset`; checked with sumo 1.28), so our
//!   offset, the time into the cycle at time 0, is `-offset` modulo the cycle.

use std::collections::{HashMap, HashSet};
use std::path::Path;

use super::load_util::{format_error, parse_f64, parse_shape, parse_xml, read_map_file, required_attr};
use super::sumo_lanes::{EdgeLane, SumoLanes};
use super::{BoundaryKind, LaneBoundary, LightPhase, LightProgram, LightState, LoadOptions, Map, MapParts, StopLine, YieldLine};
use crate::error::Result;
use crate::geometry::Vec2;

/// Loads a SUMO `.net.xml` file.
pub fn load_file(path: &Path, opts: &LoadOptions) -> Result<Map> {
    let (text, source) = read_map_file(path)?;
    parse_str(&text, &source, opts)
}

/// Parses a SUMO network; `source` names it in error messages.
pub fn parse_str(text: &str, source: &str, opts: &LoadOptions) -> Result<Map> {
    let doc = parse_xml(text, source)?;
    let root = doc.root_element();
    if !root.has_tag_name("net") {
        return Err(format_error(source, format!("root element is <{}>, expected <net>", root.tag_name().name())));
    }
    let mut net = Net { source, parts: MapParts::default(), lanes: HashMap::new(), graph: SumoLanes::default(), side: 1.0,
                       junctions_from_lanes: opts.junctions_from_lanes };
    if root.attribute("lefthand") == Some("true") {
        net.side = -1.0;
    }
    let children = || root.children().filter(|c| c.is_element());
    for el in children().filter(|c| c.has_tag_name("edge")) {
        net.edge(el)?;
    }
    for el in children().filter(|c| c.has_tag_name("junction")) {
        net.junction(el)?;
    }
    let mut lights = Lights::default();
    let mut yields = Yields::default();
    for el in children().filter(|c| c.has_tag_name("connection")) {
        net.connection(el, &mut lights)?;
        net.link(el);
        yields.count(el);
    }
    net.yield_lines(&yields);
    let mut seen_programs = HashSet::new();
    for el in children().filter(|c| c.has_tag_name("tlLogic")) {
        let id = required_attr(el, "id", source, "a <tlLogic>")?;
        if seen_programs.insert(id) {
            net.program(el, id, &lights)?;
        }
    }
    net.parts.light_ids = lights.ids;
    net.parts.lanes = net.graph.finish();
    Map::new(net.parts, source, opts)
}

/// The `netOffset` of `<location>`: what netconvert added to the original
/// (projected) coordinates. None when absent or unreadable.
pub fn net_offset(text: &str) -> Option<Vec2> {
    super::load_util::check_xml_depth(text).ok()?;
    let doc = roxmltree::Document::parse(text).ok()?;
    let loc = doc.root_element().children().find(|c| c.has_tag_name("location"))?;
    let (x, y) = loc.attribute("netOffset")?.split_once(',')?;
    let p = Vec2::new(x.trim().parse().ok()?, y.trim().parse().ok()?);
    p.is_finite().then_some(p)
}

const DEFAULT_LANE_WIDTH: f64 = 3.2;
/// Longest mitre, in half-widths: sharper corners are clipped.
const MITRE_LIMIT: f64 = 3.0;
/// Vehicle classes whose lanes are road surface (see the module docs).
const ROAD_VEHICLES: [&str; 15] = [
    "passenger",
    "private",
    "taxi",
    "bus",
    "coach",
    "delivery",
    "truck",
    "trailer",
    "emergency",
    "authority",
    "army",
    "vip",
    "hov",
    "evehicle",
    "motorcycle",
];

/// What a connection needs of its incoming lane.
struct LaneEnd {
    end: Vec2,
    direction: Vec2,
    width: f64,
    kept: bool,
}

struct Net<'s> {
    source: &'s str,
    parts: MapParts,
    /// Every lane by id, kept or not, so that connections can be checked.
    lanes: HashMap<String, LaneEnd>,
    /// The lanes to drive along and how they connect.
    graph: SumoLanes,
    /// +1 for right-hand traffic (lane index grows leftwards), -1 for left-hand.
    side: f64,
    /// LoadOptions::junctions_from_lanes.
    junctions_from_lanes: bool,
}

/// Light ids in order of first appearance, and the stop lines made so far.
#[derive(Default)]
struct Lights {
    ids: Vec<String>,
    index: HashMap<String, usize>,
    stops: HashSet<(String, usize)>,
}

/// Per normal lane with links no light governs (first appearance first):
/// how many of them yield, of how many.
#[derive(Default)]
struct Yields {
    lanes: Vec<(String, u32, u32)>,
    index: HashMap<String, usize>,
}

impl Yields {
    /// Counts a `<connection>` from a normal lane without `tl`: its `state`
    /// m (minor), = (equal: right before left), s (stop) or w (all-way stop)
    /// yields; M (major) and the rest do not.
    fn count(&mut self, el: roxmltree::Node) {
        let (Some(from), Some(lane), Some(state)) = (el.attribute("from"), el.attribute("fromLane"), el.attribute("state")) else { return };
        if from.starts_with(':') || el.attribute("tl").is_some() {
            return;
        }
        let id = format!("{from}_{}", lane.trim());
        let k = *self.index.entry(id.clone()).or_insert_with(|| {
            self.lanes.push((id, 0, 0));
            self.lanes.len() - 1
        });
        let entry = &mut self.lanes[k];
        entry.1 += u32::from(matches!(state.trim(), "m" | "=" | "s" | "w"));
        entry.2 += 1;
    }
}

/// One parsed lane: its id, index within the edge, centre line (consecutive
/// duplicates removed), width and speed.
struct Lane {
    id: String,
    index: i64,
    shape: Vec<Vec2>,
    width: f64,
    speed: Option<f64>,
    /// For road vehicles on a road edge.
    road: bool,
    /// Road, and with an area (not zero-length).
    kept: bool,
}

impl Net<'_> {
    fn edge(&mut self, el: roxmltree::Node) -> Result<()> {
        let src = self.source;
        let edge_id = required_attr(el, "id", src, "an <edge>")?;
        let function = el.attribute("function").unwrap_or("normal");
        let road_function = !matches!(function, "crossing" | "walkingarea" | "connector");
        let mut lanes = Vec::new();
        for (pos, l) in el.children().filter(|c| c.is_element() && c.has_tag_name("lane")).enumerate() {
            let lane = self.lane(l, edge_id, pos, road_function)?;
            lanes.push(lane);
        }
        for lane in lanes.iter().filter(|l| l.kept) {
            let half = lane.width / 2.0;
            // A long lane becomes several overlapping polygons (their union is
            // the lane): no single polygon makes a tile or an off-road check slow.
            for piece in super::overlapping_pieces(&lane.shape, super::MAX_ITEM_POINTS) {
                let mut poly = offset_polyline(piece, half);
                poly.extend(offset_polyline(piece, -half).into_iter().rev());
                self.parts.drivable.push(poly);
            }
        }
        let edge_lanes: Vec<EdgeLane> = lanes
            .iter()
            .map(|l| EdgeLane { id: &l.id, index: l.index, shape: &l.shape, width: l.width, speed: l.speed, road: l.road, kept: l.kept })
            .collect();
        self.graph.add_edge(&edge_lanes, self.side, function == "internal");
        if function == "normal" {
            self.edge_boundaries(lanes);
        }
        Ok(())
    }

    fn lane(&mut self, l: roxmltree::Node, edge_id: &str, pos: usize, road_function: bool) -> Result<Lane> {
        let src = self.source;
        let id = required_attr(l, "id", src, format_args!("edge '{edge_id}': a <lane>"))?;
        let what = format!("lane '{id}'");
        let index = match l.attribute("index") {
            Some(v) => v.trim().parse::<i64>().map_err(|_| format_error(src, format!("{what}: index '{v}' is not an integer")))?,
            None => pos as i64,
        };
        let width = match l.attribute("width") {
            Some(v) => parse_f64(src, format_args!("{what}: width"), v)?,
            None => DEFAULT_LANE_WIDTH,
        };
        // netconvert writes -1 for "default width" in some plain outputs.
        let width = if width > 0.0 { width } else { DEFAULT_LANE_WIDTH };
        let shape = dedup(parse_shape(src, &what, required_attr(l, "shape", src, &what)?)?);
        let speed = match l.attribute("speed") {
            Some(v) => Some(parse_f64(src, format_args!("{what}: speed"), v)?).filter(|&v| v > 0.0),
            None => None,
        };
        let road = road_function && allows_road_vehicles(l.attribute("allow"), l.attribute("disallow"));
        let kept = road;
        // netconvert writes zero-length internal lanes (all points equal) at
        // some junctions: they cover no ground, so keep them out of the
        // drivable area instead of refusing the whole net.
        let (end, direction, kept) = match (shape.last(), shape.len().checked_sub(2).and_then(|i| shape.get(i))) {
            (Some(&end), Some(before)) => (end, (end - *before).normalized(), kept),
            (Some(&end), None) => (end, Vec2::new(1.0, 0.0), false),
            _ => return Err(format_error(src, format!("{what}: empty shape"))),
        };
        self.lanes.insert(id.to_string(), LaneEnd { end, direction, width, kept });
        Ok(Lane { id: id.to_string(), index, shape, width, speed, road, kept })
    }

    /// The outer borders of a normal edge's kept lanes (RoadEdge) and the
    /// borders between neighbours (Dashed).
    fn edge_boundaries(&mut self, mut lanes: Vec<Lane>) {
        lanes.retain(|l| l.kept);
        lanes.sort_by_key(|l| l.index);
        let s = self.side;
        // Offset of a lane's border towards higher (+1) or lower (-1) indices.
        let border = |l: &Lane, towards: f64| offset_polyline(&l.shape, s * towards * l.width / 2.0);
        for (i, lane) in lanes.iter().enumerate() {
            let below = i.checked_sub(1).and_then(|j| lanes.get(j));
            let above = lanes.get(i + 1);
            // The border to the lower neighbour was drawn with that neighbour.
            if below.map_or(true, |b| b.index.checked_add(1) != Some(lane.index)) {
                self.parts.boundaries.push(LaneBoundary { points: border(lane, -1.0), kind: BoundaryKind::RoadEdge });
            }
            let kind = match above {
                Some(a) if Some(a.index) == lane.index.checked_add(1) => BoundaryKind::Dashed,
                _ => BoundaryKind::RoadEdge,
            };
            self.parts.boundaries.push(LaneBoundary { points: border(lane, 1.0), kind });
        }
    }

    fn junction(&mut self, el: roxmltree::Node) -> Result<()> {
        let src = self.source;
        let id = required_attr(el, "id", src, "a <junction>")?;
        if matches!(el.attribute("type"), Some("internal" | "district")) {
            return Ok(());
        }
        // With junctions_from_lanes, a junction with an internal lane that
        // is kept (a car lane) is drawn by its internal lanes alone: they are
        // drivable polygons like every other kept lane.
        if self.junctions_from_lanes {
            let int_lanes = el.attribute("intLanes").unwrap_or("");
            if int_lanes.split_whitespace().any(|id| self.lanes.get(id).is_some_and(|l| l.kept)) {
                return Ok(());
            }
        }
        let Some(shape) = el.attribute("shape") else { return Ok(()) };
        let poly = dedup(parse_shape(src, format_args!("junction '{id}'"), shape)?);
        // Dead ends get zero-area shapes: nothing to drive on.
        if poly.len() >= 3 && polygon_area(&poly).abs() > 1e-6 {
            self.parts.drivable.push(poly);
        }
        Ok(())
    }

    /// A connection in the lane graph: from its from-lane to its `via`
    /// (internal) lane, or to its to-lane when it has no via.
    fn link(&mut self, el: roxmltree::Node) {
        let (Some(from), Some(from_lane)) = (el.attribute("from"), el.attribute("fromLane")) else { return };
        let target = match (el.attribute("via"), el.attribute("to"), el.attribute("toLane")) {
            (Some(via), _, _) => via.trim().to_string(),
            (None, Some(to), Some(to_lane)) => format!("{to}_{}", to_lane.trim()),
            _ => return,
        };
        self.graph.connect(&format!("{from}_{}", from_lane.trim()), &target);
    }

    fn connection(&mut self, el: roxmltree::Node, lights: &mut Lights) -> Result<()> {
        let Some(tl) = el.attribute("tl") else { return Ok(()) };
        let src = self.source;
        let from = required_attr(el, "from", src, "a <connection>")?;
        let what = format!("connection from '{from}'");
        let from_lane = required_attr(el, "fromLane", src, &what)?;
        let link = required_attr(el, "linkIndex", src, &what)?;
        // netconvert writes linkIndex="-1" for connections a traffic light does
        // not control (e.g. some turns at Berlin's junctions): no light for them.
        if link.trim() == "-1" {
            return Ok(());
        }
        let link: usize =
            link.trim().parse().map_err(|_| format_error(src, format!("{what}: linkIndex '{link}' is not a non-negative integer")))?;
        let lane_id = format!("{from}_{}", from_lane.trim());
        let lane = self.lanes.get(&lane_id).ok_or_else(|| format_error(src, format!("{what}: lane '{lane_id}' does not exist")))?;
        if !lane.kept {
            return Ok(());
        }
        let id = format!("{tl}:{link}");
        let light = match lights.index.get(&id) {
            Some(&i) => i,
            None => {
                lights.index.insert(id.clone(), lights.ids.len());
                lights.ids.push(id);
                lights.ids.len() - 1
            }
        };
        if lights.stops.insert((lane_id, light)) {
            let across = lane.direction.perp() * (lane.width / 2.0);
            let stop = StopLine { a: lane.end - across, b: lane.end + across, direction: lane.direction, light };
            self.parts.stop_lines.push(stop);
        }
        Ok(())
    }

    /// A give-way line across the end of every kept lane some of whose links
    /// yield (placed like a light's stop line), valued by their share.
    fn yield_lines(&mut self, yields: &Yields) {
        for (id, yielding, links) in &yields.lanes {
            let Some(lane) = self.lanes.get(id) else { continue };
            if *yielding == 0 || !lane.kept {
                continue;
            }
            let across = lane.direction.perp() * (lane.width / 2.0);
            let share = *yielding as f32 / *links as f32;
            self.parts.yield_lines.push(YieldLine { a: lane.end - across, b: lane.end + across, direction: lane.direction, share });
        }
    }

    fn program(&mut self, el: roxmltree::Node, id: &str, lights: &Lights) -> Result<()> {
        let src = self.source;
        let what = format!("tlLogic '{id}'");
        let mut states: Vec<(f64, Vec<char>)> = Vec::new();
        for (k, ph) in el.children().filter(|c| c.is_element() && c.has_tag_name("phase")).enumerate() {
            let d = parse_f64(
                src,
                format_args!("{what} phase {k}: duration"),
                required_attr(ph, "duration", src, format_args!("{what} phase {k}"))?,
            )?;
            let state = required_attr(ph, "state", src, format_args!("{what} phase {k}"))?;
            states.push((d, state.chars().collect()));
        }
        if states.is_empty() {
            return Err(format_error(src, format!("{what} has no phases")));
        }
        // (link index, light index) for the links of this tl that are lights, in index order.
        let prefix = format!("{id}:");
        let mut links: Vec<(usize, usize)> =
            lights.ids.iter().enumerate().filter_map(|(l, name)| Some((name.strip_prefix(&prefix)?.parse::<usize>().ok()?, l))).collect();
        links.sort_unstable();
        if links.is_empty() {
            return Ok(());
        }
        let mut phases = Vec::new();
        for (k, (duration, chars)) in states.iter().enumerate() {
            let mut ph = LightPhase { duration: *duration, states: Vec::with_capacity(links.len()) };
            for &(i, _) in &links {
                let c = chars.get(i).ok_or_else(|| format_error(src, format!("{what} phase {k}: state has no link {i}")))?;
                ph.states
                    .push(light_state(*c).ok_or_else(|| format_error(src, format!("{what} phase {k}: unknown state '{c}' for link {i}")))?);
            }
            phases.push(ph);
        }
        let offset = match el.attribute("offset") {
            Some(v) => parse_f64(src, format_args!("{what}: offset"), v)?,
            None => 0.0,
        };
        let cycle: f64 = phases.iter().map(|p| p.duration).sum();
        let offset = if cycle > 0.0 && cycle.is_finite() { (-offset).rem_euclid(cycle) } else { 0.0 };
        let lights_of = links.iter().map(|&(_, l)| l).collect();
        self.parts.programs.push(LightProgram { name: id.to_string(), lights: lights_of, phases, offset });
        Ok(())
    }
}

fn light_state(c: char) -> Option<LightState> {
    Some(match c {
        'r' | 's' => LightState::Red,
        'y' | 'u' => LightState::Yellow,
        'G' | 'g' => LightState::Green,
        'o' | 'O' => LightState::Off,
        _ => return None,
    })
}

/// Whether a lane with these `allow`/`disallow` lists admits any road motor vehicle.
fn allows_road_vehicles(allow: Option<&str>, disallow: Option<&str>) -> bool {
    let has = |list: &str, class: &str| list.split_whitespace().any(|c| c == class || c == "all");
    ROAD_VEHICLES.iter().any(|class| match (allow, disallow) {
        (Some(a), _) => has(a, class),
        (None, Some(d)) => !has(d, class),
        (None, None) => true,
    })
}

/// Drops consecutive points closer than a micrometre (zero-length segments
/// have no direction).
fn dedup(points: Vec<Vec2>) -> Vec<Vec2> {
    let mut out: Vec<Vec2> = Vec::with_capacity(points.len());
    for p in points {
        if out.last().map_or(true, |q| (p - *q).norm() > 1e-6) {
            out.push(p);
        }
    }
    out
}

/// Signed area (positive counter-clockwise).
fn polygon_area(poly: &[Vec2]) -> f64 {
    let n = poly.len();
    (0..n).filter_map(|i| Some(poly.get(i)?.cross(*poly.get((i + 1) % n)?))).sum::<f64>() / 2.0
}

/// The polyline moved sideways by `d` (positive to the left) with mitre
/// joins. Expects no zero-length segments.
fn offset_polyline(line: &[Vec2], d: f64) -> Vec<Vec2> {
    let normals: Vec<Vec2> = line.windows(2).map(|w| (w[1] - w[0]).normalized().perp()).collect();
    let mut out = Vec::with_capacity(line.len());
    for (i, p) in line.iter().enumerate() {
        let before = i.checked_sub(1).and_then(|j| normals.get(j));
        let n = match (before, normals.get(i)) {
            (Some(a), Some(b)) => mitre(*a, *b),
            (Some(a), None) | (None, Some(a)) => *a,
            (None, None) => continue,
        };
        out.push(*p + n * d);
    }
    out
}

/// The mitre vector between two unit normals: along their bisector, long
/// enough that the offset lines meet, clipped at [`MITRE_LIMIT`].
fn mitre(a: Vec2, b: Vec2) -> Vec2 {
    let m = (a + b).normalized();
    let cos_half = m.dot(a);
    if m.norm() == 0.0 {
        a // a full reversal: no bisector
    } else if cos_half < 1.0 / MITRE_LIMIT {
        m * MITRE_LIMIT
    } else {
        m * (1.0 / cos_half)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::ErrorKind;

    use crate::map::load_util::test_support::fixture;

    fn tiny() -> Map {
        load_file(&fixture("tiny.net.xml"), &LoadOptions::default()).unwrap_or_else(|e| panic!("{}", e.message))
    }

    fn count(map: &Map, kind: BoundaryKind) -> usize {
        map.boundaries.iter().filter(|b| b.kind == kind).count()
    }

    /// tiny.net.xml: a 4-arm traffic-light junction C at (60, 60); W-E arms
    /// with 2 car lanes each way, N-S arms 1 lane; WC has a sidewalk, EC a
    /// bike lane (see the comment at the top of the file).
    /// With junctions_from_lanes, junction C's polygon is left out and its
    /// internal lanes carry the junction: the centre stays drivable, the
    /// corners between the turning lanes (the polygon's gores) do not.
    #[test]
    fn junctions_from_lanes_leaves_junctions_to_their_internal_lanes() {
        let opts = LoadOptions { junctions_from_lanes: true, ..Default::default() };
        let lanes_only = load_file(&fixture("tiny.net.xml"), &opts).unwrap_or_else(|e| panic!("{}", e.message));
        let with_polygon = tiny();
        assert_eq!(lanes_only.drivable.len(), with_polygon.drivable.len() - 1);
        assert!(lanes_only.is_drivable(Vec2::new(60.0, 60.0)));
        let grid = (0..=80).flat_map(|i| (0..=80).map(move |j| Vec2::new(50.0 + i as f64 * 0.25, 50.0 + j as f64 * 0.25)));
        let (mut gores, mut only_lanes) = (0, 0);
        for p in grid {
            match (with_polygon.is_drivable(p), lanes_only.is_drivable(p)) {
                (true, false) => gores += 1,
                (false, true) => only_lanes += 1,
                _ => {}
            }
        }
        assert!(gores > 0, "the polygon covers ground no internal lane does");
        assert_eq!(only_lanes, 0, "leaving the polygon out adds no road");
    }

    #[test]
    fn tiny_net_geometry() {
        let map = tiny();
        // 12 normal car lanes + 19 internal car lanes + junction C (dead ends have no area).
        assert_eq!(map.drivable.len(), 32);
        assert!(map.is_drivable(Vec2::new(26.0, 55.2))); // WC_1
        assert!(map.is_drivable(Vec2::new(60.0, 60.0))); // junction
        assert!(map.is_drivable(Vec2::new(61.6, 100.0))); // CN_0
        assert!(!map.is_drivable(Vec2::new(26.0, 52.6))); // WC_0, the sidewalk
        assert!(!map.is_drivable(Vec2::new(100.0, 67.15))); // EC_0, the bike lane
        assert!(!map.is_drivable(Vec2::new(30.0, 40.0))); // beside the road
                                                          // Per normal edge: lanes + 1 borders; the inner ones dashed.
        assert_eq!(map.boundaries.len(), 20);
        assert_eq!(count(&map, BoundaryKind::Dashed), 4);
        assert_eq!(count(&map, BoundaryKind::RoadEdge), 16);
        // WC's right road edge is the curb beside the sidewalk at y = 53.6.
        let curb = map.boundaries.iter().any(|b| b.points.iter().all(|p| (p.y - 53.6).abs() < 1e-9));
        assert!(curb);
    }

    #[test]
    fn tiny_net_lights() {
        let map = tiny();
        // Link indices 3 and 4 come from the bike lane: no light.
        assert_eq!(map.light_ids.len(), 14);
        assert!(map.light_index("C:3").is_none() && map.light_index("C:4").is_none());
        assert_eq!(map.stop_lines.len(), 14);
        // NC_0 ends at (58.4, 71.9) heading south.
        let l1 = map.light_index("C:1").unwrap();
        let s = map.stop_lines.iter().find(|s| s.light == l1).unwrap();
        assert!((s.direction.x).abs() < 1e-9 && (s.direction.y + 1.0).abs() < 1e-9);
        assert!(((s.a + s.b) * 0.5 - Vec2::new(58.4, 71.9)).norm() < 1e-9);
        assert!(((s.a - s.b).norm() - 3.2).abs() < 1e-9);
        assert_eq!(map.programs.len(), 1);
        let prog = &map.programs[0];
        assert_eq!(prog.lights.len(), 14);
        // The fixture's offset is 10: the first phase starts at t = 10.
        let state = |t: f64, id: &str| {
            let li = map.light_index(id).unwrap();
            let k = prog.lights.iter().position(|&l| l == li).unwrap();
            prog.phase_at(t).states[k]
        };
        assert_eq!(state(0.0, "C:0"), LightState::Green); // phase 2, "GGgrrrrrrGGgrrrr"
        assert_eq!(state(0.0, "C:5"), LightState::Red);
        assert_eq!(state(10.0, "C:0"), LightState::Red); // phase 0, "rrrGggGGgrrrGGGg"
        assert_eq!(state(10.0, "C:5"), LightState::Green);
        assert_eq!(state(53.0, "C:5"), LightState::Yellow); // phase 1 from t = 52
        assert_eq!(state(98.0, "C:0"), LightState::Yellow); // phase 3 at cycle time 88, "yyyr..."
        assert_eq!(state(98.0, "C:15"), LightState::Red);
    }

    #[test]
    fn net_offset_is_read() {
        let text = std::fs::read_to_string(fixture("tiny.net.xml")).unwrap();
        assert_eq!(net_offset(&text), Some(Vec2::new(60.0, 60.0)));
        assert_eq!(net_offset("<net/>"), None);
        assert_eq!(net_offset("<net><location netOffset='a,b'/></net>"), None);
    }

    #[test]
    fn permissions() {
        assert!(allows_road_vehicles(None, None));
        assert!(!allows_road_vehicles(Some("pedestrian"), None));
        assert!(!allows_road_vehicles(Some("bicycle"), None));
        assert!(allows_road_vehicles(Some("bus"), None));
        assert!(allows_road_vehicles(Some("all"), None));
        assert!(allows_road_vehicles(None, Some("pedestrian bicycle")));
        assert!(!allows_road_vehicles(None, Some("all")));
        assert!(!allows_road_vehicles(Some("tram rail_urban"), None));
    }

    #[test]
    fn offset_mitres() {
        // A right-angle corner: the offset corner is at (d, d) diagonally, length d*sqrt(2).
        let line = [Vec2::new(0.0, 0.0), Vec2::new(10.0, 0.0), Vec2::new(10.0, 10.0)];
        let left = offset_polyline(&line, 1.0);
        assert_eq!(left.len(), 3);
        assert!((left[1] - Vec2::new(9.0, 1.0)).norm() < 1e-9);
        // A hairpin: the mitre is clipped at 3 offsets.
        let hairpin = [Vec2::new(0.0, 0.0), Vec2::new(10.0, 0.0), Vec2::new(0.0, 0.1)];
        let out = offset_polyline(&hairpin, 1.0);
        assert!((out[1] - Vec2::new(10.0, 0.0)).norm() <= 3.0 + 1e-9);
        // A full reversal does not produce NaN.
        let back = [Vec2::new(0.0, 0.0), Vec2::new(10.0, 0.0), Vec2::new(5.0, 0.0)];
        assert!(offset_polyline(&back, 1.0).iter().all(|p| p.is_finite()));
    }

    fn format_error_of(name: &str) -> String {
        crate::map::load_util::test_support::format_error_of(load_file, name)
    }

    #[test]
    fn malformed_files() {
        assert!(format_error_of("bad_truncated.net.xml").contains("malformed XML"));
        let m = format_error_of("bad_shape.net.xml");
        assert!(m.contains("lane 'CE_0'") && m.contains("'1x.20'"), "{m}");
        let m = format_error_of("bad_connection.net.xml");
        assert!(m.contains("lane 'XX_0' does not exist"), "{m}");
        let m = format_error_of("bad_state.net.xml");
        assert!(m.contains("tlLogic 'C' phase 0") && m.contains("'x'"), "{m}");
        let e = load_file(&fixture("missing.net.xml"), &LoadOptions::default()).unwrap_err();
        assert_eq!(e.kind, ErrorKind::Io);
        assert!(e.message.contains("missing.net.xml"));
    }

    #[test]
    fn malformed_strings() {
        let opts = LoadOptions::default();
        let bad = |text: &str| parse_str(text, "s.net.xml", &opts).unwrap_err().message;
        assert!(bad("<osm/>").starts_with("s.net.xml: root element is <osm>"));
        assert!(bad("<net><edge id='e'><lane id='e_0'/></edge></net>").contains("lane 'e_0' has no 'shape'"));
        assert!(bad("<net><edge id='e'><lane id='e_0' shape='1,1 1,1'/></edge></net>").contains("no drivable area"));
        assert!(bad("<net><edge id='e'><lane id='e_0' shape='1,1 2'/></edge></net>").contains("not 'x,y'"));
        assert!(bad("<net><edge id='e'><lane id='e_0' shape='0,0 9,0' width='w'/></edge></net>").contains("width"));
        let one_lane = "<net><edge id='e'><lane id='e_0' shape='0,0 9,0'/></edge>";
        let tl = |rest: &str| format!("{one_lane}<connection from='e' to='f' fromLane='0' toLane='0' tl='t' linkIndex='0'/>{rest}</net>");
        assert!(parse_str(&tl(""), "ok", &opts).is_ok());
        assert!(bad(&tl("<tlLogic id='t'/>")).contains("tlLogic 't' has no phases"));
        assert!(bad(&tl("<tlLogic id='t'><phase duration='0' state='G'/></tlLogic>")).contains("duration 0"));
        assert!(bad(&tl("<tlLogic id='t'><phase duration='5' state=''/></tlLogic>")).contains("has no link 0"));
        // linkIndex -1 marks a connection the light does not control: no light.
        let uncontrolled = format!("{one_lane}<connection from='e' fromLane='0' tl='t' linkIndex='-1'/></net>");
        assert!(parse_str(&uncontrolled, "ok", &opts).unwrap().light_ids.is_empty());
        let bad_link = format!("{one_lane}<connection from='e' fromLane='0' tl='t' linkIndex='-2'/></net>");
        assert!(bad(&bad_link).contains("linkIndex '-2'"));
    }

    #[test]
    fn minor_links_make_yield_lines_at_their_lanes_end_valued_by_their_share() {
        // A minor road (m) with two lanes: lane 0 turns (minor) or goes
        // straight (major), lane 1 only turns (minor); a major road (M); a
        // right-before-left approach (=); a light-controlled lane (tl) and a
        // link from an internal lane (waiting inside the junction): no line.
        let net = "<net>\
            <edge id='minor'><lane id='minor_0' shape='0,-20 0,-5' width='3'/><lane id='minor_1' shape='3,-20 3,-5' width='3'/></edge>\
            <edge id='major'><lane id='major_0' shape='-20,0 -5,0'/></edge>\
            <edge id='equal'><lane id='equal_0' shape='20,0 5,0'/></edge>\
            <edge id='lit'><lane id='lit_0' shape='0,20 0,5'/></edge>\
            <edge id=':J_0' function='internal'><lane id=':J_0_0' shape='0,-5 0,0'/></edge>\
            <connection from='minor' to='out' fromLane='0' toLane='0' state='M'/>\
            <connection from='minor' to='out2' fromLane='0' toLane='0' state='m'/>\
            <connection from='minor' to='out2' fromLane='1' toLane='0' state='m'/>\
            <connection from='major' to='out' fromLane='0' toLane='0' state='M'/>\
            <connection from='equal' to='out' fromLane='0' toLane='0' state='='/>\
            <connection from='lit' to='out' fromLane='0' toLane='0' tl='t' linkIndex='0' state='o'/>\
            <connection from=':J_0' to='out' fromLane='0' toLane='0' state='m'/>\
            </net>";
        let map = parse_str(net, "yields", &LoadOptions::default()).unwrap();
        let line = |x: f64, y: f64| map.yield_lines.iter().find(|l| ((l.a + l.b) * 0.5 - Vec2::new(x, y)).norm() < 1e-9);
        assert_eq!(map.yield_lines.len(), 3, "{:?}", map.yield_lines);
        let half = line(0.0, -5.0).expect("minor_0's end");
        assert_eq!(half.share, 0.5);
        assert!((half.direction - Vec2::new(0.0, 1.0)).norm() < 1e-12 && ((half.b - half.a).norm() - 3.0).abs() < 1e-12);
        assert_eq!(line(3.0, -5.0).expect("minor_1's end").share, 1.0);
        assert_eq!(line(5.0, 0.0).expect("equal_0's end").share, 1.0);
        assert!(line(-5.0, 0.0).is_none() && line(0.0, 5.0).is_none());
        // They render: the plane shows the line in front of an ego on the minor road.
        use crate::render::{render_birdview, tiles::TileCache, BirdviewInput, Channel, RasterSpec};
        let names: Vec<String> = vec!["yield_lines".into()];
        let spec = RasterSpec::new(64, 64, 0.6, 32.0, 44.0, &names).unwrap();
        let mut out = vec![0.0f32; spec.len()];
        let ego = crate::geometry::OrientedBox { center: Vec2::new(3.0, -12.0), heading: std::f64::consts::FRAC_PI_2, length: 4.5, width: 2.0 };
        let tiles = TileCache::default();
        let input = BirdviewInput { map: &map, tiles: &tiles, ego, others: &[], waypoint: None, waypoint_radius: 2.0, light_states: &[] };
        render_birdview(&spec, &input, &mut out);
        // 7 m ahead (row 44 - 11.7): minor_1's line (1.0) under the ego, minor_0's (0.5) 3 m (5 columns) to its left.
        assert!(out[32 * 64 + 32] > 0.9, "{}", out[32 * 64 + 32]);
        assert!((out[32 * 64 + 27] - 0.5).abs() < 0.05, "{}", out[32 * 64 + 27]);
        assert!(out.iter().filter(|v| **v > 0.0).count() < 400, "only the lines are drawn");
        assert_eq!(spec.channels, vec![Channel::YieldLines]);
    }
}
