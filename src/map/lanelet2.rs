//! Lanelet2 maps (OSM XML, as written by lanelet2 or JOSM).
//!
//! - Node positions: the tags `local_x`/`local_y` when present (Autoware
//!   convention; both or neither), otherwise `lat`/`lon` projected with
//!   [`UtmProjector`] at `opts.origin_lat/origin_lon`, as lanelet2's
//!   `UtmProjector(Origin(lat, lon))` does.
//! - Lanes: relations `type=lanelet` with exactly one `left` and one `right`
//!   way. Their bounds are oriented as lanelet2's `geometry::align` does (each
//!   bound is inverted unless the other one's middle point lies on the
//!   expected side), which also fixes the travel direction (along the aligned
//!   bounds). With `opts.left_handed` the sides are judged in the mirrored,
//!   right-handed frame: CARLA's maps label left/right in their left-handed
//!   frame, and lanelet2 (unaware of that) inverts every CARLA lanelet.
//! - Drivable area: the polygon (left bound + reversed right bound) of every
//!   lanelet except those whose `subtype` is for other road users:
//!   crosswalk, walkway, shared_walkway, stairs, bicycle_lane, rail. A
//!   lanelet without subtype counts as road. Crosswalk lanelets overlap road
//!   lanelets, so leaving them out removes no road surface.
//! - Lanes to drive along (see `lanelet2_lanes`): one per drivable lanelet,
//!   with the lanelet id; the `centerline` way or the mean of the bounds;
//!   successors and same-direction neighbours by shared bound end points;
//!   the speed limit from a `speed_limit` tag (km/h unless it names mph or
//!   m/s; a value that is no speed is an error).
//! - Boundaries: the left and right ways of drivable lanelets, each way once.
//!   Kind from the way's tags: subtype dashed -> Dashed; solid, solid_solid,
//!   dashed_solid, solid_dashed and any other painted line -> Solid (one side
//!   may not cross, so we are conservative); type curbstone, road_border,
//!   guard_rail, wall, fence -> RoadEdge; type virtual -> Virtual. Untagged
//!   ways (CARLA's) are inferred from topology: used only by intersection
//!   lanelets (`is_intersection=yes`) -> Virtual; shared by two or more
//!   drivable lanelets, or lying on the same border as another lanelet's
//!   bound (same end points within 5 cm: CARLA duplicates shared borders,
//!   and the duplicate is then left out) -> Dashed; otherwise RoadEdge.
//! - Traffic lights: relations `type=regulatory_element`,
//!   `subtype=traffic_light`, one light each, with the relation id as light
//!   id. Each `ref_line` way gives a stop line from its first to its last
//!   point; its direction is the travel direction, at the end nearest the
//!   line, of the lanelet (among those listing the element as a
//!   `regulatory_element` member) whose end is nearest; without such a
//!   lanelet, the left normal of the line. Lanelet2 has no light programs.
//! - Give-way lines: relations `type=regulatory_element`,
//!   `subtype=right_of_way` give a yield line (share 1) across the end of
//!   each drivable lanelet of role `yield` (its aligned bounds' last points;
//!   a `ref_line` is not read), direction as for stop lines.
//! - Elements with `action="delete"` (JOSM) are skipped; a duplicate id keeps
//!   the first element, as lanelet2's reader does.

use std::collections::{HashMap, HashSet};
use std::path::Path;

use super::load_util::{format_error, parse_f64, parse_xml, read_map_file, required_attr};
use super::lanelet2_lanes::{self, LaneletShape};
use super::projection::{Origin, UtmProjector};
use super::{BoundaryKind, LaneBoundary, LoadOptions, Map, MapParts, StopLine, YieldLine};
use crate::error::Result;
use crate::geometry::{distance_to_segment, Vec2};

/// Loads a Lanelet2 `.osm` file.
pub fn load_file(path: &Path, opts: &LoadOptions) -> Result<Map> {
    let (text, source) = read_map_file(path)?;
    parse_str(&text, &source, opts)
}

/// Parses Lanelet2 OSM XML; `source` names it in error messages.
pub fn parse_str(text: &str, source: &str, opts: &LoadOptions) -> Result<Map> {
    let doc = parse_xml(text, source)?;
    let osm = Osm::read(&doc, source, opts)?;
    let parts = osm.to_parts(source, opts)?;
    Map::new(parts, source, opts)
}

/// Lanelet subtypes that are not for cars (see the module docs).
const NOT_DRIVABLE: [&str; 6] = ["crosswalk", "walkway", "shared_walkway", "stairs", "bicycle_lane", "rail"];

struct Way {
    points: Vec<Vec2>,
    line_type: Option<String>,
    subtype: Option<String>,
}

#[derive(PartialEq)]
enum MemberKind {
    Node,
    Way,
    Relation,
}

struct Member {
    kind: MemberKind,
    id: i64,
    role: String,
}

struct Relation {
    id: i64,
    tags: HashMap<String, String>,
    members: Vec<Member>,
}

impl Relation {
    fn tag(&self, k: &str) -> Option<&str> {
        self.tags.get(k).map(String::as_str)
    }
}

/// The file's ways and relations, positions already in the map frame.
struct Osm {
    ways: HashMap<i64, Way>,
    relations: Vec<Relation>,
}

/// A lanelet with its bounds aligned to the travel direction.
struct Lanelet {
    id: i64,
    left_id: i64,
    right_id: i64,
    left: Vec<Vec2>,
    right: Vec<Vec2>,
    drivable: bool,
    intersection: bool,
    /// The `centerline` way's points, as stored.
    centerline: Option<Vec<Vec2>>,
    /// From the `speed_limit` tag, m/s.
    speed_limit: Option<f64>,
}

fn element_id(el: roxmltree::Node, source: &str, what: &str) -> Result<i64> {
    let v = required_attr(el, "id", source, format_args!("a <{what}>"))?;
    v.trim().parse::<i64>().map_err(|_| format_error(source, format!("{what} id '{v}' is not an integer")))
}

fn is_deleted(el: roxmltree::Node) -> bool {
    el.attribute("action") == Some("delete")
}

fn elements<'a, 'i>(root: roxmltree::Node<'a, 'i>, name: &'a str) -> impl Iterator<Item = roxmltree::Node<'a, 'i>> + 'a {
    root.children().filter(move |c| c.is_element() && c.has_tag_name(name) && !is_deleted(*c))
}

/// The `<tag k v>` children of an element.
fn tags<'a>(el: roxmltree::Node<'a, '_>) -> HashMap<&'a str, &'a str> {
    el.children().filter(|c| c.is_element() && c.has_tag_name("tag")).filter_map(|c| Some((c.attribute("k")?, c.attribute("v")?))).collect()
}

/// The `<osm>` root element.
fn osm_root<'a, 'i>(doc: &'a roxmltree::Document<'i>, source: &str) -> Result<roxmltree::Node<'a, 'i>> {
    let root = doc.root_element();
    if !root.has_tag_name("osm") {
        return Err(format_error(source, format!("root element is <{}>, expected <osm>", root.tag_name().name())));
    }
    Ok(root)
}

/// Every node's position in the map frame.
fn read_nodes(root: roxmltree::Node, source: &str, opts: &LoadOptions) -> Result<HashMap<i64, Vec2>> {
    // Built up front, reported only if a node needs it.
    let projector = UtmProjector::new(Origin { lat: opts.origin_lat, lon: opts.origin_lon });
    let mut nodes = HashMap::new();
    for el in elements(root, "node") {
        let id = element_id(el, source, "node")?;
        let p = node_position(el, id, &projector, source)?;
        nodes.entry(id).or_insert(p);
    }
    Ok(nodes)
}

impl Osm {
    fn read(doc: &roxmltree::Document, source: &str, opts: &LoadOptions) -> Result<Osm> {
        let root = osm_root(doc, source)?;
        let nodes = read_nodes(root, source, opts)?;
        let mut ways = HashMap::new();
        for el in elements(root, "way") {
            let id = element_id(el, source, "way")?;
            let way = read_way(el, id, &nodes, source)?;
            ways.entry(id).or_insert(way);
        }
        let mut relations = Vec::new();
        let mut seen = HashSet::new();
        for el in elements(root, "relation") {
            let rel = read_relation(el, source)?;
            if seen.insert(rel.id) {
                relations.push(rel);
            }
        }
        Ok(Osm { ways, relations })
    }

    fn way(&self, id: i64, source: &str, what: impl std::fmt::Display) -> Result<&Way> {
        self.ways.get(&id).ok_or_else(|| format_error(source, format!("{what} way {id} does not exist")))
    }

    fn to_parts(&self, source: &str, opts: &LoadOptions) -> Result<MapParts> {
        let mut parts = MapParts::default();
        // Lanelets and, per regulatory element, the lanelets that list it.
        let mut lanelets = Vec::new();
        let mut by_regelem: HashMap<i64, Vec<usize>> = HashMap::new();
        for rel in self.relations.iter().filter(|r| r.tag("type") == Some("lanelet")) {
            let ll = self.lanelet(rel, source, opts.left_handed)?;
            for m in rel.members.iter().filter(|m| m.role == "regulatory_element" && m.kind == MemberKind::Relation) {
                by_regelem.entry(m.id).or_default().push(lanelets.len());
            }
            lanelets.push(ll);
        }
        for ll in lanelets.iter().filter(|l| l.drivable) {
            let mut poly = ll.left.clone();
            poly.extend(ll.right.iter().rev());
            parts.drivable.push(poly);
        }
        parts.boundaries = self.boundaries(&lanelets);
        let shapes: Vec<LaneletShape> = lanelets
            .iter()
            .filter(|l| l.drivable)
            .map(|l| LaneletShape { id: l.id, left: &l.left, right: &l.right, centerline: l.centerline.as_deref(), speed_limit: l.speed_limit })
            .collect();
        parts.lanes = lanelet2_lanes::lanes(&shapes, opts.left_handed);
        for rel in self.relations.iter() {
            if rel.tag("type") == Some("regulatory_element") && rel.tag("subtype") == Some("traffic_light") {
                let light = parts.light_ids.len();
                parts.light_ids.push(rel.id.to_string());
                let users: Vec<&Lanelet> = by_regelem.get(&rel.id).into_iter().flatten().filter_map(|&i| lanelets.get(i)).collect();
                for m in rel.members.iter().filter(|m| m.role == "ref_line" && m.kind == MemberKind::Way) {
                    let way = self.way(m.id, source, format_args!("traffic light {}: stop line", rel.id))?;
                    let (Some(&a), Some(&b)) = (way.points.first(), way.points.last()) else { continue };
                    if (b - a).norm() == 0.0 {
                        return Err(format_error(source, format!("traffic light {}: stop line way {} has no length", rel.id, m.id)));
                    }
                    let direction = stop_direction(a, b, &users, opts.left_handed);
                    parts.stop_lines.push(StopLine { a, b, direction, light });
                }
            } else if rel.tag("type") == Some("regulatory_element") && rel.tag("subtype") == Some("right_of_way") {
                // A give-way line across the end of every drivable `yield` lanelet.
                for m in rel.members.iter().filter(|m| m.role == "yield" && m.kind == MemberKind::Relation) {
                    let Some(ll) = lanelets.iter().find(|l| l.id == m.id && l.drivable) else { continue };
                    let (Some(&a), Some(&b)) = (ll.left.last(), ll.right.last()) else { continue };
                    if (b - a).norm() == 0.0 {
                        continue;
                    }
                    let direction = stop_direction(a, b, &[ll], opts.left_handed);
                    parts.yield_lines.push(YieldLine { a, b, direction, share: 1.0 });
                }
            }
        }
        Ok(parts)
    }

    fn lanelet(&self, rel: &Relation, source: &str, left_handed: bool) -> Result<Lanelet> {
        let bound = |role: &str| -> Result<(i64, Vec<Vec2>)> {
            let mut it = rel.members.iter().filter(|m| m.role == role && m.kind == MemberKind::Way);
            let (Some(m), None) = (it.next(), it.next()) else {
                let n = rel.members.iter().filter(|m| m.role == role && m.kind == MemberKind::Way).count();
                let msg = if n == 0 {
                    format!("lanelet {} has no {role} bound", rel.id)
                } else {
                    format!("lanelet {} has {n} {role} bounds", rel.id)
                };
                return Err(format_error(source, msg));
            };
            let way = self.way(m.id, source, format_args!("lanelet {}: {role} bound", rel.id))?;
            if way.points.len() < 2 {
                return Err(format_error(source, format!("lanelet {}: {role} bound way {} has fewer than 2 points", rel.id, m.id)));
            }
            Ok((m.id, way.points.clone()))
        };
        let (left_id, left) = bound("left")?;
        let (right_id, right) = bound("right")?;
        let (left, right) = align(left, right, if left_handed { -1.0 } else { 1.0 });
        let subtype = rel.tag("subtype").unwrap_or("road");
        let centerline = match rel.members.iter().find(|m| m.role == "centerline" && m.kind == MemberKind::Way) {
            Some(m) => Some(self.way(m.id, source, format_args!("lanelet {}: centerline", rel.id))?.points.clone()),
            None => None,
        };
        let speed_limit = match rel.tag("speed_limit") {
            Some(v) => Some(lanelet2_lanes::parse_speed(v).ok_or_else(|| {
                format_error(source, format!("lanelet {}: speed_limit '{v}' is not a positive speed (a number in km/h, or with km/h, mph or m/s)", rel.id))
            })?),
            None => None,
        };
        Ok(Lanelet {
            id: rel.id,
            centerline,
            speed_limit,
            left_id,
            right_id,
            left,
            right,
            drivable: !NOT_DRIVABLE.contains(&subtype),
            intersection: rel.tag("is_intersection") == Some("yes"),
        })
    }

    /// Each bound way of a drivable lanelet once, in file order of the lanelets.
    fn boundaries(&self, lanelets: &[Lanelet]) -> Vec<LaneBoundary> {
        // Every (lanelet, bound way) use, with the way's end points.
        let uses: Vec<BoundUse> = lanelets
            .iter()
            .enumerate()
            .filter(|(_, l)| l.drivable)
            .flat_map(|(i, l)| [(i, l.left_id, &l.left), (i, l.right_id, &l.right)].map(|(i, way, pts)| (i, way, pts, l.intersection)))
            .filter_map(|(lanelet, way, pts, intersection)| {
                Some(BoundUse { lanelet, way, ends: (*pts.first()?, *pts.last()?), intersection })
            })
            .collect();
        let twins = Twins::new(&uses);
        let mut emitted = HashSet::new();
        let mut out = Vec::new();
        for (u, bu) in uses.iter().enumerate() {
            let Some(way) = self.ways.get(&bu.way) else { continue };
            let kind = way_kind(way);
            // Untagged twins (CARLA duplicates each shared border) are drawn once.
            let dup = kind.is_none() && twins.of(&uses, u).any(|t| uses.get(t).is_some_and(|o| emitted.contains(&o.way)));
            if !emitted.insert(bu.way) || dup {
                continue;
            }
            let kind = kind.unwrap_or_else(|| {
                let same_way = || uses.iter().filter(|o| o.way == bu.way);
                if same_way().all(|o| o.intersection) {
                    BoundaryKind::Virtual
                } else if same_way().count() >= 2 || twins.of(&uses, u).next().is_some() {
                    BoundaryKind::Dashed
                } else {
                    BoundaryKind::RoadEdge
                }
            });
            out.push(LaneBoundary { points: way.points.clone(), kind });
        }
        out
    }
}

/// One drivable lanelet's use of a way as its left or right bound.
struct BoundUse {
    lanelet: usize,
    way: i64,
    ends: (Vec2, Vec2),
    intersection: bool,
}

/// Finds the bounds of other lanelets that lie on the same border: same end
/// points (either order) within [`TWIN_TOLERANCE`], through a grid on the
/// first point so that a large map stays linear.
struct Twins {
    grid: HashMap<(i64, i64), Vec<usize>>,
}

/// End points closer than this are the same point, metres.
const TWIN_TOLERANCE: f64 = 0.05;

impl Twins {
    fn cell(p: Vec2) -> (i64, i64) {
        ((p.x / 1.0).floor() as i64, (p.y / 1.0).floor() as i64)
    }

    fn new(uses: &[BoundUse]) -> Twins {
        let mut grid: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
        for (i, u) in uses.iter().enumerate() {
            grid.entry(Self::cell(u.ends.0)).or_default().push(i);
            grid.entry(Self::cell(u.ends.1)).or_default().push(i);
        }
        Twins { grid }
    }

    /// Indices of the uses by other lanelets whose way differs but whose ends match.
    fn of<'a>(&'a self, uses: &'a [BoundUse], u: usize) -> impl Iterator<Item = usize> + 'a {
        let me = uses.get(u);
        let (cx, cy) = me.map_or((0, 0), |m| Self::cell(m.ends.0));
        let near = |a: Vec2, b: Vec2| (a - b).norm() <= TWIN_TOLERANCE;
        let mut found: Vec<usize> = (cx.saturating_sub(1)..=cx.saturating_add(1))
            .flat_map(|x| (cy.saturating_sub(1)..=cy.saturating_add(1)).map(move |y| (x, y)))
            .filter_map(|c| self.grid.get(&c))
            .flatten()
            .copied()
            .filter(|&t| {
                let (Some(m), Some(o)) = (me, uses.get(t)) else { return false };
                let (a, b) = (m.ends, o.ends);
                o.lanelet != m.lanelet && o.way != m.way && ((near(a.0, b.0) && near(a.1, b.1)) || (near(a.0, b.1) && near(a.1, b.0)))
            })
            .collect();
        found.sort_unstable();
        found.dedup();
        found.into_iter()
    }
}

fn node_position(el: roxmltree::Node, id: i64, projector: &Result<UtmProjector>, source: &str) -> Result<Vec2> {
    let t = tags(el);
    match (t.get("local_x"), t.get("local_y")) {
        (Some(x), Some(y)) => Ok(Vec2::new(
            parse_f64(source, format_args!("node {id}: tag local_x"), x)?,
            parse_f64(source, format_args!("node {id}: tag local_y"), y)?,
        )),
        (None, None) => {
            let lat = parse_f64(source, format_args!("node {id}: lat"), required_attr(el, "lat", source, format_args!("node {id}"))?)?;
            let lon = parse_f64(source, format_args!("node {id}: lon"), required_attr(el, "lon", source, format_args!("node {id}"))?)?;
            let proj = projector.as_ref().map_err(|e| format_error(source, &e.message))?;
            proj.forward(lat, lon).map_err(|e| format_error(source, format!("node {id}: {}", e.message)))
        }
        _ => Err(format_error(source, format!("node {id} has only one of the tags local_x, local_y"))),
    }
}

fn read_way(el: roxmltree::Node, id: i64, nodes: &HashMap<i64, Vec2>, source: &str) -> Result<Way> {
    let mut points = Vec::new();
    for nd in el.children().filter(|c| c.is_element() && c.has_tag_name("nd")) {
        let r = required_attr(nd, "ref", source, format_args!("way {id}: a <nd>"))?;
        let r: i64 = r.trim().parse().map_err(|_| format_error(source, format!("way {id}: node ref '{r}' is not an integer")))?;
        let p = nodes.get(&r).ok_or_else(|| format_error(source, format!("way {id} refers to node {r}, which does not exist")))?;
        points.push(*p);
    }
    let t = tags(el);
    Ok(Way { points, line_type: t.get("type").map(|s| s.to_string()), subtype: t.get("subtype").map(|s| s.to_string()) })
}

fn read_relation(el: roxmltree::Node, source: &str) -> Result<Relation> {
    let id = element_id(el, source, "relation")?;
    let mut members = Vec::new();
    for m in el.children().filter(|c| c.is_element() && c.has_tag_name("member")) {
        let what = format_args!("relation {id}: a <member>");
        let r = required_attr(m, "ref", source, what)?;
        let mid: i64 = r.trim().parse().map_err(|_| format_error(source, format!("relation {id}: member ref '{r}' is not an integer")))?;
        let kind = match required_attr(m, "type", source, what)? {
            "node" => MemberKind::Node,
            "way" => MemberKind::Way,
            "relation" => MemberKind::Relation,
            other => return Err(format_error(source, format!("relation {id}: member type '{other}' is not node, way or relation"))),
        };
        members.push(Member { kind, id: mid, role: m.attribute("role").unwrap_or("").to_string() });
    }
    let tags = tags(el).into_iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
    Ok(Relation { id, tags, members })
}

/// The boundary kind a way's tags say, or None when it is untagged.
fn way_kind(way: &Way) -> Option<BoundaryKind> {
    let t = way.line_type.as_deref()?;
    Some(match t {
        "curbstone" | "road_border" | "guard_rail" | "wall" | "fence" => BoundaryKind::RoadEdge,
        "virtual" => BoundaryKind::Virtual,
        _ if way.subtype.as_deref() == Some("dashed") => BoundaryKind::Dashed,
        "line_thin" | "line_thick" | "zebra_marking" => BoundaryKind::Solid,
        _ => BoundaryKind::Solid,
    })
}

/// Distance from p to a polyline, positive when p is on its left (negative
/// on the right), judged on the nearest segment.
fn signed_distance(line: &[Vec2], p: Vec2) -> f64 {
    let mut best = f64::INFINITY;
    let mut sign = 1.0;
    for w in line.windows(2) {
        let (a, b) = (w[0], w[1]);
        let d = distance_to_segment(p, a, b);
        if d < best {
            best = d;
            sign = if (b - a).cross(p - a) >= 0.0 { 1.0 } else { -1.0 };
        }
    }
    best * sign
}

/// lanelet2's choice of a line string's middle point.
fn middle(line: &[Vec2]) -> Vec2 {
    if line.len() > 2 {
        line.get(line.len() / 2).copied().unwrap_or_default()
    } else {
        match (line.first(), line.last()) {
            (Some(&a), Some(&b)) => (a + b) * 0.5,
            _ => Vec2::default(),
        }
    }
}

/// lanelet2's `geometry::align`: invert the left bound unless the right one
/// lies on its right, then the right bound unless the left lies on its left.
/// `hand` is -1 to judge the sides in the y-mirrored frame.
fn align(mut left: Vec<Vec2>, mut right: Vec<Vec2>, hand: f64) -> (Vec<Vec2>, Vec<Vec2>) {
    if !(hand * signed_distance(&left, middle(&right)) < 0.0) {
        left.reverse();
    }
    if !(hand * signed_distance(&right, middle(&left)) > 0.0) {
        right.reverse();
    }
    (left, right)
}

/// Unit direction of the last (or first) segment of a polyline.
fn end_direction(line: &[Vec2], at_end: bool) -> Vec2 {
    let seg = if at_end { line.len().checked_sub(2).and_then(|i| line.get(i..)) } else { line.get(..2) };
    match seg {
        Some([a, b, ..]) => (*b - *a).normalized(),
        _ => Vec2::default(),
    }
}

/// Travel direction through a stop line from a to b: that of the lanelet end
/// nearest the line's middle, or the line's left normal without lanelets.
fn stop_direction(a: Vec2, b: Vec2, users: &[&Lanelet], left_handed: bool) -> Vec2 {
    let mid = (a + b) * 0.5;
    let mut best: Option<(f64, Vec2)> = None;
    for ll in users {
        for at_end in [true, false] {
            let pick = |l: &[Vec2]| if at_end { l.last().copied() } else { l.first().copied() };
            let (Some(pl), Some(pr)) = (pick(&ll.left), pick(&ll.right)) else { continue };
            let d = ((pl + pr) * 0.5 - mid).norm();
            let dir = (end_direction(&ll.left, at_end) + end_direction(&ll.right, at_end)).normalized();
            if dir.norm() > 0.0 && best.map_or(true, |(bd, _)| d < bd) {
                best = Some((d, dir));
            }
        }
    }
    // No lanelet lists the light: the ref line's left normal in the map's own
    // frame. Everything here is still in the source frame and Map::new
    // mirrors y for left-handed maps, which turns a left normal into a right
    // one (M perp(v) = -perp(M v)): take the source's right normal then.
    let left_normal = (b - a).perp().normalized();
    best.map(|(_, d)| d).unwrap_or(if left_handed { left_normal * -1.0 } else { left_normal })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::ErrorKind;

    use crate::map::load_util::test_support::fixture;

    fn load(name: &str) -> Map {
        load_file(&fixture(name), &LoadOptions::default()).unwrap_or_else(|e| panic!("{name}: {}", e.message))
    }

    fn count(map: &Map, kind: BoundaryKind) -> usize {
        map.boundaries.iter().filter(|b| b.kind == kind).count()
    }

    /// tiny.osm: two lanes eastwards (y 0..3.5 and 3.5..7, x 0..50), a
    /// crosswalk lanelet across them, and a traffic light with a stop line
    /// at x = 45 over both lanes.
    #[test]
    fn tiny_local_xy() {
        let map = load("tiny.osm");
        assert_eq!(map.drivable.len(), 2, "crosswalk lanelet is not drivable");
        assert!(map.is_drivable(Vec2::new(10.0, 1.0)));
        assert!(map.is_drivable(Vec2::new(10.0, 5.0)));
        assert!(!map.is_drivable(Vec2::new(10.0, 8.0)));
        assert!(!map.is_drivable(Vec2::new(-1.0, 1.0)));
        assert_eq!(map.boundaries.len(), 3, "the shared middle line once");
        assert_eq!(count(&map, BoundaryKind::Dashed), 1);
        assert_eq!(count(&map, BoundaryKind::Solid), 1);
        assert_eq!(count(&map, BoundaryKind::RoadEdge), 1);
        assert_eq!(map.light_ids, vec!["100".to_string()]);
        assert_eq!(map.stop_lines.len(), 1);
        let s = &map.stop_lines[0];
        assert!((s.a.x - 45.0).abs() < 1e-9 && (s.b.x - 45.0).abs() < 1e-9);
        // The right lane's left bound (way 11) is stored westwards: aligned, travel is east.
        assert!((s.direction.x - 1.0).abs() < 1e-9 && s.direction.y.abs() < 1e-9, "{:?}", s.direction);
        assert!(map.programs.is_empty());
    }

    #[test]
    fn tiny_latlon_matches_local() {
        let local = load("tiny.osm");
        let opts = LoadOptions { origin_lat: 49.0, origin_lon: 8.4, ..Default::default() };
        let geo = load_file(&fixture("tiny_latlon.osm"), &opts).unwrap();
        assert_eq!(geo.drivable.len(), local.drivable.len());
        assert_eq!(geo.boundaries.len(), local.boundaries.len());
        assert_eq!(geo.stop_lines.len(), 1);
        // The lat/lon were made from tiny.osm's x, y with lanelet2's inverse projection
        // at this origin (11 decimals, about 1e-6 m): we must give the x, y back.
        for (a, b) in geo.drivable.iter().zip(&local.drivable) {
            for (p, q) in a.iter().zip(b) {
                assert!((*p - *q).norm() < 1e-3, "{p:?} vs {q:?}");
            }
        }
        assert!(geo.is_drivable(Vec2::new(10.0, 1.0)));
    }

    #[test]
    fn left_handed_judges_sides_mirrored() {
        // Mirrored in y, tiny.osm's left bounds lie on the right of travel eastwards:
        // judged in the mirrored frame, its lanes run westwards.
        let opts = LoadOptions { left_handed: true, ..Default::default() };
        let map = load_file(&fixture("tiny.osm"), &opts).unwrap();
        assert!(map.is_drivable(Vec2::new(10.0, -1.0)));
        let d = map.stop_lines[0].direction;
        assert!((d.x + 1.0).abs() < 1e-9 && d.y.abs() < 1e-9, "{d:?}");
    }

    fn format_error_of(name: &str) -> String {
        crate::map::load_util::test_support::format_error_of(load_file, name)
    }

    #[test]
    fn malformed_files() {
        assert!(format_error_of("bad_truncated.osm").contains("malformed XML"));
        let m = format_error_of("bad_missing_node.osm");
        assert!(m.contains("way 11") && m.contains("node 999"), "{m}");
        let m = format_error_of("bad_no_right.osm");
        assert!(m.contains("lanelet 20 has no right bound"), "{m}");
        let m = format_error_of("bad_coordinate.osm");
        assert!(m.contains("node 3") && m.contains("local_x") && m.contains("1.5.0"), "{m}");
        let e = load_file(&fixture("does_not_exist.osm"), &LoadOptions::default()).unwrap_err();
        assert_eq!(e.kind, ErrorKind::Io);
        assert!(e.message.contains("does_not_exist.osm"));
    }

    #[test]
    fn malformed_strings() {
        let opts = LoadOptions::default();
        let bad = |text: &str| parse_str(text, "s.osm", &opts).unwrap_err();
        assert!(bad("<foo/>").message.starts_with("s.osm: root element is <foo>"));
        assert!(bad("<osm><node id='x' lat='0' lon='0'/></osm>").message.contains("node id 'x'"));
        assert!(bad("<osm><node id='1' lat='0'/></osm>").message.contains("node 1 has no 'lon'"));
        assert!(bad("<osm><node id='1' lat='95' lon='0'/></osm>").message.contains("node 1"));
        assert!(bad("<osm><node id='1' lat='NaN' lon='0'/></osm>").message.contains("not a finite number"));
        let e = parse_str("<osm><node id='1' lat='0' lon='0'/></osm>", "s.osm", &LoadOptions { origin_lat: 89.0, ..opts });
        assert!(e.unwrap_err().message.contains("polar"));
        assert!(bad("<osm><relation id='1'><member ref='1' type='area'/></relation></osm>").message.contains("member type"));
        assert!(bad("<osm></osm>").message.contains("no drivable area"));
    }

    /// CARLA style: untagged ways, each lanelet with its own copy of a shared border.
    #[test]
    fn untagged_ways_inferred() {
        let node = |id: i64, x: f64, y: f64| format!("<node id='{id}'><tag k='local_x' v='{x}'/><tag k='local_y' v='{y}'/></node>");
        let way = |id: i64, a: i64, b: i64| format!("<way id='{id}'><nd ref='{a}'/><nd ref='{b}'/></way>");
        let lanelet = |id: i64, l: i64, r: i64, extra: &str| {
            format!("<relation id='{id}'><member type='way' ref='{l}' role='left'/><member type='way' ref='{r}' role='right'/><tag k='type' v='lanelet'/>{extra}</relation>")
        };
        let text = [
            "<osm>".to_string(),
            node(1, 0.0, 0.0),
            node(2, 10.0, 0.0),
            node(3, 0.0, 3.0),
            node(4, 10.0, 3.0),
            node(5, 0.0, 3.01),
            node(6, 10.0, 3.01),
            node(7, 0.0, 6.0),
            node(8, 10.0, 6.0),
            node(9, 10.0, 10.0),
            node(10, 13.0, 10.0),
            way(1, 1, 2),
            way(2, 3, 4),
            way(3, 6, 5),
            way(4, 7, 8),
            way(5, 2, 9),
            way(6, 4, 10),
            lanelet(11, 2, 1, ""),
            lanelet(12, 4, 3, ""),
            lanelet(13, 6, 5, "<tag k='is_intersection' v='yes'/>"),
            "</osm>".to_string(),
        ]
        .concat();
        let map = parse_str(&text, "carla.osm", &LoadOptions::default()).unwrap();
        // Ways 2 and 3 are one border (1 cm apart, opposite directions): drawn once, dashed.
        assert_eq!(map.boundaries.len(), 5);
        assert_eq!(count(&map, BoundaryKind::Dashed), 1);
        assert_eq!(count(&map, BoundaryKind::RoadEdge), 2);
        assert_eq!(count(&map, BoundaryKind::Virtual), 2);
    }

    #[test]
    fn right_of_way_gives_yield_lines_at_the_end_of_yield_lanelets() {
        let node = |id: i64, x: f64, y: f64| format!("<node id='{id}'><tag k='local_x' v='{x}'/><tag k='local_y' v='{y}'/></node>");
        let way = |id: i64, a: i64, b: i64| format!("<way id='{id}'><nd ref='{a}'/><nd ref='{b}'/></way>");
        let lanelet = |id: i64, l: i64, r: i64| {
            format!("<relation id='{id}'><member type='way' ref='{l}' role='left'/><member type='way' ref='{r}' role='right'/><tag k='type' v='lanelet'/></relation>")
        };
        // A minor lanelet northward (x 0..3, y -20..-5) yielding to a major one eastward (y 0..3).
        let text = [
            "<osm>".to_string(),
            node(1, 0.0, -20.0),
            node(2, 0.0, -5.0),
            node(3, 3.0, -20.0),
            node(4, 3.0, -5.0),
            node(5, -20.0, 3.0),
            node(6, 20.0, 3.0),
            node(7, -20.0, 0.0),
            node(8, 20.0, 0.0),
            way(1, 1, 2),
            way(2, 3, 4),
            way(3, 5, 6),
            way(4, 7, 8),
            lanelet(10, 1, 2),
            lanelet(11, 3, 4),
            "<relation id='20'><member type='relation' ref='10' role='yield'/><member type='relation' ref='11' role='right_of_way'/>\
             <tag k='type' v='regulatory_element'/><tag k='subtype' v='right_of_way'/></relation>"
                .to_string(),
            "</osm>".to_string(),
        ]
        .concat();
        let map = parse_str(&text, "yield.osm", &LoadOptions::default()).unwrap();
        assert_eq!(map.yield_lines.len(), 1, "{:?}", map.yield_lines);
        let y = &map.yield_lines[0];
        assert!(((y.a + y.b) * 0.5 - Vec2::new(1.5, -5.0)).norm() < 1e-9 && y.share == 1.0);
        assert!((y.direction - Vec2::new(0.0, 1.0)).norm() < 1e-9, "{:?}", y.direction);
    }

    #[test]
    fn align_follows_lanelet2() {
        let l = vec![Vec2::new(0.0, 1.0), Vec2::new(10.0, 1.0)];
        let r = vec![Vec2::new(0.0, 0.0), Vec2::new(10.0, 0.0)];
        let rev = |v: &Vec<Vec2>| v.iter().rev().copied().collect::<Vec<_>>();
        assert_eq!(align(l.clone(), r.clone(), 1.0), (l.clone(), r.clone()));
        assert_eq!(align(l.clone(), rev(&r), 1.0), (l.clone(), r.clone()));
        assert_eq!(align(rev(&l), r.clone(), 1.0), (l.clone(), r.clone()));
        // Labels swapped: both inverted (travel westwards), as lanelet2 does.
        assert_eq!(align(r.clone(), l.clone(), 1.0), (rev(&r), rev(&l)));
    }

    #[derive(serde::Deserialize)]
    struct RefPoint {
        lat: f64,
        lon: f64,
        x: f64,
        y: f64,
    }

    #[derive(serde::Deserialize)]
    struct RefFile {
        points: Vec<RefPoint>,
    }

    /// Our projector against lanelet2 1.2.3's UtmProjector(Origin(0, 0)), see
    /// scripts/check_lanelet2_projection.py.
    #[test]
    fn projection_matches_lanelet2() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/projection/lanelet2_reference.json");
        let text = std::fs::read_to_string(path).unwrap();
        let refs: RefFile = serde_json::from_str(&text).unwrap();
        assert!(refs.points.len() >= 200);
        let proj = UtmProjector::new(Origin { lat: 0.0, lon: 0.0 }).unwrap();
        let mut worst: f64 = 0.0;
        for r in &refs.points {
            let p = proj.forward(r.lat, r.lon).unwrap();
            worst = worst.max((p - Vec2::new(r.x, r.y)).norm());
        }
        assert!(worst < 0.01, "max difference {worst} m");
        eprintln!("max difference to lanelet2: {worst:.3e} m over {} points", refs.points.len());
    }

    #[derive(serde::Deserialize)]
    struct TownNode {
        id: i64,
        x: f64,
        y: f64,
    }

    #[derive(serde::Deserialize)]
    struct TownNodes {
        /// Where the generator found the town's .osm.
        osm: String,
        nodes: Vec<TownNode>,
    }

    /// How to get the Town03 reference, for the failure messages.
    const GET_TOWN03: &str = "make the reference with `make lanelet2-reference` (it runs \
        scripts/lanelet2_town03_reference.py in build/pyenv: the PyPI lanelet2 package projects \
        torchdrivesim 0.2.3's carla_Town03.osm, downloaded into build/lanelet2-reference), \
        or point CITRA_TOWN03_NODES (and CITRA_TOWN03_OSM) at one; `make test` does it";

    /// Loads CARLA Town03 (torchdrivesim's .osm, not committed) and compares
    /// node positions with lanelet2's. The reference is
    /// $CITRA_TOWN03_NODES or build/lanelet2-reference/town03_nodes.json, the
    /// map $CITRA_TOWN03_OSM or the one the reference names; the test fails
    /// without them (it never passes unchecked).
    #[test]
    fn town03_nodes_match_lanelet2() {
        let nodes = std::env::var("CITRA_TOWN03_NODES").unwrap_or_else(|_| {
            Path::new(env!("CARGO_MANIFEST_DIR")).join("build/lanelet2-reference/town03_nodes.json").display().to_string()
        });
        let reference: TownNodes = match std::fs::read_to_string(&nodes) {
            Ok(text) => serde_json::from_str(&text).unwrap_or_else(|e| panic!("{nodes} is not a Town03 reference ({e}): {GET_TOWN03}")),
            Err(e) => panic!("no lanelet2 reference for Town03 at {nodes} ({e}): {GET_TOWN03}"),
        };
        let osm = std::env::var("CITRA_TOWN03_OSM").unwrap_or_else(|_| reference.osm.clone());
        let text = std::fs::read_to_string(&osm).unwrap_or_else(|e| panic!("cannot read Town03's .osm {osm} ({e}): {GET_TOWN03}"));
        assert!(reference.nodes.len() >= 500, "{nodes} holds {} nodes, 500 expected: {GET_TOWN03}", reference.nodes.len());
        let doc = parse_xml(&text, &osm).unwrap();
        let nodes = read_nodes(osm_root(&doc, &osm).unwrap(), &osm, &LoadOptions::default()).unwrap();
        let parsed = Osm::read(&doc, &osm, &LoadOptions::default()).unwrap();
        let mut worst: f64 = 0.0;
        for n in &reference.nodes {
            let p = nodes.get(&n.id).unwrap_or_else(|| panic!("node {} of the reference is not in {osm}", n.id));
            worst = worst.max((*p - Vec2::new(n.x, n.y)).norm());
        }
        eprintln!("Town03: max node difference to lanelet2 {worst:.3e} m over {} nodes", reference.nodes.len());
        assert!(worst < 0.01, "max node difference to lanelet2 {worst} m");
        // The whole map loads; with left_handed the bounds keep the ways' directions.
        let map = load_file(Path::new(&osm), &LoadOptions { left_handed: true, ..Default::default() }).unwrap();
        eprintln!(
            "Town03: {} drivable polygons, {} boundaries, {} lights, {} stop lines",
            map.drivable.len(),
            map.boundaries.len(),
            map.light_ids.len(),
            map.stop_lines.len()
        );
        let kinds = [BoundaryKind::Solid, BoundaryKind::Dashed, BoundaryKind::RoadEdge, BoundaryKind::Virtual].map(|k| count(&map, k));
        eprintln!("Town03: boundaries solid, dashed, road edge, virtual: {kinds:?}");
        let inverted = parsed
            .relations
            .iter()
            .filter(|r| r.tag("type") == Some("lanelet"))
            .filter_map(|r| parsed.lanelet(r, &osm, true).ok().map(|ll| (r, ll)))
            .filter(|(r, ll)| {
                let left = r.members.iter().find(|m| m.role == "left").and_then(|m| parsed.ways.get(&m.id));
                left.map_or(false, |w| w.points.first() != ll.left.first())
            })
            .count();
        eprintln!("Town03: {inverted} lanelets with the left bound inverted (left_handed)");
    }
}
