//! Placing and routing traffic (issue 12 items 3-4): spawn states on lanes
//! and routes over the lane graph, through the safe core and the C API, on
//! the committed fixtures and CARLA Town01.

mod common;

use std::ffi::{CStr, CString};
use std::ptr::{null, null_mut};
use std::sync::Arc;

use citra::capi::lanes::citra_pose;
use citra::capi::map::*;
use citra::capi::agents::citra_agent_state;
use citra::capi::status::*;
use citra::capi::traffic::*;
use citra::geometry::{distance_to_segment, Aabb, OrientedBox, Vec2};
use citra::map::route::{self, Route};
use citra::map::spawn::{self, SpawnOptions};
use citra::map::{json, sumo, LoadOptions, Map};
use citra::render::RasterSpec;
use citra::scene::infractions::OFF_ROAD_TOLERANCE;
use citra::scene::{AgentConfig, ControlMode, Scene, SceneConfig};

fn fixture(name: &str) -> std::path::PathBuf {
    let p = common::root().join("tests/fixtures/maps").join(name);
    assert!(p.is_file(), "{} is missing (committed fixtures must be there)", p.display());
    p
}

fn town01() -> Map {
    sumo::load_file(&fixture("carla_Town01.net.xml"), &LoadOptions::default()).unwrap()
}

fn box_of(s: &spawn::Spawn, o: &SpawnOptions) -> OrientedBox {
    OrientedBox { center: Vec2::new(s.state.x, s.state.y), heading: s.state.heading, length: o.length, width: o.width }
}

/// The distance between two boxes that do not overlap: the least
/// corner-to-edge distance either way.
fn box_distance(a: &OrientedBox, b: &OrientedBox) -> f64 {
    let (ca, cb) = (a.corners(), b.corners());
    let one_way = |p: &[Vec2; 4], q: &[Vec2; 4]| {
        p.iter().flat_map(|v| (0..4).map(move |k| distance_to_segment(*v, q[k], q[(k + 1) % 4]))).fold(f64::INFINITY, f64::min)
    };
    one_way(&ca, &cb).min(one_way(&cb, &ca))
}

fn check_spawns(map: &Map, spawns: &[spawn::Spawn], o: &SpawnOptions) {
    for (i, s) in spawns.iter().enumerate() {
        let b = box_of(s, o);
        assert!(!map.is_off_road(&b, OFF_ROAD_TOLERANCE), "{s:?} off road");
        let (p, h) = map.lane_pose_at(s.lane, s.s).unwrap();
        assert!((p - b.center).norm() < 1e-9 && (h - s.state.heading).abs() < 1e-12, "on its lane, along it");
        if let Some(r) = o.region {
            assert!(r.contains(b.center));
        }
        for t in &spawns[..i] {
            let c = box_of(t, o);
            assert!(!b.overlaps(&c), "{s:?} overlaps {t:?}");
            let apart = box_distance(&b, &c);
            assert!(apart >= spawn::SIDE_CLEARANCE - 1e-9, "{s:?} and {t:?} {apart} m apart");
            // In the same lane: at least the gap, bumper to bumper (a little
            // less in arc length on a bend, where the boxes turn apart).
            if s.lane == t.lane {
                assert!((s.s - t.s).abs() >= 0.95 * (o.length + o.min_gap), "{s:?} and {t:?}");
            }
        }
    }
}

#[test]
fn spawns_on_town01_are_on_road_apart_and_repeatable() {
    let map = town01();
    let o = SpawnOptions { count: 80, seed: 11, min_gap: 3.0, ..Default::default() };
    let a = spawn::sample(&map, &o).unwrap();
    assert_eq!(a.len(), 80);
    check_spawns(&map, &a, &o);
    // Speeds are the lanes' limits (Town01: 13.89 m/s on roads, less in turns).
    assert!(a.iter().all(|s| Some(s.state.speed) == map.lanes[s.lane].speed_limit));
    assert_eq!(spawn::sample(&map, &o).unwrap(), a, "the same seed, the same states");
    assert_ne!(spawn::sample(&map, &SpawnOptions { seed: 12, ..o }).unwrap(), a);
    // A given speed for all; a region.
    let region = Aabb { min: Vec2::new(80.0, -80.0), max: Vec2::new(200.0, 10.0) };
    let o = SpawnOptions { count: 15, seed: 3, region: Some(region), speed: Some(4.0), ..o };
    let r = spawn::sample(&map, &o).unwrap();
    assert_eq!(r.len(), 15);
    check_spawns(&map, &r, &o);
    assert!(r.iter().all(|s| s.state.speed == 4.0));
}

#[test]
fn spawns_stop_when_the_lanes_are_full() {
    let map = json::load_file(&fixture("lanes.json"), &LoadOptions::default()).unwrap();
    // Two 100 m lanes: cars of 4.5 m with 2 m gaps fit about 2 * 96 / 6.5 = 29 times
    // (not within 2 m of the ends: the road ends there); random placement fills 3/4 or so.
    let o = SpawnOptions { count: 500, seed: 1, ..Default::default() };
    let s = spawn::sample(&map, &o).unwrap();
    assert!(s.len() > 18 && s.len() <= 29, "{}", s.len());
    check_spawns(&map, &s, &o);
    // The lanes have no limit: speed_without_limit, except right_a's 13.9.
    assert!(s.iter().all(|x| x.state.speed == if map.lanes[x.lane].id == "right_a" { 13.9 } else { 0.0 }));
    let bad = SpawnOptions { min_gap: -1.0, ..o };
    assert!(spawn::sample(&map, &bad).unwrap_err().message.contains("min_gap"));
}

/// Spawned agents added to a scene and stepped: no collision, none off road.
#[test]
fn spawned_agents_start_clean_in_a_scene() {
    let map = Arc::new(town01());
    let o = SpawnOptions { count: 120, seed: 5, min_gap: 1.0, ..Default::default() };
    let spawns = spawn::sample(&map, &o).unwrap();
    assert_eq!(spawns.len(), 120);
    let raster = RasterSpec::new(16, 16, 1.0, 8.0, 8.0, &["drivable_area".to_string()]).unwrap();
    let mut scene = Scene::without_model(map.clone(), raster, SceneConfig::default());
    let body = AgentConfig::default();
    assert_eq!((body.length, body.width), (o.length, o.width), "the defaults are the default car's");
    for s in &spawns {
        scene.add_agent(body, s.state, ControlMode::Host).unwrap();
    }
    scene.step().unwrap();
    for a in scene.agents() {
        assert!(!a.infractions.collision && !a.infractions.off_road, "agent {} {:?}", a.id, a.infractions);
    }
}

fn check_route(map: &Map, r: &Route) {
    for w in r.legs.windows(2) {
        let (a, b) = (w[0], w[1]);
        let lane = &map.lanes[a.lane];
        let follows = lane.successors.contains(&b.lane) && (a.s1 - map.lane_length(a.lane)).abs() < 1e-9 && b.s0 == 0.0;
        let changes = lane.left == Some(b.lane) || lane.right == Some(b.lane);
        assert!(follows || changes, "{a:?} -> {b:?}");
    }
    assert!(r.legs.iter().all(|l| l.s0 <= l.s1 + 1e-12));
}

#[test]
fn routes_follow_lanes_and_change_where_needed() {
    let map = json::load_file(&fixture("lanes.json"), &LoadOptions::default()).unwrap();
    let id = |s: &str| map.lane_index(s).unwrap();
    let r = route::shortest(&map, (id("right_a"), 10.0), (id("right_b"), 30.0)).unwrap();
    assert_eq!(r.legs.len(), 2);
    assert!((r.length() - 70.0).abs() < 1e-9);
    let w = r.waypoints(&map, 10.0);
    assert_eq!(w.len(), 7);
    assert_eq!((w[0], *w.last().unwrap()), (Vec2::new(20.0, 1.75), Vec2::new(80.0, 1.75)));
    // To the other lane: one change, spread over the shared stretch.
    let r = route::shortest(&map, (id("right_a"), 10.0), (id("left_b"), 30.0)).unwrap();
    check_route(&map, &r);
    let lanes: Vec<&str> = r.legs.iter().map(|l| map.lanes[l.lane].id.as_str()).collect();
    assert_eq!(lanes.len(), 3, "{lanes:?}");
    assert_eq!(*r.waypoints(&map, 5.0).last().unwrap(), Vec2::new(80.0, 5.25));
    // Backwards along a lane: no way.
    assert!(route::shortest(&map, (id("right_b"), 30.0), (id("right_b"), 10.0)).is_none());
    assert!(route::shortest(&map, (id("right_b"), 10.0), (id("right_b"), 30.0)).is_some());

    // tiny.net.xml: from WC_1 (straight on or right only) north: change to WC_2, then its left turn.
    let map = sumo::load_file(&fixture("tiny.net.xml"), &LoadOptions::default()).unwrap();
    let id = |s: &str| map.lane_index(s).unwrap();
    let r = route::shortest(&map, (id("WC_1"), 5.0), (id("CN_0"), 20.0)).unwrap();
    check_route(&map, &r);
    let lanes: Vec<&str> = r.legs.iter().map(|l| map.lanes[l.lane].id.as_str()).collect();
    assert_eq!(lanes, ["WC_1", "WC_2", ":C_15_0", ":C_20_0", "CN_0"]);
    // The arms end in dead ends without turnarounds: no way back west from CE.
    assert!(route::shortest(&map, (id("CE_0"), 5.0), (id("CW_0"), 5.0)).is_none());
}

#[test]
fn routes_on_town01() {
    let map = town01();
    let n = map.lanes.len();
    let mut found = 0;
    for k in 0..60 {
        let (a, b) = ((k * 37) % n, (k * 101 + 7) % n);
        let Some(r) = route::shortest(&map, (a, 1.0), (b, 2.0)) else { continue };
        found += 1;
        check_route(&map, &r);
        assert_eq!((r.legs[0].lane, r.legs.last().unwrap().lane), (a, b));
        let w = r.waypoints(&map, 8.0);
        assert!(w.len() as f64 >= r.length() / 8.0 - 1.0);
        // Every waypoint is on the road, and consecutive ones about 8 m apart (a lane change adds a step aside).
        for p in &w {
            assert!(!map.is_point_off_road(*p, OFF_ROAD_TOLERANCE));
        }
        for pair in w.windows(2) {
            assert!((pair[1] - pair[0]).norm() <= 8.0 + 4.5, "{pair:?}");
        }
    }
    // Town01's roads are two-way and closed: everything reaches everything.
    assert_eq!(found, 60);
    // Random drives: the asked length unless a dead end, repeatable, along successors.
    let r = route::random(&map, (3, 0.0), 500.0, 9);
    check_route(&map, &r);
    assert!((r.length() - 500.0).abs() < 1e-6);
    assert_eq!(route::random(&map, (3, 0.0), 500.0, 9), r);
    let others = (10..20).filter(|&s| route::random(&map, (3, 0.0), 500.0, s) != r).count();
    assert!(others > 0);
}

// ---- The C API ----

fn last_error() -> String {
    unsafe { CStr::from_ptr(citra_last_error_message()) }.to_string_lossy().into_owned()
}

fn c_map(name: &str) -> *mut citra_map {
    let path = CString::new(fixture(name).to_string_lossy().into_owned()).unwrap();
    let mut map = null_mut();
    let s = if name.ends_with(".json") {
        unsafe { citra_map_load_json(path.as_ptr(), null(), &mut map) }
    } else {
        unsafe { citra_map_load_sumo(path.as_ptr(), null(), &mut map) }
    };
    assert_eq!(s, citra_status::Ok, "{}", last_error());
    map
}

fn options() -> citra_spawn_options {
    let mut o = citra_spawn_options {
        size: std::mem::size_of::<citra_spawn_options>(),
        count: 0,
        seed: 0,
        min_gap: 0.0,
        use_region: true,
        region: citra_bounds { min_x: 0.0, min_y: 0.0, max_x: 0.0, max_y: 0.0 },
        speed: 0.0,
        speed_without_limit: 0.0,
        length: 0.0,
        width: 0.0,
    };
    assert_eq!(unsafe { citra_spawn_options_default(&mut o) }, citra_status::Ok);
    o
}

#[test]
fn c_spawns() {
    let map = c_map("carla_Town01.net.xml");
    let d = options();
    assert_eq!((d.count, d.min_gap, d.use_region, d.length, d.width), (1, 2.0, false, 4.5, 1.9));
    assert!(d.speed.is_nan());
    let o = citra_spawn_options { count: 30, seed: 4, ..d };
    let mut states = vec![citra_agent_state::default(); 30];
    let mut lanes = vec![usize::MAX; 30];
    let mut n = 0usize;
    assert_eq!(unsafe { citra_map_sample_spawns(map, &o, states.as_mut_ptr(), lanes.as_mut_ptr(), 29, &mut n) }, citra_status::BufferTooSmall);
    assert_eq!(n, 30);
    assert_eq!(unsafe { citra_map_sample_spawns(map, &o, states.as_mut_ptr(), lanes.as_mut_ptr(), 30, &mut n) }, citra_status::Ok);
    assert_eq!(n, 30);
    // The same as the safe core's.
    let core = spawn::sample(&town01(), &SpawnOptions { count: 30, seed: 4, ..Default::default() }).unwrap();
    for ((s, l), c) in states.iter().zip(&lanes).zip(&core) {
        assert_eq!((s.x, s.y, s.heading, s.speed, *l), (c.state.x, c.state.y, c.state.heading, c.state.speed, c.lane));
    }
    // Lanes output is optional; NULL options are the defaults (one agent).
    assert_eq!(unsafe { citra_map_sample_spawns(map, &o, states.as_mut_ptr(), null_mut(), 30, &mut n) }, citra_status::Ok);
    assert_eq!(unsafe { citra_map_sample_spawns(map, null(), states.as_mut_ptr(), null_mut(), 1, &mut n) }, citra_status::Ok);
    assert_eq!(n, 1);
    // Bad options.
    let bad = citra_spawn_options { width: f64::NAN, ..o };
    assert_eq!(unsafe { citra_map_sample_spawns(map, &bad, states.as_mut_ptr(), null_mut(), 30, &mut n) }, citra_status::InvalidArgument);
    let unsized_opts = citra_spawn_options { size: 4, ..o };
    assert_eq!(unsafe { citra_map_sample_spawns(map, &unsized_opts, states.as_mut_ptr(), null_mut(), 30, &mut n) }, citra_status::InvalidArgument);
    assert!(last_error().contains("opts->size is 4"));
    let mut no_size = citra_spawn_options { size: 0, ..o };
    assert_eq!(unsafe { citra_spawn_options_default(&mut no_size) }, citra_status::InvalidArgument);
    assert_eq!(unsafe { citra_map_free(map) }, citra_status::Ok);
}

#[test]
fn c_routes() {
    let map = c_map("lanes.json");
    let mut n = 0usize;
    // Ask for the number, then fill.
    assert_eq!(unsafe { citra_map_route_lanes(map, 0, 10.0, 1, 30.0, 10.0, null_mut(), 0, &mut n) }, citra_status::BufferTooSmall);
    assert_eq!(n, 7);
    let mut pts = vec![citra_point { x: 0.0, y: 0.0 }; n];
    assert_eq!(unsafe { citra_map_route_lanes(map, 0, 10.0, 1, 30.0, 10.0, pts.as_mut_ptr(), pts.len(), &mut n) }, citra_status::Ok);
    assert_eq!((pts[0].x, pts[0].y, pts[6].x), (20.0, 1.75, 80.0));
    assert_eq!(unsafe { citra_map_route_lanes(map, 1, 30.0, 1, 10.0, 10.0, pts.as_mut_ptr(), pts.len(), &mut n) }, citra_status::NotFound);
    assert_eq!(unsafe { citra_map_route_lanes(map, 9, 0.0, 1, 10.0, 10.0, pts.as_mut_ptr(), pts.len(), &mut n) }, citra_status::InvalidArgument);
    assert_eq!(unsafe { citra_map_route_lanes(map, 0, 0.0, 1, 10.0, 0.0, pts.as_mut_ptr(), pts.len(), &mut n) }, citra_status::InvalidArgument);
    // Between poses: snapped to the lanes under them.
    let from = citra_pose { x: 10.0, y: 1.5, heading: 0.0 };
    let to = citra_pose { x: 80.0, y: 5.0, heading: 0.1 };
    let mut buf = vec![citra_point { x: 0.0, y: 0.0 }; 64];
    assert_eq!(unsafe { citra_map_route_poses(map, &from, &to, 5.0, buf.as_mut_ptr(), buf.len(), &mut n) }, citra_status::Ok);
    assert_eq!((buf[n - 1].x, buf[n - 1].y), (80.0, 5.25));
    let wrong_way = citra_pose { heading: std::f64::consts::PI, ..to };
    assert_eq!(unsafe { citra_map_route_poses(map, &from, &wrong_way, 5.0, buf.as_mut_ptr(), buf.len(), &mut n) }, citra_status::NotFound);
    // A random drive: 30 m from x = 10 on right_a.
    assert_eq!(unsafe { citra_map_route_random(map, &from, 30.0, 1, 10.0, buf.as_mut_ptr(), buf.len(), &mut n) }, citra_status::Ok);
    assert_eq!((n, buf[2].x), (3, 40.0));
    assert_eq!(unsafe { citra_map_route_random(map, &from, -1.0, 1, 10.0, buf.as_mut_ptr(), buf.len(), &mut n) }, citra_status::InvalidArgument);
    assert_eq!(unsafe { citra_map_free(map) }, citra_status::Ok);
}
