//! Step timings as wall and thread CPU time (issue 12 item 7): the core
//! returns both per part, the C call reads the last successful step's.

mod common;

use std::ffi::CString;
use std::ptr::{null, null_mut};

use citra::capi::agents::{citra_agent_state, citra_scene_add_agent};
use citra::capi::map::{citra_map, citra_map_free, citra_map_load_sumo};
use citra::capi::model::{citra_model, citra_model_free, citra_model_load_file};
use citra::capi::scene::{citra_scene, citra_scene_free, citra_scene_new, citra_scene_step};
use citra::capi::status::citra_status;
use citra::capi::step_profile::{citra_scene_last_step_profile, citra_step_profile};
use citra::kinematics::State;
use citra::scene::{AgentConfig, ControlMode, Scene, SceneConfig};

fn profile(scene: *mut citra_scene) -> (citra_status, citra_step_profile) {
    let mut p = citra_step_profile { size: std::mem::size_of::<citra_step_profile>(), ..Default::default() };
    let st = unsafe { citra_scene_last_step_profile(scene, &mut p) };
    (st, p)
}

#[test]
fn the_core_reports_wall_and_cpu_time_per_part() {
    let mut s = Scene::new(common::junction(), common::fixture_model(), SceneConfig::default());
    for k in 0..8 {
        let st = State { x: -150.0 + 12.0 * k as f64, y: -3.5, heading: 0.0, speed: 5.0 };
        s.add_agent(AgentConfig::default(), st, ControlMode::Model).unwrap();
    }
    assert_eq!(s.last_step_timings(), Default::default());
    let t = s.step().unwrap();
    assert_eq!(s.last_step_timings(), t);
    assert_eq!(t.model_agents, 8);
    for (name, wall, cpu) in [("render", t.render, t.render_cpu), ("model", t.model, t.model_cpu), ("kinematics", t.kinematics_and_checks, t.kinematics_and_checks_cpu)] {
        // CPU time of one thread cannot exceed the wall time it ran in (clock granularity aside).
        assert!(wall > 0.0 && cpu >= 0.0 && cpu <= wall + 2e-3, "{name}: wall {wall} cpu {cpu}");
    }
    assert!(t.render_cpu > 0.0 && t.model_cpu > 0.0, "{t:?}");
    assert!((t.total() - (t.render + t.model + t.kinematics_and_checks)).abs() < 1e-12);
}

#[test]
fn the_c_call_reads_the_last_step() {
    citra::model::runtime::init(None).unwrap();
    let model_path = CString::new(common::root().join("onnx/models/fixture.onnx").to_str().unwrap()).unwrap();
    let map_path = CString::new(common::root().join("tests/fixtures/maps/tiny.net.xml").to_str().unwrap()).unwrap();
    let (mut model, mut map, mut scene): (*mut citra_model, *mut citra_map, *mut citra_scene) = (null_mut(), null_mut(), null_mut());
    unsafe {
        assert_eq!(citra_model_load_file(model_path.as_ptr(), &mut model), citra_status::Ok);
        assert_eq!(citra_map_load_sumo(map_path.as_ptr(), null(), &mut map), citra_status::Ok);
        assert_eq!(citra_scene_new(model, map, null(), &mut scene), citra_status::Ok);
    }
    // Before any step: zeros, step 0.
    let (st, p) = profile(scene);
    assert_eq!(st, citra_status::Ok);
    assert_eq!((p.step, p.model_agents, p.total, p.total_cpu), (0, 0, 0.0, 0.0));
    assert_eq!(p.size, std::mem::size_of::<citra_step_profile>());
    let mut id = 0u64;
    let s = citra_agent_state { x: 10.0, y: -1.6, heading: 0.0, speed: 3.0 };
    unsafe {
        assert_eq!(citra_scene_add_agent(scene, null(), &s, 0, &mut id), citra_status::Ok);
        for _ in 0..3 {
            assert_eq!(citra_scene_step(scene, null_mut()), citra_status::Ok);
        }
    }
    let (st, p) = profile(scene);
    assert_eq!(st, citra_status::Ok);
    assert_eq!((p.step, p.model_agents), (3, 1));
    assert!(p.total > 0.0 && p.model > 0.0 && p.total_cpu > 0.0 && p.total_cpu <= p.total + 2e-3, "{p:?}");
    assert!((p.total - (p.render + p.model + p.kinematics_and_checks)).abs() < 1e-12);
    assert!((p.total_cpu - (p.render_cpu + p.model_cpu + p.kinematics_and_checks_cpu)).abs() < 1e-12);
    // An unsized struct and NULLs are refused; the struct is left alone.
    let mut bad = citra_step_profile { size: 0, step: 77, ..Default::default() };
    assert_eq!(unsafe { citra_scene_last_step_profile(scene, &mut bad) }, citra_status::InvalidArgument);
    assert_eq!(bad.step, 77);
    assert_eq!(unsafe { citra_scene_last_step_profile(scene, null_mut()) }, citra_status::NullPointer);
    assert_eq!(unsafe { citra_scene_last_step_profile(null(), &mut bad) }, citra_status::NullPointer);
    unsafe {
        citra_scene_free(scene);
        citra_map_free(map);
        citra_model_free(model);
    }
}
