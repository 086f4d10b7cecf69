//! Odd but legal inputs: each is accepted and has a defined behaviour
//! (documented in docs/hardening.md, "Odd but legal inputs").

mod common;

use std::sync::Arc;

use citra::error::ErrorKind;
use citra::geometry::Vec2;
use citra::kinematics::State;
use citra::map::{LoadOptions, Map, MapParts};
use citra::render::Channel;
use citra::scene::{AgentConfig, ControlMode, Scene, SceneConfig, MAX_COORDINATE, MAX_WAYPOINTS};

fn east(x: f64, speed: f64) -> State {
    State { x, y: -3.5, heading: 0.0, speed }
}

fn scene() -> Scene {
    Scene::new(common::junction(), common::fixture_model(), SceneConfig { seed: 5 })
}

fn all_finite(s: &Scene) {
    for a in s.agents() {
        let st = a.state;
        assert!(st.x.is_finite() && st.y.is_finite() && st.heading.is_finite() && st.speed.is_finite(), "agent {}: {st:?}", a.id);
        assert!(a.recurrent.iter().all(|v| v.is_finite()), "agent {}: recurrent state", a.id);
        assert!(st.speed >= 0.0);
    }
}

fn plane(s: &mut Scene, id: u64, ch: Channel) -> f32 {
    let mut buf = vec![0.0; s.raster().len()];
    s.render_birdview(id, &mut buf).unwrap();
    let k = s.raster().channels.iter().position(|c| *c == ch).unwrap();
    let n = s.raster().plane_len();
    buf[k * n..(k + 1) * n].iter().sum()
}

/// An empty scene steps (time advances, nothing else happens), draws, and
/// runs light programs.
#[test]
fn empty_scene() {
    let mut s = scene();
    for _ in 0..5 {
        let t = s.step().unwrap();
        assert_eq!(t.model, 0.0, "no model call without model-driven agents");
    }
    assert_eq!(s.steps(), 5);
    assert_eq!(s.agent_count(), 0);
    let view = citra::render::topdown::TopdownView { center: Vec2::new(0.0, 0.0), meters_per_pixel: 0.5, width: 64, height: 64 };
    s.render_topdown(&view).unwrap();
    // A scene with only host agents needs no model either.
    let mut r = Scene::without_model(common::junction(), citra::render::RasterSpec::standard(), SceneConfig::default());
    r.step().unwrap();
}

/// Agents far outside the map are accepted up to |x|, |y| <= 1e7 m: they
/// see an empty map (no drivable area in the birdview), are flagged off-road
/// every step, and keep driving on the model's prior with finite states.
#[test]
fn agents_far_outside_the_map() {
    let mut s = scene();
    let far = s.add_agent(AgentConfig::default(), State { x: 5.0e6, y: -5.0e6, heading: 2.0, speed: 10.0 }, ControlMode::Model).unwrap();
    let edge = s.add_agent(AgentConfig::default(), State { x: MAX_COORDINATE, y: MAX_COORDINATE, heading: 0.0, speed: 0.0 }, ControlMode::Host).unwrap();
    assert_eq!(
        s.add_agent(AgentConfig::default(), State { x: MAX_COORDINATE * 1.000001, y: 0.0, heading: 0.0, speed: 0.0 }, ControlMode::Model).unwrap_err().kind,
        ErrorKind::InvalidArgument
    );
    assert_eq!(plane(&mut s, far, Channel::DrivableArea), 0.0);
    assert!(plane(&mut s, far, Channel::Ego) > 0.0, "the ego is still drawn");
    for _ in 0..20 {
        s.step().unwrap();
    }
    all_finite(&s);
    let a = s.agent(far).unwrap();
    assert!(a.infractions.off_road && a.totals.off_road_steps == 20);
    assert!((a.state.x - 5.0e6).abs() < 100.0 && a.state.speed > 0.0, "{:?}", a.state);
    assert!(s.agent(edge).unwrap().infractions.off_road);
}

/// Agents spawned on top of each other are accepted; from the first step
/// each reports a collision with the lowest other id, every step they
/// overlap. Nothing is moved apart.
#[test]
fn agents_spawned_overlapping() {
    let mut s = scene();
    let ids: Vec<u64> = (0..30).map(|_| s.add_agent(AgentConfig::default(), east(-60.0, 5.0), ControlMode::Model).unwrap()).collect();
    let host = s.add_agent(AgentConfig::default(), east(-60.0, 0.0), ControlMode::Host).unwrap();
    assert!(plane(&mut s, ids[0], Channel::OtherAgents) > 0.0);
    s.step().unwrap();
    for &id in &ids {
        let a = s.agent(id).unwrap();
        let lowest = if id == ids[0] { ids[1] } else { ids[0] };
        assert!(a.infractions.collision && a.infractions.collided_with == Some(lowest), "agent {id}: {:?}", a.infractions);
    }
    assert_eq!(s.agent(host).unwrap().infractions.collided_with, Some(ids[0]));
    for _ in 0..10 {
        s.step().unwrap();
    }
    all_finite(&s);
    // Same seed, same controls: the stacked model agents share a position but
    // not their noise (it depends on the agent id).
    assert!(s.agent(ids[0]).unwrap().totals.collision_steps >= 1);
}

/// A waypoint on the agent itself counts as reached at the next step (within
/// 2 m), and every further waypoint already within 2 m with it; thousands of
/// waypoints (up to 100,000) are accepted and consumed in order.
#[test]
fn waypoints_on_the_agent_and_thousands_of_them() {
    let mut s = scene();
    let id = s.add_agent(AgentConfig::default(), east(-150.0, 8.0), ControlMode::Model).unwrap();
    let here = Vec2::new(-150.0, -3.5);
    s.set_waypoints(id, &[here, here, Vec2::new(-149.5, -3.5), Vec2::new(-100.0, -3.5)]).unwrap();
    s.step().unwrap();
    assert_eq!(s.agent(id).unwrap().waypoint_index, 3, "the three waypoints within 2 m are reached at once");
    // 5,000 waypoints 0.1 m apart along the lane: several are passed per step.
    let many: Vec<Vec2> = (0..5_000).map(|k| Vec2::new(-148.0 + 0.1 * k as f64, -3.5)).collect();
    s.set_waypoints(id, &many).unwrap();
    for _ in 0..30 {
        s.step().unwrap();
    }
    let a = s.agent(id).unwrap();
    assert!(a.waypoint_index > 100 && a.waypoint_index < 5_000, "{}", a.waypoint_index);
    assert!((a.state.y + 3.5).abs() < 0.5, "stays on the line of waypoints: {:?}", a.state);
    let max: Vec<Vec2> = (0..MAX_WAYPOINTS).map(|k| Vec2::new(-150.0 + (k % 300) as f64, -3.5)).collect();
    s.set_waypoints(id, &max).unwrap();
    let mut over = max.clone();
    over.push(Vec2::new(0.0, 0.0));
    assert_eq!(s.set_waypoints(id, &over).unwrap_err().kind, ErrorKind::InvalidArgument);
    assert_eq!(s.agent(id).unwrap().waypoints.len(), MAX_WAYPOINTS, "the refused list changed nothing");
    s.step().unwrap();
    all_finite(&s);
}

/// Target speed 0 brings the agent to a stop (never reversing) and counts as
/// reached; a very high target (up to 200 m/s is accepted) is followed up to
/// the model's max_speed and then never reached; above 200 is refused.
#[test]
fn target_speed_zero_and_very_high() {
    let mut s = scene();
    let max_speed = s.model().unwrap().spec.limits.max_speed;
    let stop = s.add_agent(AgentConfig::default(), east(-150.0, 10.0), ControlMode::Model).unwrap();
    let fast = s.add_agent(AgentConfig::default(), State { x: -3.5, y: -190.0, heading: std::f64::consts::FRAC_PI_2, speed: 10.0 }, ControlMode::Model).unwrap();
    s.set_target_speed(stop, Some(0.0)).unwrap();
    s.set_target_speed(fast, Some(200.0)).unwrap();
    assert_eq!(s.set_target_speed(fast, Some(200.5)).unwrap_err().kind, ErrorKind::InvalidArgument);
    assert_eq!(s.agent(fast).unwrap().target_speed, Some(200.0), "the refused target changed nothing");
    let mut top = 0.0f64;
    for _ in 0..80 {
        s.step().unwrap();
        top = top.max(s.agent(fast).unwrap().state.speed);
        assert!(s.agent(stop).unwrap().state.speed >= 0.0);
    }
    all_finite(&s);
    let a = s.agent(stop).unwrap();
    assert!(a.state.speed <= 1.0 && a.target_speed_reached, "{:?}", a.state);
    let f = s.agent(fast).unwrap();
    assert!(top <= max_speed + 1e-9, "speed {top} above the model's max_speed {max_speed}");
    assert!(!f.target_speed_ever_reached);
}

fn grid() -> Arc<Map> {
    let mut parts = MapParts::default();
    for k in 0..11 {
        let c = k as f64 * 100.0;
        parts.drivable.push(common::rect(0.0, c - 7.0, 1000.0, c + 7.0));
        parts.drivable.push(common::rect(c - 7.0, 0.0, c + 7.0, 1000.0));
    }
    Arc::new(Map::new(parts, "grid", &LoadOptions::default()).unwrap())
}

/// 2,000 model-driven agents in one scene (one batched model call of 2,000
/// rows) step with finite states; MAX_AGENTS (100,000) bounds a scene.
#[test]
fn a_scene_of_2000_agents() {
    let mut s = Scene::new(grid(), common::fixture_model(), SceneConfig { seed: 9 });
    for k in 0..2_000usize {
        let road = (k % 11) as f64 * 100.0;
        let along = 10.0 + (k / 22) as f64 * 10.5;
        let st = if k % 2 == 0 {
            State { x: along, y: road - 3.5, heading: 0.0, speed: 8.0 }
        } else {
            State { x: road + 3.5, y: along, heading: std::f64::consts::FRAC_PI_2, speed: 8.0 }
        };
        s.add_agent(AgentConfig::default(), st, ControlMode::Model).unwrap();
    }
    assert_eq!(s.agent_count(), 2_000);
    for _ in 0..3 {
        s.step().unwrap();
    }
    all_finite(&s);
    assert_eq!(s.steps(), 3);
}
