//! citra_scene_step_many: many scenes stepped in one call across threads
//! give bit for bit what stepping them one by one gives (same seeds); bad
//! entries (NULL, stale, the same scene twice) refuse the whole call; a
//! scene whose step fails is reported in its own status.

mod common;

use std::ffi::{CStr, CString};
use std::ptr::{null, null_mut};

use citra::capi::map::*;
use citra::capi::model::*;
use citra::capi::status::*;
use citra::capi::step_many::*;
use citra::capi::{agents::*, conditions::*, events::*, lights::*, reports::*, scene::*};

const SCENES: usize = 6;
const STEPS: usize = 25;
const MODEL: u32 = citra_control_mode::Model as u32;
const HOST_ACTION: u32 = citra_control_mode::HostAction as u32;

fn last_error() -> String {
    unsafe { CStr::from_ptr(citra_last_error_message()) }.to_string_lossy().into_owned()
}

struct World {
    model: *mut citra_model,
    map: *mut citra_map,
    recurrent: usize,
}

impl World {
    fn new() -> World {
        let (model, map) = common::c_fixture_model_and_map();
        let mut info = common::sized::<citra_model_info>();
        assert_eq!(unsafe { citra_model_get_info(model, &mut info) }, citra_status::Ok);
        World { model, map, recurrent: info.recurrent_size as usize }
    }

    /// A scene of model-driven cars (one with waypoints, one with a target
    /// speed), a host-action car and the light programs, seeded by `seed`.
    fn scene(&self, seed: u64) -> *mut citra_scene {
        let mut scene = null_mut();
        let cfg = citra_scene_config { seed, ..common::sized() };
        assert_eq!(unsafe { citra_scene_new(self.model, self.map, &cfg, &mut scene) }, citra_status::Ok);
        let off = (seed % 4) as f64;
        for k in 0..5 {
            let st = citra_agent_state { x: -45.0 + 8.0 * k as f64 + off, y: -1.75, heading: 0.0, speed: 4.0 + k as f64 };
            let mut id = 0;
            assert_eq!(unsafe { citra_scene_add_agent(scene, null(), &st, MODEL, &mut id) }, citra_status::Ok);
            if k == 2 {
                let wp = [citra_point { x: -1.75, y: 40.0 }];
                assert_eq!(unsafe { citra_scene_set_waypoints(scene, id, wp.as_ptr(), 1) }, citra_status::Ok);
            }
            if k == 3 {
                assert_eq!(unsafe { citra_scene_set_target_speed(scene, id, 9.0) }, citra_status::Ok);
            }
        }
        let st = citra_agent_state { x: 1.75, y: -40.0, heading: 1.5708, speed: 6.0 };
        let mut id = 0;
        assert_eq!(unsafe { citra_scene_add_agent(scene, null(), &st, HOST_ACTION, &mut id) }, citra_status::Ok);
        let act = citra_agent_action { acceleration: 0.5 + 0.1 * off, steering: 0.01 };
        assert_eq!(unsafe { citra_scene_set_agent_action(scene, id, &act) }, citra_status::Ok);
        assert_eq!(unsafe { citra_scene_run_light_programs(scene, true) }, citra_status::Ok);
        scene
    }
}

impl Drop for World {
    fn drop(&mut self) {
        unsafe {
            assert_eq!(citra_model_free(self.model), citra_status::Ok);
            assert_eq!(citra_map_free(self.map), citra_status::Ok);
        }
    }
}

/// Everything a step leaves readable, floats as bits: every agent's report
/// and recurrent state, and the step's events.
fn snapshot(w: &World, scene: *mut citra_scene, out: &mut Vec<u64>) {
    let mut reports = vec![common::sized::<citra_agent_report>(); 16];
    let mut n = 0;
    assert_eq!(unsafe { citra_scene_get_agents(scene, reports.as_mut_ptr(), std::mem::size_of::<citra_agent_report>(), reports.len(), &mut n) }, citra_status::Ok);
    for r in &reports[..n] {
        out.extend([r.id, r.state.x.to_bits(), r.state.y.to_bits(), r.state.heading.to_bits(), r.state.speed.to_bits()]);
        out.extend([r.waypoints_reached, r.collision as u64, r.off_road as u64, r.red_light as u64, r.target_speed_ever_reached as u64]);
        if r.mode == MODEL {
            let mut h = vec![0f32; w.recurrent];
            assert_eq!(unsafe { citra_scene_get_recurrent_state(scene, r.id, h.as_mut_ptr(), h.len()) }, citra_status::Ok, "{}", last_error());
            out.extend(h.iter().map(|v| v.to_bits() as u64));
        }
    }
    let mut ev = vec![common::sized::<citra_event>(); 64];
    let mut m = 0;
    assert_eq!(unsafe { citra_scene_events(scene, ev.as_mut_ptr(), std::mem::size_of::<citra_event>(), ev.len(), &mut m) }, citra_status::Ok);
    for e in &ev[..m] {
        out.extend([e.step, e.agent, e.kind as u64, e.other_agent, e.index as u64]);
    }
}

fn counts(scene: *mut citra_scene) -> u64 {
    let mut steps = 0;
    assert_eq!(unsafe { citra_scene_counts(scene, &mut steps, null_mut()) }, citra_status::Ok);
    steps
}

#[test]
fn one_call_for_many_scenes_matches_stepping_them_one_by_one() {
    let w = World::new();
    let seeds: Vec<u64> = (0..SCENES as u64).map(|k| 31 * k + 3).collect();
    let one_by_one: Vec<Vec<u64>> = seeds
        .iter()
        .map(|&seed| {
            let s = w.scene(seed);
            let mut trace = Vec::new();
            for _ in 0..STEPS {
                assert_eq!(unsafe { citra_scene_step(s, null_mut()) }, citra_status::Ok, "{}", last_error());
                snapshot(&w, s, &mut trace);
            }
            assert_eq!(unsafe { citra_scene_free(s) }, citra_status::Ok);
            trace
        })
        .collect();
    assert_ne!(one_by_one[0], one_by_one[1], "different seeds give different runs (the comparison is not vacuous)");
    for threads in [1usize, 0, 3, 64] {
        let scenes: Vec<*mut citra_scene> = seeds.iter().map(|&s| w.scene(s)).collect();
        let mut traces = vec![Vec::new(); SCENES];
        for _ in 0..STEPS {
            let mut statuses = [citra_status::Panic; SCENES];
            let st = unsafe { citra_scene_step_many(scenes.as_ptr(), SCENES, threads, statuses.as_mut_ptr()) };
            assert_eq!(st, citra_status::Ok, "threads {threads}: {}", last_error());
            assert!(statuses.iter().all(|&s| s == citra_status::Ok));
            for (k, &s) in scenes.iter().enumerate() {
                snapshot(&w, s, &mut traces[k]);
            }
        }
        for (k, (a, b)) in one_by_one.iter().zip(&traces).enumerate() {
            assert!(a == b, "threads {threads}, seed {}: the batched run differs from stepping the scene alone", seeds[k]);
        }
        for s in scenes {
            assert_eq!(counts(s), STEPS as u64);
            assert_eq!(unsafe { citra_scene_free(s) }, citra_status::Ok);
        }
    }
}

#[test]
fn bad_entries_refuse_the_whole_call_and_name_the_entry() {
    let w = World::new();
    let a = w.scene(1);
    let b = w.scene(2);
    let mut statuses = [citra_status::Panic; 3];
    let mut refused = |list: &[*mut citra_scene], threads: usize, want: citra_status, says: &str| {
        let st = unsafe { citra_scene_step_many(list.as_ptr(), list.len(), threads, statuses.as_mut_ptr()) };
        assert_eq!(st, want, "{list:?}: {}", last_error());
        assert!(last_error().contains(says), "{}", last_error());
        assert!(statuses[..list.len()].iter().all(|&s| s == want), "every entry gets the refusal's status");
        assert_eq!((counts(a), counts(b)), (0, 0), "a refused call steps nothing");
    };
    refused(&[a, null_mut(), b], 2, citra_status::NullPointer, "scenes[1] is NULL");
    refused(&[a, b, a], 2, citra_status::InvalidArgument, "scenes[2] is scenes[0] again");
    refused(&[b, b], 1, citra_status::InvalidArgument, "scenes[1] is scenes[0] again");
    refused(&[a, b], 1025, citra_status::InvalidArgument, "at most 1024");
    let gone = w.scene(3);
    assert_eq!(unsafe { citra_scene_free(gone) }, citra_status::Ok);
    refused(&[a, b, gone], 0, citra_status::InvalidHandle, "scenes[2]");
    let model_as_scene = w.model as *mut citra_scene;
    refused(&[model_as_scene], 0, citra_status::InvalidHandle, "scenes[0]");

    // scenes or statuses NULL; n = 0 does nothing, NULLs and all.
    let list = [a, b];
    assert_eq!(unsafe { citra_scene_step_many(list.as_ptr(), 2, 0, null_mut()) }, citra_status::NullPointer);
    assert!(last_error().contains("statuses is NULL"));
    let mut two = [citra_status::Panic; 2];
    assert_eq!(unsafe { citra_scene_step_many(null(), 2, 0, two.as_mut_ptr()) }, citra_status::NullPointer);
    assert_eq!(two, [citra_status::NullPointer; 2]);
    assert_eq!(unsafe { citra_scene_step_many(null(), 0, 0, null_mut()) }, citra_status::Ok);
    assert_eq!((counts(a), counts(b)), (0, 0));

    // And then the same scenes step.
    assert_eq!(unsafe { citra_scene_step_many(list.as_ptr(), 2, 2, two.as_mut_ptr()) }, citra_status::Ok, "{}", last_error());
    assert_eq!((counts(a), counts(b)), (1, 1));
    unsafe {
        assert_eq!(citra_scene_free(a), citra_status::Ok);
        assert_eq!(citra_scene_free(b), citra_status::Ok);
    }
}

#[test]
fn a_scene_whose_step_fails_gets_its_status_and_the_others_step() {
    let w = World::new();
    // A scene without a model, holding a model-driven agent: its step is CITRA_STATUS_NO_MODEL.
    let channels = CString::new("drivable_area,ego").unwrap();
    let raster = citra_raster_spec { width: 16, height: 16, meters_per_pixel: 1.0, ego_col: 8.0, ego_row: 8.0, channels: channels.as_ptr(), ..common::sized() };
    let mut bare = null_mut();
    assert_eq!(unsafe { citra_scene_new_render_only(w.map, &raster, null(), &mut bare) }, citra_status::Ok, "{}", last_error());
    let st = citra_agent_state { x: -40.0, y: -1.75, heading: 0.0, speed: 3.0 };
    let mut id = 0;
    assert_eq!(unsafe { citra_scene_add_agent(bare, null(), &st, MODEL, &mut id) }, citra_status::Ok);
    let good = [w.scene(5), w.scene(6), w.scene(7)];
    let list = [good[0], bare, good[1], good[2]];
    for threads in [1, 4] {
        let mut statuses = [citra_status::Panic; 4];
        let s = unsafe { citra_scene_step_many(list.as_ptr(), 4, threads, statuses.as_mut_ptr()) };
        assert_eq!(s, citra_status::NoModel);
        assert!(last_error().starts_with("scenes[1]: "), "{}", last_error());
        assert_eq!(statuses, [citra_status::Ok, citra_status::NoModel, citra_status::Ok, citra_status::Ok]);
    }
    assert_eq!(counts(bare), 0, "the failed scene is left as it was");
    for s in good {
        assert_eq!(counts(s), 2);
        assert_eq!(unsafe { citra_scene_free(s) }, citra_status::Ok);
    }
    assert_eq!(unsafe { citra_scene_free(bare) }, citra_status::Ok);
}
