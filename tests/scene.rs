//! Stepping scenes with the fixture model: controls, determinism, failures.

mod common;

use std::sync::Arc;

use citra::error::ErrorKind;
use citra::geometry::Vec2;
use citra::kinematics::State;
use citra::model::Model;
use citra::scene::{AgentConfig, ControlMode, Scene, SceneConfig};

fn east(x: f64, speed: f64) -> State {
    State { x, y: -3.5, heading: 0.0, speed }
}

#[test]
fn waypoints_advance_in_order_and_steer_the_agent() {
    let mut s = Scene::new(common::junction(), common::fixture_model(), SceneConfig { seed: 1 });
    let id = s.add_agent(AgentConfig::default(), east(-80.0, 8.0), ControlMode::Model).unwrap();
    // The second waypoint is 3 m to the left of the lane: the agent must steer to it.
    let wps = [Vec2::new(-60.0, -3.5), Vec2::new(-40.0, -0.5), Vec2::new(-20.0, -0.5)];
    s.set_waypoints(id, &wps).unwrap();
    let mut reached_at = Vec::new();
    for step in 0..100 {
        s.step().unwrap();
        let a = s.agent(id).unwrap();
        if reached_at.len() < a.waypoint_index {
            reached_at.push(step);
        }
    }
    let a = s.agent(id).unwrap();
    assert_eq!(a.waypoint_index, 3, "reached {:?}, now at {:?}", reached_at, a.state);
    assert!(reached_at.windows(2).all(|w| w[0] < w[1]));
    assert!(a.current_waypoint().is_none());
}

#[test]
fn target_speed_is_reached_and_clearing_returns_to_the_prior() {
    let mut s = Scene::new(common::junction(), common::fixture_model(), SceneConfig { seed: 2 });
    let id = s.add_agent(AgentConfig::default(), east(-150.0, 12.0), ControlMode::Model).unwrap();
    s.set_target_speed(id, Some(3.0)).unwrap();
    for _ in 0..60 {
        s.step().unwrap();
    }
    let a = s.agent(id).unwrap();
    assert!(a.target_speed_reached && a.target_speed_ever_reached, "{:?}", a.state);
    assert!((a.state.speed - 3.0).abs() <= 1.0);
    s.set_target_speed(id, None).unwrap();
    for _ in 0..60 {
        s.step().unwrap();
    }
    // The fixture's prior cruises at 8 m/s.
    assert!((s.agent(id).unwrap().state.speed - 8.0).abs() < 1.0);
}

fn run(seed: u64) -> Vec<(u64, State, Vec<f32>)> {
    let mut s = Scene::new(common::junction(), common::fixture_model(), SceneConfig { seed });
    let a = s.add_agent(AgentConfig::default(), east(-90.0, 6.0), ControlMode::Model).unwrap();
    let b = s.add_agent(AgentConfig::default(), State { x: -3.5, y: -60.0, heading: 1.57, speed: 5.0 }, ControlMode::Model).unwrap();
    s.set_waypoints(b, &[Vec2::new(-3.5, -20.0)]).unwrap();
    for k in 0..30 {
        if k == 10 {
            s.remove_agent(a).unwrap();
            s.add_agent(AgentConfig::default(), east(-70.0, 4.0), ControlMode::Model).unwrap();
        }
        s.step().unwrap();
    }
    s.agents().map(|a| (a.id, a.state, a.recurrent.clone())).collect()
}

#[test]
fn same_seed_same_run_bit_for_bit() {
    let one = run(7);
    assert_eq!(one, run(7));
    assert_ne!(one, run(8));
}

#[test]
fn host_driven_agents_stay_put_and_are_seen() {
    let mut s = Scene::new(common::junction(), common::fixture_model(), SceneConfig::default());
    let host = s.add_agent(AgentConfig::default(), east(-30.0, 0.0), ControlMode::Host).unwrap();
    let model = s.add_agent(AgentConfig::default(), east(-36.0, 8.0), ControlMode::Model).unwrap();
    let mut buf = vec![0.0; s.raster().len()];
    s.render_birdview(model, &mut buf).unwrap();
    let plane = s.raster().plane_len();
    let others: f32 = buf[2 * plane..3 * plane].iter().sum();
    assert!(others > 20.0, "the host car is drawn for the model agent ({others})");
    for _ in 0..10 {
        s.step().unwrap();
    }
    assert_eq!(s.agent(host).unwrap().state, east(-30.0, 0.0));
    // The fixture does not brake for cars: it runs into the parked one.
    let a = s.agent(model).unwrap();
    assert!(a.infractions.collision && a.infractions.collided_with == Some(host), "{:?}", a.state);
    assert_eq!(s.agent(host).unwrap().infractions.collided_with, Some(model));
}

#[test]
fn off_road_and_red_light_are_detected() {
    let mut s = Scene::new(common::junction(), common::fixture_model(), SceneConfig::default());
    let runner = s.add_agent(AgentConfig::default(), east(-14.0, 8.0), ControlMode::Model).unwrap();
    let off = s.add_agent(AgentConfig::default(), State { x: -50.0, y: 20.0, heading: 0.0, speed: 0.0 }, ControlMode::Host).unwrap();
    s.set_light("west", citra::map::LightState::Red).unwrap();
    let mut violations = 0;
    for _ in 0..20 {
        s.step().unwrap();
        violations += s.agent(runner).unwrap().infractions.red_light as u32;
    }
    assert_eq!(violations, 1, "entering the red stop line counts once");
    assert_eq!(s.agent(runner).unwrap().totals.red_light_violations, 1);
    assert!(s.agent(off).unwrap().infractions.off_road);
    assert!(!s.agent(runner).unwrap().infractions.off_road);
    // Green: no violation.
    let mut s2 = Scene::new(common::junction(), common::fixture_model(), SceneConfig::default());
    let g = s2.add_agent(AgentConfig::default(), east(-14.0, 8.0), ControlMode::Model).unwrap();
    s2.set_light("west", citra::map::LightState::Green).unwrap();
    for _ in 0..20 {
        s2.step().unwrap();
    }
    assert_eq!(s2.agent(g).unwrap().totals.red_light_violations, 0);
}

#[test]
fn a_failed_step_changes_nothing() {
    let nan = Arc::new(Model::from_file(&common::bad_model_path("nan_output.onnx")).unwrap());
    let mut s = Scene::new(common::junction(), nan, SceneConfig::default());
    let id = s.add_agent(AgentConfig::default(), east(-50.0, 5.0), ControlMode::Model).unwrap();
    let before = s.agent(id).unwrap().clone();
    let err = s.step().unwrap_err();
    assert_eq!(err.kind, ErrorKind::NonFiniteOutput);
    assert!(err.message.contains("action"), "{}", err.message);
    let after = s.agent(id).unwrap();
    assert_eq!(after.state, before.state);
    assert_eq!(after.recurrent, before.recurrent);
    assert_eq!(s.steps(), 0);
}

#[test]
fn recurrent_state_exports_and_imports() {
    let mut s = Scene::new(common::junction(), common::fixture_model(), SceneConfig { seed: 3 });
    let id = s.add_agent(AgentConfig::default(), east(-50.0, 5.0), ControlMode::Model).unwrap();
    assert!(s.recurrent_state(id).unwrap().iter().all(|v| *v == 0.0));
    for _ in 0..5 {
        s.step().unwrap();
    }
    let h = s.recurrent_state(id).unwrap().to_vec();
    assert!(h.iter().any(|v| *v != 0.0));
    let st = s.agent(id).unwrap().state;
    // Continue in a second scene from the checkpoint: identical future.
    let mut t = Scene::new(common::junction(), common::fixture_model(), SceneConfig { seed: 3 });
    let id2 = t.add_agent(AgentConfig::default(), st, ControlMode::Model).unwrap();
    t.set_recurrent_state(id2, &h).unwrap();
    assert_eq!(t.set_recurrent_state(id2, &h[1..]).unwrap_err().kind, ErrorKind::InvalidArgument);
    let mut nanh = h.clone();
    nanh[0] = f32::NAN;
    assert_eq!(t.set_recurrent_state(id2, &nanh).unwrap_err().kind, ErrorKind::InvalidArgument);
    s.step().unwrap();
    t.step().unwrap();
    // The fixture's recurrent update sees only the birdview and h (no noise),
    // so the restored agent continues exactly like the original.
    assert_eq!(s.recurrent_state(id).unwrap(), t.recurrent_state(id2).unwrap());
}

#[test]
fn bad_arguments_are_refused() {
    let mut s = Scene::new(common::junction(), common::fixture_model(), SceneConfig::default());
    let bad_states = [
        State { x: f64::NAN, ..east(0.0, 0.0) },
        State { heading: f64::INFINITY, ..east(0.0, 0.0) },
        east(0.0, -1.0),
        east(1e12, 1.0),
    ];
    for st in bad_states {
        assert_eq!(s.add_agent(AgentConfig::default(), st, ControlMode::Model).unwrap_err().kind, ErrorKind::InvalidArgument);
    }
    let bad_cfg = AgentConfig { length: 0.0, ..AgentConfig::default() };
    assert!(s.add_agent(bad_cfg, east(0.0, 0.0), ControlMode::Model).is_err());
    let id = s.add_agent(AgentConfig::default(), east(0.0, 0.0), ControlMode::Model).unwrap();
    assert_eq!(s.set_target_speed(id, Some(f64::NAN)).unwrap_err().kind, ErrorKind::InvalidArgument);
    assert_eq!(s.set_target_speed(id, Some(-3.0)).unwrap_err().kind, ErrorKind::InvalidArgument);
    assert_eq!(s.set_target_speed(999, Some(3.0)).unwrap_err().kind, ErrorKind::NotFound);
    assert_eq!(s.set_waypoints(id, &[Vec2::new(f64::NAN, 0.0)]).unwrap_err().kind, ErrorKind::InvalidArgument);
    assert_eq!(s.set_light("nope", citra::map::LightState::Red).unwrap_err().kind, ErrorKind::NotFound);
    assert_eq!(s.remove_agent(999).unwrap_err().kind, ErrorKind::NotFound);
    assert!(s.run_light_programs(true).is_err(), "the junction has no programs");
    s.remove_agent(id).unwrap();
    assert_eq!(s.remove_agent(id).unwrap_err().kind, ErrorKind::NotFound);
    let next = s.add_agent(AgentConfig::default(), east(0.0, 0.0), ControlMode::Model).unwrap();
    assert!(next > id, "ids are not reused");
}

#[test]
fn render_only_scene_refuses_model_agents() {
    let mut s = Scene::without_model(common::junction(), citra::render::RasterSpec::standard(), SceneConfig::default());
    let h = s.add_agent(AgentConfig::default(), east(-20.0, 3.0), ControlMode::Host).unwrap();
    s.step().unwrap();
    let mut buf = vec![0.0; s.raster().len()];
    s.render_birdview(h, &mut buf).unwrap();
    s.add_agent(AgentConfig::default(), east(-40.0, 3.0), ControlMode::Model).unwrap();
    assert_eq!(s.step().unwrap_err().kind, ErrorKind::NoModel);
}

/// 30 steps of one agent driven by the shipped model (the fixture ignores
/// its latent noise) at the given latent scale (None: the default).
fn drive_shipped(seed: u64, scale: Option<f64>) -> Vec<State> {
    let model = Arc::new(Model::default_model().unwrap());
    let mut s = Scene::new(common::junction(), model, SceneConfig { seed });
    if let Some(k) = scale {
        s.set_latent_scale(k).unwrap();
    }
    let id = s.add_agent(AgentConfig::default(), east(-90.0, 6.0), ControlMode::Model).unwrap();
    (0..30)
        .map(|_| {
            s.step().unwrap();
            s.agent(id).unwrap().state
        })
        .collect()
}

#[test]
fn latent_scale_zero_takes_the_prior_mean_whatever_the_seed() {
    assert_eq!(drive_shipped(1, Some(0.0)), drive_shipped(2, Some(0.0)));
    // The default samples the prior: seeds differ, and 1 is the default.
    assert_ne!(drive_shipped(1, None), drive_shipped(2, None));
    assert_eq!(drive_shipped(1, Some(1.0)), drive_shipped(1, None));
    assert_ne!(drive_shipped(1, Some(0.5)), drive_shipped(1, None));
}

#[test]
fn latent_scale_outside_its_range_is_refused_and_changes_nothing() {
    let mut s = Scene::new(common::junction(), common::fixture_model(), SceneConfig { seed: 1 });
    assert_eq!(s.latent_scale(), 1.0);
    s.set_latent_scale(0.25).unwrap();
    for bad in [-0.01, 4.01, f64::NAN, f64::INFINITY] {
        assert_eq!(s.set_latent_scale(bad).unwrap_err().kind, ErrorKind::InvalidArgument, "{bad}");
        assert_eq!(s.latent_scale(), 0.25);
    }
    s.set_latent_scale(citra::scene::MAX_LATENT_SCALE).unwrap();
}
