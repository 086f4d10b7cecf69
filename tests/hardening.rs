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
