//! Hardening regressions: every committed fuzz seed and crash input replayed
//! through the fuzz targets' own logic (fuzz/src/lib.rs, included here), and
//! one test per bug the fuzzers or the hardening work found.

#[path = "../fuzz/src/lib.rs"]
mod fuzz_logic;

use std::ffi::CStr;
use std::path::{Path, PathBuf};
use std::ptr::null_mut;
use std::sync::mpsc;
use std::time::Duration;

use citra::capi::render::*;
use citra::capi::{agents::*, lights::*, reports::*, scene::*};
use citra::capi::status::*;
use fuzz_logic::MapKind;

/// A zeroed C struct with its leading `size` set to the struct's size.
fn sized<T>() -> T {
    // SAFETY: the C API's sized structs are plain data whose first field is a usize.
    let mut v: T = unsafe { std::mem::zeroed() };
    unsafe { (&mut v as *mut T as *mut usize).write(std::mem::size_of::<T>()) };
    v
}

fn corpus(target: &str) -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/fuzz").join(target);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())).map(|e| e.unwrap().path()).filter(|p| p.is_file()).collect();
    files.sort();
    assert!(!files.is_empty(), "no seeds in {}", dir.display());
    files
}

fn replay(target: &str, run: fn(&[u8])) {
    for f in corpus(target) {
        let data = std::fs::read(&f).unwrap();
        // Name the input when it fails.
        let r = std::panic::catch_unwind(|| run(&data));
        assert!(r.is_ok(), "{target}: {} fails", f.display());
    }
}

/// Runs `f` on another thread; fails if it takes longer than `secs` (a hang).
fn within<T: Send + 'static>(secs: u64, f: impl FnOnce() -> T + Send + 'static) -> T {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(f());
    });
    rx.recv_timeout(Duration::from_secs(secs)).unwrap_or_else(|_| panic!("did not finish within {secs} s (hang)"))
}

#[test]
fn lanelet2_corpus_replays() {
    replay("lanelet2", |d| fuzz_logic::map_target(MapKind::Lanelet2, d));
}

#[test]
fn sumo_corpus_replays() {
    replay("sumo", |d| fuzz_logic::map_target(MapKind::Sumo, d));
}

#[test]
fn json_map_corpus_replays() {
    replay("json_map", |d| fuzz_logic::map_target(MapKind::Json, d));
}

#[test]
fn model_spec_corpus_replays() {
    replay("model_spec", fuzz_logic::model_spec_target);
}

#[test]
fn capi_sequence_corpus_replays() {
    replay("capi_sequence", fuzz_logic::capi_target);
}

fn last_error() -> String {
    unsafe { CStr::from_ptr(citra_last_error_message()) }.to_string_lossy().into_owned()
}

/// A model scene on the geometry map with one agent (through the C API).
fn scene_with_agent() -> usize {
    fuzz_logic::init_runtime();
    let mut scene = null_mut();
    let model = {
        let p = std::ffi::CString::new(fuzz_logic::root().join("onnx/models/fixture.onnx").to_string_lossy().into_owned()).unwrap();
        let mut m = null_mut();
        assert_eq!(unsafe { citra::capi::model::citra_model_load_file(p.as_ptr(), &mut m) }, citra_status::Ok, "{}", last_error());
        m
    };
    let json = std::ffi::CString::new(fuzz_logic::root().join("tests/fixtures/maps/tiny.json").to_string_lossy().into_owned()).unwrap();
    let mut map = null_mut();
    assert_eq!(unsafe { citra::capi::map::citra_map_load_json(json.as_ptr(), std::ptr::null(), &mut map) }, citra_status::Ok);
    assert_eq!(unsafe { citra_scene_new(model, map, std::ptr::null(), &mut scene) }, citra_status::Ok);
    unsafe {
        citra::capi::model::citra_model_free(model);
        citra::capi::map::citra_map_free(map);
    }
    let st = citra_agent_state { x: -30.0, y: -1.75, heading: 0.0, speed: 5.0 };
    let mut id = 0;
    assert_eq!(unsafe { citra_scene_add_agent(scene, std::ptr::null(), &st, 0, &mut id) }, citra_status::Ok);
    scene as usize
}

/// Found by reading src/map/index.rs while writing the capi_sequence target
/// (and then by the fuzzer): a top-down view with a huge but finite
/// meters_per_pixel makes GridIndex::query's cell range span i64::MIN..=MAX;
/// `x1 - x0 + 1` overflowed (a panic with debug assertions, and in release a
/// wrap to 0 that made the query loop over 2^128 cells: a hang). It must be
/// refused or drawn, quickly.
#[test]
fn topdown_with_a_huge_scale_does_not_hang() {
    let scene = scene_with_agent();
    let (status, msg) = within(30, move || {
        let v = citra_view { center_x: 0.0, center_y: 0.0, meters_per_pixel: 1.0e200, width: 16, height: 16 };
        let mut rgba = vec![0u8; 16 * 16 * 4];
        let s = unsafe { citra_scene_render_topdown(scene as *const citra_scene, &v, rgba.as_mut_ptr(), 64) };
        (s, last_error())
    });
    assert!(matches!(status, citra_status::Ok | citra_status::InvalidArgument), "{status:?}: {msg}");
    assert_eq!(unsafe { citra_scene_free(scene as *mut citra_scene) }, citra_status::Ok);
}

/// Bad models through the C API: each gives its own status and message, and
/// a failed step (a model that answers NaN) leaves the scene as it was.
#[test]
fn bad_models_through_the_c_api() {
    use citra::capi::model::*;
    fuzz_logic::init_runtime();
    let bytes = std::fs::read(fuzz_logic::root().join("onnx/models/fixture.onnx")).unwrap();
    let mut m = null_mut();
    for (data, want) in [(&bytes[..bytes.len() / 3], citra_status::ModelFormat), (&b"not onnx at all"[..], citra_status::ModelFormat), (&[][..], citra_status::ModelFormat)] {
        let s = unsafe { citra_model_load_bytes(data.as_ptr(), data.len(), &mut m) };
        assert_eq!(s, want, "{}", last_error());
        assert!(m.is_null(), "out-param untouched");
        assert!(last_error().contains("model bytes"), "{}", last_error());
    }
    for (name, want, says) in [
        ("bad_dt.onnx", citra_status::ModelMismatch, "'dt'"),
        ("missing_input.onnx", citra_status::ModelMismatch, "target_speed_mask"),
        ("fixed_batch.onnx", citra_status::ModelMismatch, "batch"),
    ] {
        let p = std::ffi::CString::new(fuzz_logic::root().join("tests/fixtures/models").join(name).to_string_lossy().into_owned()).unwrap();
        assert_eq!(unsafe { citra_model_load_file(p.as_ptr(), &mut m) }, want, "{name}");
        assert!(last_error().contains(says) && last_error().contains(name), "{name}: {}", last_error());
    }
    // The NaN model loads (its contract is fine) but every step fails unchanged.
    let p = std::ffi::CString::new(fuzz_logic::root().join("tests/fixtures/models/nan_output.onnx").to_string_lossy().into_owned()).unwrap();
    assert_eq!(unsafe { citra_model_load_file(p.as_ptr(), &mut m) }, citra_status::Ok, "{}", last_error());
    let json = std::ffi::CString::new(fuzz_logic::root().join("tests/fixtures/maps/tiny.json").to_string_lossy().into_owned()).unwrap();
    let mut map = null_mut();
    assert_eq!(unsafe { citra::capi::map::citra_map_load_json(json.as_ptr(), std::ptr::null(), &mut map) }, citra_status::Ok);
    let mut scene = null_mut();
    assert_eq!(unsafe { citra_scene_new(m, map, std::ptr::null(), &mut scene) }, citra_status::Ok);
    let st = citra_agent_state { x: -30.0, y: -1.75, heading: 0.0, speed: 5.0 };
    let mut ids = [0u64; 2];
    assert_eq!(unsafe { citra_scene_add_agent(scene, std::ptr::null(), &st, 0, &mut ids[0]) }, citra_status::Ok);
    let host = citra_agent_state { x: -10.0, ..st };
    assert_eq!(unsafe { citra_scene_add_agent(scene, std::ptr::null(), &host, 1, &mut ids[1]) }, citra_status::Ok);
    assert_eq!(unsafe { citra_scene_run_light_programs(scene, true) }, citra_status::Ok);
    let report = |id: u64| {
        let mut r = sized::<citra_agent_report>();
        assert_eq!(unsafe { citra_scene_get_agent(scene, id, &mut r) }, citra_status::Ok);
        (r.state.x.to_bits(), r.state.y.to_bits(), r.state.heading.to_bits(), r.state.speed.to_bits(), r.collision_steps, r.off_road_steps)
    };
    let before = (report(ids[0]), report(ids[1]));
    for _ in 0..3 {
        let mut t = citra_step_timings { size: std::mem::size_of::<citra_step_timings>(), render: -1.0, model: -1.0, kinematics_and_checks: -1.0 };
        assert_eq!(unsafe { citra_scene_step(scene, &mut t) }, citra_status::NonFiniteOutput);
        assert!(last_error().contains("not finite"), "{}", last_error());
        assert_eq!(t.render, -1.0, "timings are an out-param: untouched on error");
    }
    assert_eq!((report(ids[0]), report(ids[1])), before);
    let mut steps = 9u64;
    assert_eq!(unsafe { citra_scene_counts(scene, &mut steps, null_mut()) }, citra_status::Ok);
    assert_eq!(steps, 0, "failed steps do not count");
    // With only host agents the model is not called: the step succeeds.
    assert_eq!(unsafe { citra_scene_set_control_mode(scene, ids[0], 1) }, citra_status::Ok);
    assert_eq!(unsafe { citra_scene_step(scene, null_mut()) }, citra_status::Ok);
    unsafe {
        citra_scene_free(scene);
        citra::capi::map::citra_map_free(map);
        citra_model_free(m);
    }
}

/// Found by replaying the seed corpora on commit 8ac4a5f ("Faster
/// birdviews ..."): the bilinear blend in `TileWindow::sample_row`
/// (src/render/tiles.rs) multiplies a weighted sum of 0..=255 texels by
/// `1.0 / 255.0` in f32 and can give 1.0000001 at the edge of a polygon; the
/// header promises birdview values in [0, 1]. Fix: clamp the blended values
/// (`(lo * TO_UNIT).min(1.0)`, `(hi * TO_UNIT).min(1.0)`).
#[test]
fn birdview_values_stay_within_0_and_1() {
    use citra::kinematics::State;
    use citra::render::RasterSpec;
    use citra::scene::{AgentConfig, ControlMode, Scene, SceneConfig};
    use std::sync::Arc;
    for name in ["json_map/small.json", "json_map/tiny.json"] {
        let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/fuzz").join(name)).unwrap();
        let map = Arc::new(citra::map::json::parse_str(&text, name, &citra::map::LoadOptions::default()).unwrap());
        let c = (map.bounds.min + map.bounds.max) * 0.5;
        let mut s = Scene::without_model(map, RasterSpec::standard(), SceneConfig::default());
        let mut worst = 0.0f32;
        for k in 0..16 {
            let st = State { x: c.x + k as f64 * 0.37, y: c.y - k as f64 * 0.23, heading: 0.3 + 0.4 * k as f64, speed: 1.0 };
            let id = s.add_agent(AgentConfig::default(), st, ControlMode::Host).unwrap();
            let mut buf = vec![0.0f32; s.raster().len()];
            s.render_birdview(id, &mut buf).unwrap();
            worst = buf.iter().fold(worst, |m, v| m.max(*v));
            assert!(buf.iter().all(|v| *v >= 0.0), "{name}: negative birdview value");
        }
        assert!(worst <= 1.0, "{name}: birdview value {worst} above 1");
    }
}

/// The `json_map` fuzzer's crash input on 8ac4a5f (birdview value 1.0000001,
/// see `birdview_values_stay_within_0_and_1`), replayed through the target.
#[test]
fn json_map_crash_birdview_above_1() {
    let data = std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/fuzz/json_map/crash-birdview-above-1.json")).unwrap();
    fuzz_logic::map_target(MapKind::Json, &data);
}

/// Nesting 30,000 deep (a few hundred KB) used to overflow the host's stack
/// in both XML loaders, and a device path was read until memory ran out.
/// Both are refused with a clear status through the C API, on a thread with
/// a small stack, quickly.
#[test]
fn deep_xml_and_device_paths_are_refused_through_the_c_api() {
    use citra::capi::map::*;
    use std::ffi::CString;
    let dir = std::env::temp_dir().join(format!("citra-hardening-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let deep = dir.join("deep.net.xml");
    std::fs::write(&deep, format!("<net>{}{}</net>", "<edge>".repeat(30_000), "</edge>".repeat(30_000))).unwrap();
    let deep_osm = dir.join("deep.osm");
    std::fs::write(&deep_osm, format!("<osm>{}{}</osm>", "<way>".repeat(30_000), "</way>".repeat(30_000))).unwrap();
    let paths: Vec<(CString, bool, citra_status)> = vec![
        (CString::new(deep.to_str().unwrap()).unwrap(), true, citra_status::MapFormat),
        (CString::new(deep_osm.to_str().unwrap()).unwrap(), false, citra_status::MapFormat),
        (CString::new("/dev/zero").unwrap(), true, citra_status::Io),
        (CString::new("/dev/urandom").unwrap(), false, citra_status::Io),
    ];
    let statuses = within(30, move || {
        std::thread::Builder::new()
            .stack_size(512 * 1024)
            .spawn(move || {
                paths
                    .iter()
                    .map(|(p, sumo, want)| {
                        let mut map = null_mut();
                        let got = unsafe { if *sumo { citra_map_load_sumo(p.as_ptr(), std::ptr::null(), &mut map) } else { citra_map_load_lanelet2(p.as_ptr(), std::ptr::null(), &mut map) } };
                        assert!(map.is_null());
                        (got, *want)
                    })
                    .collect::<Vec<_>>()
            })
            .unwrap()
            .join()
            .unwrap()
    });
    for (got, want) in statuses {
        assert_eq!(got, want);
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn gz_corpus_replays() {
    replay("gz", fuzz_logic::gz_target);
}

#[test]
fn light_programs_corpus_replays() {
    replay("light_programs", fuzz_logic::light_programs_target);
}

#[test]
fn lanes_corpus_replays() {
    replay("lanes", fuzz_logic::lanes_target);
}

// ---------------------------------------------------------------- lanes (campaign of 16 December 2026)

/// A C map from JSON text (written to a scratch file).
fn c_map_of_json(name: &str, text: &str) -> *mut citra::capi::map::citra_map {
    let path = fuzz_logic::scratch(name);
    std::fs::write(&path, text).unwrap();
    let c = std::ffi::CString::new(path.to_string_lossy().into_owned()).unwrap();
    let mut map = null_mut();
    assert_eq!(unsafe { citra::capi::map::citra_map_load_json(c.as_ptr(), std::ptr::null(), &mut map) }, citra_status::Ok, "{}", last_error());
    map
}

fn lanes_json() -> *mut citra::capi::map::citra_map {
    c_map_of_json("lanes.json", &std::fs::read_to_string(fuzz_logic::root().join("tests/fixtures/maps/lanes.json")).unwrap())
}

/// Found by the `lanes` fuzzer on its first seeds (the fuzz build has
/// overflow checks): `SegmentGrid::nearest` for a point far outside the
/// grid (|x| ~ 1e300, whose cell saturates to i64::MAX) overflowed `cx + r`
/// (a PANIC status; in release a wrapped search). The query cell is now
/// clamped to just outside the grid; every far point finds the nearest lane.
#[test]
fn nearest_lane_of_a_far_point_does_not_overflow() {
    use citra::capi::lanes::*;
    replay("lanes", fuzz_logic::lanes_target);
    let map = lanes_json();
    for (x, y) in [(1e300, 2.0), (-1e300, 2.0), (50.0, 1e300), (50.0, -1e300), (1e300, -1e300), (-1.7e308, 1.7e308), (1e7, 3.0)] {
        let pose = citra_pose { x, y, heading: 0.0 };
        let mut out = citra_lane_position { lane: usize::MAX, s: 0.0, lateral_offset: 0.0, heading_difference: 0.0 };
        let s = unsafe { citra_map_nearest_lane(map, &pose, std::f64::consts::PI, &mut out) };
        assert_eq!(s, citra_status::Ok, "({x}, {y}): {}", last_error());
        assert!(out.lane < 4 && out.s.is_finite(), "({x}, {y}): {out:?}");
        // Far east the nearest lanes are the eastern ones, ending at x = 100.
        if x > 1e6 && y.abs() < 10.0 {
            assert_eq!(out.s, 50.0, "({x}, {y}): {out:?}");
        }
    }
    unsafe { citra::capi::map::citra_map_free(map) };
}

/// Found while writing the `lanes` target (and then by it: a timeout and an
/// out-of-memory): waypoints every 1e-6 m of a 100 m route were 1e8 points
/// (1.6 GB, 9 s), and every 1e-300 m practically endless. Routes now refuse
/// a spacing that gives more than the 100,000 waypoints a scene takes.
#[test]
fn route_waypoints_with_a_tiny_spacing_are_refused() {
    use citra::capi::lanes::citra_pose;
    use citra::capi::traffic::*;
    let map = lanes_json() as usize;
    within(20, move || {
        let map = map as *const citra::capi::map::citra_map;
        for spacing in [1e-6, 5e-324, f64::MIN_POSITIVE, 1e-3 * 0.999] {
            let mut n = usize::MAX;
            let s = unsafe { citra_map_route_lanes(map, 0, 0.0, 1, 50.0, spacing, null_mut(), 0, &mut n) };
            assert_eq!(s, citra_status::InvalidArgument, "spacing {spacing}: {}", last_error());
            assert!(last_error().contains("more than the 100000"), "{}", last_error());
            if spacing > 1e-4 {
                continue; // 100 m of lanes, but the routes below are shorter
            }
            let (a, b) = (citra_pose { x: 1.0, y: 1.75, heading: 0.0 }, citra_pose { x: 99.0, y: 1.75, heading: 0.0 });
            assert_eq!(unsafe { citra_map_route_poses(map, &a, &b, spacing, null_mut(), 0, &mut n) }, citra_status::InvalidArgument);
            assert_eq!(unsafe { citra_map_route_random(map, &a, 90.0, 1, spacing, null_mut(), 0, &mut n) }, citra_status::InvalidArgument);
        }
        // 100 m every 1.001 mm: just under 100,000 waypoints, still given.
        let mut n = 0usize;
        assert_eq!(unsafe { citra_map_route_lanes(map, 0, 0.0, 1, 50.0, 1.001e-3, null_mut(), 0, &mut n) }, citra_status::BufferTooSmall, "{}", last_error());
        assert!(n <= 100_000 && n > 99_000, "{n}");
    });
    unsafe { citra::capi::map::citra_map_free(map as *mut _) };
}

/// Found while writing the `lanes` target: a random drive of 1e300 m round
/// a loop of lanes never ended (each lane added a leg: a hang, then out of
/// memory). A drive now ends after 100,000 lanes.
#[test]
fn a_random_drive_round_a_loop_ends() {
    use citra::capi::lanes::citra_pose;
    use citra::capi::traffic::*;
    let text = r#"{"format": "citra-map", "version": 1,
      "drivable": [[[-5, -5], [55, -5], [55, 55], [-5, 55]]],
      "lanes": [{"id": "a", "centre_line": [[0, 0], [50, 0]], "width": 3.5, "successors": ["b"]},
                {"id": "b", "centre_line": [[50, 0], [50, 50], [0, 50], [0, 0]], "width": 3.5, "successors": ["a"]}]}"#;
    let map = c_map_of_json("loop.json", text) as usize;
    within(20, move || {
        let map = map as *const citra::capi::map::citra_map;
        let from = citra_pose { x: 1.0, y: 0.0, heading: 0.0 };
        let mut n = 0usize;
        // 100,000 lanes of 50 and 150 m: about 1e7 m, every 1 km.
        let s = unsafe { citra_map_route_random(map, &from, 1e300, 7, 1000.0, null_mut(), 0, &mut n) };
        assert_eq!(s, citra_status::BufferTooSmall, "{}", last_error());
        assert!((9_000..=10_001).contains(&n), "{n}");
        let mut pts = vec![citra::capi::map::citra_point { x: 0.0, y: 0.0 }; n];
        assert_eq!(unsafe { citra_map_route_random(map, &from, 1e300, 7, 1000.0, pts.as_mut_ptr(), n, &mut n) }, citra_status::Ok);
        // Every 1 m it is more than a scene takes.
        assert_eq!(unsafe { citra_map_route_random(map, &from, 1e300, 7, 1.0, null_mut(), 0, &mut n) }, citra_status::InvalidArgument);
    });
    unsafe { citra::capi::map::citra_map_free(map as *mut _) };
}

/// Found while writing the `lanes` target: the nearest-lane index sized its
/// grid by area only, so one lane 1e12 m long (a thin map) asked for 4.5e8
/// cells (1.8 GB, minutes) before the map's extent check refused it. The
/// grid now stays within ~2^21 cells whatever its shape.
#[test]
fn a_very_long_lane_is_refused_quickly() {
    let out = within(20, || {
        let mut msgs = Vec::new();
        for len in ["1e12", "1e300", "-1.7e308"] {
            let text = format!(
                r#"{{"format": "citra-map", "version": 1, "drivable": [[[0, 0], [10, 0], [10, 7], [0, 7]]],
                  "lanes": [{{"id": "a", "centre_line": [[0, 1.75], [{len}, 1.75]], "width": 3.5}}]}}"#
            );
            let e = citra::map::json::parse_str(&text, "long.json", &Default::default()).unwrap_err();
            msgs.push((e.kind, e.message));
        }
        msgs
    });
    for (kind, msg) in out {
        assert_eq!(kind, citra::error::ErrorKind::MapFormat, "{msg}");
        assert!(msg.starts_with("long.json: ") && msg.contains("more than the 200000 m supported"), "{msg}");
    }
}
