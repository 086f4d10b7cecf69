//! Step events (issue 12 item 6): each kind at the step it happens, an
//! infraction at its first step only (a collision per pair), the recorded
//! kinds, the order, failed steps, agreement with polling every report, and
//! the C call (sizes, count query, refusals).

mod common;

use std::collections::BTreeSet;
use std::ptr::{null, null_mut};

use citra::capi::agents::*;
use citra::capi::events::*;
use citra::capi::map::*;
use citra::capi::reports::*;
use citra::capi::scene::*;
use citra::capi::status::*;
use citra::error::ErrorKind;
use citra::geometry::Vec2;
use citra::kinematics::State;
use citra::map::LightState;
use citra::render::RasterSpec;
use citra::scene::{AgentConfig, ControlMode, Event, EventKind, EventKinds, Scene, SceneConfig};

fn host_scene() -> Scene {
    Scene::without_model(common::junction(), RasterSpec::standard(), SceneConfig::default())
}

fn east(x: f64, y: f64, speed: f64) -> State {
    State { x, y, heading: 0.0, speed }
}

fn add(s: &mut Scene, st: State) -> u64 {
    s.add_agent(AgentConfig::default(), st, ControlMode::Host).unwrap()
}

/// Steps once and returns that step's events.
fn step(s: &mut Scene) -> Vec<Event> {
    s.step().unwrap();
    let events = s.events().to_vec();
    assert!(events.iter().all(|e| e.step == s.steps()), "events carry their step");
    events
}

#[test]
fn a_collision_gives_one_event_per_pair_at_its_first_step() {
    let mut s = host_scene();
    let a = add(&mut s, east(-100.0, -3.5, 0.0));
    let b = add(&mut s, east(-80.0, -3.5, 0.0));
    let c = add(&mut s, east(-60.0, 3.5, 0.0));
    let mut seen: Vec<(u64, u64, u64)> = Vec::new();
    for k in 1..=10u64 {
        // b overlaps a at steps 3-6 and again from 8; c joins a at step 5 and stays.
        let bx = if (3..=6).contains(&k) || k >= 8 { -97.0 } else { -80.0 };
        s.set_state(b, east(bx, -3.5, 0.0)).unwrap();
        if k >= 5 {
            s.set_state(c, east(-103.0, -2.5, 0.0)).unwrap();
        }
        for e in step(&mut s) {
            match e.kind {
                EventKind::Collision { other } => seen.push((e.step, e.agent, other)),
                other => panic!("unexpected {other:?} at step {k}"),
            }
        }
        let ra = s.agent(a).unwrap();
        assert_eq!(ra.infractions.collision, k >= 3, "step {k}");
    }
    let want = vec![(3, a, b), (3, b, a), (5, a, c), (5, c, a), (8, a, b), (8, b, a)];
    assert_eq!(seen, want, "onsets only, both agents of each pair, in agent order");
    let ta = s.agent(a).unwrap().totals;
    assert_eq!((ta.collision_events, ta.collision_steps), (3, 8));
    assert_eq!(s.agent(b).unwrap().totals.collision_events, 2);
    assert_eq!(s.agent(c).unwrap().totals.collision_events, 1);
}

#[test]
fn removing_an_agent_ends_its_pairs() {
    let mut s = host_scene();
    let a = add(&mut s, east(-100.0, -3.5, 0.0));
    let b = add(&mut s, east(-97.0, -3.5, 0.0));
    assert_eq!(step(&mut s).len(), 2);
    assert!(step(&mut s).is_empty(), "the pair persists: no new events");
    s.remove_agent(b).unwrap();
    assert!(step(&mut s).is_empty());
    assert!(!s.agent(a).unwrap().infractions.collision);
    let b2 = add(&mut s, east(-97.0, -3.5, 0.0));
    let ev = step(&mut s);
    assert_eq!(ev.iter().map(|e| (e.agent, e.kind)).collect::<Vec<_>>(), vec![(a, EventKind::Collision { other: b2 }), (b2, EventKind::Collision { other: a })]);
}

#[test]
fn off_road_gives_an_event_each_time_the_agent_leaves_the_road() {
    let mut s = host_scene();
    let id = add(&mut s, east(-100.0, -3.5, 5.0));
    let mut at = Vec::new();
    for k in 1..=9u64 {
        let off = (3..=5).contains(&k) || k >= 7;
        s.set_state(id, east(-100.0 + k as f64, if off { -20.0 } else { -3.5 }, 5.0)).unwrap();
        for e in step(&mut s) {
            assert_eq!((e.agent, e.kind), (id, EventKind::OffRoad));
            at.push(e.step);
        }
        assert_eq!(s.agent(id).unwrap().infractions.off_road, off);
    }
    assert_eq!(at, vec![3, 7]);
    let t = s.agent(id).unwrap().totals;
    assert_eq!((t.off_road_events, t.off_road_steps), (2, 6));
}

#[test]
fn an_agent_added_off_road_gets_its_event_at_the_first_step() {
    let mut s = host_scene();
    let id = add(&mut s, east(-100.0, -30.0, 0.0));
    assert_eq!(step(&mut s), vec![Event { step: 1, agent: id, kind: EventKind::OffRoad }]);
    assert!(step(&mut s).is_empty());
}

#[test]
fn running_a_red_light_names_the_light_once() {
    let mut s = host_scene();
    s.set_light("west", LightState::Red).unwrap();
    // The stop line is at x = -8 (y from -7 to 0), crossed eastbound; the box is 4.5 m long.
    let id = add(&mut s, east(-20.0, -3.5, 5.0));
    let west = add(&mut s, State { x: -2.0, y: -6.0, heading: std::f64::consts::PI, speed: 5.0 });
    let mut at = Vec::new();
    for k in 1..=12u64 {
        let x = -20.0 + k as f64;
        s.set_state(id, east(x, -3.5, 5.0)).unwrap();
        // A westbound agent through the same line (the wrong way) runs nothing.
        s.set_state(west, State { x: -2.0 - k as f64, y: -6.0, heading: std::f64::consts::PI, speed: 5.0 }).unwrap();
        for e in step(&mut s) {
            match e.kind {
                EventKind::RedLight { light } => {
                    assert_eq!((e.agent, light), (id, 0));
                    at.push(e.step);
                }
                other => panic!("unexpected {other:?}"),
            }
        }
    }
    // Box front reaches x = -8 when the centre is at -10.25: step 10 (x = -10 overlaps).
    assert_eq!(at, vec![10], "once, at the step the box enters the line");
    assert_eq!(s.agent(id).unwrap().totals.red_light_violations, 1);
    // Green: crossing again gives nothing.
    s.set_light("west", LightState::Green).unwrap();
    s.set_state(id, east(-20.0, -3.5, 5.0)).unwrap();
    step(&mut s);
    s.set_state(id, east(-9.0, -3.5, 5.0)).unwrap();
    assert!(step(&mut s).iter().all(|e| !matches!(e.kind, EventKind::RedLight { .. })));
}

#[test]
fn stop_lines_on_one_another_are_one_red_light() {
    // Lights "straight" and "turn" share one stop line (as SUMO's links of a
    // lane do); "other" has its own line 1 m further on, entered at the same step.
    let mut parts = common::junction_parts();
    parts.light_ids = vec!["other".into(), "turn".into(), "straight".into()];
    let line = |x: f64, light: usize| citra::map::StopLine { a: Vec2::new(x, -7.0), b: Vec2::new(x, 0.0), direction: Vec2::new(1.0, 0.0), light };
    parts.stop_lines = vec![line(-8.0, 2), line(-8.0, 1), line(-7.0, 0)];
    let map = std::sync::Arc::new(citra::map::Map::new(parts, "shared lines", &citra::map::LoadOptions::default()).unwrap());
    let mut s = Scene::without_model(map, RasterSpec::standard(), SceneConfig::default());
    s.set_lights(&[LightState::Red; 3]).unwrap();
    let id = add(&mut s, east(-12.0, -3.5, 5.0));
    assert!(step(&mut s).is_empty());
    s.set_state(id, east(-9.0, -3.5, 5.0)).unwrap();
    let lights: Vec<EventKind> = step(&mut s).iter().map(|e| e.kind).collect();
    assert_eq!(lights, vec![EventKind::RedLight { light: 0 }, EventKind::RedLight { light: 1 }], "the shared line once, under the lower index");
    assert_eq!(s.agent(id).unwrap().totals.red_light_violations, 1, "a step with a red light");
}

#[test]
fn waypoints_give_their_indices_at_the_step_they_are_passed() {
    let mut s = host_scene();
    let id = add(&mut s, east(-70.0, -3.5, 5.0));
    s.set_waypoints(id, &[Vec2::new(-50.0, -3.5), Vec2::new(-49.0, -3.5), Vec2::new(-30.0, -3.5)]).unwrap();
    let xs = [-60.0, -49.5, -40.0, -30.5, -20.0, -10.0];
    let mut got = Vec::new();
    for x in xs {
        s.set_state(id, east(x, -3.5, 5.0)).unwrap();
        for e in step(&mut s) {
            got.push((e.step, e.kind));
        }
    }
    let want = vec![
        (2, EventKind::WaypointReached { index: 0 }),
        (2, EventKind::WaypointReached { index: 1 }),
        (4, EventKind::WaypointReached { index: 2 }),
    ];
    assert_eq!(got, want, "two within the radius at once, then the last; nothing once the list is done");
    // A new list starts from index 0 again.
    s.set_waypoints(id, &[Vec2::new(-10.0, -3.5)]).unwrap();
    assert_eq!(step(&mut s), vec![Event { step: 7, agent: id, kind: EventKind::WaypointReached { index: 0 } }]);
}

#[test]
fn target_speed_reached_comes_each_time_the_speed_enters_the_tolerance() {
    let mut s = host_scene();
    let id = add(&mut s, east(-100.0, -3.5, 5.0));
    s.set_target_speed(id, Some(8.0)).unwrap();
    let speeds = [5.0, 7.5, 8.2, 10.0, 8.0, 8.0];
    let mut at = Vec::new();
    for (k, v) in speeds.iter().enumerate() {
        s.set_state(id, east(-100.0 + k as f64, -3.5, *v)).unwrap();
        for e in step(&mut s) {
            assert_eq!(e.kind, EventKind::TargetSpeedReached);
            at.push(e.step);
        }
    }
    assert_eq!(at, vec![2, 5]);
    // A new target (even the same value) counts afresh.
    s.set_target_speed(id, Some(8.0)).unwrap();
    assert_eq!(step(&mut s).len(), 1);
    s.set_target_speed(id, None).unwrap();
    assert!(step(&mut s).is_empty());
}

#[test]
fn events_are_ordered_by_agent_then_kind_and_filtered_by_the_mask() {
    let run = |kinds: EventKinds| {
        let mut s = host_scene();
        s.set_event_kinds(kinds);
        let a = add(&mut s, east(-100.0, -30.0, 8.0));
        let b = add(&mut s, east(-98.0, -30.0, 8.0));
        s.set_target_speed(a, Some(8.0)).unwrap();
        s.set_waypoints(b, &[Vec2::new(-98.0, -30.0)]).unwrap();
        (a, b, step(&mut s))
    };
    let (a, b, all) = run(EventKinds::ALL);
    let kinds: Vec<(u64, EventKind)> = all.iter().map(|e| (e.agent, e.kind)).collect();
    assert_eq!(
        kinds,
        vec![
            (a, EventKind::Collision { other: b }),
            (a, EventKind::OffRoad),
            (a, EventKind::TargetSpeedReached),
            (b, EventKind::Collision { other: a }),
            (b, EventKind::OffRoad),
            (b, EventKind::WaypointReached { index: 0 }),
        ]
    );
    let (_, _, only) = run(EventKinds(1 << EventKind::OffRoad.code()));
    assert_eq!(only.iter().map(|e| e.kind).collect::<Vec<_>>(), vec![EventKind::OffRoad; 2]);
    let (_, _, none) = run(EventKinds::NONE);
    assert!(none.is_empty());
}

#[test]
fn a_failed_step_keeps_the_last_steps_events() {
    let mut s = host_scene();
    let a = add(&mut s, east(-100.0, -30.0, 0.0));
    let before = step(&mut s);
    assert_eq!(before.len(), 1);
    // A model-driven agent in a scene without a model: the step fails.
    s.add_agent(AgentConfig::default(), east(50.0, -3.5, 0.0), ControlMode::Model).unwrap();
    assert_eq!(s.step().unwrap_err().kind, ErrorKind::NoModel);
    assert_eq!(s.events(), &before[..]);
    assert_eq!(s.events()[0].agent, a);
}

/// Polling every report after every step finds the same things as the
/// events (the events' reason to exist is that nobody has to do this).
#[test]
fn events_agree_with_polling_every_report() {
    let mut s = Scene::new(common::junction(), common::fixture_model(), SceneConfig { seed: 11 });
    s.set_light("west", LightState::Red).unwrap();
    let mut ids = Vec::new();
    for k in 0..6 {
        let st = east(-60.0 + 9.0 * k as f64, if k % 2 == 0 { -3.5 } else { -5.0 }, 6.0 + k as f64);
        ids.push(s.add_agent(AgentConfig::default(), st, ControlMode::Model).unwrap());
    }
    s.set_waypoints(ids[0], &[Vec2::new(-40.0, -3.5), Vec2::new(-20.0, -3.5), Vec2::new(-3.5, 10.0), Vec2::new(-3.5, 40.0)]).unwrap();
    s.set_target_speed(ids[1], Some(3.0)).unwrap();
    s.set_waypoints(ids[2], &[Vec2::new(0.0, -20.0)]).unwrap();
    // A host car crossing the others' path makes collisions.
    let host = s.add_agent(AgentConfig::default(), State { x: -3.5, y: -40.0, heading: 1.5708, speed: 7.0 }, ControlMode::Host).unwrap();
    ids.push(host);
    let mut prev: Vec<(bool, bool, usize, bool)> = ids.iter().map(|_| (false, false, 0, false)).collect();
    let mut counts = [0usize; 5];
    for k in 0..120u64 {
        s.set_state(host, State { x: -3.5, y: -40.0 + 0.7 * k as f64, heading: 1.5708, speed: 7.0 }).unwrap();
        s.step().unwrap();
        let events: BTreeSet<(u64, u32, u64)> = s.events().iter().map(|e| (e.agent, e.kind.code(), e.kind.subject())).collect();
        assert_eq!(events.len(), s.events().len(), "no event twice in a step");
        for e in s.events() {
            counts[e.kind.code() as usize] += 1;
        }
        for (j, id) in ids.iter().enumerate() {
            let a = s.agent(*id).unwrap();
            let (was_colliding, was_off, was_index, was_reached) = prev[j];
            let mine = |code: u32| events.iter().filter(|(ag, c, _)| ag == id && *c == code).count();
            assert_eq!(mine(1) == 1, a.infractions.off_road && !was_off, "off road, agent {id} step {}", k + 1);
            assert_eq!(mine(2) == 1, a.infractions.red_light, "red light, agent {id}");
            assert_eq!(mine(3), a.waypoint_index - was_index, "waypoints, agent {id}");
            assert_eq!(mine(4) == 1, a.target_speed_reached && !was_reached, "target speed, agent {id}");
            if a.infractions.collision && !was_colliding {
                assert!(mine(0) >= 1, "a collision that begins has its event, agent {id}");
            }
            if !a.infractions.collision {
                assert_eq!(mine(0), 0);
            }
            prev[j] = (a.infractions.collision, a.infractions.off_road, a.waypoint_index, a.target_speed_reached);
        }
    }
    // The run exercises every kind it checks (seed 11 gives [4, 6, 3, 4, 1]).
    assert!(counts.iter().all(|c| *c >= 1) && counts[0] >= 2 && counts[3] >= 3, "events per kind {counts:?}");
}

// ---- the C API -------------------------------------------------------------

const EVENT: usize = std::mem::size_of::<citra_event>();

fn sized<T>() -> T {
    common::sized::<T>()
}

/// The test junction through the C API: the two roads and the stop line of light "west".
unsafe fn c_junction() -> *mut citra_map {
    let ew = [citra_point { x: -200.0, y: -7.0 }, citra_point { x: 200.0, y: -7.0 }, citra_point { x: 200.0, y: 7.0 }, citra_point { x: -200.0, y: 7.0 }];
    let ns = [citra_point { x: -7.0, y: -200.0 }, citra_point { x: 7.0, y: -200.0 }, citra_point { x: 7.0, y: 200.0 }, citra_point { x: -7.0, y: 200.0 }];
    let polys = [citra_polygon { points: ew.as_ptr(), len: 4 }, citra_polygon { points: ns.as_ptr(), len: 4 }];
    let light = std::ffi::CString::new("west").unwrap();
    let stops = [citra_stop_line { a: citra_point { x: -8.0, y: -7.0 }, b: citra_point { x: -8.0, y: 0.0 }, direction: citra_point { x: 1.0, y: 0.0 }, light_id: light.as_ptr() }];
    let mut g = sized::<citra_map_geometry>();
    (g.polygons, g.polygon_count, g.stop_lines, g.stop_line_count) = (polys.as_ptr(), 2, stops.as_ptr(), 1);
    let mut map = null_mut();
    assert_eq!(citra_map_from_geometry(&g, null(), &mut map), citra_status::Ok);
    map
}

unsafe fn c_new_scene(config: *const citra_scene_config) -> (citra_status, *mut citra_scene) {
    let map = c_junction();
    let ch = std::ffi::CString::new("drivable_area,ego").unwrap();
    let spec = citra_raster_spec { size: std::mem::size_of::<citra_raster_spec>(), width: 16, height: 16, meters_per_pixel: 1.0, ego_col: 8.0, ego_row: 8.0, channels: ch.as_ptr() };
    let mut scene = null_mut();
    let status = citra_scene_new_render_only(map, &spec, config, &mut scene);
    assert_eq!(citra_map_free(map), citra_status::Ok);
    (status, scene)
}

unsafe fn c_scene(config: *const citra_scene_config) -> *mut citra_scene {
    let (status, scene) = c_new_scene(config);
    assert_eq!(status, citra_status::Ok);
    scene
}

unsafe fn c_add(scene: *mut citra_scene, x: f64, y: f64) -> u64 {
    let st = citra_agent_state { x, y, heading: 0.0, speed: 0.0 };
    let mut id = 0;
    assert_eq!(citra_scene_add_agent(scene, null(), &st, citra_control_mode::Host as u32, &mut id), citra_status::Ok);
    id
}

#[test]
fn c_events_count_query_buffers_and_sizes() {
    unsafe {
        let scene = c_scene(null());
        let mut n = 99usize;
        assert_eq!(citra_scene_events(scene, null_mut(), EVENT, 0, &mut n), citra_status::Ok);
        assert_eq!(n, 0, "none before the first step");
        let a = c_add(scene, -100.0, -3.5);
        let b = c_add(scene, -97.0, -3.5);
        let wp = [citra_point { x: -97.0, y: -3.5 }];
        assert_eq!(citra::capi::conditions::citra_scene_set_waypoints(scene, b, wp.as_ptr(), 1), citra_status::Ok);
        assert_eq!(citra_scene_step(scene, null_mut()), citra_status::Ok);
        // The count query: BUFFER_TOO_SMALL with the number (as every array call).
        assert_eq!(citra_scene_events(scene, null_mut(), EVENT, 0, &mut n), citra_status::BufferTooSmall);
        assert_eq!(n, 3);
        let blank = citra_event { size: 0, step: 77, agent: 77, kind: 77, other_agent: 77, index: 77 };
        let mut out = [blank; 3];
        let mut m = 0usize;
        assert_eq!(citra_scene_events(scene, out.as_mut_ptr(), EVENT, 2, &mut m), citra_status::BufferTooSmall);
        assert_eq!(m, 3);
        assert!(out.iter().all(|e| e.step == 77), "nothing written when the room is short");
        assert_eq!(citra_scene_events(scene, out.as_mut_ptr(), EVENT, 3, &mut m), citra_status::Ok);
        let got: Vec<(usize, u64, u64, u32, u64, usize)> = out.iter().map(|e| (e.size, e.step, e.agent, e.kind, e.other_agent, e.index)).collect();
        let (c, w) = (citra_event_kind::Collision as u32, citra_event_kind::WaypointReached as u32);
        assert_eq!(got, vec![(EVENT, 1, a, c, b, 0), (EVENT, 1, b, c, a, 0), (EVENT, 1, b, w, 0, 0)]);
        // The call changes nothing: again, same answer; out_len may be NULL.
        let mut again = [blank; 3];
        assert_eq!(citra_scene_events(scene, again.as_mut_ptr(), EVENT, 3, null_mut()), citra_status::Ok);
        assert_eq!(again.iter().map(|e| e.agent).collect::<Vec<_>>(), vec![a, b, b]);
        // Refusals.
        assert_eq!(citra_scene_events(scene, out.as_mut_ptr(), EVENT - 1, 3, &mut m), citra_status::InvalidArgument);
        assert_eq!(citra_scene_events(scene, null_mut(), EVENT, 3, &mut m), citra_status::NullPointer);
        assert_eq!(citra_scene_events(null(), out.as_mut_ptr(), EVENT, 3, &mut m), citra_status::NullPointer);
        assert_eq!(citra_scene_events(scene, out.as_mut_ptr(), usize::MAX / 2, 3, &mut m), citra_status::InvalidArgument);
        // A host built against a later, longer citra_event: each gets this
        // version's bytes, its size says how many, the rest is not touched.
        let stride = EVENT + 16;
        let mut big = vec![0xABu8; 3 * stride];
        assert_eq!(citra_scene_events(scene, big.as_mut_ptr() as *mut citra_event, stride, 3, &mut m), citra_status::Ok);
        for k in 0..3 {
            let e: citra_event = std::ptr::read_unaligned(big.as_ptr().add(k * stride) as *const citra_event);
            assert_eq!((e.size, e.agent), (EVENT, got[k].2));
            assert!(big[k * stride + EVENT..(k + 1) * stride].iter().all(|v| *v == 0xAB));
        }
        // The second step: the pair persists, the waypoint is done.
        assert_eq!(citra_scene_step(scene, null_mut()), citra_status::Ok);
        assert_eq!(citra_scene_events(scene, null_mut(), EVENT, 0, &mut n), citra_status::Ok);
        assert_eq!(n, 0);
        assert_eq!(citra_scene_free(scene), citra_status::Ok);
        assert_eq!(citra_scene_events(scene, null_mut(), EVENT, 0, &mut n), citra_status::InvalidHandle);
    }
}

#[test]
fn c_scene_config_event_mask_and_its_first_layout() {
    unsafe {
        let mut cfg = sized::<citra_scene_config>();
        assert_eq!(citra_scene_config_default(&mut cfg), citra_status::Ok);
        assert_eq!((cfg.seed, cfg.event_mask), (0, u32::MAX));
        // Only collisions.
        cfg.event_mask = 1 << citra_event_kind::Collision as u32;
        let scene = c_scene(&cfg);
        c_add(scene, -100.0, -30.0);
        c_add(scene, -97.0, -30.0);
        assert_eq!(citra_scene_step(scene, null_mut()), citra_status::Ok);
        let mut n = 0;
        assert_eq!(citra_scene_events(scene, null_mut(), EVENT, 0, &mut n), citra_status::BufferTooSmall);
        assert_eq!(n, 2, "the off-road events are not recorded");
        citra_scene_free(scene);
        // A host compiled against the first layout (size and seed only)
        // gets every kind, the default of the field it does not know.
        let first = std::mem::offset_of!(citra_scene_config, event_mask);
        let mut old = [0u64; 2];
        old[0] = first as u64;
        old[1] = 5;
        let scene = c_scene(old.as_ptr() as *const citra_scene_config);
        c_add(scene, -100.0, -30.0);
        c_add(scene, -97.0, -30.0);
        assert_eq!(citra_scene_step(scene, null_mut()), citra_status::Ok);
        assert_eq!(citra_scene_events(scene, null_mut(), EVENT, 0, &mut n), citra_status::BufferTooSmall);
        assert_eq!(n, 4);
        citra_scene_free(scene);
        // The default filled into a first-layout struct: its bytes only.
        let mut short = [0xFFu8; 24];
        (short.as_mut_ptr() as *mut usize).write_unaligned(first);
        assert_eq!(citra_scene_config_default(short.as_mut_ptr() as *mut citra_scene_config), citra_status::Ok);
        assert_eq!(&short[8..16], &[0u8; 8], "seed 0");
        assert_eq!(&short[16..], &[0xFFu8; 8], "past the caller's size: untouched");
        // Below the first layout, or unset: refused.
        let mut bad = sized::<citra_scene_config>();
        bad.size = 8;
        let (status, scene) = c_new_scene(&bad);
        assert_eq!(status, citra_status::InvalidArgument);
        assert!(scene.is_null());
        assert_eq!(citra_scene_config_default(&mut bad), citra_status::InvalidArgument);
    }
}

#[test]
fn c_reports_honour_the_callers_size() {
    unsafe {
        let scene = c_scene(null());
        let a = c_add(scene, -100.0, -30.0);
        let b = c_add(scene, -97.0, -30.0);
        assert_eq!(citra_scene_step(scene, null_mut()), citra_status::Ok);
        let full = std::mem::size_of::<citra_agent_report>();
        let mut r = sized::<citra_agent_report>();
        assert_eq!(citra_scene_get_agent(scene, a, &mut r), citra_status::Ok);
        assert_eq!((r.size, r.id, r.collision_events, r.off_road_events, r.collided_with), (full, a, 1, 1, b));
        // The first layout (up to red_light_violations): those bytes only.
        let first = std::mem::offset_of!(citra_agent_report, collision_events);
        let mut buf = vec![0xCDu8; 2 * first + 8];
        (buf.as_mut_ptr() as *mut usize).write_unaligned(first);
        assert_eq!(citra_scene_get_agent(scene, b, buf.as_mut_ptr() as *mut citra_agent_report), citra_status::Ok);
        assert_eq!((buf.as_ptr() as *const usize).read_unaligned(), first);
        assert_eq!((buf.as_ptr().add(8) as *const u64).read_unaligned(), b);
        assert!(buf[first..].iter().all(|v| *v == 0xCD));
        // An array of first-layout reports: that stride.
        let mut n = 0;
        assert_eq!(citra_scene_get_agents(scene, buf.as_mut_ptr() as *mut citra_agent_report, first, 2, &mut n), citra_status::Ok);
        assert_eq!(n, 2);
        for (k, id) in [a, b].iter().enumerate() {
            assert_eq!((buf.as_ptr().add(k * first) as *const usize).read_unaligned(), first);
            assert_eq!((buf.as_ptr().add(k * first + 8) as *const u64).read_unaligned(), *id);
        }
        assert!(buf[2 * first..].iter().all(|v| *v == 0xCD));
        // Too small a size, an unset one: refused, nothing written.
        let mut z: citra_agent_report = std::mem::zeroed();
        assert_eq!(citra_scene_get_agent(scene, a, &mut z), citra_status::InvalidArgument);
        assert_eq!(z.id, 0);
        assert_eq!(citra_scene_get_agents(scene, &mut z, first - 8, 1, &mut n), citra_status::InvalidArgument);
        // Timings too.
        let mut t = sized::<citra_step_timings>();
        t.size = 0;
        assert_eq!(citra_scene_step(scene, &mut t), citra_status::InvalidArgument);
        let mut steps = 0;
        assert_eq!(citra_scene_counts(scene, &mut steps, null_mut()), citra_status::Ok);
        assert_eq!(steps, 1, "a refused timings struct is found before the step runs");
        citra_scene_free(scene);
    }
}
