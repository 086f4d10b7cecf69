//! Light programs for any map (issue 12 item 5) through the C API: our
//! program file and torchdrivesim's controller loaded onto a Lanelet2 map
//! (which has none of its own), a scene of the new map running them exactly
//! as citra_map_light_states_at says, offsets and random starts, refusals.

use std::ffi::{CStr, CString};
use std::path::{Path, PathBuf};
use std::ptr::{null, null_mut};

use citra::capi::light_programs::*;
use citra::capi::lights::citra_light_state as S;
use citra::capi::map::*;
use citra::capi::status::*;
use std::sync::Arc;

use citra::map::light_programs::{load_programs, ProgramFormat, ProgramOptions};
use citra::map::{LightState, LoadOptions};
use citra::render::RasterSpec;
use citra::scene::{Scene, SceneConfig};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/maps").join(name)
}

fn cpath(p: &Path) -> CString {
    CString::new(p.to_str().unwrap()).unwrap()
}

fn last_error() -> String {
    unsafe { CStr::from_ptr(citra_last_error_message()) }.to_string_lossy().into_owned()
}

/// tiny.osm as CARLA files are loaded (left-handed): one light, "100".
fn tiny_osm() -> *mut citra_map {
    let opts = citra_map_options { size: std::mem::size_of::<citra_map_options>(), left_handed: true, origin_lat: 0.0, origin_lon: 0.0, junctions_from_lanes: false };
    let mut m = null_mut();
    assert_eq!(unsafe { citra_map_load_lanelet2(cpath(&fixture("tiny.osm")).as_ptr(), &opts, &mut m) }, citra_status::Ok);
    m
}

fn options() -> citra_light_program_options {
    let mut o = citra_light_program_options {
        size: std::mem::size_of::<citra_light_program_options>(),
        format: 9,
        stop_lines_path: null(),
        left_handed: false,
        match_radius: 0.0,
        offsets: null(),
        offset_count: 0,
        random_start: true,
        seed: 1,
    };
    assert_eq!(unsafe { citra_light_program_options_default(&mut o) }, citra_status::Ok);
    o
}

fn load(map: *const citra_map, file: &Path, o: &citra_light_program_options) -> Result<*mut citra_map, (citra_status, String)> {
    let mut out = null_mut();
    match unsafe { citra_map_load_light_programs(map, cpath(file).as_ptr(), o, &mut out) } {
        citra_status::Ok => Ok(out),
        s => {
            assert!(out.is_null(), "out written on error");
            Err((s, last_error()))
        }
    }
}

fn states_at(map: *const citra_map, t: f64) -> u32 {
    let mut s = [99u32];
    assert_eq!(unsafe { citra_map_light_states_at(map, t, s.as_mut_ptr(), 1) }, citra_status::Ok);
    s[0]
}

/// A scene running the programs shows, step by step, what
/// `program_light_states` (citra_map_light_states_at) says (the safe core:
/// the C scene wraps the same Scene).
fn scene_matches_the_map(file: &str, opts: &ProgramOptions, steps: usize) {
    let base = citra::map::lanelet2::load_file(&fixture("tiny.osm"), &LoadOptions { left_handed: true, ..Default::default() }).unwrap();
    let programs = load_programs(&base, &fixture(file), opts).unwrap();
    let map = Arc::new(base.with_light_programs(programs, "t").unwrap());
    let mut scene = Scene::without_model(map.clone(), RasterSpec::standard(), SceneConfig::default());
    scene.run_light_programs(true).unwrap();
    let dt = scene.rules().dt;
    let mut want = vec![LightState::Off; 1];
    for k in 0..steps {
        // Step k starts at k dt and sets the lights first: it is judged
        // (red lights) and drawn with these states.
        scene.step().unwrap();
        map.program_light_states(k as f64 * dt, &mut want);
        assert_eq!(scene.light_states(), &want[..], "step {k}");
    }
}

#[test]
fn our_program_file_runs_on_a_lanelet2_map() {
    let base = tiny_osm();
    let mut n = 9usize;
    unsafe { assert_eq!(citra_map_light_program_count(base, &mut n), citra_status::Ok) };
    assert_eq!(n, 0);
    // Without programs a Lanelet2 light shows OFF, and has no program.
    assert_eq!(states_at(base, 0.0), S::Off as u32);
    unsafe { assert_eq!(citra_map_light_program_of(base, 0, &mut n), citra_status::NotFound) };
    let with = load(base, &fixture("tiny_programs.json"), &options()).unwrap();
    unsafe { citra_map_free(base) }; // the new map stands alone
    unsafe { assert_eq!(citra_map_light_program_count(with, &mut n), citra_status::Ok) };
    assert_eq!(n, 1);
    unsafe { assert_eq!(citra_map_light_program_of(with, 0, &mut n), citra_status::Ok) };
    assert_eq!(n, 0);
    // Offset 5: green until 25 s, yellow 25-28, red 28-55, green again.
    for (t, want) in [(0.0, S::Green), (24.9, S::Green), (25.0, S::Yellow), (28.0, S::Red), (54.9, S::Red), (55.0, S::Green)] {
        assert_eq!(states_at(with, t), want as u32, "t = {t}");
    }
    scene_matches_the_map("tiny_programs.json", &ProgramOptions::default(), 600);
    unsafe { citra_map_free(with) };
}

#[test]
fn torchdrivesim_controllers_match_lights_by_stop_line() {
    let base = tiny_osm();
    let mut o = options();
    o.format = citra_light_program_format::Torchdrivesim as u32;
    o.left_handed = true;
    // The stop-line file is found beside the controller.
    let with = load(base, &fixture("tiny_traffic_light_controller.json"), &o).unwrap();
    let mut n = 0usize;
    unsafe { assert_eq!(citra_map_light_program_count(with, &mut n), citra_status::Ok) };
    assert_eq!(n, 2); // one per state machine, the second matching no light
    unsafe { assert_eq!(citra_map_light_program_of(with, 0, &mut n), citra_status::Ok) };
    assert_eq!(n, 0);
    // From the lowest state with its full duration: red 2 s, green 20 s, yellow 5 s.
    for (t, want) in [(0.0, S::Red), (1.9, S::Red), (2.0, S::Green), (21.9, S::Green), (22.0, S::Yellow), (27.0, S::Red), (29.0, S::Green)] {
        assert_eq!(states_at(with, t), want as u32, "t = {t}");
    }
    let core = ProgramOptions { format: ProgramFormat::Torchdrivesim, left_handed: true, ..Default::default() };
    scene_matches_the_map("tiny_traffic_light_controller.json", &core, 300);
    scene_matches_the_map("tiny_traffic_light_controller.json", &ProgramOptions { random_start: true, seed: 5, ..core }, 300);
    // Offsets per program: 2 s into the first cycle starts at green.
    let offsets = [2.0, 0.0];
    let o2 = citra_light_program_options { offsets: offsets.as_ptr(), offset_count: 2, ..o };
    let shifted = load(base, &fixture("tiny_traffic_light_controller.json"), &o2).unwrap();
    assert_eq!(states_at(shifted, 0.0), S::Green as u32);
    // Random starts begin a phase; the same seed repeats them.
    let o3 = citra_light_program_options { random_start: true, seed: 3, ..o };
    let (a, b) = (load(base, &fixture("tiny_traffic_light_controller.json"), &o3).unwrap(), load(base, &fixture("tiny_traffic_light_controller.json"), &o3).unwrap());
    let seq = |m| (0..270).map(|k| states_at(m, k as f64 * 0.1)).collect::<Vec<_>>();
    assert_eq!(seq(a), seq(b));
    // Not mirrored, the controller's light is 7 m away: no match, so in no program.
    let o4 = citra_light_program_options { left_handed: false, ..o };
    let unmatched = load(base, &fixture("tiny_traffic_light_controller.json"), &o4).unwrap();
    unsafe { assert_eq!(citra_map_light_program_of(unmatched, 0, &mut n), citra_status::NotFound) };
    assert_eq!(states_at(unmatched, 5.0), S::Off as u32);
    for m in [with, shifted, a, b, unmatched, base] {
        unsafe { citra_map_free(m) };
    }
}

#[test]
fn programs_load_onto_other_formats_and_save_back() {
    // A SUMO net's own programs are replaced by the file's; they save as a
    // program file that loads back to the same states.
    let mut net = null_mut();
    assert_eq!(unsafe { citra_map_load_sumo(cpath(&fixture("tiny.net.xml")).as_ptr(), null(), &mut net) }, citra_status::Ok);
    let dir = std::env::temp_dir().join(format!("citra-lp-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let saved = dir.join("net_programs.json");
    assert_eq!(unsafe { citra_map_save_light_programs(net, cpath(&saved).as_ptr()) }, citra_status::Ok);
    // Gzipped, too.
    let gz = dir.join("net_programs.json.gz");
    {
        use std::io::Write;
        let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
        e.write_all(&std::fs::read(&saved).unwrap()).unwrap();
        std::fs::write(&gz, e.finish().unwrap()).unwrap();
    }
    let again = load(net, &gz, &options()).unwrap();
    let mut count = 0usize;
    unsafe { citra_map_light_count(net, &mut count) };
    for t in [0.0, 7.3, 31.0, 44.4, 90.0] {
        let (mut a, mut b) = (vec![0u32; count], vec![0u32; count]);
        unsafe {
            assert_eq!(citra_map_light_states_at(net, t, a.as_mut_ptr(), count), citra_status::Ok);
            assert_eq!(citra_map_light_states_at(again, t, b.as_mut_ptr(), count), citra_status::Ok);
        }
        assert_eq!(a, b, "t = {t}");
        assert!(a.iter().any(|&s| s != S::Off as u32));
    }
    // tiny.osm's program file names light "100", which the net lacks.
    let (st, msg) = load(net, &fixture("tiny_programs.json"), &options()).unwrap_err();
    assert_eq!(st, citra_status::MapFormat);
    assert!(msg.contains("tiny_programs.json") && msg.contains("has no light '100'"), "{msg}");
    std::fs::remove_dir_all(&dir).unwrap();
    unsafe {
        citra_map_free(again);
        citra_map_free(net);
    }
}

#[test]
fn bad_calls_are_refused_and_out_is_unchanged() {
    let base = tiny_osm();
    let file = fixture("tiny_programs.json");
    let (st, _) = load(base, &fixture("missing.json"), &options()).unwrap_err();
    assert_eq!(st, citra_status::Io);
    let (st, msg) = load(base, &fixture("tiny.json"), &options()).unwrap_err();
    assert_eq!(st, citra_status::MapFormat);
    assert!(msg.contains("format is 'citra-map'"), "{msg}");
    let mut o = options();
    o.format = 7;
    assert_eq!(load(base, &file, &o).unwrap_err().0, citra_status::InvalidArgument);
    let offsets = [1.0, 2.0];
    let o = citra_light_program_options { offsets: offsets.as_ptr(), offset_count: 2, ..options() };
    let (st, msg) = load(base, &file, &o).unwrap_err();
    assert_eq!(st, citra_status::InvalidArgument);
    assert!(msg.contains("2 offsets given"), "{msg}");
    let o = citra_light_program_options { offsets: null(), offset_count: 1, ..options() };
    assert_eq!(load(base, &file, &o).unwrap_err().0, citra_status::NullPointer);
    let o = citra_light_program_options { match_radius: f64::NAN, ..options() };
    assert_eq!(load(base, &file, &o).unwrap_err().0, citra_status::InvalidArgument);
    let o = citra_light_program_options { size: 3, ..options() };
    assert_eq!(load(base, &file, &o).unwrap_err().0, citra_status::InvalidArgument);
    // A torchdrivesim file whose name gives no stop-line file.
    let o = citra_light_program_options { format: citra_light_program_format::Torchdrivesim as u32, ..options() };
    let (st, msg) = load(base, &file, &o).unwrap_err();
    assert_eq!(st, citra_status::InvalidArgument);
    assert!(msg.contains("stop_lines_path"), "{msg}");
    let mut out = null_mut();
    unsafe {
        assert_eq!(citra_map_load_light_programs(null(), cpath(&file).as_ptr(), null(), &mut out), citra_status::NullPointer);
        assert_eq!(citra_map_load_light_programs(base, null(), null(), &mut out), citra_status::NullPointer);
        assert_eq!(citra_map_load_light_programs(base, cpath(&file).as_ptr(), null(), null_mut()), citra_status::NullPointer);
        let mut s = [0u32; 2];
        assert_eq!(citra_map_light_states_at(base, 0.0, s.as_mut_ptr(), 2), citra_status::InvalidArgument);
        assert_eq!(citra_map_light_states_at(base, 0.0, s.as_mut_ptr(), 0), citra_status::BufferTooSmall);
        assert_eq!(citra_map_light_states_at(base, f64::INFINITY, s.as_mut_ptr(), 1), citra_status::InvalidArgument);
        let mut n = 0usize;
        assert_eq!(citra_map_light_program_of(base, 1, &mut n), citra_status::InvalidArgument);
    }
    assert!(out.is_null());
    unsafe { citra_map_free(base) };
}
