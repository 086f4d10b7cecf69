//! torchdrivesim's CARLA traffic-light files (PyPI torchdrivesim 0.2.3,
//! `resources/maps/carla_TownXX/`), played as light programs on a map.
//!
//! - `carla_TownXX_traffic_light_controller.json`: a list of state
//!   machines, each a list of phases `{"state": int, "next_state": int,
//!   "duration": seconds (a string or a number), "actor_states": {actor id:
//!   "red" | "yellow" | "green"}}`. A machine is one program: its phases in
//!   the order of `next_state` from its lowest `state` (the chain must run
//!   through every phase and back), offset 0 (phase `lowest` starts at scene
//!   time 0 with its full duration) unless the options say otherwise.
//! - `carla_TownXX_stoplines.json`: a list of `{"actor_id": int,
//!   "agent_type": "traffic_light" | "stop_sign" | "yield_sign", "x", "y",
//!   ...}` boxes in CARLA's frame; only traffic lights are read.
//!
//! Matching, as onnx/citra_eval/towns.py did in Python: each map light
//! takes the controller light (actor) whose stop-line box centre is nearest
//! to the light's position (the mean of its stop lines' middle points), if
//! that is within `match_radius` (3 m by default; one Town03 light has its
//! nearest 25 m away and stays unmatched). A map light without stop lines,
//! or unmatched, is in no program (it stays Off unless the host sets it).
//! An actor missing from a phase shows Off in that phase; other state
//! names ("off", "unknown") too.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::light_programs::ProgramOptions;
use super::load_util::format_error;
use super::{LightPhase, LightProgram, LightState, Map};
use crate::error::Result;
use crate::geometry::Vec2;

#[derive(Deserialize)]
#[serde(untagged)]
enum Seconds {
    Number(f64),
    Text(String),
}

#[derive(Deserialize)]
struct Phase {
    state: i64,
    next_state: i64,
    duration: Seconds,
    actor_states: BTreeMap<String, String>,
}

#[derive(Deserialize)]
struct Stop {
    actor_id: i64,
    agent_type: String,
    x: f64,
    y: f64,
}

/// The stop-line file beside a controller file.
pub(super) fn sibling_stop_lines(controller: &Path) -> Result<PathBuf> {
    const SUFFIX: &str = "_traffic_light_controller.json";
    let name = controller.file_name().and_then(|n| n.to_str()).unwrap_or_default();
    let stem = name.strip_suffix(SUFFIX).or_else(|| name.strip_suffix(&format!("{SUFFIX}.gz")));
    match stem {
        Some(stem) => Ok(controller.with_file_name(format!("{stem}_stoplines.json"))),
        None => Err(crate::error::Error::invalid(format!(
            "{}: the name does not end in {SUFFIX}, so its stop-line file cannot be found: give stop_lines_path",
            controller.display()
        ))),
    }
}

/// The controller's state machines as programs on `map`'s lights.
pub(super) fn programs(map: &Map, controller: &str, source: &str, stop_lines: &str, stop_source: &str, opts: &ProgramOptions) -> Result<Vec<LightProgram>> {
    let machines: Vec<Vec<Phase>> = serde_json::from_str(controller).map_err(|e| format_error(source, format!("not a torchdrivesim traffic-light controller: {e}")))?;
    let stops: Vec<Stop> = serde_json::from_str(stop_lines).map_err(|e| format_error(stop_source, format!("not a torchdrivesim stop-line file: {e}")))?;
    let actor_of = match_lights(map, &stops, stop_source, opts)?;
    machines.iter().enumerate().map(|(k, m)| program(k, m, &actor_of, source)).collect()
}

/// Per map light, the actor id it plays (None: unmatched).
fn match_lights(map: &Map, stops: &[Stop], source: &str, opts: &ProgramOptions) -> Result<Vec<Option<String>>> {
    let sign = if opts.left_handed { -1.0 } else { 1.0 };
    let mut lights = Vec::new();
    for (i, s) in stops.iter().filter(|s| s.agent_type == "traffic_light").enumerate() {
        let p = Vec2::new(s.x, sign * s.y);
        if !p.is_finite() {
            return Err(format_error(source, format!("traffic light {i} (actor {}) has a non-finite position", s.actor_id)));
        }
        lights.push((p, s.actor_id.to_string()));
    }
    Ok((0..map.light_ids.len())
        .map(|light| {
            let at = map.light_position(light)?;
            let (d, actor) = lights.iter().map(|(p, a)| ((*p - at).norm(), a)).min_by(|x, y| x.0.total_cmp(&y.0))?;
            (d <= opts.match_radius).then(|| actor.clone())
        })
        .collect())
}

fn program(k: usize, machine: &[Phase], actor_of: &[Option<String>], source: &str) -> Result<LightProgram> {
    let what = format!("state machine {k}");
    let by_state: HashMap<i64, &Phase> = machine.iter().map(|p| (p.state, p)).collect();
    if by_state.len() != machine.len() {
        return Err(format_error(source, format!("{what}: two phases have the same state number")));
    }
    let Some(&first) = by_state.keys().min() else {
        return Err(format_error(source, format!("{what} has no phases")));
    };
    // The cycle from the lowest state: every phase once, then back.
    let mut order = Vec::with_capacity(machine.len());
    let mut s = first;
    loop {
        let p = by_state.get(&s).ok_or_else(|| format_error(source, format!("{what}: next_state {s} is not a state of it")))?;
        if order.len() == machine.len() {
            return Err(format_error(source, format!("{what}: next_state does not lead back to state {first}")));
        }
        order.push(*p);
        s = p.next_state;
        if s == first {
            break;
        }
    }
    if order.len() != machine.len() {
        return Err(format_error(source, format!("{what}: {} of its {} phases are off the cycle from state {first}", machine.len() - order.len(), machine.len())));
    }
    let lights: Vec<usize> = (0..actor_of.len()).filter(|&l| actor_of[l].as_ref().is_some_and(|a| machine.iter().any(|p| p.actor_states.contains_key(a)))).collect();
    let mut phases = Vec::with_capacity(order.len());
    for p in order {
        let duration = match &p.duration {
            Seconds::Number(v) => *v,
            Seconds::Text(t) => t.trim().parse::<f64>().map_err(|_| format_error(source, format!("{what} state {}: duration '{t}' is not a number", p.state)))?,
        };
        let states = lights
            .iter()
            .map(|&l| {
                let actor = actor_of[l].as_deref().unwrap_or_default();
                match p.actor_states.get(actor).map(|s| s.to_ascii_lowercase()).as_deref() {
                    Some("red") => LightState::Red,
                    Some("yellow") => LightState::Yellow,
                    Some("green") => LightState::Green,
                    _ => LightState::Off,
                }
            })
            .collect();
        phases.push(LightPhase { duration, states });
    }
    let actors: Vec<&str> = machine.first().map(|p| p.actor_states.keys().map(String::as_str).collect()).unwrap_or_default();
    Ok(LightProgram { name: format!("torchdrivesim {k} ({})", actors.join(" ")), lights, phases, offset: 0.0 })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::{LoadOptions, MapParts, StopLine};

    /// Light a at (0, 0) (a stop line across y = -2..2), light b at (10, 3)
    /// (y = 1..5) in the map frame, light c with no stop line.
    fn map() -> Map {
        let sl = |x: f64, y: f64, light| StopLine { a: Vec2::new(x, y - 2.0), b: Vec2::new(x, y + 2.0), direction: Vec2::new(1.0, 0.0), light };
        let parts = MapParts {
            drivable: vec![vec![Vec2::new(-20.0, -5.0), Vec2::new(30.0, -5.0), Vec2::new(30.0, 5.0), Vec2::new(-20.0, 5.0)]],
            light_ids: vec!["a".into(), "b".into(), "c".into()],
            stop_lines: vec![sl(0.0, 0.0, 0), sl(10.0, 3.0, 1)],
            ..Default::default()
        };
        Map::new(parts, "m", &LoadOptions::default()).unwrap()
    }

    const CONTROLLER: &str = r#"[[
        {"actor_states": {"7": "green", "8": "red"}, "duration": "20", "state": 1, "next_state": 2},
        {"actor_states": {"7": "red", "8": "red"}, "duration": 2, "state": 0, "next_state": 1},
        {"actor_states": {"7": "yellow", "8": "green"}, "duration": "5", "state": 2, "next_state": 0}]]"#;

    #[test]
    fn machines_become_programs_on_the_nearest_lights() {
        // Actor 7 is 0.5 m from light a; actor 8 at y = -3 in CARLA's frame
        // (y south) is b once mirrored; 9 is a stop sign.
        let stops = r#"[{"actor_id": 7, "agent_type": "traffic_light", "x": 0.5, "y": 0.0, "length": 1, "width": 4, "orientation": 0},
                        {"actor_id": 8, "agent_type": "traffic_light", "x": 10.0, "y": -3.0},
                        {"actor_id": 9, "agent_type": "stop_sign", "x": 0.0, "y": 0.0}]"#;
        let opts = ProgramOptions { left_handed: true, ..Default::default() };
        let progs = programs(&map(), CONTROLLER, "c.json", stops, "s.json", &opts).unwrap();
        assert_eq!(progs.len(), 1);
        let p = &progs[0];
        assert_eq!(p.lights, [0, 1]);
        // From the lowest state (0) along next_state: 0 -> 1 -> 2.
        let got: Vec<(f64, Vec<LightState>)> = p.phases.iter().map(|ph| (ph.duration, ph.states.clone())).collect();
        use LightState::*;
        assert_eq!(got, [(2.0, vec![Red, Red]), (20.0, vec![Green, Red]), (5.0, vec![Yellow, Green])]);
        assert_eq!(p.offset, 0.0);
        // Within 0.4 m only b matches; not mirrored, b's actor is 6 m away.
        let near = ProgramOptions { match_radius: 0.4, ..opts.clone() };
        assert_eq!(programs(&map(), CONTROLLER, "c.json", stops, "s.json", &near).unwrap()[0].lights, [1]);
        let unmirrored = ProgramOptions { left_handed: false, ..Default::default() };
        assert_eq!(programs(&map(), CONTROLLER, "c.json", stops, "s.json", &unmirrored).unwrap()[0].lights, [0]);
    }

    #[test]
    fn broken_files_are_refused_naming_the_fault() {
        let stops = r#"[{"actor_id": 7, "agent_type": "traffic_light", "x": 0.0, "y": 0.0}]"#;
        let err = |c: &str, s: &str| programs(&map(), c, "c.json", s, "s.json", &ProgramOptions::default()).unwrap_err().message;
        assert!(err("{}", stops).starts_with("c.json: not a torchdrivesim traffic-light controller"));
        assert!(err(CONTROLLER, "[{}]").starts_with("s.json: not a torchdrivesim stop-line file"));
        let dangling = r#"[[{"actor_states": {}, "duration": 1, "state": 0, "next_state": 5}]]"#;
        assert!(err(dangling, stops).contains("state machine 0: next_state 5 is not a state of it"));
        let off_cycle = r#"[[{"actor_states": {}, "duration": 1, "state": 0, "next_state": 0},
                             {"actor_states": {}, "duration": 1, "state": 1, "next_state": 0}]]"#;
        assert!(err(off_cycle, stops).contains("1 of its 2 phases are off the cycle"));
        let no_way_back = r#"[[{"actor_states": {}, "duration": 1, "state": 0, "next_state": 1},
                               {"actor_states": {}, "duration": 1, "state": 1, "next_state": 1}]]"#;
        assert!(err(no_way_back, stops).contains("does not lead back to state 0"));
        let words = r#"[[{"actor_states": {}, "duration": "soon", "state": 0, "next_state": 0}]]"#;
        assert!(err(words, stops).contains("duration 'soon' is not a number"));
        assert!(err("[[]]", stops).contains("state machine 0 has no phases"));
    }

    #[test]
    fn the_stop_line_file_is_found_beside_the_controller() {
        let p = sibling_stop_lines(Path::new("/m/carla_Town01_traffic_light_controller.json")).unwrap();
        assert_eq!(p, Path::new("/m/carla_Town01_stoplines.json"));
        assert!(sibling_stop_lines(Path::new("/m/lights.json")).unwrap_err().message.contains("give stop_lines_path"));
    }
}
