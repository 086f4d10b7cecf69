//! Light programs loaded onto a map of any format: our own program file
//! (docs/map-json.md, "Light-program files") or torchdrivesim's CARLA
//! traffic-light controller ([`super::torchdrivesim`]). A map is immutable,
//! so loading programs makes a new map: the same geometry, lanes and lights,
//! with the file's programs in place of the map's own.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::json::Program;
use super::load_util::{format_error, read_map_file};
use super::{LightProgram, LightState, LoadOptions, Map, MapParts};
use crate::error::{Error, Result};

/// The value of a light-program file's `format` field.
pub const FORMAT: &str = "citra-light-programs";
/// The only version this code reads and writes.
pub const VERSION: u64 = 1;

/// Which kind of file holds the programs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ProgramFormat {
    /// Our JSON light-program file.
    #[default]
    Citra,
    /// torchdrivesim's `*_traffic_light_controller.json` with its `*_stoplines.json`.
    Torchdrivesim,
}

/// How to load programs onto a map.
#[derive(Debug, Clone, PartialEq)]
pub struct ProgramOptions {
    pub format: ProgramFormat,
    /// torchdrivesim: the stop-line file; None: the controller file's
    /// sibling (`X_traffic_light_controller.json` -> `X_stoplines.json`).
    pub stop_lines: Option<PathBuf>,
    /// torchdrivesim: the map was loaded with `left_handed` (CARLA): mirror
    /// the file's y the same way before matching.
    pub left_handed: bool,
    /// torchdrivesim: a map light takes the controller light whose stop
    /// line is nearest, if that is within this many metres.
    pub match_radius: f64,
    /// Seconds into each program's cycle at scene time 0, one per program
    /// in file order; replaces the file's offsets (and `random_start`).
    pub offsets: Option<Vec<f64>>,
    /// Start each program at the beginning of a phase drawn from `seed`
    /// (as torchdrivesim's state machines reset), instead of the file's offset.
    pub random_start: bool,
    pub seed: u64,
}

impl Default for ProgramOptions {
    fn default() -> Self {
        ProgramOptions { format: ProgramFormat::Citra, stop_lines: None, left_handed: false, match_radius: 3.0, offsets: None, random_start: false, seed: 0 }
    }
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    format: String,
    version: u64,
    programs: Vec<Program>,
}

/// Loads the programs of `path` for `map` (its lights, in its frame).
pub fn load_programs(map: &Map, path: &Path, opts: &ProgramOptions) -> Result<Vec<LightProgram>> {
    if !(opts.match_radius.is_finite() && opts.match_radius >= 0.0) {
        return Err(Error::invalid(format!("match_radius is {}; it must be finite and >= 0", opts.match_radius)));
    }
    let (text, source) = read_map_file(path)?;
    let mut programs = match opts.format {
        ProgramFormat::Citra => parse_programs(&text, &source, map)?,
        ProgramFormat::Torchdrivesim => {
            let stop_path = match &opts.stop_lines {
                Some(p) => p.clone(),
                None => super::torchdrivesim::sibling_stop_lines(path)?,
            };
            let (stops, stop_source) = read_map_file(&stop_path)?;
            super::torchdrivesim::programs(map, &text, &source, &stops, &stop_source, opts)?
        }
    };
    set_start(&mut programs, opts, &source)?;
    Ok(programs)
}

/// Parses a light-program file naming `map`'s lights.
pub fn parse_programs(text: &str, source: &str, map: &Map) -> Result<Vec<LightProgram>> {
    let value: serde_json::Value = serde_json::from_str(text).map_err(|e| format_error(source, format!("malformed JSON: {e}")))?;
    let obj = value.as_object().ok_or_else(|| format_error(source, "expected a JSON object"))?;
    match obj.get("format").and_then(|f| f.as_str()) {
        Some(FORMAT) => {}
        Some(other) => return Err(format_error(source, format!("format is '{other}', expected '{FORMAT}'"))),
        None => return Err(format_error(source, format!("no \"format\": \"{FORMAT}\" field"))),
    }
    match obj.get("version") {
        Some(v) if v.as_u64() == Some(VERSION) => {}
        Some(v) => return Err(format_error(source, format!("version {v} is not supported (this build reads version {VERSION})"))),
        None => return Err(format_error(source, "no \"version\" field")),
    }
    let file: File = serde_json::from_value(value).map_err(|e| format_error(source, e))?;
    let light = |id: &str, what: &str| -> Result<usize> {
        map.light_index(id).ok_or_else(|| format_error(source, format!("{what}: the map ({}) has no light '{id}'", map.source)))
    };
    file.programs.iter().map(|p| p.to_program(&light)).collect()
}

/// The map's programs as a light-program file (compact JSON).
pub fn programs_to_string(map: &Map) -> String {
    let file = File { format: FORMAT.into(), version: VERSION, programs: map.programs.iter().map(|p| Program::of(p, &map.light_ids)).collect() };
    serde_json::to_string(&file).unwrap_or_default()
}

/// Offsets from the options: given ones, or a random phase start per program.
fn set_start(programs: &mut [LightProgram], opts: &ProgramOptions, source: &str) -> Result<()> {
    if let Some(offsets) = &opts.offsets {
        if offsets.len() != programs.len() {
            return Err(Error::invalid(format!("{} offsets given, {source} has {} programs", offsets.len(), programs.len())));
        }
        for (k, (p, &o)) in programs.iter_mut().zip(offsets).enumerate() {
            p.offset = crate::error::check_finite(&format!("offsets[{k}]"), o)?;
        }
    } else if opts.random_start {
        let mut state = opts.seed;
        for p in programs.iter_mut().filter(|p| !p.phases.is_empty()) {
            let k = (splitmix64(&mut state) % p.phases.len() as u64) as usize;
            p.offset = p.phases[..k].iter().map(|ph| ph.duration).sum();
        }
    }
    Ok(())
}

/// A small, well-mixed generator: the same seed gives the same starts on
/// every platform.
fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Map {
    /// A new map with `programs` in place of this map's own (checked as any
    /// loader's). The geometry, lanes and lights are the same; the indices
    /// are rebuilt, so this costs about what loading the map did after parsing.
    pub fn with_light_programs(&self, programs: Vec<LightProgram>, source: &str) -> Result<Map> {
        let parts = MapParts {
            drivable: self.drivable.clone(),
            boundaries: self.boundaries.clone(),
            light_ids: self.light_ids.clone(),
            stop_lines: self.stop_lines.clone(),
            programs,
            lanes: self.lanes.clone(),
            yield_lines: self.yield_lines.clone(),
        };
        // Already in the right-handed frame: no mirror again.
        Map::new(parts, source, &LoadOptions::default())
    }

    /// The state the map's programs give each light at scene time `t`
    /// (what a scene running them shows during the step that starts at t).
    /// Lights no program controls are Off; where programs overlap, the
    /// later program wins, as in a scene.
    pub fn program_light_states(&self, t: f64, out: &mut [LightState]) {
        out.iter_mut().for_each(|s| *s = LightState::Off);
        self.apply_light_programs(t, out);
    }

    /// Writes the programs' states at scene time `t` over `lights`, leaving
    /// lights no program controls as they are (a scene's step).
    pub fn apply_light_programs(&self, t: f64, lights: &mut [LightState]) {
        for prog in self.programs.iter().filter(|p| !p.phases.is_empty()) {
            let phase = prog.phase_at(t);
            for (k, &light) in prog.lights.iter().enumerate() {
                if let Some(s) = lights.get_mut(light) {
                    *s = phase.states[k];
                }
            }
        }
    }

    /// The last program that controls light `light` (the one whose state a
    /// scene shows), if any.
    pub fn light_program_of(&self, light: usize) -> Option<usize> {
        self.programs.iter().rposition(|p| p.lights.contains(&light))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::load_util::test_support::fixture;
    use crate::map::{json, lanelet2};

    fn tiny_osm() -> Map {
        lanelet2::load_file(&fixture("tiny.osm"), &LoadOptions { left_handed: true, ..Default::default() }).unwrap()
    }

    /// A program file onto a Lanelet2 map (which has none): the new map runs
    /// it, the old one is unchanged, and it saves and loads back the same.
    #[test]
    fn a_program_file_loads_onto_a_lanelet2_map() {
        let map = tiny_osm();
        assert!(map.programs.is_empty() && map.light_ids == ["100"]);
        let text = r#"{"format": "citra-light-programs", "version": 1, "programs": [
            {"name": "j", "lights": ["100"], "offset": 2, "phases": [
                {"duration": 10, "states": ["green"]}, {"duration": 3, "states": ["yellow"]}, {"duration": 7, "states": ["red"]}]}]}"#;
        let progs = parse_programs(text, "p.json", &map).unwrap();
        let with = map.with_light_programs(progs, "tiny.osm + p.json").unwrap();
        assert!(map.programs.is_empty());
        let mut s = [LightState::Off];
        for (t, want) in [(0.0, LightState::Green), (7.9, LightState::Green), (8.0, LightState::Yellow), (11.0, LightState::Red), (18.0, LightState::Green)] {
            with.program_light_states(t, &mut s);
            assert_eq!(s[0], want, "t = {t}");
        }
        assert_eq!(with.light_program_of(0), Some(0));
        assert_eq!(json::to_string(&with.with_light_programs(vec![], "x").unwrap()), json::to_string(&map));
        let back = parse_programs(&programs_to_string(&with), "saved.json", &map).unwrap();
        assert_eq!(back, with.programs);
    }

    #[test]
    fn bad_program_files_are_refused_naming_the_fault() {
        let map = tiny_osm();
        let bad = |text: &str| parse_programs(text, "p.json", &map).unwrap_err().message;
        assert!(bad("[]").contains("expected a JSON object"));
        assert!(bad(r#"{"format": "citra-map", "version": 1}"#).contains("format is 'citra-map'"));
        assert!(bad(r#"{"format": "citra-light-programs", "version": 3, "programs": []}"#).contains("version 3 is not supported"));
        let unknown = r#"{"format": "citra-light-programs", "version": 1, "programs": [{"name": "j", "lights": ["7"], "phases": [{"duration": 1, "states": ["red"]}]}]}"#;
        assert!(bad(unknown).contains("program 'j': the map") && bad(unknown).contains("has no light '7'"));
        let extra = r#"{"format": "citra-light-programs", "version": 1, "programs": [], "colour": 1}"#;
        assert!(bad(extra).contains("unknown field `colour`"));
        // Phases are checked as a map's programs are.
        let zero = r#"{"format": "citra-light-programs", "version": 1, "programs": [{"name": "j", "lights": ["100"], "phases": [{"duration": 0, "states": ["red"]}]}]}"#;
        let progs = parse_programs(zero, "p.json", &map).unwrap();
        assert!(map.with_light_programs(progs, "p.json").unwrap_err().message.contains("phase 0 has duration 0"));
    }

    #[test]
    fn offsets_replace_the_file_and_random_starts_begin_phases() {
        let phase = |d: f64| crate::map::LightPhase { duration: d, states: vec![] };
        let prog = LightProgram { name: "p".into(), lights: vec![], phases: vec![phase(2.0), phase(20.0), phase(5.0)], offset: 1.0 };
        let mut ps = vec![prog.clone(), prog.clone()];
        set_start(&mut ps, &ProgramOptions { offsets: Some(vec![3.0, 22.0]), ..Default::default() }, "f").unwrap();
        assert_eq!((ps[0].offset, ps[1].offset), (3.0, 22.0));
        assert!(set_start(&mut ps, &ProgramOptions { offsets: Some(vec![1.0]), ..Default::default() }, "f").unwrap_err().message.contains("1 offsets given, f has 2"));
        assert!(set_start(&mut ps, &ProgramOptions { offsets: Some(vec![1.0, f64::NAN]), ..Default::default() }, "f").is_err());
        let mut seen = std::collections::BTreeSet::new();
        for seed in 0..64 {
            let mut ps = vec![prog.clone(); 3];
            set_start(&mut ps, &ProgramOptions { random_start: true, seed, ..Default::default() }, "f").unwrap();
            let mut again = vec![prog.clone(); 3];
            set_start(&mut again, &ProgramOptions { random_start: true, seed, ..Default::default() }, "f").unwrap();
            assert_eq!(ps, again);
            seen.extend(ps.iter().map(|p| p.offset as u64));
        }
        assert_eq!(seen.into_iter().collect::<Vec<_>>(), [0, 2, 22]);
    }
}
