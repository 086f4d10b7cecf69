//! Host-action agents: the host gives acceleration and steering, the step
//! integrates them with the library's kinematics and the model's clamps.

mod common;

use std::ffi::{CStr, CString};
use std::ptr::{null, null_mut};

use citra::error::ErrorKind;
use citra::kinematics::{self, Action, Limits, State};
use citra::render::RasterSpec;
use citra::scene::{AgentConfig, ControlMode, Scene, SceneConfig};

fn east(x: f64, speed: f64) -> State {
    State { x, y: -3.5, heading: 0.0, speed }
}

fn close(a: State, b: State, tol: f64) -> bool {
    (a.x - b.x).abs() < tol && (a.y - b.y).abs() < tol && (a.heading - b.heading).abs() < tol && (a.speed - b.speed).abs() < tol
}

#[test]
fn the_step_integrates_the_clamped_action_with_the_library_kinematics() {
    let model = common::fixture_model();
    let limits = model.spec.limits;
    let mut s = Scene::new(common::junction(), model.clone(), SceneConfig { seed: 3 });
    let body = AgentConfig { length: 4.8, width: 2.0, rear_axle_offset: 1.6 };
    let id = s.add_agent(body, east(-150.0, 6.0), ControlMode::HostAction).unwrap();
    // A model agent in the same scene: both move in one step.
    let other = s.add_agent(AgentConfig::default(), State { x: -3.5, y: -150.0, heading: 1.5708, speed: 6.0 }, ControlMode::Model).unwrap();
    let plan = [(1.5, 0.05), (-2.0, -0.1), (100.0, 3.0), (-100.0, -3.0), (0.0, 0.0)];
    let mut expect = s.agent(id).unwrap().state;
    for (acc, steer) in plan {
        let a = Action { acceleration: acc, steering: steer };
        s.set_action(id, a).unwrap();
        let clamped = limits.clamp(a);
        assert_eq!(s.action(id).unwrap(), clamped, "the action reported is the one the step applies");
        let before = s.agent(other).unwrap().state;
        s.step().unwrap();
        expect = kinematics::step(expect, clamped, body.rear_axle_offset, s.rules().dt, limits.max_speed);
        assert_eq!(s.agent(id).unwrap().state, expect, "action {a:?}");
        assert_ne!(s.agent(other).unwrap().state, before, "the model agent moved in the same step");
    }
    // The host agent's recurrent state is not the model's business.
    assert!(s.recurrent_state(id).unwrap().iter().all(|v| *v == 0.0));
}

#[test]
fn the_action_is_held_until_changed_and_starts_at_zero() {
    let mut s = Scene::new(common::junction(), common::fixture_model(), SceneConfig { seed: 4 });
    let id = s.add_agent(AgentConfig::default(), east(-150.0, 5.0), ControlMode::HostAction).unwrap();
    assert_eq!(s.action(id).unwrap(), Action::default());
    s.step().unwrap();
    let a = s.agent(id).unwrap().state;
    assert!((a.speed - 5.0).abs() < 1e-12 && a.heading == 0.0 && (a.x - (-149.5)).abs() < 1e-9, "{a:?}");
    s.set_action(id, Action { acceleration: 2.0, steering: 0.0 }).unwrap();
    for _ in 0..5 {
        s.step().unwrap();
    }
    assert!((s.agent(id).unwrap().state.speed - 6.0).abs() < 1e-9, "held for five steps");
    // Leaving the mode and coming back resets the action; set_mode to the same mode keeps it.
    s.set_mode(id, ControlMode::HostAction).unwrap();
    assert_eq!(s.action(id).unwrap().acceleration, 2.0);
    s.set_mode(id, ControlMode::Host).unwrap();
    assert_eq!(s.action(id).unwrap_err().kind, ErrorKind::InvalidArgument);
    s.set_mode(id, ControlMode::HostAction).unwrap();
    assert_eq!(s.action(id).unwrap(), Action::default());
}

#[test]
fn host_actions_replay_a_model_agents_drive_exactly() {
    // The model drives an agent; the actions recovered from its states, given
    // to a host-action agent in a second scene, reproduce the drive: one physics.
    let model = common::fixture_model();
    let mut a = Scene::new(common::junction(), model.clone(), SceneConfig { seed: 5 });
    let start = east(-120.0, 7.0);
    let m = a.add_agent(AgentConfig::default(), start, ControlMode::Model).unwrap();
    a.set_waypoints(m, &[citra::geometry::Vec2::new(-80.0, -1.0), citra::geometry::Vec2::new(-40.0, -5.0)]).unwrap();
    let mut states = vec![start];
    for _ in 0..40 {
        a.step().unwrap();
        states.push(a.agent(m).unwrap().state);
    }
    let mut b = Scene::new(common::junction(), model, SceneConfig { seed: 99 });
    let h = b.add_agent(AgentConfig::default(), start, ControlMode::HostAction).unwrap();
    let lr = AgentConfig::default().rear_axle_offset;
    for w in states.windows(2) {
        b.set_action(h, kinematics::inverse(w[0], w[1], lr, b.rules().dt)).unwrap();
        b.step().unwrap();
        assert!(close(b.agent(h).unwrap().state, w[1], 1e-9), "{:?} vs {:?}", b.agent(h).unwrap().state, w[1]);
    }
    assert!(states.last().unwrap().x > -100.0, "the model drove somewhere");
}

#[test]
fn bad_actions_are_refused_and_change_nothing() {
    let mut s = Scene::new(common::junction(), common::fixture_model(), SceneConfig { seed: 6 });
    let h = s.add_agent(AgentConfig::default(), east(-150.0, 5.0), ControlMode::HostAction).unwrap();
    let h2 = s.add_agent(AgentConfig::default(), east(-120.0, 5.0), ControlMode::HostAction).unwrap();
    let m = s.add_agent(AgentConfig::default(), east(-90.0, 5.0), ControlMode::Model).unwrap();
    let host = s.add_agent(AgentConfig::default(), east(-60.0, 0.0), ControlMode::Host).unwrap();
    let good = Action { acceleration: 1.0, steering: 0.1 };
    s.set_action(h, good).unwrap();
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        for act in [Action { acceleration: bad, steering: 0.0 }, Action { acceleration: 0.0, steering: bad }] {
            let e = s.set_action(h, act).unwrap_err();
            assert_eq!(e.kind, ErrorKind::InvalidArgument);
            assert!(e.message.contains(&format!("agent {h}")), "{}", e.message);
        }
    }
    assert_eq!(s.action(h).unwrap(), good);
    let e = s.set_action(m, good).unwrap_err();
    assert_eq!(e.kind, ErrorKind::InvalidArgument);
    assert!(e.message.contains("model-driven"), "{}", e.message);
    assert!(s.set_action(host, good).unwrap_err().message.contains("host-driven"));
    assert_eq!(s.set_action(999, good).unwrap_err().kind, ErrorKind::NotFound);
    // Many at once: all checked first.
    let z = Action::default();
    assert_eq!(s.set_actions(&[h2, m], &[good, z]).unwrap_err().kind, ErrorKind::InvalidArgument);
    assert_eq!(s.set_actions(&[h2, h], &[good, Action { acceleration: f64::NAN, steering: 0.0 }]).unwrap_err().kind, ErrorKind::InvalidArgument);
    assert_eq!(s.set_actions(&[h2], &[good, z]).unwrap_err().kind, ErrorKind::InvalidArgument);
    assert_eq!(s.action(h2).unwrap(), z, "nothing changed");
    s.set_actions(&[h2, h], &[good, z]).unwrap();
    assert_eq!((s.action(h2).unwrap(), s.action(h).unwrap()), (good, z));
}

#[test]
fn host_action_agents_get_the_infraction_checks() {
    // Render-only scene: no model, the default limits, and still a step.
    let mut s = Scene::without_model(common::junction(), RasterSpec::standard(), SceneConfig::default());
    assert_eq!(s.limits(), Limits::DEFAULT);
    let runner = s.add_agent(AgentConfig::default(), east(-14.0, 8.0), ControlMode::HostAction).unwrap();
    let rammer = s.add_agent(AgentConfig::default(), State { x: 30.0, y: -3.5, heading: 0.0, speed: 10.0 }, ControlMode::HostAction).unwrap();
    let _parked = s.add_agent(AgentConfig::default(), State { x: 45.0, y: -3.5, heading: 0.0, speed: 0.0 }, ControlMode::Host).unwrap();
    s.set_light("west", citra::map::LightState::Red).unwrap();
    s.set_action(rammer, Action { acceleration: 50.0, steering: 0.0 }).unwrap();
    let mut red = false;
    let mut hit = false;
    for _ in 0..20 {
        s.step().unwrap();
        red |= s.agent(runner).unwrap().infractions.red_light;
        hit |= s.agent(rammer).unwrap().infractions.collision;
    }
    assert!(red, "ran the red light at x = -8");
    assert!(hit, "drove into the parked car");
    // Clamped to the default limits: +4 m/s^2 at most.
    let v = s.agent(rammer).unwrap().state.speed;
    assert!(v <= 10.0 + 4.0 * 2.0 + 1e-9, "{v}");
    // A model agent in a render-only scene still needs a model.
    s.add_agent(AgentConfig::default(), east(-100.0, 5.0), ControlMode::Model).unwrap();
    assert_eq!(s.step().unwrap_err().kind, ErrorKind::NoModel);
}

// --- the C API ------------------------------------------------------------------

use citra::capi::agents::*;
use citra::capi::map::*;
use citra::capi::model::*;
use citra::capi::reports::*;
use citra::capi::scene::*;
use citra::capi::status::*;

fn last_error() -> String {
    unsafe { CStr::from_ptr(citra_last_error_message()) }.to_string_lossy().into_owned()
}

#[test]
fn c_api_sets_and_reads_actions_with_every_check() {
    unsafe {
        let path = CString::new(concat!(env!("CARGO_MANIFEST_DIR"), "/onnx/models/fixture.onnx")).unwrap();
        let mut model = null_mut();
        assert_eq!(citra_model_load_file(path.as_ptr(), &mut model), citra_status::Ok, "{}", last_error());
        let mut info = common::sized::<citra_model_info>();
        assert_eq!(citra_model_get_info(model, &mut info), citra_status::Ok);
        let pts = [citra_point { x: -100.0, y: -10.0 }, citra_point { x: 100.0, y: -10.0 }, citra_point { x: 100.0, y: 10.0 }, citra_point { x: -100.0, y: 10.0 }];
        let polys = [citra_polygon { points: pts.as_ptr(), len: 4 }];
        let g = citra_map_geometry { size: std::mem::size_of::<citra_map_geometry>(), polygons: polys.as_ptr(), polygon_count: 1, triangles: null(), triangle_count: 0, boundaries: null(), boundary_count: 0, stop_lines: null(), stop_line_count: 0, ..Default::default() };
        let mut map = null_mut();
        assert_eq!(citra_map_from_geometry(&g, null(), &mut map), citra_status::Ok);
        let cfg = citra_scene_config { seed: 1, ..common::sized() };
        let mut scene = null_mut();
        assert_eq!(citra_scene_new(model, map, &cfg, &mut scene), citra_status::Ok);
        let st = citra_agent_state { x: -50.0, y: -5.0, heading: 0.0, speed: 5.0 };
        let (mut a, mut b, mut m) = (0u64, 0u64, 0u64);
        let ha = citra_control_mode::HostAction as u32;
        assert_eq!(ha, 2);
        assert_eq!(citra_scene_add_agent(scene, null(), &st, ha, &mut a), citra_status::Ok);
        let st2 = citra_agent_state { x: -20.0, ..st };
        assert_eq!(citra_scene_add_agent(scene, null(), &st2, ha, &mut b), citra_status::Ok);
        let st3 = citra_agent_state { x: 20.0, ..st };
        assert_eq!(citra_scene_add_agent(scene, null(), &st3, citra_control_mode::Model as u32, &mut m), citra_status::Ok);

        let act = citra_agent_action { acceleration: 99.0, steering: -2.0 };
        assert_eq!(citra_scene_set_agent_action(scene, a, &act), citra_status::Ok);
        let mut got = citra_agent_action { acceleration: 7.0, steering: 7.0 };
        assert_eq!(citra_scene_get_agent_action(scene, a, &mut got), citra_status::Ok);
        assert_eq!((got.acceleration, got.steering), (info.max_acceleration, -info.max_steering), "clamped");
        // Errors: NULLs, NaN, unknown id, wrong mode; out-params untouched.
        assert_eq!(citra_scene_set_agent_action(scene, a, null()), citra_status::NullPointer);
        assert_eq!(citra_scene_get_agent_action(scene, a, null_mut()), citra_status::NullPointer);
        assert_eq!(citra_scene_set_agent_action(null_mut(), a, &act), citra_status::NullPointer);
        let nan = citra_agent_action { acceleration: 0.0, steering: f64::NAN };
        assert_eq!(citra_scene_set_agent_action(scene, a, &nan), citra_status::InvalidArgument);
        assert!(last_error().contains("steering"), "{}", last_error());
        assert_eq!(citra_scene_set_agent_action(scene, 77, &act), citra_status::NotFound);
        assert_eq!(citra_scene_set_agent_action(scene, m, &act), citra_status::InvalidArgument);
        assert!(last_error().contains("not host-action"), "{}", last_error());
        let mut keep = citra_agent_action { acceleration: 7.0, steering: 7.0 };
        assert_eq!(citra_scene_get_agent_action(scene, m, &mut keep), citra_status::InvalidArgument);
        assert_eq!((keep.acceleration, keep.steering), (7.0, 7.0));
        let mut none = 0u64;
        assert_eq!(citra_scene_add_agent(scene, null(), &st, 3, &mut none), citra_status::InvalidArgument);
        // Many at once.
        let ids = [b, a];
        let acts = [citra_agent_action { acceleration: 1.0, steering: 0.0 }, citra_agent_action { acceleration: -1.0, steering: 0.0 }];
        assert_eq!(citra_scene_set_agent_actions(scene, ids.as_ptr(), acts.as_ptr(), 2), citra_status::Ok);
        assert_eq!(citra_scene_set_agent_actions(scene, null(), null(), 0), citra_status::Ok);
        assert_eq!(citra_scene_set_agent_actions(scene, null(), acts.as_ptr(), 1), citra_status::NullPointer);
        let with_model = [b, m];
        assert_eq!(citra_scene_set_agent_actions(scene, with_model.as_ptr(), acts.as_ptr(), 2), citra_status::InvalidArgument);
        assert_eq!(citra_scene_get_agent_action(scene, b, &mut got), citra_status::Ok);
        assert_eq!(got.acceleration, 1.0);
        // The step moves them; the report says host action.
        assert_eq!(citra_scene_step(scene, null_mut()), citra_status::Ok, "{}", last_error());
        let mut r = common::sized::<citra_agent_report>();
        assert_eq!(citra_scene_get_agent(scene, b, &mut r), citra_status::Ok);
        assert_eq!(r.mode, ha);
        assert!((r.state.speed - 5.1).abs() < 1e-9 && (r.state.x - (-20.0 + 0.51)).abs() < 1e-9, "{:?}", r.state);
        assert_eq!(citra_scene_get_agent(scene, a, &mut r), citra_status::Ok);
        assert!((r.state.speed - 4.9).abs() < 1e-9);
        // Switching modes through the C API: back in, the action is zero.
        assert_eq!(citra_scene_set_control_mode(scene, a, 1), citra_status::Ok);
        assert_eq!(citra_scene_set_control_mode(scene, a, ha), citra_status::Ok);
        assert_eq!(citra_scene_get_agent_action(scene, a, &mut got), citra_status::Ok);
        assert_eq!((got.acceleration, got.steering), (0.0, 0.0));
        citra_scene_free(scene);
        citra_map_free(map);
        citra_model_free(model);
    }
}
