//! The logic of every fuzz target, in one self-contained file so that
//! `tests/hardening.rs` can include it (`#[path]`) and replay the committed
//! corpora and crash inputs through exactly the same code in `cargo test`.
//!
//! Each function takes the fuzzer's bytes and panics on a bug: a panic
//! inside the library, an undocumented status, a failed call that changed
//! the scene, a non-finite state, a loaded map that does not save and load
//! back.
#![allow(clippy::missing_safety_doc)]
#![allow(dead_code)]

use std::ffi::{c_char, CStr, CString};
use std::path::PathBuf;
use std::ptr::{null, null_mut};
use std::sync::{Arc, OnceLock};

use citra::capi::map::*;
use citra::capi::model::*;
use citra::capi::render::*;
use citra::capi::runtime::*;
use citra::capi::{agents::*, conditions::*, events::*, lights::*, reports::*, scene::*};
use citra::capi::status::*;
use citra::error::ErrorKind;
use citra::kinematics::State;
use citra::map::{LoadOptions, Map};
use citra::model::ModelSpec;
use citra::render::RasterSpec;
use citra::scene::{AgentConfig, ControlMode, Scene, SceneConfig};

/// The repository root (this file is compiled from `fuzz/` and from the root).
pub fn root() -> PathBuf {
    let d = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    if d.join("onnx/models/fixture.onnx").exists() {
        d
    } else {
        d.parent().map(PathBuf::from).unwrap_or(d)
    }
}

/// Loads ONNX Runtime: `$CITRA_ONNXRUNTIME` if set, else the fetched copy.
pub fn init_runtime() {
    static DONE: OnceLock<()> = OnceLock::new();
    DONE.get_or_init(|| {
        let status = if std::env::var_os("CITRA_ONNXRUNTIME").is_some_and(|v| !v.is_empty()) {
            unsafe { citra_runtime_init(null()) }
        } else {
            let p = CString::new(root().join("third_party/onnxruntime/libonnxruntime.so").to_string_lossy().into_owned()).unwrap();
            unsafe { citra_runtime_init(p.as_ptr()) }
        };
        assert!(matches!(status, citra_status::Ok | citra_status::Runtime), "runtime init: {status:?}");
    });
}

// ---------------------------------------------------------------- maps

/// Which loader a map target drives.
#[derive(Debug, Clone, Copy)]
pub enum MapKind {
    Lanelet2,
    Sumo,
    Json,
}

type Parse = fn(&str, &str, &LoadOptions) -> citra::error::Result<Map>;

fn parser(kind: MapKind) -> Parse {
    match kind {
        MapKind::Lanelet2 => citra::map::lanelet2::parse_str,
        MapKind::Sumo => citra::map::sumo::parse_str,
        MapKind::Json => citra::map::json::parse_str,
    }
}

/// Parses the bytes (as lossy UTF-8) with default options and with
/// left-handed + a lat/lon origin; a map that loads must be finite, save and
/// load back as JSON, and render and step without trouble.
pub fn map_target(kind: MapKind, data: &[u8]) {
    let text = String::from_utf8_lossy(data);
    let parse = parser(kind);
    for opts in [LoadOptions::default(), LoadOptions { left_handed: true, origin_lat: 49.0, origin_lon: 8.4, ..LoadOptions::default() }] {
        match parse(&text, "fuzz", &opts) {
            Ok(map) => check_map(map),
            Err(e) => {
                assert!(matches!(e.kind, ErrorKind::MapFormat | ErrorKind::InvalidArgument), "{kind:?}: unexpected error kind {:?}: {}", e.kind, e.message);
                assert!(e.message.starts_with("fuzz"), "{kind:?}: the message does not name the source: {}", e.message);
            }
        }
    }
}

fn check_map(map: Map) {
    let b = map.bounds;
    assert!(b.min.is_finite() && b.max.is_finite(), "bounds not finite: {b:?}");
    assert!(map.drivable.iter().all(|p| p.len() >= 3 && p.iter().all(|q| q.is_finite())));
    assert!(map.stop_lines.iter().all(|s| s.light < map.light_ids.len() && s.direction.is_finite()));
    // Any loaded map saves as JSON and loads back (README: "any loaded map can be converted").
    let text = citra::map::json::to_string(&map);
    let back = citra::map::json::parse_str(&text, "saved", &LoadOptions::default())
        .unwrap_or_else(|e| panic!("a loaded map does not load back from its JSON: {}", e.message));
    assert_eq!(back.drivable.len(), map.drivable.len());
    assert_eq!(back.light_ids, map.light_ids);
    assert_eq!(back.stop_lines.len(), map.stop_lines.len());
    // Render a birdview at the centre and step a host agent there.
    let centre = (b.min + b.max) * 0.5;
    let map = Arc::new(map);
    let mut scene = Scene::without_model(map.clone(), RasterSpec::standard(), SceneConfig::default());
    let st = State { x: centre.x, y: centre.y, heading: 0.3, speed: 1.0 };
    let Ok(id) = scene.add_agent(AgentConfig::default(), st, ControlMode::Host) else { return };
    if !map.programs.is_empty() {
        scene.run_light_programs(true).expect("a map with programs runs them");
    }
    let mut buf = vec![0.0f32; scene.raster().len()];
    scene.render_birdview(id, &mut buf).expect("birdview of a loaded map");
    if let Some(i) = buf.iter().position(|v| !(0.0..=1.0).contains(v)) {
        let plane = scene.raster().plane_len();
        panic!("birdview value {} outside [0, 1] in channel {:?} pixel {}", buf[i], scene.raster().channels[i / plane], i % plane);
    }
    scene.step().expect("a host-only step");
}

// ---------------------------------------------------------------- model spec

/// The model-metadata check: Ok gives a usable spec, Err a ModelMismatch.
pub fn model_spec_target(data: &[u8]) {
    let text = String::from_utf8_lossy(data);
    match ModelSpec::from_json(&text, "fuzz") {
        Ok(s) => {
            assert!(s.raster.len() > 0 && s.raster.view_radius().is_finite());
            let l = s.limits;
            for v in [l.max_acceleration, l.max_deceleration, l.max_steering, l.max_speed] {
                assert!(v.is_finite() && v > 0.0);
            }
            assert!(s.recurrent_size >= 1 && s.latent_size >= 1);
            let r = s.rules;
            for ((name, lo, hi, _), v) in citra::model::spec::StepRules::BOUNDS.iter().zip([r.dt, r.waypoint_radius, r.target_speed_tolerance]) {
                assert!(*lo <= v && v <= *hi, "{name} {v} outside [{lo}, {hi}]");
            }
            for name in citra::model::spec::INPUTS.iter().chain(citra::model::spec::OUTPUTS.iter()) {
                assert!(s.expected_shape(name).iter().skip(1).all(|&d| d >= 1));
            }
        }
        Err(e) => {
            assert_eq!(e.kind, ErrorKind::ModelMismatch, "{}", e.message);
            assert!(e.message.starts_with("fuzz: "), "{}", e.message);
        }
    }
}

// ---------------------------------------------------------------- the C API

struct Handles {
    /// The fixture model, and the fixture that answers NaN.
    models: [usize; 2],
    /// tiny.json (lights and programs), a geometry map (one light, no programs).
    maps: [usize; 2],
}

fn handles() -> &'static Handles {
    static H: OnceLock<Handles> = OnceLock::new();
    H.get_or_init(|| {
        init_runtime();
        let model = |p: PathBuf| {
            let c = CString::new(p.to_string_lossy().into_owned()).unwrap();
            let mut m = null_mut();
            let s = unsafe { citra_model_load_file(c.as_ptr(), &mut m) };
            assert_eq!(s, citra_status::Ok, "{}: {}", p.display(), last_error());
            m as usize
        };
        let r = root();
        let json = CString::new(r.join("tests/fixtures/maps/tiny.json").to_string_lossy().into_owned()).unwrap();
        let mut tiny = null_mut();
        assert_eq!(unsafe { citra_map_load_json(json.as_ptr(), null(), &mut tiny) }, citra_status::Ok, "{}", last_error());
        let pts = [citra_point { x: -100.0, y: -10.0 }, citra_point { x: 100.0, y: -10.0 }, citra_point { x: 100.0, y: 10.0 }, citra_point { x: -100.0, y: 10.0 }];
        let polys = [citra_polygon { points: pts.as_ptr(), len: 4 }];
        let id = CString::new("L1").unwrap();
        let stops = [citra_stop_line { a: citra_point { x: 0.0, y: -10.0 }, b: citra_point { x: 0.0, y: 0.0 }, direction: citra_point { x: 1.0, y: 0.0 }, light_id: id.as_ptr() }];
        let g = citra_map_geometry { size: std::mem::size_of::<citra_map_geometry>(), polygons: polys.as_ptr(), polygon_count: 1, triangles: null(), triangle_count: 0, boundaries: null(), boundary_count: 0, stop_lines: stops.as_ptr(), stop_line_count: 1, ..Default::default() };
        let mut geo = null_mut();
        assert_eq!(unsafe { citra_map_from_geometry(&g, null(), &mut geo) }, citra_status::Ok, "{}", last_error());
        Handles {
            models: [model(r.join("onnx/models/fixture.onnx")), model(r.join("tests/fixtures/models/nan_output.onnx"))],
            maps: [tiny as usize, geo as usize],
        }
    })
}

pub fn last_error() -> String {
    unsafe { CStr::from_ptr(citra_last_error_message()) }.to_string_lossy().into_owned()
}

/// The fuzzer's bytes as a stream of values; zeros once it runs out.
pub struct Bytes<'a> {
    data: &'a [u8],
    pos: usize,
}

impl<'a> Bytes<'a> {
    pub fn new(data: &'a [u8]) -> Self {
        Bytes { data, pos: 0 }
    }
    pub fn done(&self) -> bool {
        self.pos >= self.data.len()
    }
    pub fn u8(&mut self) -> u8 {
        let v = self.data.get(self.pos).copied().unwrap_or(0);
        self.pos += 1;
        v
    }
    fn take<const N: usize>(&mut self) -> [u8; N] {
        let mut b = [0u8; N];
        for x in b.iter_mut() {
            *x = self.u8();
        }
        b
    }
    pub fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }
    pub fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take())
    }
    /// A float: mostly plausible values near the map, often a special one.
    pub fn f64(&mut self) -> f64 {
        const SPECIAL: [f64; 20] = [
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            0.0,
            -0.0,
            1.0e308,
            -1.0e308,
            1.0e7,
            1.0e7 + 1.0,
            -1.0e7 - 1.0,
            f64::MIN_POSITIVE,
            5.0e-324,
            -1.0,
            200.0,
            200.000001,
            1.0e200,
            -5.0e5,
            50.0,
            f64::MAX,
            f64::EPSILON,
        ];
        match self.u8() % 8 {
            0 => SPECIAL[self.u8() as usize % SPECIAL.len()],
            1 => f64::from_bits(self.u64()),
            2 => self.u32() as f64 * 1.0e-3,
            _ => (self.u8() as f64 - 128.0) * 0.5 + self.u8() as f64 / 256.0,
        }
    }
    /// A length: small, or huge (as a negative C size would be).
    pub fn len(&mut self, small: usize) -> usize {
        match self.u8() % 8 {
            0 => usize::MAX,
            1 => isize::MAX as usize + 1,
            2 => usize::MAX / 2 + self.u8() as usize,
            3 => self.u32() as usize,
            _ => self.u8() as usize % (small + 1),
        }
    }
}

/// How a caller buffer is passed: a real one of `len` elements, NULL, or a
/// dangling non-NULL pointer (only with lengths no real buffer could have:
/// the library must refuse them before touching memory).
enum Buf {
    Real,
    Null,
    Dangling,
}

fn buf_kind(b: &mut Bytes, len: usize, elem: usize) -> Buf {
    let impossible = len > isize::MAX as usize / elem.max(1);
    match b.u8() % 8 {
        0 => Buf::Null,
        1 if impossible => Buf::Dangling,
        _ if impossible || len > 1 << 22 => Buf::Null,
        _ => Buf::Real,
    }
}

fn dangling<T>() -> *mut T {
    std::ptr::NonNull::<T>::dangling().as_ptr()
}

/// Statuses a call may give, beyond the ones any scene call may give for a
/// NULL or dead scene.
fn expect(status: citra_status, allowed: &[citra_status], what: &str) {
    assert_ne!(status, citra_status::Panic, "{what}: the library panicked: {}", last_error());
    assert!(
        status == citra_status::Ok || allowed.contains(&status),
        "{what}: undocumented status {status:?} ({})",
        last_error()
    );
    if status != citra_status::Ok {
        assert!(!last_error().is_empty(), "{what}: failed with {status:?} but left no message");
    }
}

use citra_status as S;

/// Everything observable about a scene, floats as bits.
fn snapshot(scene: *const citra_scene, recurrent: usize) -> Option<Vec<u64>> {
    let mut steps = 0u64;
    let mut n = 0usize;
    if unsafe { citra_scene_counts(scene, &mut steps, &mut n) } != S::Ok {
        return None;
    }
    let mut reports = vec![empty_report(); n];
    let mut len = 0usize;
    let s = unsafe { citra_scene_get_agents(scene, reports.as_mut_ptr(), REPORT, n, &mut len) };
    assert_eq!(s, S::Ok, "get_agents: {}", last_error());
    assert_eq!(len, n);
    let mut out = vec![steps, n as u64];
    // The last step's events are part of what a failed call must not change.
    let mut count = 0usize;
    assert_eq!(unsafe { citra_scene_events(scene, null_mut(), EVENT, 0, &mut count) }, S::Ok, "events: {}", last_error());
    let mut events = vec![empty_event(); count];
    assert_eq!(unsafe { citra_scene_events(scene, events.as_mut_ptr(), EVENT, count, &mut count) }, S::Ok);
    for e in &events {
        assert_eq!(e.step, steps, "events belong to the last step");
        out.extend([e.size as u64, e.step, e.agent, e.kind as u64, e.other_agent, e.index as u64]);
    }
    let mut h = vec![0f32; recurrent];
    for r in &reports {
        out.extend(report_bits(r));
        if recurrent > 0 {
            let s = unsafe { citra_scene_get_recurrent_state(scene, r.id, h.as_mut_ptr(), h.len()) };
            assert_eq!(s, S::Ok, "get_recurrent_state: {}", last_error());
            out.extend(h.iter().map(|v| v.to_bits() as u64));
        }
    }
    Some(out)
}

const REPORT: usize = std::mem::size_of::<citra_agent_report>();
const EVENT: usize = std::mem::size_of::<citra_event>();

fn empty_event() -> citra_event {
    citra_event { size: 0, step: 0, agent: 0, kind: 0, other_agent: 0, index: 0 }
}

fn empty_report() -> citra_agent_report {
    citra_agent_report {
        size: REPORT,
        id: 0,
        state: citra_agent_state::default(),
        mode: 0,
        waypoints_total: 0,
        waypoints_reached: 0,
        has_target_speed: false,
        target_speed: 0.0,
        target_speed_reached: false,
        target_speed_ever_reached: false,
        collision: false,
        collided_with: 0,
        off_road: false,
        red_light: false,
        collision_steps: 0,
        off_road_steps: 0,
        red_light_violations: 0,
        collision_events: 0,
        off_road_events: 0,
    }
}

fn report_bits(r: &citra_agent_report) -> Vec<u64> {
    vec![
        r.id,
        r.state.x.to_bits(),
        r.state.y.to_bits(),
        r.state.heading.to_bits(),
        r.state.speed.to_bits(),
        r.mode as u64,
        r.waypoints_total,
        r.waypoints_reached,
        r.has_target_speed as u64,
        r.target_speed.to_bits(),
        r.target_speed_reached as u64,
        r.target_speed_ever_reached as u64,
        r.collision as u64,
        r.collided_with,
        r.off_road as u64,
        r.red_light as u64,
        r.collision_steps,
        r.off_road_steps,
        r.red_light_violations,
        r.collision_events,
        r.off_road_events,
    ]
}

fn check_finite_states(scene: *const citra_scene) {
    let mut n = 0usize;
    if unsafe { citra_scene_counts(scene, null_mut(), &mut n) } != S::Ok {
        return;
    }
    let mut reports = vec![empty_report(); n];
    let mut len = 0;
    assert_eq!(unsafe { citra_scene_get_agents(scene, reports.as_mut_ptr(), REPORT, n, &mut len) }, S::Ok);
    for r in &reports {
        let s = r.state;
        assert!(s.x.is_finite() && s.y.is_finite() && s.heading.is_finite() && s.speed.is_finite(), "agent {} state {s:?}", r.id);
        assert!((0.0..=200.0).contains(&s.speed), "agent {} speed {}", r.id, s.speed);
        assert!(r.waypoints_reached <= r.waypoints_total);
    }
}

/// A scene driven by a sequence of C calls decoded from the bytes.
pub fn capi_target(data: &[u8]) {
    let h = handles();
    let mut b = Bytes::new(data);
    let head = b.u8();
    let nan_model = head & 1 == 1 && head & 0x80 == 0x80; // rare: a model that answers NaN
    let model = h.models[nan_model as usize] as *const citra_model;
    let map = h.maps[(head >> 1) as usize & 1] as *const citra_map;
    let map_has_programs = (head >> 1) & 1 == 0;
    let light_names: &[&str] = if map_has_programs { &["west", "north"] } else { &["L1"] };
    let cfg = citra_scene_config { size: std::mem::size_of::<citra_scene_config>(), seed: b.u64(), event_mask: u32::MAX };
    let mut info = citra_model_info {
        size: std::mem::size_of::<citra_model_info>(),
        raster_width: 0,
        raster_height: 0,
        raster_channels: 0,
        meters_per_pixel: 0.0,
        ego_col: 0.0,
        ego_row: 0.0,
        recurrent_size: 0,
        latent_size: 0,
        max_acceleration: 0.0,
        max_deceleration: 0.0,
        max_steering: 0.0,
        max_speed: 0.0,
    };
    assert_eq!(unsafe { citra_model_get_info(model, &mut info) }, S::Ok);
    let mut scene: *mut citra_scene = null_mut();
    expect(unsafe { citra_scene_new(model, map, &cfg, &mut scene) }, &[], "scene_new");
    let mut recurrent = info.recurrent_size;
    let mut render_only = false;
    let mut ids: Vec<u64> = Vec::new();
    let mut max_id = 0u64;
    let mut steps = 0;
    // A freed scene pointer kept to check it is refused.
    let mut dead: *mut citra_scene = null_mut();
    let mut ops = 0;
    while !b.done() && ops < 300 {
        ops += 1;
        let op = b.u8() % 32;
        // Which scene the call goes to: mostly the live one.
        let target = match b.u8() % 32 {
            0 => null_mut(),
            1 if !dead.is_null() => dead,
            _ => scene,
        };
        let live = target == scene;
        let base: &[citra_status] = if live { &[] } else { &[S::NullPointer, S::InvalidHandle] };
        let id = match b.u8() % 8 {
            0 => 0,
            1 => u64::MAX,
            2 => max_id + 1,
            3 => b.u64(),
            _ if !ids.is_empty() => ids[b.u8() as usize % ids.len()],
            _ => 1,
        };
        let known = ids.contains(&id);
        // The live scene before the call: only a successful change may alter it.
        let before = snapshot(scene, recurrent);
        let allowed = |extra: &[citra_status]| -> Vec<citra_status> { base.iter().chain(extra.iter()).copied().collect() };
        let status: citra_status;
        let what: &str;
        let mut changes = false;
        match op {
            0 | 1 | 2 => {
                what = "add_agent";
                let size = std::mem::size_of::<citra_agent_config>();
                let cfg = citra_agent_config { size, length: b.f64(), width: b.f64(), rear_axle_offset: b.f64() };
                let plain = citra_agent_config { size, length: 4.0 + (b.u8() % 8) as f64 * 0.5, width: 1.8, rear_axle_offset: 1.3 };
                let st = citra_agent_state { x: b.f64(), y: b.f64(), heading: b.f64(), speed: b.f64() };
                let mode = match b.u8() % 8 {
                    0 => b.u32(),
                    1 | 2 => 1,
                    _ => 0,
                };
                let cfgp: *const citra_agent_config = match b.u8() % 4 {
                    0 => null(),
                    1 => &cfg,
                    _ => &plain,
                };
                let mut out = 0xDEAD_BEEFu64;
                let outp: *mut u64 = if b.u8() % 16 == 0 { null_mut() } else { &mut out };
                let n = ids.len();
                if n >= 48 {
                    continue;
                }
                status = unsafe { citra_scene_add_agent(target, cfgp, &st, mode, outp) };
                expect(status, &allowed(&[S::InvalidArgument, S::NullPointer]), what);
                if status == S::Ok {
                    assert!(out > max_id, "ids are never reused: {out} after {max_id}");
                    max_id = out;
                    ids.push(out);
                    changes = true;
                } else if !outp.is_null() {
                    assert_eq!(out, 0xDEAD_BEEF, "add_agent wrote its out-param on error");
                }
            }
            3 => {
                what = "remove_agent";
                status = unsafe { citra_scene_remove_agent(target, id) };
                expect(status, &allowed(&[S::NotFound]), what);
                if live {
                    assert_eq!(status == S::Ok, known, "remove_agent {id}");
                }
                if status == S::Ok {
                    ids.retain(|&x| x != id);
                    changes = true;
                }
            }
            4 | 5 => {
                what = "set_agent_state";
                let st = citra_agent_state { x: b.f64(), y: b.f64(), heading: b.f64(), speed: b.f64() };
                let p: *const citra_agent_state = if b.u8() % 16 == 0 { null() } else { &st };
                status = unsafe { citra_scene_set_agent_state(target, id, p) };
                expect(status, &allowed(&[S::InvalidArgument, S::NotFound, S::NullPointer]), what);
                changes = status == S::Ok;
            }
            6 => {
                what = "set_agent_states";
                let count = b.len(8);
                let kind = buf_kind(&mut b, count, 32);
                let real = count.min(64);
                let idv: Vec<u64> = (0..real).map(|_| if ids.is_empty() || b.u8() % 8 == 0 { b.u64() } else { ids[b.u8() as usize % ids.len()] }).collect();
                let sts: Vec<citra_agent_state> = (0..real).map(|_| citra_agent_state { x: b.f64(), y: b.f64(), heading: b.f64(), speed: b.f64() }).collect();
                let (ip, sp): (*const u64, *const citra_agent_state) = match kind {
                    Buf::Real if count <= real => (idv.as_ptr(), sts.as_ptr()),
                    Buf::Dangling => (dangling(), dangling()),
                    _ => (null(), null()),
                };
                let count = if matches!(kind, Buf::Real) { count.min(real) } else { count };
                status = unsafe { citra_scene_set_agent_states(target, ip, sp, count) };
                expect(status, &allowed(&[S::InvalidArgument, S::NotFound, S::NullPointer]), what);
                changes = status == S::Ok;
            }
            7 => {
                what = "set_control_mode";
                let mode = if b.u8() % 4 == 0 { b.u32() } else { b.u8() as u32 % 2 };
                status = unsafe { citra_scene_set_control_mode(target, id, mode) };
                expect(status, &allowed(&[S::InvalidArgument, S::NotFound]), what);
                changes = status == S::Ok;
            }
            8 | 9 => {
                what = "set_waypoints";
                let count = match b.u8() % 16 {
                    0 => 100_001,
                    1 => 5_000,
                    _ => b.len(6),
                };
                let kind = buf_kind(&mut b, count, 16);
                let real = if count <= 100_001 { count } else { 0 };
                let (x0, y0, spread) = (b.f64(), b.f64(), b.u8() as f64);
                let pts: Vec<citra_point> = (0..real)
                    .map(|k| if k < 8 { citra_point { x: b.f64(), y: b.f64() } } else { citra_point { x: x0 + k as f64 % spread, y: y0 } })
                    .collect();
                let p: *const citra_point = match kind {
                    Buf::Real if real == count => pts.as_ptr(),
                    Buf::Dangling => dangling(),
                    _ => null(),
                };
                status = unsafe { citra_scene_set_waypoints(target, id, p, count) };
                expect(status, &allowed(&[S::InvalidArgument, S::NotFound, S::NullPointer]), what);
                changes = status == S::Ok;
            }
            10 | 11 => {
                what = "set_target_speed";
                let v = b.f64();
                status = if b.u8() % 4 == 0 { unsafe { citra_scene_clear_target_speed(target, id) } } else { unsafe { citra_scene_set_target_speed(target, id, v) } };
                expect(status, &allowed(&[S::InvalidArgument, S::NotFound]), what);
                changes = status == S::Ok;
            }
            12 => {
                what = "set_light_state";
                let name = match b.u8() % 6 {
                    0 => CString::new("nope").unwrap(),
                    1 => CString::new("").unwrap(),
                    2 => CString::new(vec![0xffu8, 0xfe, b'a']).unwrap(),
                    _ => CString::new(light_names[b.u8() as usize % light_names.len()]).unwrap(),
                };
                let p = if b.u8() % 16 == 0 { null() } else { name.as_ptr() };
                let v = if b.u8() % 8 == 0 { b.u32() } else { b.u8() as u32 % 4 };
                status = unsafe { citra_scene_set_light_state(target, p, v) };
                expect(status, &allowed(&[S::InvalidArgument, S::NotFound, S::NullPointer]), what);
            }
            13 => {
                what = "set_light_states";
                let count = b.len(3);
                let kind = buf_kind(&mut b, count, 4);
                let vals: Vec<u32> = (0..count.min(8)).map(|_| if b.u8() % 8 == 0 { b.u32() } else { b.u8() as u32 % 4 }).collect();
                let p: *const u32 = match kind {
                    Buf::Real if count <= 8 => vals.as_ptr(),
                    Buf::Dangling => dangling(),
                    _ => null(),
                };
                status = unsafe { citra_scene_set_light_states(target, p, count) };
                expect(status, &allowed(&[S::InvalidArgument, S::NullPointer]), what);
            }
            14 => {
                what = "run_light_programs";
                let on = b.u8() % 2 == 0;
                status = unsafe { citra_scene_run_light_programs(target, on) };
                expect(status, &allowed(&[S::InvalidArgument]), what);
                if live && on {
                    assert_eq!(status == S::Ok, map_has_programs);
                }
            }
            15..=19 => {
                what = "step";
                if steps >= 12 {
                    continue;
                }
                steps += 1;
                let mut t = citra_step_timings { size: std::mem::size_of::<citra_step_timings>(), ..Default::default() };
                let tp: *mut citra_step_timings = if b.u8() % 2 == 0 { null_mut() } else { &mut t };
                status = unsafe { citra_scene_step(target, tp) };
                let mut extra = vec![];
                if nan_model {
                    extra.push(S::NonFiniteOutput);
                }
                if render_only {
                    extra.push(S::NoModel);
                }
                expect(status, &allowed(&extra), what);
                if status == S::Ok {
                    changes = true;
                    assert!(t.render >= 0.0 && t.model >= 0.0 && t.kinematics_and_checks >= 0.0);
                }
            }
            20 => {
                what = "get_agent";
                let mut r = empty_report();
                r.id = 0x5EED;
                let p: *mut citra_agent_report = if b.u8() % 16 == 0 { null_mut() } else { &mut r };
                status = unsafe { citra_scene_get_agent(target, id, p) };
                expect(status, &allowed(&[S::NotFound, S::NullPointer]), what);
                if live && !p.is_null() {
                    assert_eq!(status == S::Ok, known);
                    if status == S::Ok {
                        assert_eq!(r.id, id);
                    } else {
                        assert_eq!(r.id, 0x5EED, "get_agent wrote its out-param on error");
                    }
                }
            }
            21 => {
                what = "get_agents";
                let cap = b.len(64);
                let kind = buf_kind(&mut b, cap, std::mem::size_of::<citra_agent_report>());
                let mut v = vec![empty_report(); cap.min(64)];
                let p: *mut citra_agent_report = match kind {
                    Buf::Real if cap <= 64 => v.as_mut_ptr(),
                    _ => null_mut(),
                };
                let cap = if p.is_null() { cap } else { cap.min(64) };
                let mut len = usize::MAX;
                let lp: *mut usize = if b.u8() % 16 == 0 { null_mut() } else { &mut len };
                // Now and then an element size below the first layout (refused) or a shorter one.
                // (never a longer one: the buffer's stride is REPORT).
                let first_layout = std::mem::offset_of!(citra_agent_report, collision_events);
                let size = match b.u8() % 16 {
                    0 => b.u8() as usize % first_layout,
                    1 => first_layout,
                    _ => REPORT,
                };
                status = unsafe { citra_scene_get_agents(target, p, size, cap, lp) };
                expect(status, &allowed(&[S::BufferTooSmall, S::NullPointer, S::InvalidArgument]), what);
                assert!(status != S::InvalidArgument || size < first_layout);
                if live && status == S::Ok {
                    assert_eq!(len, ids.len());
                }
            }
            22 => {
                what = "get_recurrent_state";
                let len = if b.u8() % 2 == 0 { recurrent } else { b.len(64) };
                let kind = buf_kind(&mut b, len, 4);
                let mut v = vec![7.0f32; len.min(4096)];
                let p: *mut f32 = match kind {
                    Buf::Real if len <= 4096 => v.as_mut_ptr(),
                    Buf::Dangling => dangling(),
                    _ => null_mut(),
                };
                status = unsafe { citra_scene_get_recurrent_state(target, id, p, len) };
                expect(status, &allowed(&[S::InvalidArgument, S::NotFound, S::NullPointer]), what);
                if status == S::Ok {
                    assert!(v.iter().all(|x| x.is_finite()));
                }
            }
            23 => {
                what = "set_recurrent_state";
                let len = if b.u8() % 2 == 0 { recurrent } else { b.len(64) };
                let kind = buf_kind(&mut b, len, 4);
                let v: Vec<f32> = (0..len.min(4096)).map(|_| if b.u8() % 32 == 0 { f32::NAN } else { b.f64() as f32 }).collect();
                let p: *const f32 = match kind {
                    Buf::Real if len <= 4096 => v.as_ptr(),
                    Buf::Dangling => dangling(),
                    _ => null(),
                };
                status = unsafe { citra_scene_set_recurrent_state(target, id, p, len) };
                expect(status, &allowed(&[S::InvalidArgument, S::NotFound, S::NullPointer]), what);
                changes = status == S::Ok;
            }
            24 | 25 => {
                what = "render_birdview";
                let mut per = 0usize;
                let s = unsafe { citra_scene_birdview_len(target, &mut per) };
                expect(s, base, "birdview_len");
                let batch = b.u8() % 2 == 0;
                let count = if batch { b.len(4) } else { 1 };
                let want = per.saturating_mul(count.min(8));
                let len = match b.u8() % 4 {
                    0 => b.len(per),
                    _ => want,
                };
                let kind = buf_kind(&mut b, len, 4);
                let mut out = vec![-1.0f32; if matches!(kind, Buf::Real) { len } else { 0 }];
                let op: *mut f32 = match kind {
                    Buf::Real => out.as_mut_ptr(),
                    Buf::Dangling => dangling(),
                    Buf::Null => null_mut(),
                };
                status = if batch {
                    let idv: Vec<u64> = (0..count.min(8)).map(|_| if ids.is_empty() || b.u8() % 8 == 0 { b.u64() } else { ids[b.u8() as usize % ids.len()] }).collect();
                    let ip: *const u64 = if count <= 8 { idv.as_ptr() } else if count > isize::MAX as usize / 8 { dangling() } else { null() };
                    unsafe { citra_scene_render_birdviews(target, ip, count, op, len) }
                } else {
                    unsafe { citra_scene_render_birdview(target, id, op, len) }
                };
                expect(status, &allowed(&[S::InvalidArgument, S::NotFound, S::NullPointer]), what);
                if status == S::Ok {
                    assert!(out.iter().all(|v| (0.0..=1.0).contains(v)), "birdview values outside [0, 1]");
                }
            }
            26 => {
                what = "render_topdown";
                let side = |b: &mut Bytes| match b.u8() % 8 {
                    0 => b.u32(),
                    1 => 0,
                    _ => 1 + b.u8() as u32 % 96,
                };
                let v = citra_view { center_x: b.f64(), center_y: b.f64(), meters_per_pixel: b.f64(), width: side(&mut b), height: side(&mut b) };
                let stride = match b.u8() % 4 {
                    0 => b.len(4096),
                    _ => v.width as usize * 4 + (b.u8() % 4) as usize,
                };
                let bytes = stride.checked_mul(v.height as usize);
                let mut rgba = vec![0u8; bytes.filter(|&n| n <= 1 << 20).unwrap_or(0)];
                let p: *mut u8 = if rgba.is_empty() || b.u8() % 16 == 0 { null_mut() } else { rgba.as_mut_ptr() };
                let vp: *const citra_view = if b.u8() % 16 == 0 { null() } else { &v };
                // A huge picture is only asked for with a NULL buffer (refused, or drawn and then refused).
                if p.is_null() && v.width as u64 * v.height as u64 > 1 << 20 && v.width <= 8192 && v.height <= 8192 {
                    continue;
                }
                status = unsafe { citra_scene_render_topdown(target, vp, p, stride) };
                expect(status, &allowed(&[S::InvalidArgument, S::NullPointer]), what);
            }
            27 => {
                what = "free_and_renew";
                // Free the scene (its pointer is kept to check it is refused) and make a new one.
                if live {
                    let s = unsafe { citra_scene_free(scene) };
                    assert_eq!(s, S::Ok);
                    dead = scene;
                    scene = null_mut();
                    ids.clear();
                    max_id = 0;
                    render_only = b.u8() % 4 == 0;
                    if render_only {
                        let names = match b.u8() % 5 {
                            0 => CString::new("").unwrap(),
                            1 => CString::new("ego,lidar").unwrap(),
                            2 => CString::new("ego, waypoint ,drivable_area").unwrap(),
                            3 => CString::new("lane_centres,ego,lane_boundaries").unwrap(),
                            _ => CString::new("drivable_area,lane_boundaries,other_agents,agent_fronts,ego,waypoint,light_red,light_yellow,light_green").unwrap(),
                        };
                        let side = |b: &mut Bytes| if b.u8() % 8 == 0 { b.u32() } else { 1 + b.u8() as u32 % 64 };
                        let r = citra_raster_spec { size: std::mem::size_of::<citra_raster_spec>(), width: side(&mut b), height: side(&mut b), meters_per_pixel: b.f64(), ego_col: b.f64(), ego_row: b.f64(), channels: names.as_ptr() };
                        status = unsafe { citra_scene_new_render_only(map, &r, &cfg, &mut scene) };
                        expect(status, &[S::InvalidArgument], "scene_new_render_only");
                        assert_eq!(status == S::Ok, !scene.is_null(), "scene_new_render_only wrote its out-param on error");
                        recurrent = 0;
                    } else {
                        status = unsafe { citra_scene_new(model, map, &cfg, &mut scene) };
                        expect(status, &[], "scene_new");
                        recurrent = info.recurrent_size;
                    }
                    if scene.is_null() {
                        // The render-only spec was refused: go on with a model scene.
                        render_only = false;
                        assert_eq!(unsafe { citra_scene_new(model, map, &cfg, &mut scene) }, S::Ok);
                        recurrent = info.recurrent_size;
                    }
                    steps = 0;
                    continue;
                } else {
                    status = unsafe { citra_scene_free(target) };
                    // NULL is a no-op; the dead pointer is refused (unless a new scene got its address).
                    if target.is_null() {
                        assert_eq!(status, S::Ok);
                    } else if target != scene {
                        assert_eq!(status, S::InvalidHandle);
                    }
                }
            }
            28 => {
                what = "counts";
                let mut st = 0u64;
                let mut n = 0usize;
                let (sp, np): (*mut u64, *mut usize) = match b.u8() % 4 {
                    0 => (null_mut(), null_mut()),
                    1 => (&mut st, null_mut()),
                    _ => (&mut st, &mut n),
                };
                status = unsafe { citra_scene_counts(target, sp, np) };
                expect(status, base, what);
                if live && !np.is_null() {
                    assert_eq!(n, ids.len());
                }
            }
            29 => {
                what = "strings";
                // Buffer-copy functions with short, NULL and huge-but-NULL buffers.
                let cap = b.len(40);
                let mut buf = vec![0 as c_char; cap.min(64)];
                let p: *mut c_char = if cap <= 64 && b.u8() % 4 != 0 { buf.as_mut_ptr() } else { null_mut() };
                let cap = if p.is_null() { cap } else { cap.min(64) };
                let mut len = 0usize;
                let index = b.len(12);
                let which = b.u8() % 5;
                if which == 4 {
                    // citra_last_error leaves the last error as it is (maybe empty).
                    let s = unsafe { citra_last_error(p, cap, &mut len) };
                    assert!(matches!(s, S::Ok | S::BufferTooSmall), "last_error: {s:?}");
                    continue;
                }
                status = match which {
                    0 => unsafe { citra_model_variant(model, p, cap, &mut len) },
                    1 => unsafe { citra_model_channel_name(model, index, p, cap, &mut len) },
                    2 => unsafe { citra_map_light_id(map, index, p, cap, &mut len) },
                    3 => unsafe { citra_runtime_path(p, cap, &mut len) },
                    _ => unsafe { citra_last_error(p, cap, &mut len) },
                };
                expect(status, &[S::BufferTooSmall, S::InvalidArgument, S::NullPointer], what);
                if status == S::Ok && !p.is_null() {
                    assert_eq!(unsafe { CStr::from_ptr(p) }.to_bytes().len(), len);
                }
                continue;
            }
            _ => {
                // Wrong handles: a pointer that is not a handle, a map passed as a model.
                let fake = &ids as *const Vec<u64> as *const citra_model;
                let mut out = null_mut();
                let s1 = unsafe { citra_scene_new(fake, map, null(), &mut out) };
                assert_eq!(s1, S::InvalidHandle, "a foreign pointer as model");
                let s2 = unsafe { citra_scene_new(model, map, null(), null_mut()) };
                expect(s2, &[S::NullPointer], "scene_new with NULL out");
                let mut bounds = citra_bounds { min_x: 0.0, min_y: 0.0, max_x: 0.0, max_y: 0.0 };
                assert_eq!(unsafe { citra_map_bounds(map, &mut bounds) }, S::Ok);
                assert!(out.is_null());
                continue;
            }
        }
        check_finite_states(scene);
        if !changes {
            // A failed call, a call on another (NULL, dead) scene, or one that
            // only reads, renders or sets lights leaves the agents as they were.
            let after = snapshot(scene, recurrent);
            assert_eq!(before, after, "{what} on {} returned {status:?} and changed the scene", if live { "the scene" } else { "another handle" });
        }
    }
    check_finite_states(scene);
    assert_eq!(unsafe { citra_scene_free(scene) }, S::Ok);
}


// ---------------------------------------------------------------- files (gz, light programs, lanes)

/// A scratch directory of this process for the files the file loaders read
/// (in memory where /dev/shm exists).
pub fn scratch(name: &str) -> PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    let dir = DIR.get_or_init(|| {
        let base = if std::path::Path::new("/dev/shm").is_dir() { PathBuf::from("/dev/shm") } else { std::env::temp_dir() };
        let d = base.join(format!("citra-fuzz-{}", std::process::id()));
        std::fs::create_dir_all(&d).expect("scratch directory");
        d
    });
    dir.join(name)
}

fn write_file(path: &std::path::Path, bytes: &[u8]) {
    std::fs::write(path, bytes).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
}

/// gzip of `data` at compression level `level` (0-9).
pub fn gzip(data: &[u8], level: u32) -> Vec<u8> {
    use std::io::Write;
    let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::new(level.min(9)));
    enc.write_all(data).unwrap();
    enc.finish().unwrap()
}

/// A fixture map (tests/fixtures/maps), loaded once.
fn fixture_map(name: &'static str, left_handed: bool) -> Arc<Map> {
    static MAPS: OnceLock<std::sync::Mutex<Vec<(&'static str, bool, Arc<Map>)>>> = OnceLock::new();
    let mut maps = MAPS.get_or_init(Default::default).lock().unwrap_or_else(|e| e.into_inner());
    if let Some((_, _, m)) = maps.iter().find(|(n, l, _)| *n == name && *l == left_handed) {
        return m.clone();
    }
    let path = root().join("tests/fixtures/maps").join(name);
    let opts = LoadOptions { left_handed, ..LoadOptions::default() };
    let map = if name.ends_with(".osm") {
        citra::map::lanelet2::load_file(&path, &opts)
    } else if name.ends_with(".net.xml") {
        citra::map::sumo::load_file(&path, &opts)
    } else {
        citra::map::json::load_file(&path, &opts)
    };
    let map = Arc::new(map.unwrap_or_else(|e| panic!("{name}: {}", e.message)));
    maps.push((name, left_handed, map.clone()));
    map
}

/// The same outcome: the same map (as JSON), or errors of the same kind and message.
fn same_map(a: &citra::error::Result<Map>, b: &citra::error::Result<Map>, what: &str) {
    match (a, b) {
        (Ok(x), Ok(y)) => assert_eq!(citra::map::json::to_string(x), citra::map::json::to_string(y), "{what}: different maps"),
        (Err(x), Err(y)) => assert_eq!((x.kind, &x.message), (y.kind, &y.message), "{what}: different errors"),
        (Ok(_), Err(e)) | (Err(e), Ok(_)) => panic!("{what}: one loads, the other fails: {}", e.message),
    }
}

/// Decodes gzip data (every member) as `gzip -d` would, stopping once more
/// than `cap` bytes came out: (output, whether it ended in an error).
fn gunzip_reference(bytes: &[u8], cap: usize) -> (Vec<u8>, bool) {
    use std::io::Read;
    let mut d = flate2::read::MultiGzDecoder::new(bytes);
    let mut out = Vec::new();
    let mut chunk = [0u8; 4096];
    loop {
        match d.read(&mut chunk) {
            Ok(0) => return (out, false),
            Ok(n) => {
                out.extend_from_slice(&chunk[..n]);
                if out.len() > cap {
                    return (out, false);
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(_) => return (out, true),
        }
    }
}

/// The size caps: `gunzip_capped` and `read_maybe_gzipped` with small caps
/// agree with a plain decoder (a bomb is refused as Io at the cap, corrupt
/// data is MapFormat, what fits comes back whole).
fn check_caps(gz: &[u8], path: &std::path::Path, cap: u64, file_cap: u64) {
    use citra::files::{gunzip_capped, is_gzip, read_maybe_gzipped};
    let (reference, failed) = gunzip_reference(gz, cap as usize);
    match gunzip_capped(gz, cap, "fuzz.gz", "map file") {
        Ok(v) => {
            assert!(v.len() as u64 <= cap, "{} bytes past the cap {cap}", v.len());
            assert!(!failed && reference == v, "capped decode differs from the reference ({} vs {} bytes, reference failed: {failed})", v.len(), reference.len());
        }
        Err(e) if e.kind == ErrorKind::Io => {
            assert!(reference.len() as u64 > cap, "Io (too large) but the data decodes to {} <= {cap} bytes: {}", reference.len(), e.message);
            assert!(e.message.starts_with("fuzz.gz: ") && e.message.contains("decompresses to more than"), "{}", e.message);
        }
        Err(e) => {
            assert_eq!(e.kind, ErrorKind::MapFormat, "{}", e.message);
            assert!(failed && reference.len() as u64 <= cap, "MapFormat but the reference decodes {} bytes (failed: {failed}): {}", reference.len(), e.message);
            assert!(e.message.starts_with("fuzz.gz: cannot decompress"), "{}", e.message);
        }
    }
    // Through a file with both caps.
    write_file(path, gz);
    match read_maybe_gzipped(path, file_cap, cap, "map file") {
        Ok((v, was_gz)) => {
            assert!(gz.len() as u64 <= file_cap);
            assert_eq!(was_gz, is_gzip(gz));
            if was_gz {
                assert!(v.len() as u64 <= cap && !failed && reference == v);
            } else {
                assert_eq!(v, gz);
            }
        }
        Err(e) => {
            assert!(matches!(e.kind, ErrorKind::Io | ErrorKind::MapFormat), "{:?}: {}", e.kind, e.message);
            assert!(e.message.starts_with(&path.display().to_string()), "{}", e.message);
            if gz.len() as u64 > file_cap {
                assert!(e.message.contains("more than the"), "{}", e.message);
            } else {
                assert!(is_gzip(gz), "a plain file within the cap fails: {}", e.message);
            }
        }
    }
}

/// Gzipped input to every file loader: the first byte picks the loader
/// (Lanelet2, SUMO, JSON map, light-program file) and how the rest becomes
/// the file (taken as it is, which may be gzip data or not; or gzipped here
/// at a fuzzed level, as one or two members, possibly cut short). A gzipped
/// file must load exactly as its plain text does; every file also goes
/// through the size caps with small caps (a decompression bomb is refused
/// at the cap with an Io error).
pub fn gz_target(data: &[u8]) {
    let Some((&head, rest)) = data.split_first() else { return };
    let Some((&knobs, rest)) = rest.split_first() else { return };
    let kind = head % 4;
    let file: Vec<u8> = match (head >> 2) % 4 {
        0 => rest.to_vec(),
        1 => gzip(rest, knobs as u32 % 10),
        2 => {
            // Two members (`cat a.gz b.gz`).
            let cut = (knobs as usize * rest.len()) / 255;
            [gzip(&rest[..cut], 6), gzip(&rest[cut..], 1)].concat()
        }
        _ => {
            // Cut short or with one byte flipped.
            let mut g = gzip(rest, 6);
            let at = (knobs as usize * g.len()) / 256;
            if head & 0x80 != 0 {
                g.truncate(at);
            } else if let Some(b) = g.get_mut(at) {
                *b ^= 1 << (head >> 4 & 7);
            }
            g
        }
    };
    let path = scratch(if kind == 3 { "programs.json.gz" } else { "map.gz" });
    let source = path.display().to_string();
    // The plain text the file holds, if it decodes (a map is at most 16 KB
    // of fuzz input, so at most ~16 MB decompressed).
    let (plain, failed) = if citra::files::is_gzip(&file) { gunzip_reference(&file, 64 << 20) } else { (file.clone(), false) };
    let caps = [(knobs as u64) << 4, file.len() as u64 / 2, plain.len() as u64, 1 << 20];
    check_caps(&file, &path, caps[(head as usize >> 5) % 4], if head & 0x40 != 0 { file.len() as u64 } else { file.len() as u64 / 2 });
    write_file(&path, &file);
    let opts = LoadOptions { left_handed: head & 0x10 != 0, ..LoadOptions::default() };
    let text = if failed { None } else { std::str::from_utf8(&plain).ok() };
    if kind == 3 {
        let map = fixture_map("tiny.osm", true);
        let loaded = citra::map::light_programs::load_programs(&map, &path, &Default::default());
        match (&loaded, text) {
            (Ok(p), Some(t)) => assert_eq!(Ok(p), citra::map::light_programs::parse_programs(t, &source, &map).as_ref().map_err(|e| &e.message)),
            (Ok(_), None) => panic!("a light-program file that does not decode loads"),
            (Err(e), Some(t)) => {
                let plain = citra::map::light_programs::parse_programs(t, &source, &map);
                assert_eq!(plain.as_ref().err().map(|p| (p.kind, &p.message)), Some((e.kind, &e.message)), "the gzipped programs fail, the plain text does not");
            }
            (Err(e), None) => assert_eq!(e.kind, ErrorKind::MapFormat, "{}", e.message),
        }
        return;
    }
    let (load, parse): (fn(&std::path::Path, &LoadOptions) -> citra::error::Result<Map>, Parse) = match kind {
        0 => (citra::map::lanelet2::load_file, citra::map::lanelet2::parse_str),
        1 => (citra::map::sumo::load_file, citra::map::sumo::parse_str),
        _ => (citra::map::json::load_file, citra::map::json::parse_str),
    };
    let loaded = load(&path, &opts);
    match text {
        Some(t) => same_map(&loaded, &parse(t, &source, &opts), "gzipped file vs its text"),
        None => {
            let e = loaded.as_ref().err().expect("a map file that does not decode (or is not UTF-8) loads");
            assert_eq!(e.kind, ErrorKind::MapFormat, "{}", e.message);
            assert!(e.message.starts_with(&source), "{}", e.message);
        }
    }
    if let Ok(map) = loaded {
        check_map(map);
    }
}

/// Light programs: our program file or torchdrivesim's controller (with its
/// stop-line file: the part after the first NUL byte, else the fixture's),
/// loaded onto a fixture map by `load_programs` with fuzzed options and by
/// `citra_map_load_light_programs` on the same files; both must agree, the
/// new map must run the programs in a scene exactly as
/// `program_light_states` says, and save and load back the same programs.
/// The first 24 bytes are options; the rest the file.
pub fn light_programs_target(data: &[u8]) {
    use citra::capi::light_programs::*;
    use citra::map::light_programs::{load_programs, parse_programs, programs_to_string, ProgramFormat, ProgramOptions};
    use citra::map::LightState;
    const HEAD: usize = 24;
    let (head, body) = data.split_at(data.len().min(HEAD));
    let mut b = Bytes::new(head);
    let flags = b.u8();
    let torch = flags & 1 != 0;
    // Maps: tiny.osm (one light "100", CARLA-style left-handed, where the
    // torchdrivesim fixture matches), tiny.json (two lights with programs),
    // tiny.net.xml (SUMO: its own programs replaced), lanes.json.
    const MAPS: [(&str, bool); 4] = [("tiny.osm", true), ("tiny.json", false), ("tiny.net.xml", false), ("lanes.json", false)];
    let (map_name, left) = MAPS[(flags >> 1) as usize % 4];
    let map = fixture_map(map_name, left);
    let (file_part, stops_part) = match body.iter().position(|&c| c == 0) {
        Some(k) if torch => (&body[..k], Some(&body[k + 1..])),
        _ => (body, None),
    };
    let gz = flags & 0x80 != 0;
    let name = match (torch, gz) {
        (true, false) => "fuzz_traffic_light_controller.json",
        (true, true) => "fuzz_traffic_light_controller.json.gz",
        (false, false) => "fuzz_programs.json",
        (false, true) => "fuzz_programs.json.gz",
    };
    let path = scratch(name);
    write_file(&path, &if gz { gzip(file_part, 1) } else { file_part.to_vec() });
    let sibling = scratch("fuzz_stoplines.json");
    match stops_part {
        Some(s) => write_file(&sibling, s),
        None => {
            let fixture = std::fs::read(root().join("tests/fixtures/maps/tiny_stoplines.json")).unwrap();
            write_file(&sibling, &fixture);
        }
    }
    let explicit_stops = flags & 0x40 != 0;
    let offsets: Option<Vec<f64>> = if flags & 0x20 != 0 { Some((0..b.u8() % 4).map(|_| b.f64()).collect()) } else { None };
    let match_radius = match b.u8() % 4 {
        0 => 3.0,
        1 => 0.0,
        _ => b.f64(),
    };
    let opts = ProgramOptions {
        format: if torch { ProgramFormat::Torchdrivesim } else { ProgramFormat::Citra },
        stop_lines: explicit_stops.then(|| sibling.clone()),
        left_handed: flags & 0x10 != 0,
        match_radius,
        offsets: offsets.clone(),
        random_start: flags & 0x08 != 0,
        seed: b.u64(),
    };
    let t = b.f64();
    let source = path.display().to_string();
    let loaded = load_programs(&map, &path, &opts);
    // The same through the C API.
    let cmap = c_map(map_name, left);
    let cpath = CString::new(source.clone()).unwrap();
    let cstops = CString::new(sibling.display().to_string()).unwrap();
    let offs = offsets.clone().unwrap_or_default();
    let copts = citra_light_program_options {
        size: std::mem::size_of::<citra_light_program_options>(),
        format: torch as u32,
        stop_lines_path: if explicit_stops { cstops.as_ptr() } else { null() },
        left_handed: opts.left_handed,
        match_radius,
        offsets: if offsets.is_some() { offs.as_ptr() } else { null() },
        offset_count: offs.len(),
        random_start: opts.random_start,
        seed: opts.seed,
    };
    let mut cout = null_mut();
    let cstatus = unsafe { citra_map_load_light_programs(cmap, cpath.as_ptr(), &copts, &mut cout) };
    assert_ne!(cstatus, S::Panic, "load_light_programs panicked: {}", last_error());
    let with = loaded.and_then(|p| map.with_light_programs(p, &source));
    match &with {
        Err(e) => {
            assert!(matches!(e.kind, ErrorKind::MapFormat | ErrorKind::InvalidArgument), "{:?}: {}", e.kind, e.message);
            assert!(!e.message.is_empty());
            let want = if e.kind == ErrorKind::MapFormat { S::MapFormat } else { S::InvalidArgument };
            assert_eq!(cstatus, want, "Rust: {:?} {}; C: {}", e.kind, e.message, last_error());
            assert!(cout.is_null());
            return;
        }
        Ok(_) => assert_eq!(cstatus, S::Ok, "Rust loads; C: {}", last_error()),
    }
    let with = Arc::new(with.unwrap());
    // Programs are checked: every phase finite and > 0, states one per light.
    for p in &with.programs {
        assert!(!p.phases.is_empty() && p.offset.is_finite() && p.lights.iter().all(|&l| l < with.light_ids.len()));
        for ph in &p.phases {
            assert!(ph.duration.is_finite() && ph.duration > 0.0, "phase duration {}", ph.duration);
            assert_eq!(ph.states.len(), p.lights.len());
        }
    }
    // The C map shows what the Rust map does.
    let n = with.light_ids.len();
    let mut count = 0usize;
    assert_eq!(unsafe { citra_map_light_program_count(cout, &mut count) }, S::Ok);
    assert_eq!(count, with.programs.len());
    let mut mine = vec![LightState::Off; n];
    let mut theirs = vec![0u32; n];
    for time in [0.0, 1.0, 29.9, 1e6, -7.5, t] {
        let st = unsafe { citra_map_light_states_at(cout, time, theirs.as_mut_ptr(), n) };
        if !time.is_finite() {
            assert_eq!(st, S::InvalidArgument);
            continue;
        }
        assert_eq!(st, S::Ok, "light_states_at({time}): {}", last_error());
        with.program_light_states(time, &mut mine);
        let mine_c: Vec<u32> = mine.iter().map(|&s| citra::capi::lights::citra_light_state::from(s) as u32).collect();
        assert_eq!(mine_c, theirs, "t = {time}");
    }
    assert_eq!(unsafe { citra_map_free(cout) }, S::Ok);
    // Saved as our file, the programs load back the same (offsets included).
    let saved = programs_to_string(&with);
    let back = parse_programs(&saved, "saved", &with).unwrap_or_else(|e| panic!("saved programs do not load back: {}", e.message));
    assert_eq!(back, with.programs);
    // A scene running them shows the programs' states every step (lights
    // no program controls stay Off: the host set none).
    if with.programs.is_empty() {
        return;
    }
    let mut scene = Scene::without_model(with.clone(), RasterSpec::standard(), SceneConfig::default());
    scene.run_light_programs(true).expect("run programs");
    for _ in 0..4 {
        // A step sets the lights to the programs' states at its start.
        let t0 = scene.time();
        scene.step().expect("a step without agents");
        with.program_light_states(t0, &mut mine);
        assert_eq!(scene.light_states(), &mine[..], "scene lights in the step from t = {t0}");
    }
}

/// The C map of a fixture (for the C calls beside the Rust ones), loaded once.
fn c_map(name: &'static str, left_handed: bool) -> *const citra_map {
    static MAPS: OnceLock<std::sync::Mutex<Vec<(&'static str, bool, usize)>>> = OnceLock::new();
    let mut maps = MAPS.get_or_init(Default::default).lock().unwrap_or_else(|e| e.into_inner());
    if let Some((_, _, m)) = maps.iter().find(|(n, l, _)| *n == name && *l == left_handed) {
        return *m as *const citra_map;
    }
    let path = CString::new(root().join("tests/fixtures/maps").join(name).to_string_lossy().into_owned()).unwrap();
    let mut o = citra_map_options { size: std::mem::size_of::<citra_map_options>(), left_handed: false, origin_lat: 0.0, origin_lon: 0.0, junctions_from_lanes: false };
    assert_eq!(unsafe { citra_map_options_default(&mut o) }, S::Ok);
    o.left_handed = left_handed;
    let mut m = null_mut();
    let s = unsafe {
        if name.ends_with(".osm") {
            citra_map_load_lanelet2(path.as_ptr(), &o, &mut m)
        } else if name.ends_with(".net.xml") {
            citra_map_load_sumo(path.as_ptr(), &o, &mut m)
        } else {
            citra_map_load_json(path.as_ptr(), &o, &mut m)
        }
    };
    assert_eq!(s, S::Ok, "{name}: {}", last_error());
    maps.push((name, left_handed, m as usize));
    m as *const citra_map
}

/// Statuses of a map query: Ok or one of `allowed`; never PANIC; a failure
/// leaves a message.
fn expect_map(status: citra_status, allowed: &[citra_status], what: &str) {
    expect(status, allowed, what);
}

fn finite_point(p: &citra_point) -> bool {
    p.x.is_finite() && p.y.is_finite()
}

/// Calls a waypoint-returning route function twice, as the header says a
/// host does (first NULL and capacity 0 to learn the count, then a buffer
/// of that size); checks the statuses and that every point is finite.
fn route_points(what: &str, mut call: impl FnMut(*mut citra_point, usize, *mut usize) -> citra_status) {
    let mut n = usize::MAX;
    let s = call(null_mut(), 0, &mut n);
    expect_map(s, &[S::BufferTooSmall, S::InvalidArgument, S::NotFound], what);
    if s != S::Ok && s != S::BufferTooSmall {
        return;
    }
    assert!(n != usize::MAX && (s == S::Ok) == (n == 0), "{what}: {s:?} with count {n}");
    assert!(n <= 1 << 22, "{what}: {n} waypoints");
    let mut pts = vec![citra_point { x: f64::NAN, y: f64::NAN }; n];
    let mut m = 0usize;
    let s = call(pts.as_mut_ptr(), n, &mut m);
    assert_eq!(s, S::Ok, "{what} with room for {n}: {}", last_error());
    assert_eq!(m, n, "{what}: the count changed between calls");
    assert!(pts.iter().all(finite_point), "{what}: a waypoint is not finite");
}

/// Lane data and the lane queries and routing of the C API: the bytes after
/// a 96-byte header are a map (the header's first byte picks JSON, SUMO,
/// SUMO with `junctions_from_lanes`, or Lanelet2, and left-handed); a map
/// that loads must have checked lanes (finite centre lines of 2+ points,
/// positive widths, in-range successors, predecessors that mirror them, ids
/// that find their lane), the C map from the same file must report the same
/// lanes, and the rest of the header drives lane queries, nearest-lane,
/// routes (shortest between lanes and poses, random drives) and spawn
/// sampling with fuzzed arguments: documented statuses only, finite
/// results, positions on their lanes.
pub fn lanes_target(data: &[u8]) {
    use citra::capi::agents::citra_agent_state;
    use citra::capi::lanes::*;
    use citra::capi::traffic::*;
    const HEAD: usize = 96;
    let (head, body) = data.split_at(data.len().min(HEAD));
    let mut b = Bytes::new(head);
    let flags = b.u8();
    let kind = flags % 4;
    let opts = LoadOptions { left_handed: flags & 4 != 0, junctions_from_lanes: kind == 2, origin_lat: 49.0, origin_lon: 8.4 };
    let text = String::from_utf8_lossy(body);
    let parse: Parse = match kind {
        0 => citra::map::json::parse_str,
        1 | 2 => citra::map::sumo::parse_str,
        _ => citra::map::lanelet2::parse_str,
    };
    let map = match parse(&text, "fuzz", &opts) {
        Ok(m) => m,
        Err(e) => {
            assert!(matches!(e.kind, ErrorKind::MapFormat | ErrorKind::InvalidArgument), "unexpected error kind {:?}: {}", e.kind, e.message);
            assert!(e.message.starts_with("fuzz"), "the message does not name the source: {}", e.message);
            return;
        }
    };
    // The lanes as Map::new promises them.
    let n = map.lanes.len();
    for (i, l) in map.lanes.iter().enumerate() {
        assert!(l.centre.len() >= 2 && l.centre.iter().all(|p| p.is_finite()), "lane {i}: centre line");
        assert!(l.width.is_finite() && l.width > 0.0, "lane {i}: width {}", l.width);
        assert!(l.speed_limit.map_or(true, |v| v.is_finite() && v > 0.0));
        let len = map.lane_length(i);
        assert!(len.is_finite() && len > 0.0, "lane {i}: length {len}");
        assert!(l.successors.iter().chain(l.left.iter()).chain(l.right.iter()).all(|&j| j < n));
        for &s in &l.successors {
            assert!(map.lane_predecessors(s).contains(&i), "lane {i} -> {s} but {s} does not list {i} as predecessor");
        }
        assert_eq!(map.lane_index(&l.id), Some(i), "lane id '{}'", l.id);
    }
    // The same file through the C loader, with the same options.
    let ext = ["json", "net.xml", "net.xml", "osm"][kind as usize];
    let path = scratch(&format!("lanes.{ext}"));
    write_file(&path, text.as_bytes());
    let cpath = CString::new(path.display().to_string()).unwrap();
    let mut o = citra_map_options { size: std::mem::size_of::<citra_map_options>(), left_handed: false, origin_lat: 0.0, origin_lon: 0.0, junctions_from_lanes: false };
    assert_eq!(unsafe { citra_map_options_default(&mut o) }, S::Ok);
    o.left_handed = opts.left_handed;
    o.junctions_from_lanes = opts.junctions_from_lanes;
    o.origin_lat = opts.origin_lat;
    o.origin_lon = opts.origin_lon;
    let mut cm = null_mut();
    let st = unsafe {
        match kind {
            0 => citra_map_load_json(cpath.as_ptr(), &o, &mut cm),
            1 | 2 => citra_map_load_sumo(cpath.as_ptr(), &o, &mut cm),
            _ => citra_map_load_lanelet2(cpath.as_ptr(), &o, &mut cm),
        }
    };
    assert_eq!(st, S::Ok, "the Rust loader loads the text, the C loader does not: {}", last_error());
    let cmap = cm as *const citra_map;
    let mut count = usize::MAX;
    assert_eq!(unsafe { citra_map_lane_count(cmap, &mut count) }, S::Ok);
    assert_eq!(count, n);
    let lane_arg = |b: &mut Bytes| -> usize {
        match b.u8() % 8 {
            0 => b.len(n + 2),
            _ => b.u8() as usize % (n + 2),
        }
    };
    let pose_arg = |b: &mut Bytes| -> citra_pose {
        // Near a lane point mostly, else anywhere.
        let (x, y) = if n > 0 && b.u8() % 4 != 0 {
            let l = &map.lanes[b.u8() as usize % n];
            let p = l.centre[b.u8() as usize % l.centre.len()];
            (p.x + (b.u8() as f64 - 128.0) / 16.0, p.y + (b.u8() as f64 - 128.0) / 16.0)
        } else {
            (b.f64(), b.f64())
        };
        citra_pose { x, y, heading: if b.u8() % 4 == 0 { b.f64() } else { (b.u8() as f64 - 128.0) / 20.0 } }
    };
    let mut ops = 0;
    while !b.done() && ops < 16 {
        ops += 1;
        match b.u8() % 8 {
            0 => {
                let lane = lane_arg(&mut b);
                let mut info: citra_lane_info = unsafe { std::mem::zeroed() };
                info.size = std::mem::size_of::<citra_lane_info>();
                let s = unsafe { citra_map_lane_info(cmap, lane, &mut info) };
                expect_map(s, &[S::InvalidArgument], "lane_info");
                assert_eq!(s == S::Ok, lane < n, "lane_info({lane}) of {n}: {s:?}");
                if s != S::Ok {
                    continue;
                }
                let l = &map.lanes[lane];
                assert_eq!((info.point_count, info.successor_count, info.predecessor_count), (l.centre.len(), l.successors.len(), map.lane_predecessors(lane).len()));
                assert_eq!(info.length, map.lane_length(lane));
                assert_eq!((info.has_left, info.has_right), (l.left.is_some(), l.right.is_some()));
                let cap = b.u8() as usize % (l.centre.len() + 2);
                let mut pts = vec![citra_point { x: 0.0, y: 0.0 }; cap];
                let mut len = 0usize;
                let s = unsafe { citra_map_lane_points(cmap, lane, if cap == 0 { null_mut() } else { pts.as_mut_ptr() }, cap, &mut len) };
                expect_map(s, &[S::BufferTooSmall], "lane_points");
                assert_eq!(len, l.centre.len());
                if s == S::Ok {
                    assert!(pts[..len].iter().zip(&l.centre).all(|(a, c)| a.x == c.x && a.y == c.y));
                }
                let mut succ = vec![0usize; l.successors.len()];
                assert_eq!(unsafe { citra_map_lane_successors(cmap, lane, succ.as_mut_ptr(), succ.len(), &mut len) }, S::Ok);
                assert_eq!(succ, l.successors);
                let mut pred = vec![0usize; info.predecessor_count];
                assert_eq!(unsafe { citra_map_lane_predecessors(cmap, lane, pred.as_mut_ptr(), pred.len(), &mut len) }, S::Ok);
                assert_eq!(pred, map.lane_predecessors(lane));
                // The id, copied out, finds the lane again (ids without NUL).
                let mut idlen = 0usize;
                let s = unsafe { citra_map_lane_id(cmap, lane, null_mut(), 0, &mut idlen) };
                expect_map(s, &[S::BufferTooSmall, S::InvalidArgument, S::NullPointer], "lane_id");
                if !l.id.contains('\0') {
                    let mut buf = vec![0 as c_char; l.id.len() + 1];
                    let s = unsafe { citra_map_lane_id(cmap, lane, buf.as_mut_ptr(), buf.len(), &mut idlen) };
                    assert_eq!(s, S::Ok, "lane_id: {}", last_error());
                    assert_eq!(idlen, l.id.len());
                    let mut found = usize::MAX;
                    assert_eq!(unsafe { citra_map_lane_find(cmap, buf.as_ptr(), &mut found) }, S::Ok, "lane_find('{}'): {}", l.id, last_error());
                    assert_eq!(found, lane);
                }
            }
            1 => {
                let lane = lane_arg(&mut b);
                let s_arg = b.f64();
                let mut pose = citra_pose { x: f64::NAN, y: f64::NAN, heading: f64::NAN };
                let s = unsafe { citra_map_lane_pose_at(cmap, lane, s_arg, &mut pose) };
                expect_map(s, &[S::InvalidArgument], "lane_pose_at");
                assert_eq!(s == S::Ok, lane < n && s_arg.is_finite(), "lane_pose_at({lane}, {s_arg}): {s:?}");
                if s == S::Ok {
                    assert!(pose.x.is_finite() && pose.y.is_finite() && pose.heading.is_finite(), "{pose:?}");
                    // On the lane's bounding box.
                    let c = &map.lanes[lane].centre;
                    let (lo_x, hi_x) = c.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, z), p| (a.min(p.x), z.max(p.x)));
                    let (lo_y, hi_y) = c.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, z), p| (a.min(p.y), z.max(p.y)));
                    let tol = 1e-6 * (1.0 + hi_x.abs().max(lo_x.abs()).max(hi_y.abs()).max(lo_y.abs()));
                    assert!(pose.x >= lo_x - tol && pose.x <= hi_x + tol && pose.y >= lo_y - tol && pose.y <= hi_y + tol, "pose {pose:?} off lane {lane}");
                }
            }
            2 => {
                let pose = pose_arg(&mut b);
                let max = match b.u8() % 4 {
                    0 => b.f64(),
                    1 => std::f64::consts::PI,
                    _ => std::f64::consts::FRAC_PI_2,
                };
                let mut out = citra_lane_position { lane: usize::MAX, s: f64::NAN, lateral_offset: f64::NAN, heading_difference: f64::NAN };
                let s = unsafe { citra_map_nearest_lane(cmap, &pose, max, &mut out) };
                expect_map(s, &[S::InvalidArgument, S::NotFound], "nearest_lane");
                if s == S::Ok {
                    assert!(out.lane < n, "lane {} of {n}", out.lane);
                    let len = map.lane_length(out.lane);
                    assert!(out.s >= 0.0 && out.s <= len * (1.0 + 1e-9) + 1e-9, "s {} on a lane of {len}", out.s);
                    assert!(out.lateral_offset.is_finite() && out.heading_difference.abs() <= max + 1e-9, "{out:?} (max {max})");
                } else {
                    assert_eq!(out.lane, usize::MAX, "nearest_lane wrote its out-parameter on failure");
                }
            }
            3 => {
                let (from, fs, to, ts) = (lane_arg(&mut b), b.f64(), lane_arg(&mut b), b.f64());
                let spacing = spacing_arg(&mut b);
                route_points("route_lanes", |buf, cap, len| unsafe { citra_map_route_lanes(cmap, from, fs, to, ts, spacing, buf, cap, len) });
            }
            4 => {
                let (from, to) = (pose_arg(&mut b), pose_arg(&mut b));
                let spacing = spacing_arg(&mut b);
                route_points("route_poses", |buf, cap, len| unsafe { citra_map_route_poses(cmap, &from, &to, spacing, buf, cap, len) });
            }
            5 => {
                let from = pose_arg(&mut b);
                let length = match b.u8() % 4 {
                    0 => b.f64(),
                    _ => b.u8() as f64 * 4.0,
                };
                let (seed, spacing) = (b.u64(), spacing_arg(&mut b));
                route_points("route_random", |buf, cap, len| unsafe { citra_map_route_random(cmap, &from, length, seed, spacing, buf, cap, len) });
            }
            6 => {
                let mut so: citra_spawn_options = unsafe { std::mem::zeroed() };
                so.size = std::mem::size_of::<citra_spawn_options>();
                assert_eq!(unsafe { citra_spawn_options_default(&mut so) }, S::Ok);
                so.count = match b.u8() % 8 {
                    0 => b.len(64),
                    _ => b.u8() as usize % 16,
                };
                so.seed = b.u64();
                let k = b.u8();
                if k & 1 != 0 {
                    so.min_gap = b.f64();
                }
                if k & 2 != 0 {
                    so.length = b.f64();
                    so.width = b.f64();
                }
                if k & 4 != 0 {
                    so.speed = b.f64();
                }
                if k & 8 != 0 {
                    so.speed_without_limit = b.f64();
                }
                if k & 16 != 0 {
                    so.use_region = true;
                    so.region = citra_bounds { min_x: b.f64(), min_y: b.f64(), max_x: b.f64(), max_y: b.f64() };
                }
                let cap = if so.count <= 64 { so.count } else { 64 };
                let mut states = vec![citra_agent_state::default(); cap];
                let mut lanes = vec![usize::MAX; cap];
                let mut len = usize::MAX;
                let s = unsafe { citra_map_sample_spawns(cmap, &so, states.as_mut_ptr(), if k & 32 != 0 { null_mut() } else { lanes.as_mut_ptr() }, cap, &mut len) };
                expect_map(s, &[S::InvalidArgument, S::BufferTooSmall], "sample_spawns");
                if s == S::Ok {
                    assert!(len <= so.count && (n > 0 || len == 0), "{len} spawns of {}", so.count);
                    for st in &states[..len] {
                        assert!(st.x.is_finite() && st.y.is_finite() && st.heading.is_finite() && st.speed.is_finite() && st.speed >= 0.0, "{st:?}");
                    }
                    if k & 32 == 0 {
                        assert!(lanes[..len].iter().all(|&l| l < n));
                    }
                } else if s == S::BufferTooSmall {
                    assert!(cap < so.count && len == so.count);
                }
            }
            _ => {
                // On-road tests beside the lanes.
                let p = pose_arg(&mut b);
                let mut on = false;
                let s = unsafe { citra_map_point_on_road(cmap, p.x, p.y, &mut on) };
                expect_map(s, &[S::InvalidArgument], "point_on_road");
            }
        }
    }
    assert_eq!(unsafe { citra_map_free(cm) }, S::Ok);
}

/// A waypoint spacing: mostly a few metres, sometimes anything.
fn spacing_arg(b: &mut Bytes) -> f64 {
    match b.u8() % 4 {
        0 => b.f64(),
        _ => 1.0 + b.u8() as f64 / 8.0,
    }
}
