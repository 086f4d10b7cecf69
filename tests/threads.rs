//! Threads: scenes stepped concurrently on one shared model give exactly the
//! results of the same seeds run one at a time; one scene used from two
//! threads at once refuses the second caller with CITRA_STATUS_BUSY.

mod common;

use std::ffi::CStr;
use std::ptr::{null, null_mut};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Barrier};

use citra::capi::map::*;
use citra::capi::model::*;
use citra::capi::{agents::*, conditions::*, lights::*, reports::*, scene::*};
use citra::capi::status::*;
use citra::geometry::Vec2;
use citra::kinematics::State;
use citra::map::Map;
use citra::model::Model;
use citra::scene::{AgentConfig, ControlMode, Scene, SceneConfig};

const THREADS: usize = 4;
const STEPS: usize = 40;

/// Everything a run produces, floats as bits, step by step.
type Trace = Vec<u64>;

fn run_scene(map: Arc<Map>, model: Arc<Model>, seed: u64) -> Trace {
    let mut s = Scene::new(map, model, SceneConfig { seed });
    let off = seed as f64 % 5.0;
    let mut ids = Vec::new();
    for k in 0..6 {
        let st = State { x: -150.0 + 20.0 * k as f64 + off, y: -3.5, heading: 0.0, speed: 4.0 + k as f64 };
        ids.push(s.add_agent(AgentConfig::default(), st, ControlMode::Model).unwrap());
    }
    let north = s.add_agent(AgentConfig::default(), State { x: 3.5, y: -120.0, heading: 1.5708, speed: 6.0 }, ControlMode::Model).unwrap();
    s.set_waypoints(north, &[Vec2::new(3.5, -80.0), Vec2::new(0.0, -40.0)]).unwrap();
    s.set_target_speed(ids[1], Some(11.0)).unwrap();
    let mut trace = Vec::new();
    for step in 0..STEPS {
        if step == 15 {
            s.remove_agent(ids[0]).unwrap();
            s.add_agent(AgentConfig::default(), State { x: -60.0, y: 3.5, heading: std::f64::consts::PI, speed: 7.0 }, ControlMode::Model).unwrap();
        }
        s.step().unwrap();
        for a in s.agents() {
            trace.extend([a.id, a.state.x.to_bits(), a.state.y.to_bits(), a.state.heading.to_bits(), a.state.speed.to_bits()]);
            trace.extend(a.recurrent.iter().map(|v| v.to_bits() as u64));
        }
    }
    trace
}

#[test]
fn scenes_on_threads_sharing_one_model_match_sequential_runs() {
    let map = common::junction();
    let model = common::fixture_model();
    let seeds: Vec<u64> = (0..THREADS as u64).map(|k| 100 + k).collect();
    let sequential: Vec<Trace> = seeds.iter().map(|&s| run_scene(map.clone(), model.clone(), s)).collect();
    let barrier = Arc::new(Barrier::new(THREADS));
    let concurrent: Vec<Trace> = seeds
        .iter()
        .map(|&seed| {
            let (map, model, barrier) = (map.clone(), model.clone(), barrier.clone());
            std::thread::spawn(move || {
                barrier.wait();
                run_scene(map, model, seed)
            })
        })
        .collect::<Vec<_>>()
        .into_iter()
        .map(|h| h.join().unwrap())
        .collect();
    for (k, (a, b)) in sequential.iter().zip(&concurrent).enumerate() {
        assert_eq!(a.len(), b.len(), "seed {}: trace lengths", seeds[k]);
        assert!(a == b, "seed {}: the concurrent run differs from the sequential one", seeds[k]);
    }
    // Different seeds really give different runs (the comparison is not vacuous).
    assert_ne!(sequential[0], sequential[1]);
}

fn last_error() -> String {
    unsafe { CStr::from_ptr(citra_last_error_message()) }.to_string_lossy().into_owned()
}

struct Handles {
    model: usize,
    map: usize,
}

fn c_handles() -> Handles {
    let (model, map) = common::c_fixture_model_and_map();
    Handles { model: model as usize, map: map as usize }
}

/// The same through the C API: one citra_model handle, a scene per thread.
fn run_c(h: &Handles, seed: u64) -> Vec<u64> {
    let mut scene = null_mut();
    let cfg = citra_scene_config { seed, ..common::sized() };
    assert_eq!(unsafe { citra_scene_new(h.model as *const _, h.map as *const _, &cfg, &mut scene) }, citra_status::Ok);
    for k in 0..5 {
        let st = citra_agent_state { x: -45.0 + 8.0 * k as f64, y: -1.75, heading: 0.0, speed: 5.0 };
        let mut id = 0;
        assert_eq!(unsafe { citra_scene_add_agent(scene, null(), &st, CITRA_MODEL, &mut id) }, citra_status::Ok);
        if k == 2 {
            let wp = [citra_point { x: -1.75, y: 40.0 }];
            assert_eq!(unsafe { citra_scene_set_waypoints(scene, id, wp.as_ptr(), 1) }, citra_status::Ok);
        }
    }
    assert_eq!(unsafe { citra_scene_run_light_programs(scene, true) }, citra_status::Ok);
    let mut out = Vec::new();
    let mut reports = vec![common::sized::<citra_agent_report>(); 5];
    for _ in 0..STEPS {
        assert_eq!(unsafe { citra_scene_step(scene, null_mut()) }, citra_status::Ok, "{}", last_error());
        let mut n = 0;
        assert_eq!(unsafe { citra_scene_get_agents(scene, reports.as_mut_ptr(), std::mem::size_of::<citra_agent_report>(), reports.len(), &mut n) }, citra_status::Ok);
        for r in &reports[..n] {
            out.extend([r.id, r.state.x.to_bits(), r.state.y.to_bits(), r.state.heading.to_bits(), r.state.speed.to_bits(), r.red_light_violations]);
        }
    }
    assert_eq!(unsafe { citra_scene_free(scene) }, citra_status::Ok);
    out
}

const CITRA_MODEL: u32 = citra_control_mode::Model as u32;

#[test]
fn c_scenes_on_threads_sharing_one_model_handle_match_sequential_runs() {
    let h = Arc::new(c_handles());
    let seeds: Vec<u64> = (0..THREADS as u64).map(|k| 7 * k + 1).collect();
    let sequential: Vec<Vec<u64>> = seeds.iter().map(|&s| run_c(&h, s)).collect();
    let barrier = Arc::new(Barrier::new(THREADS));
    let handles: Vec<_> = seeds
        .iter()
        .map(|&seed| {
            let (h, barrier) = (h.clone(), barrier.clone());
            std::thread::spawn(move || {
                barrier.wait();
                run_c(&h, seed)
            })
        })
        .collect();
    let concurrent: Vec<Vec<u64>> = handles.into_iter().map(|t| t.join().unwrap()).collect();
    assert!(sequential == concurrent, "concurrent C scenes differ from sequential ones");
    assert_ne!(sequential[0], sequential[1]);
    unsafe {
        assert_eq!(citra_model_free(h.model as *mut _), citra_status::Ok);
        assert_eq!(citra_map_free(h.map as *mut _), citra_status::Ok);
    }
}

/// One scene, two threads: the stepping thread owns it while a call runs;
/// the other thread's calls either run (between steps) or are refused with
/// CITRA_STATUS_BUSY and change nothing. Never anything else, never a crash.
#[test]
fn one_scene_from_two_threads_is_refused_with_busy() {
    let h = c_handles();
    let mut scene = null_mut();
    assert_eq!(unsafe { citra_scene_new(h.model as *const _, h.map as *const _, null(), &mut scene) }, citra_status::Ok);
    for k in 0..20 {
        let st = citra_agent_state { x: -48.0 + 4.5 * k as f64, y: -1.75, heading: 0.0, speed: 3.0 };
        let mut id = 0;
        assert_eq!(unsafe { citra_scene_add_agent(scene, null(), &st, CITRA_MODEL, &mut id) }, citra_status::Ok);
    }
    let addr = scene as usize;
    let done = Arc::new(AtomicBool::new(false));
    let (busy, ok_adds) = (Arc::new(AtomicUsize::new(0)), Arc::new(AtomicUsize::new(0)));
    let other = {
        let (done, busy, ok_adds) = (done.clone(), busy.clone(), ok_adds.clone());
        std::thread::spawn(move || {
            let scene = addr as *mut citra_scene;
            let mut k = 0u64;
            while !done.load(Ordering::Acquire) {
                k += 1;
                let st = citra_agent_state { x: 0.0, y: -30.0 - (k % 10) as f64, heading: 1.5708, speed: 0.0 };
                let mut id = 0xABCD;
                let s = unsafe { citra_scene_add_agent(scene, null(), &st, citra_control_mode::Host as u32, &mut id) };
                match s {
                    citra_status::Ok => {
                        ok_adds.fetch_add(1, Ordering::Relaxed);
                        let r = unsafe { citra_scene_remove_agent(scene, id) };
                        assert!(matches!(r, citra_status::Ok | citra_status::Busy), "remove: {r:?}");
                        if r == citra_status::Ok {
                            ok_adds.fetch_sub(1, Ordering::Relaxed);
                        }
                    }
                    citra_status::Busy => {
                        busy.fetch_add(1, Ordering::Relaxed);
                        assert_eq!(id, 0xABCD, "a refused call wrote its out-param");
                        assert!(last_error().contains("another thread"), "{}", last_error());
                    }
                    other => panic!("add_agent from the second thread: {other:?} ({})", last_error()),
                }
                let mut n = 0usize;
                let c = unsafe { citra_scene_counts(scene, null_mut(), &mut n) };
                assert!(matches!(c, citra_status::Ok | citra_status::Busy), "counts: {c:?}");
            }
        })
    };
    let mut step_busy = 0;
    let mut steps = 0;
    while steps < 60 {
        match unsafe { citra_scene_step(scene, null_mut()) } {
            citra_status::Ok => steps += 1,
            citra_status::Busy => step_busy += 1,
            other => panic!("step: {other:?} ({})", last_error()),
        }
    }
    done.store(true, Ordering::Release);
    other.join().unwrap();
    let mut st = 0u64;
    let mut n = 0usize;
    assert_eq!(unsafe { citra_scene_counts(scene, &mut st, &mut n) }, citra_status::Ok);
    assert_eq!(st, 60, "only the successful steps count");
    assert_eq!(n, 20 + ok_adds.load(Ordering::Relaxed), "refused adds added nothing");
    assert!(busy.load(Ordering::Relaxed) + step_busy > 0, "60 steps of 20 agents never overlapped a call from the other thread");
    assert_eq!(unsafe { citra_scene_free(scene) }, citra_status::Ok);
    unsafe {
        citra_model_free(h.model as *mut _);
        citra_map_free(h.map as *mut _);
    }
}
