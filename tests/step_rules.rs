//! A scene applies its model's dt, waypoint radius and target-speed
//! tolerance (from the model's metadata), within bounds; scenes without a
//! model apply the contract's defaults, which citra_contract_json reports.
//!
//! `tests/fixtures/models/dt0.2_radius3.onnx` is the fixture controller
//! (the same graph and weights as onnx/models/fixture.onnx) whose metadata
//! says dt 0.2 s, waypoint radius 3 m and target-speed tolerance 0.5 m/s
//! (onnx/scripts/make_fixture_model.py).

mod common;

use std::sync::Arc;

use citra::capi::scene::{citra_scene_get_step_rules, citra_step_rules};
use citra::capi::status::citra_status;
use citra::error::ErrorKind;
use citra::kinematics::{self, State};
use citra::model::spec::{ModelSpec, StepRules, DT, TARGET_SPEED_TOLERANCE, WAYPOINT_RADIUS};
use citra::model::Model;
use citra::render::{Channel, RasterSpec};
use citra::scene::{AgentConfig, ControlMode, Scene, SceneConfig};

fn coarse_model() -> Arc<Model> {
    Arc::new(Model::from_file(&common::root().join("tests/fixtures/models/dt0.2_radius3.onnx")).unwrap())
}

const COARSE: StepRules = StepRules { dt: 0.2, waypoint_radius: 3.0, target_speed_tolerance: 0.5 };

fn start() -> State {
    State { x: -50.0, y: -3.5, heading: 0.0, speed: 8.0 }
}

#[test]
fn the_model_metadata_sets_the_rules_and_the_defaults_are_the_contracts() {
    assert_eq!(coarse_model().spec.rules, COARSE);
    assert_eq!(common::fixture_model().spec.rules, StepRules::DEFAULT);
    assert_eq!(Model::default_model().unwrap().spec.rules, StepRules::DEFAULT);
    let map = common::junction();
    assert_eq!(Scene::new(map.clone(), coarse_model(), SceneConfig::default()).rules(), COARSE);
    let render_only = Scene::without_model(map, RasterSpec::standard(), SceneConfig::default());
    assert_eq!(render_only.rules(), StepRules::DEFAULT);
    // The defaults are the contract's (the one source Python reads).
    let j: serde_json::Value = serde_json::from_str(&citra::model::spec::contract_json()).unwrap();
    assert_eq!(j["dt"], DT);
    assert_eq!(j["waypoint_radius"], WAYPOINT_RADIUS);
    assert_eq!(j["target_speed_tolerance"], TARGET_SPEED_TOLERANCE);
    assert_eq!(StepRules::DEFAULT, StepRules { dt: 0.1, waypoint_radius: 2.0, target_speed_tolerance: 1.0 });
    for (name, lo, hi, _) in StepRules::BOUNDS {
        assert_eq!(j["model_step_rule_bounds"][name], serde_json::json!([lo, hi]), "{name}");
    }
}

/// The same controller with dt 0.1 and 0.2 outputs the same first action
/// (same birdview, state and noise); the 0.2 scene moves by that action over
/// 0.2 s, and its clock runs at 0.2 s per step.
#[test]
fn kinematics_use_the_models_dt() {
    let map = common::junction();
    let mut fine = Scene::new(map.clone(), common::fixture_model(), SceneConfig { seed: 4 });
    let mut coarse = Scene::new(map, coarse_model(), SceneConfig { seed: 4 });
    let body = AgentConfig::default();
    let a = fine.add_agent(body, start(), ControlMode::Model).unwrap();
    let b = coarse.add_agent(body, start(), ControlMode::Model).unwrap();
    fine.step().unwrap();
    coarse.step().unwrap();
    let s_fine = fine.agent(a).unwrap().state;
    let action = kinematics::inverse(start(), s_fine, body.rear_axle_offset, 0.1);
    let limits = coarse.model().unwrap().spec.limits;
    let want = kinematics::step(start(), action, body.rear_axle_offset, 0.2, limits.max_speed);
    let got = coarse.agent(b).unwrap().state;
    for (w, g, what) in [(want.x, got.x, "x"), (want.y, got.y, "y"), (want.heading, got.heading, "heading"), (want.speed, got.speed, "speed")] {
        assert!((w - g).abs() < 1e-9, "{what}: {g} after a 0.2 s step, {w} expected");
    }
    // It really moved twice as far (not the 0.1 s step).
    let moved = |s: State| (s.x - start().x).hypot(s.y - start().y);
    assert!(moved(got) > 1.9 * moved(s_fine), "{} vs {}", moved(got), moved(s_fine));
    for _ in 0..4 {
        fine.step().unwrap();
        coarse.step().unwrap();
    }
    assert!((coarse.time() - 1.0).abs() < 1e-12, "{}", coarse.time());
    assert!((fine.time() - 0.5).abs() < 1e-12, "{}", fine.time());
}

/// Waypoints pass within the model's radius (3 m), not the default 2 m, and
/// are drawn at that size; a target speed is reached within 0.5 m/s.
#[test]
fn waypoints_and_target_speeds_use_the_models_rules() {
    let map = common::junction();
    let host = |model: Arc<Model>| {
        let mut s = Scene::new(map.clone(), model, SceneConfig::default());
        let id = s.add_agent(AgentConfig::default(), State { x: -50.0, y: -3.5, heading: 0.0, speed: 10.0 }, ControlMode::Host).unwrap();
        // 2.5 m ahead: inside 3 m, outside 2 m.
        s.set_waypoints(id, &[citra::geometry::Vec2::new(-47.5, -3.5), citra::geometry::Vec2::new(0.0, -3.5)]).unwrap();
        // 0.7 m/s off: within 1 m/s, not within 0.5 m/s.
        s.set_target_speed(id, Some(10.7)).unwrap();
        (s, id)
    };
    let (mut fine, a) = host(common::fixture_model());
    let (mut coarse, b) = host(coarse_model());
    // The drawn waypoint disc (the second waypoint is far out of view: render the first).
    let disc = |s: &mut Scene, id: u64| {
        let mut out = vec![0.0; s.raster().len()];
        s.render_birdview(id, &mut out).unwrap();
        let k = s.raster().channels.iter().position(|c| *c == Channel::Waypoint).unwrap();
        out[k * s.raster().plane_len()..(k + 1) * s.raster().plane_len()].iter().sum::<f32>()
    };
    let ratio = disc(&mut coarse, b) / disc(&mut fine, a);
    assert!((ratio - 2.25).abs() < 0.25, "disc area ratio {ratio}, (3 / 2)^2 expected");
    fine.step().unwrap();
    coarse.step().unwrap();
    let (fa, cb) = (fine.agent(a).unwrap(), coarse.agent(b).unwrap());
    assert_eq!(fa.waypoint_index, 0, "2.5 m is outside the default 2 m");
    assert_eq!(cb.waypoint_index, 1, "2.5 m is inside the model's 3 m");
    assert!(fa.target_speed_reached, "0.7 m/s is within the default 1 m/s");
    assert!(!cb.target_speed_reached, "0.7 m/s is outside the model's 0.5 m/s");
}

/// The rules through the C API: a sized struct.
#[test]
fn the_c_api_reports_the_scenes_rules() {
    use citra::capi::model::{citra_model_free, citra_model_load_file};
    use citra::capi::scene::{citra_scene_free, citra_scene_new};
    let path = std::ffi::CString::new(common::root().join("tests/fixtures/models/dt0.2_radius3.onnx").to_str().unwrap()).unwrap();
    let mut model = std::ptr::null_mut();
    assert_eq!(unsafe { citra_model_load_file(path.as_ptr(), &mut model) }, citra_status::Ok);
    let json = std::ffi::CString::new(common::root().join("tests/fixtures/maps/tiny.json").to_str().unwrap()).unwrap();
    let mut map = std::ptr::null_mut();
    assert_eq!(unsafe { citra::capi::map::citra_map_load_json(json.as_ptr(), std::ptr::null(), &mut map) }, citra_status::Ok);
    let mut scene = std::ptr::null_mut();
    assert_eq!(unsafe { citra_scene_new(model, map, std::ptr::null(), &mut scene) }, citra_status::Ok);
    let size = std::mem::size_of::<citra_step_rules>();
    let mut r = citra_step_rules { size, dt: 0.0, waypoint_radius: 0.0, target_speed_tolerance: 0.0 };
    assert_eq!(unsafe { citra_scene_get_step_rules(scene, &mut r) }, citra_status::Ok);
    assert_eq!((r.size, r.dt, r.waypoint_radius, r.target_speed_tolerance), (size, 0.2, 3.0, 0.5));
    let mut short = citra_step_rules { size: size - 8, dt: -1.0, waypoint_radius: -1.0, target_speed_tolerance: -1.0 };
    assert_eq!(unsafe { citra_scene_get_step_rules(scene, &mut short) }, citra_status::InvalidArgument);
    assert_eq!(short.dt, -1.0, "unchanged on error");
    assert_eq!(unsafe { citra_scene_get_step_rules(scene, std::ptr::null_mut()) }, citra_status::NullPointer);
    assert_eq!(unsafe { citra_scene_get_step_rules(std::ptr::null(), &mut r) }, citra_status::NullPointer);
    assert_eq!(unsafe { citra_scene_free(scene) }, citra_status::Ok);
    assert_eq!(unsafe { citra_scene_get_step_rules(scene, &mut r) }, citra_status::InvalidHandle);
    assert_eq!(unsafe { citra::capi::map::citra_map_free(map) }, citra_status::Ok);
    assert_eq!(unsafe { citra_model_free(model) }, citra_status::Ok);
}

fn spec_text(dt: f64, radius: f64, tolerance: Option<f64>) -> String {
    let mut j: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(common::root().join("tests/fixtures/fuzz/model_spec/fixture.json")).unwrap(),
    )
    .unwrap();
    j["dt"] = dt.into();
    j["waypoint_radius"] = radius.into();
    if let Some(t) = tolerance {
        j["target_speed_tolerance"] = t.into();
    }
    j.to_string()
}

/// Inside the bounds (edges included) a model's values are used; outside
/// them the model is refused, naming the field and the bounds.
#[test]
fn rules_outside_the_bounds_are_refused() {
    let ok = ModelSpec::from_json(&spec_text(0.01, 20.0, Some(10.0)), "m").unwrap();
    assert_eq!(ok.rules, StepRules { dt: 0.01, waypoint_radius: 20.0, target_speed_tolerance: 10.0 });
    let ok = ModelSpec::from_json(&spec_text(1.0, 0.1, None), "m").unwrap();
    assert_eq!(ok.rules, StepRules { dt: 1.0, waypoint_radius: 0.1, target_speed_tolerance: TARGET_SPEED_TOLERANCE });
    for (dt, radius, tol, field) in [
        (0.0, 2.0, None, "'dt' is 0 s"),
        (-0.1, 2.0, None, "'dt' is -0.1 s"),
        (1.5, 2.0, None, "'dt' is 1.5 s, the runtime accepts 0.01 to 1 s"),
        (0.1, 0.0, None, "'waypoint_radius' is 0 m"),
        (0.1, 25.0, None, "'waypoint_radius' is 25 m, the runtime accepts 0.1 to 20 m"),
        (0.1, 2.0, Some(0.0), "'target_speed_tolerance' is 0 m/s"),
        (0.1, 2.0, Some(11.0), "'target_speed_tolerance' is 11 m/s, the runtime accepts 0.01 to 10 m/s"),
    ] {
        let e = ModelSpec::from_json(&spec_text(dt, radius, tol), "m").unwrap_err();
        assert_eq!(e.kind, ErrorKind::ModelMismatch);
        assert!(e.message.starts_with("m: metadata field ") && e.message.contains(field), "{}", e.message);
    }
    let e = Model::from_file(&common::bad_model_path("bad_dt.onnx")).unwrap_err();
    assert!(e.message.contains("'dt' is 2.5 s"), "{}", e.message);
}
