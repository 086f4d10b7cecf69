//! citra's own map format: JSON with the canonical map's parts, so that any
//! loaded map can be saved and loaded back unchanged. Documented in
//! docs/map-json.md. Unknown fields are refused, so a typo is an error, not
//! a silently missing part.

use std::collections::HashMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::load_util::{format_error, read_map_file};
use super::{BoundaryKind, Lane, LaneBoundary, LightPhase, LightProgram, LightState, LoadOptions, Map, MapParts, StopLine, YieldLine};
use crate::error::Result;
use crate::geometry::Vec2;

/// The value of the `format` field.
pub const FORMAT: &str = "citra-map";
/// The only version this code reads and writes.
pub const VERSION: u64 = 1;

type Point = [f64; 2];

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    format: String,
    version: u64,
    #[serde(default)]
    drivable: Vec<Vec<Point>>,
    #[serde(default)]
    boundaries: Vec<Boundary>,
    #[serde(default)]
    lights: Vec<String>,
    #[serde(default)]
    stop_lines: Vec<Stop>,
    #[serde(default)]
    programs: Vec<Program>,
    /// Left out when empty, so that a map without lanes is written as before.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    lanes: Vec<JsonLane>,
    /// Left out when empty, as lanes.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    yield_lines: Vec<Yield>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Yield {
    a: Point,
    b: Point,
    direction: Point,
    /// The share of the lane's links that yield, in (0, 1]; 1 when left out.
    #[serde(default = "one")]
    share: f32,
}

fn one() -> f32 {
    1.0
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct JsonLane {
    id: String,
    centre_line: Vec<Point>,
    width: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    speed_limit: Option<f64>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    successors: Vec<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    left: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    right: Option<String>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Boundary {
    kind: BoundaryKind,
    points: Vec<Point>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Stop {
    a: Point,
    b: Point,
    direction: Point,
    light: String,
}

/// A light program as JSON (also the entries of a light-program file,
/// see [`super::light_programs`]).
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct Program {
    pub(super) name: String,
    pub(super) lights: Vec<String>,
    #[serde(default)]
    pub(super) offset: f64,
    pub(super) phases: Vec<Phase>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct Phase {
    pub(super) duration: f64,
    pub(super) states: Vec<LightState>,
}

impl Program {
    /// A program as JSON, naming lights by their ids in `light_ids`.
    pub(super) fn of(p: &LightProgram, light_ids: &[String]) -> Program {
        let name = |i: usize| light_ids.get(i).cloned().unwrap_or_default();
        Program {
            name: p.name.clone(),
            lights: p.lights.iter().map(|&l| name(l)).collect(),
            offset: p.offset,
            phases: p.phases.iter().map(|ph| Phase { duration: ph.duration, states: ph.states.clone() }).collect(),
        }
    }

    /// The program with light ids resolved by `light` (id, what) -> index.
    pub(super) fn to_program(&self, light: &dyn Fn(&str, &str) -> Result<usize>) -> Result<LightProgram> {
        let what = format!("program '{}'", self.name);
        let lights = self.lights.iter().map(|id| light(id, &what)).collect::<Result<Vec<_>>>()?;
        let phases = self.phases.iter().map(|ph| LightPhase { duration: ph.duration, states: ph.states.clone() }).collect();
        Ok(LightProgram { name: self.name.clone(), lights, phases, offset: self.offset })
    }
}

/// Loads a citra JSON map file.
pub fn load_file(path: &Path, opts: &LoadOptions) -> Result<Map> {
    let (text, source) = read_map_file(path)?;
    parse_str(&text, &source, opts)
}

/// Parses a citra JSON map; `source` names it in error messages.
pub fn parse_str(text: &str, source: &str, opts: &LoadOptions) -> Result<Map> {
    // Format and version first, so that a newer file gets a clear message
    // rather than one about a field this version does not know.
    let value: serde_json::Value = serde_json::from_str(text).map_err(|e| format_error(source, format!("malformed JSON: {e}")))?;
    check_header(&value, source)?;
    let file: File = serde_json::from_value(value).map_err(|e| format_error(source, e))?;
    let parts = to_parts(file, source)?;
    Map::new(parts, source, opts)
}

/// Writes a map in this format (compact JSON). Load it back with
/// `left_handed: false`: the map is already in the right-handed frame.
pub fn to_string(map: &Map) -> String {
    let pt = |p: &Vec2| [p.x, p.y];
    let name = |i: usize| map.light_ids.get(i).cloned().unwrap_or_default();
    let file = File {
        format: FORMAT.to_string(),
        version: VERSION,
        drivable: map.drivable.iter().map(|poly| poly.iter().map(pt).collect()).collect(),
        boundaries: map.boundaries.iter().map(|b| Boundary { kind: b.kind, points: b.points.iter().map(pt).collect() }).collect(),
        lights: map.light_ids.clone(),
        stop_lines: map
            .stop_lines
            .iter()
            .map(|s| Stop { a: pt(&s.a), b: pt(&s.b), direction: pt(&s.direction), light: name(s.light) })
            .collect(),
        programs: map.programs.iter().map(|p| Program::of(p, &map.light_ids)).collect(),
        lanes: map
            .lanes
            .iter()
            .map(|l| {
                let id = |i: usize| map.lanes.get(i).map(|o| o.id.clone()).unwrap_or_default();
                JsonLane {
                    id: l.id.clone(),
                    centre_line: l.centre.iter().map(pt).collect(),
                    width: l.width,
                    speed_limit: l.speed_limit,
                    successors: l.successors.iter().map(|&s| id(s)).collect(),
                    left: l.left.map(id),
                    right: l.right.map(id),
                }
            })
            .collect(),
        yield_lines: map.yield_lines.iter().map(|y| Yield { a: pt(&y.a), b: pt(&y.b), direction: pt(&y.direction), share: y.share }).collect(),
    };
    // Serialising plain structs of numbers and strings cannot fail.
    serde_json::to_string(&file).unwrap_or_default()
}

fn check_header(value: &serde_json::Value, source: &str) -> Result<()> {
    let Some(obj) = value.as_object() else {
        return Err(format_error(source, "expected a JSON object"));
    };
    match obj.get("format").and_then(|f| f.as_str()) {
        Some(FORMAT) => {}
        Some(other) => return Err(format_error(source, format!("format is '{other}', expected '{FORMAT}'"))),
        None => return Err(format_error(source, format!("no \"format\": \"{FORMAT}\" field"))),
    }
    match obj.get("version") {
        Some(v) if v.as_u64() == Some(VERSION) => Ok(()),
        Some(v) => Err(format_error(source, format!("version {v} is not supported (this build reads version {VERSION})"))),
        None => Err(format_error(source, "no \"version\" field")),
    }
}

fn to_parts(file: File, source: &str) -> Result<MapParts> {
    let v = |p: Point| Vec2::new(p[0], p[1]);
    let index: HashMap<&str, usize> = file.lights.iter().enumerate().map(|(i, id)| (id.as_str(), i)).collect();
    let light = |id: &str, what: &str| -> Result<usize> {
        index.get(id).copied().ok_or_else(|| format_error(source, format!("{what}: light '{id}' is not in \"lights\"")))
    };
    let mut stop_lines = Vec::with_capacity(file.stop_lines.len());
    for (i, s) in file.stop_lines.iter().enumerate() {
        let light = light(&s.light, &format!("stop line {i}"))?;
        let direction = v(s.direction);
        // As citra_map_from_geometry: a zero direction would never flag a red light.
        if !(direction.is_finite() && direction.norm() > 0.0) {
            return Err(format_error(source, format!("stop line {i}: direction must be finite and non-zero, not {:?}", s.direction)));
        }
        // A direction that is a unit vector already (every saved map's) is
        // kept bit for bit: normalising it again may move it by an ulp, and
        // a saved map must load back exactly.
        let direction = if (direction.norm() - 1.0).abs() <= 4.0 * f64::EPSILON { direction } else { direction.normalized() };
        stop_lines.push(StopLine { a: v(s.a), b: v(s.b), direction, light });
    }
    let mut yield_lines = Vec::with_capacity(file.yield_lines.len());
    for (i, y) in file.yield_lines.iter().enumerate() {
        let direction = v(y.direction);
        if !(direction.is_finite() && direction.norm() > 0.0) {
            return Err(format_error(source, format!("yield line {i}: direction must be finite and non-zero, not {:?}", y.direction)));
        }
        let direction = if (direction.norm() - 1.0).abs() <= 4.0 * f64::EPSILON { direction } else { direction.normalized() };
        yield_lines.push(YieldLine { a: v(y.a), b: v(y.b), direction, share: y.share });
    }
    let programs = file.programs.iter().map(|p| p.to_program(&light)).collect::<Result<Vec<_>>>()?;
    let lanes = lanes_to_parts(&file.lanes, source)?;
    Ok(MapParts {
        lanes,
        drivable: file.drivable.into_iter().map(|poly| poly.into_iter().map(v).collect()).collect(),
        boundaries: file
            .boundaries
            .into_iter()
            .map(|b| LaneBoundary { kind: b.kind, points: b.points.into_iter().map(v).collect() })
            .collect(),
        light_ids: file.lights,
        stop_lines,
        programs,
        yield_lines,
    })
}

/// Lanes refer to each other by id; the map by index.
fn lanes_to_parts(lanes: &[JsonLane], source: &str) -> Result<Vec<Lane>> {
    let mut index: HashMap<&str, usize> = HashMap::with_capacity(lanes.len());
    for (i, l) in lanes.iter().enumerate() {
        if index.insert(l.id.as_str(), i).is_some() {
            return Err(format_error(source, format!("lane id '{}' appears twice", l.id)));
        }
    }
    let find = |from: &str, role: &str, id: &str| -> Result<usize> {
        index.get(id).copied().ok_or_else(|| format_error(source, format!("lane '{from}': {role} '{id}' is not in \"lanes\"")))
    };
    let mut out = Vec::with_capacity(lanes.len());
    for l in lanes {
        out.push(Lane {
            id: l.id.clone(),
            centre: l.centre_line.iter().map(|p| Vec2::new(p[0], p[1])).collect(),
            width: l.width,
            speed_limit: l.speed_limit,
            successors: l.successors.iter().map(|s| find(&l.id, "successor", s)).collect::<Result<_>>()?,
            left: l.left.as_deref().map(|s| find(&l.id, "left", s)).transpose()?,
            right: l.right.as_deref().map(|s| find(&l.id, "right", s)).transpose()?,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::ErrorKind;

    use crate::map::load_util::test_support::fixture;

    /// tiny.json: a 4-arm crossroads of two 7 m wide roads, an east-west road
    /// (x -50..50, y -3.5..3.5) and a north-south one, with a light per arm.
    #[test]
    fn tiny_json() {
        let map = load_file(&fixture("tiny.json"), &LoadOptions::default()).unwrap_or_else(|e| panic!("{}", e.message));
        assert_eq!(map.drivable.len(), 2);
        assert!(map.is_drivable(Vec2::new(-30.0, 2.0)));
        assert!(map.is_drivable(Vec2::new(1.0, 30.0)));
        assert!(!map.is_drivable(Vec2::new(20.0, 20.0)));
        let kinds: Vec<BoundaryKind> = map.boundaries.iter().map(|b| b.kind).collect();
        assert_eq!(kinds, [BoundaryKind::RoadEdge, BoundaryKind::Dashed, BoundaryKind::Solid, BoundaryKind::Virtual]);
        assert_eq!(map.light_ids, ["west", "north"]);
        assert_eq!(map.stop_lines.len(), 2);
        let s = &map.stop_lines[1];
        assert_eq!(map.light_ids[s.light], "north");
        assert_eq!(s.direction, Vec2::new(0.0, -1.0)); // normalised from [0, -2]
        let p = &map.programs[0];
        assert_eq!(p.offset, 5.0);
        assert_eq!(p.phase_at(0.0).states, [LightState::Green, LightState::Red]);
        assert_eq!(p.phase_at(26.0).states, [LightState::Red, LightState::Green]); // cycle 5 + 26 = 31
        assert_eq!(p.phase_at(49.0).states, [LightState::Red, LightState::Yellow]);
        // cycle 54
    }

    fn same_map(a: &Map, b: &Map) {
        let close = |p: &Vec2, q: &Vec2| (*p - *q).norm() < 1e-9;
        assert_eq!(a.drivable.len(), b.drivable.len());
        for (x, y) in a.drivable.iter().zip(&b.drivable) {
            assert!(x.len() == y.len() && x.iter().zip(y).all(|(p, q)| close(p, q)));
        }
        assert_eq!(a.boundaries.len(), b.boundaries.len());
        for (x, y) in a.boundaries.iter().zip(&b.boundaries) {
            assert!(x.kind == y.kind && x.points.iter().zip(&y.points).all(|(p, q)| close(p, q)));
        }
        assert_eq!(a.light_ids, b.light_ids);
        assert_eq!(a.stop_lines.len(), b.stop_lines.len());
        for (x, y) in a.stop_lines.iter().zip(&b.stop_lines) {
            assert!(close(&x.a, &y.a) && close(&x.b, &y.b) && close(&x.direction, &y.direction) && x.light == y.light);
        }
        assert_eq!(a.programs, b.programs);
        assert_eq!(a.yield_lines, b.yield_lines);
    }

    #[test]
    fn round_trips() {
        let opts = LoadOptions::default();
        let maps = [
            super::super::sumo::load_file(&fixture("tiny.net.xml"), &opts).unwrap(),
            super::super::lanelet2::load_file(&fixture("tiny.osm"), &LoadOptions { left_handed: true, ..opts }).unwrap(),
            load_file(&fixture("tiny.json"), &opts).unwrap(),
            // a minor road into a major one: a yield line (tiny.net.xml's minor links are inside its junction)
            super::super::sumo::parse_str(
                "<net><edge id='m'><lane id='m_0' shape='0,-20 0,-5'/></edge><edge id='M'><lane id='M_0' shape='-20,0 -5,0'/></edge>\
                 <connection from='m' to='o' fromLane='0' toLane='0' state='m'/><connection from='M' to='o' fromLane='0' toLane='0' state='M'/></net>",
                "minor.net.xml",
                &opts,
            )
            .unwrap(),
        ];
        assert_eq!(maps[3].yield_lines.len(), 1);
        for map in &maps {
            let text = to_string(map);
            let back = parse_str(&text, "saved.json", &opts).unwrap_or_else(|e| panic!("{}", e.message));
            same_map(map, &back);
            // Bit for bit thanks to serde_json's float_roundtrip feature (Cargo.toml).
            assert_eq!(to_string(&back), text);
        }
    }

    fn format_error_of(name: &str) -> String {
        crate::map::load_util::test_support::format_error_of(load_file, name)
    }

    #[test]
    fn malformed_files() {
        assert!(format_error_of("bad_truncated.json").contains("malformed JSON"));
        assert!(format_error_of("bad_version.json").contains("version 2 is not supported"));
        assert!(format_error_of("bad_unknown_field.json").contains("unknown field `colour`"));
        assert!(format_error_of("bad_light_ref.json").contains("stop line 0: light 'south' is not in \"lights\""));
        assert!(format_error_of("bad_coordinate.json").contains("invalid type: string \"1.5\""));
        let e = load_file(&fixture("missing.json"), &LoadOptions::default()).unwrap_err();
        assert_eq!(e.kind, ErrorKind::Io);
    }

    #[test]
    fn malformed_strings() {
        let bad = |text: &str| parse_str(text, "s.json", &LoadOptions::default()).unwrap_err().message;
        assert!(bad("[]").contains("expected a JSON object"));
        assert!(bad("{}").contains("no \"format\""));
        assert!(bad(r#"{"format": "geojson", "version": 1}"#).contains("format is 'geojson'"));
        assert!(bad(r#"{"format": "citra-map"}"#).contains("no \"version\""));
        assert!(bad(r#"{"format": "citra-map", "version": 1}"#).contains("no drivable area"));
        let base = r#"{"format": "citra-map", "version": 1, "drivable": [[[0,0],[1,0],[1,1]]]"#;
        assert!(parse_str(&format!("{base}}}"), "s.json", &LoadOptions::default()).is_ok());
        assert!(bad(&format!(r#"{base}, "boundaries": [{{"kind": "wavy", "points": []}}]}}"#)).contains("unknown variant `wavy`"));
        assert!(bad(&format!(r#"{base}, "programs": [{{"name": "p", "lights": [], "phases": []}}]}}"#)).contains("has no phases"));
        assert!(bad(&format!(r#"{base}, "lights": ["a", "a"]}}"#)).contains("appears twice"));
        assert!(bad(&format!(r#"{base}, "drivable": [[[1e999, 0]]]}}"#)).starts_with("s.json: "));
        let zero_dir = r#", "lights": ["l"], "stop_lines": [{"a": [0, 0], "b": [0, 1], "direction": [0, 0], "light": "l"}]}"#;
        assert!(bad(&format!("{base}{zero_dir}")).contains("stop line 0: direction must be finite and non-zero"));
    }
}
