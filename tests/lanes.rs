//! Lanes from every loader and the location queries on them, through the
//! safe core and the C API, on the committed fixtures (tests/fixtures/maps)
//! and on CARLA Town01 (carla_Town01.net.xml, committed there too).

mod common;

use std::f64::consts::{FRAC_PI_2, PI};
use std::ffi::{CStr, CString};
use std::path::Path;
use std::ptr::{null, null_mut};
use std::sync::Arc;

use citra::capi::lanes::*;
use citra::capi::map::*;
use citra::capi::status::*;
use citra::geometry::{OrientedBox, Vec2};
use citra::kinematics::State;
use citra::map::{json, lanelet2, sumo, LoadOptions, Map};
use citra::render::RasterSpec;
use citra::scene::infractions::OFF_ROAD_TOLERANCE;
use citra::scene::{AgentConfig, ControlMode, Scene, SceneConfig};

fn fixture(name: &str) -> std::path::PathBuf {
    common::root().join("tests/fixtures/maps").join(name)
}

fn load(name: &str, left_handed: bool) -> Map {
    let path = fixture(name);
    assert!(path.is_file(), "{} is missing (committed fixtures must be there)", path.display());
    let opts = LoadOptions { left_handed, origin_lat: 49.0, origin_lon: 8.4, ..Default::default() };
    let m = if name.ends_with(".osm") {
        lanelet2::load_file(&path, &opts)
    } else if name.ends_with(".json") {
        json::load_file(&path, &opts)
    } else {
        sumo::load_file(&path, &opts)
    };
    m.unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// Every fixture with lanes, in both frames, and Town01.
const WITH_LANES: [&str; 6] = ["tiny.net.xml", "tiny.osm", "tiny_latlon.osm", "lanes.osm", "lanes.json", "carla_Town01.net.xml"];

fn lane<'a>(map: &'a Map, id: &str) -> (usize, &'a citra::map::Lane) {
    let i = map.lane_index(id).unwrap_or_else(|| panic!("no lane '{id}'"));
    (i, &map.lanes[i])
}

fn ids(map: &Map, list: &[usize]) -> Vec<String> {
    let mut v: Vec<String> = list.iter().map(|&i| map.lanes[i].id.clone()).collect();
    v.sort();
    v
}

#[test]
fn sumo_lanes_follow_connections_through_internal_lanes() {
    let map = load("tiny.net.xml", false);
    // 12 normal car lanes and 19 internal ones; the sidewalk WC_0 and the bike lane EC_0 are none.
    assert_eq!(map.lanes.len(), 31);
    assert!(map.lane_index("WC_0").is_none() && map.lane_index("EC_0").is_none() && map.lane_index(":C_3_0").is_none());
    let (_, wc1) = lane(&map, "WC_1");
    assert_eq!(ids(&map, &wc1.successors), [":C_12_0", ":C_13_0"]);
    assert_eq!(ids(&map, &lane(&map, ":C_13_0").1.successors), ["CE_0"]);
    // NC's left turn: two internal lanes in a row (:C_2_0, then :C_16_0 via the internal junction).
    assert_eq!(ids(&map, &lane(&map, ":C_2_0").1.successors), [":C_16_0"]);
    assert_eq!(ids(&map, &lane(&map, ":C_16_0").1.successors), ["CE_1"]);
    let (ce0, _) = lane(&map, "CE_0");
    assert_eq!(ids(&map, map.lane_predecessors(ce0)), [":C_13_0", ":C_9_0"]);
    // Neighbours by index on the same edge; the sidewalk leaves WC_1 without a right one.
    let (wc2, _) = lane(&map, "WC_2");
    assert_eq!((wc1.left, wc1.right), (Some(wc2), None));
    assert_eq!(map.lanes[wc2].right, map.lane_index("WC_1"));
    assert_eq!(lane(&map, "EC_1").1.right, None, "the bike lane is no neighbour");
    // No neighbours inside the junction (its lanes are numbered by connection).
    assert_eq!(lane(&map, ":C_6_0").1.left, None);
    assert!((wc1.width - 3.2).abs() < 1e-12 && wc1.speed_limit == Some(13.9));
    assert_eq!(wc1.centre, [Vec2::new(0.0, 55.2), Vec2::new(52.8, 55.2)]);
    assert!((map.lane_length(map.lane_index("WC_1").unwrap()) - 52.8).abs() < 1e-9);
}

#[test]
fn lanelet2_lanes_from_bounds_and_centerlines() {
    let map = load("tiny.osm", false);
    assert_eq!(map.lanes.len(), 2, "the crosswalk is no lane");
    let (l20, right_lane) = lane(&map, "20");
    let (l21, left_lane) = lane(&map, "21");
    assert_eq!((right_lane.left, right_lane.right), (Some(l21), None));
    assert_eq!((left_lane.left, left_lane.right), (None, Some(l20)));
    // Centre: the mean of the bounds (the middle way is stored westwards; aligned, it runs east).
    assert_eq!(right_lane.centre.first(), Some(&Vec2::new(0.0, 1.75)));
    assert_eq!(right_lane.centre.last(), Some(&Vec2::new(50.0, 1.75)));
    assert!((right_lane.width - 3.5).abs() < 1e-12 && right_lane.speed_limit.is_none());
    assert!(right_lane.successors.is_empty());

    let map = load("lanes.osm", false);
    assert_eq!(map.lanes.len(), 5);
    let (_, l1) = lane(&map, "1");
    assert_eq!(ids(&map, &l1.successors), ["2", "4"]);
    assert_eq!(l1.left, None, "lanelet 3 along the left bound runs the other way");
    assert!((l1.speed_limit.unwrap() - 50.0 / 3.6).abs() < 1e-12);
    let (l2, two) = lane(&map, "2");
    assert!((two.speed_limit.unwrap() - 30.0 * 0.44704).abs() < 1e-12);
    let (l5, five) = lane(&map, "5");
    assert_eq!((two.left, five.right), (Some(l5), Some(l2)), "CARLA-style twin border, 1 cm apart");
    // 5's centre line is its centerline way, turned to run east.
    assert_eq!(five.centre, [Vec2::new(20.0, 5.25), Vec2::new(30.0, 5.3), Vec2::new(40.0, 5.25)]);
    let (l4, four) = lane(&map, "4");
    assert!((four.speed_limit.unwrap() - 25.0 / 3.6).abs() < 1e-12);
    assert_eq!(ids(&map, map.lane_predecessors(l4)), ["1"]);
    let (_, h) = map.lane_pose_at(l4, map.lane_length(l4)).unwrap();
    assert!(h < -1.0, "lanelet 4 turns south: heading {h}");
    let (_, three) = lane(&map, "3");
    assert!(three.centre[0].x > three.centre.last().unwrap().x, "lanelet 3 runs west");

    // The same lanes whether nodes carry local x/y or lat/lon.
    let geo = load("tiny_latlon.osm", false);
    let local = load("tiny.osm", false);
    for (a, b) in geo.lanes.iter().zip(&local.lanes) {
        assert_eq!((&a.id, &a.successors, a.left, a.right), (&b.id, &b.successors, b.left, b.right));
        assert!(a.centre.iter().zip(&b.centre).all(|(p, q)| (*p - *q).norm() < 1e-3));
    }
}

#[test]
fn lanelet2_speed_limit_must_be_a_speed() {
    let text = std::fs::read_to_string(fixture("lanes.osm")).unwrap().replace("30 mph", "30 knots");
    let e = lanelet2::parse_str(&text, "bad.osm", &LoadOptions::default()).unwrap_err();
    assert!(e.message.contains("lanelet 2: speed_limit '30 knots'"), "{}", e.message);
}

#[test]
fn left_handed_maps_mirror_lanes_with_everything_else() {
    // SUMO: the same lanes in the same directions, mirrored; sides swap.
    let (right, left) = (load("tiny.net.xml", false), load("tiny.net.xml", true));
    assert_eq!(right.lanes.len(), left.lanes.len());
    for (a, b) in right.lanes.iter().zip(&left.lanes) {
        assert_eq!((&a.id, &a.successors), (&b.id, &b.successors));
        assert!(a.centre.iter().zip(&b.centre).all(|(p, q)| p.x == q.x && p.y == -q.y));
        assert_eq!((a.left, a.right), (b.right, b.left), "{}", a.id);
    }
    // Lanelet2 judges the travel direction in the mirrored frame (as CARLA's
    // files need): tiny.osm's lanes run west there, lanelet 21 still left of 20.
    let map = load("tiny.osm", true);
    let (_, l20) = lane(&map, "20");
    assert_eq!(l20.centre.first(), Some(&Vec2::new(50.0, -1.75)));
    assert_eq!(l20.left, map.lane_index("21"));
    // lanes.osm reversed: 2 and 4 lead into 1 now, 5 is still 2's left neighbour.
    let map = load("lanes.osm", true);
    assert_eq!(ids(&map, &lane(&map, "2").1.successors), ["1"]);
    assert_eq!(ids(&map, &lane(&map, "4").1.successors), ["1"]);
    assert_eq!(lane(&map, "2").1.left, map.lane_index("5"));
    // Left neighbours lie left of travel in both frames: invariants_hold_on_every_map.
}

#[test]
fn json_lanes_load_and_round_trip() {
    let map = load("lanes.json", false);
    let (ra, a) = lane(&map, "right_a");
    assert_eq!(ids(&map, &a.successors), ["right_b"]);
    assert_eq!(a.left, map.lane_index("left_a"));
    assert_eq!(map.lanes[map.lane_index("left_a").unwrap()].right, Some(ra));
    assert_eq!(a.speed_limit, Some(13.9));
    assert_eq!(lane(&map, "right_b").1.speed_limit, None);
    assert_eq!(load("tiny.json", false).lanes.len(), 0, "files without lanes still load");
    // Saved and loaded back: the same lanes, the same text, bit for bit.
    for name in WITH_LANES {
        let m = load(name, name.ends_with(".osm"));
        let text = json::to_string(&m);
        let back = json::parse_str(&text, "saved.json", &LoadOptions::default()).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(back.lanes, m.lanes, "{name}");
        assert_eq!(json::to_string(&back), text, "{name}");
    }
    // A map without lanes is written without the field, as before lanes existed.
    assert!(!json::to_string(&load("tiny.json", false)).contains("lanes"));
}

#[test]
fn json_lane_errors_name_the_lane() {
    let base = std::fs::read_to_string(fixture("lanes.json")).unwrap();
    let bad = |from: &str, to: &str| {
        let text = base.replacen(from, to, 1);
        assert_ne!(text, base, "{from}");
        json::parse_str(&text, "l.json", &LoadOptions::default()).unwrap_err().message
    };
    assert!(bad("\"successors\": [\"right_b\"]", "\"successors\": [\"nowhere\"]").contains("lane 'right_a': successor 'nowhere' is not in \"lanes\""));
    assert!(bad("\"id\": \"right_b\"", "\"id\": \"right_a\"").contains("lane id 'right_a' appears twice"));
    assert!(bad("\"width\": 3.5", "\"width\": 0").contains("lane 0 ('right_a') has width 0"));
    assert!(bad("[[0, 1.75], [50, 1.75]]", "[[0, 1.75]]").contains("fewer than 2 distinct points"));
    assert!(bad("\"left\": \"left_a\"", "\"left\": \"right_a\"").contains("its own neighbour"));
    assert!(bad("\"width\": 3.5", "\"width\": 3.5, \"colour\": 1").contains("unknown field `colour`"));
}

/// What every map's lanes must satisfy, in either frame.
fn check_invariants(map: &Map, name: &str) {
    assert!(!map.lanes.is_empty(), "{name}");
    for (i, l) in map.lanes.iter().enumerate() {
        // Successors start where the lane ends (SUMO's joins are within a few cm).
        let end = *l.centre.last().unwrap();
        for &s in &l.successors {
            let gap = (map.lanes[s].centre[0] - end).norm();
            assert!(gap < 0.5, "{name}: {} -> {} gap {gap}", l.id, map.lanes[s].id);
        }
        // A left neighbour lies left of the travel direction, about a lane width away.
        let (mid, h) = map.lane_pose_at(i, map.lane_length(i) / 2.0).unwrap();
        for (n, sign) in [(l.left, 1.0), (l.right, -1.0)] {
            let Some(n) = n else { continue };
            let pos = map.nearest_lane_on(n, mid);
            let side = Vec2::from_angle(h).cross(pos - mid) * sign;
            assert!(side > 0.3 * l.width && side < 2.0 * l.width, "{name}: {} neighbour {} at {side}", l.id, map.lanes[n].id);
        }
        // The centre line is on the road by the step's test.
        for p in &l.centre {
            assert!(!map.is_point_off_road(*p, OFF_ROAD_TOLERANCE), "{name}: {} point {p:?} off road", l.id);
        }
    }
}

/// The nearest point of lane `n`'s centre line to p.
trait NearestOn {
    fn nearest_lane_on(&self, n: usize, p: Vec2) -> Vec2;
}

impl NearestOn for Map {
    fn nearest_lane_on(&self, n: usize, p: Vec2) -> Vec2 {
        let c = &self.lanes[n].centre;
        let mut best = (f64::INFINITY, c[0]);
        for w in c.windows(2) {
            let d = w[1] - w[0];
            let t = ((p - w[0]).dot(d) / d.dot(d)).clamp(0.0, 1.0);
            let q = w[0] + d * t;
            if (q - p).norm() < best.0 {
                best = ((q - p).norm(), q);
            }
        }
        best.1
    }
}

#[test]
fn invariants_hold_on_every_map() {
    for name in WITH_LANES {
        for left_handed in [false, true] {
            check_invariants(&load(name, left_handed), name);
        }
    }
}

#[test]
fn town01_lanes() {
    // CARLA Town01 through netconvert (as the dataset makes it, committed as a fixture).
    let map = load("carla_Town01.net.xml", false);
    assert_eq!(map.lanes.len(), 146);
    // A closed network of two-way roads: every lane leads somewhere and is reached.
    for i in 0..map.lanes.len() {
        assert!(!map.lanes[i].successors.is_empty() && !map.lane_predecessors(i).is_empty(), "{}", map.lanes[i].id);
    }
    assert!(map.lanes.iter().all(|l| l.speed_limit.is_some()));
}

#[test]
fn nearest_lane_finds_the_lane_under_a_pose() {
    let map = load("carla_Town01.net.xml", false);
    let mut checked = 0;
    for (i, l) in map.lanes.iter().enumerate() {
        let len = map.lane_length(i);
        for k in 1..4 {
            let s = len * k as f64 / 4.0;
            let (p, h) = map.lane_pose_at(i, s).unwrap();
            // 0.8 m to the left of the centre line, heading along the lane.
            let q = p + Vec2::from_angle(h).perp() * 0.8;
            let pos = map.nearest_lane(q, h, FRAC_PI_2).unwrap();
            let (on, _) = map.lane_pose_at(pos.lane, pos.s).unwrap();
            // The lane found is this one, or another as near (a junction's lanes overlap).
            assert!(pos.lateral.abs() <= 0.8 + 1e-6, "{}: {pos:?}", l.id);
            assert!(((on - q).norm() - pos.lateral.abs()).abs() < 1e-6);
            assert!(pos.heading_difference.abs() <= FRAC_PI_2);
            if pos.lane == i {
                // Inside a bend the nearest point may lie on the next segment.
                assert!(pos.lateral > 0.0 && (pos.s - s).abs() < 1.6, "{}: {pos:?} for s {s}", l.id);
                checked += 1;
            }
        }
    }
    assert!(checked > map.lanes.len() * 2, "{checked}");
    // Heading the other way finds the opposite lane, never this one.
    let (i, _) = lane(&map, &map.lanes[0].id.clone());
    let (p, h) = map.lane_pose_at(i, map.lane_length(i) / 2.0).unwrap();
    let back = map.nearest_lane(p, h + PI, FRAC_PI_2).unwrap();
    assert_ne!(back.lane, i);
    assert!(back.heading_difference.abs() <= FRAC_PI_2);
}

#[test]
fn lights_have_stop_lines_and_positions() {
    let map = load("tiny.net.xml", false);
    let l1 = map.light_index("C:1").unwrap();
    assert_eq!(map.light_stop_lines(l1).count(), 1);
    assert!((map.light_position(l1).unwrap() - Vec2::new(58.4, 71.9)).norm() < 1e-9);
    let map = load("lanes.json", false);
    let east = map.light_index("east").unwrap();
    assert_eq!(map.light_stop_lines(east).count(), 2);
    assert_eq!(map.light_position(east), Some(Vec2::new(48.0, 3.5)));
    let map = load("tiny.osm", false);
    assert_eq!(map.light_position(0), Some(Vec2::new(45.0, 3.5)));
}

// ---- The C API ----

fn last_error() -> String {
    unsafe { CStr::from_ptr(citra_last_error_message()) }.to_string_lossy().into_owned()
}

fn c_load(name: &str) -> *mut citra_map {
    let path = CString::new(fixture(name).to_string_lossy().into_owned()).unwrap();
    let mut map = null_mut();
    let status = unsafe {
        if name.ends_with(".osm") {
            citra_map_load_lanelet2(path.as_ptr(), null(), &mut map)
        } else if name.ends_with(".json") {
            citra_map_load_json(path.as_ptr(), null(), &mut map)
        } else {
            citra_map_load_sumo(path.as_ptr(), null(), &mut map)
        }
    };
    assert_eq!(status, citra_status::Ok, "{}", last_error());
    map
}

fn info(map: *const citra_map, lane: usize) -> Result<citra_lane_info, citra_status> {
    let mut out = citra_lane_info {
        size: std::mem::size_of::<citra_lane_info>(),
        width: 0.0,
        length: 0.0,
        speed_limit: 0.0,
        point_count: 0,
        successor_count: 0,
        predecessor_count: 0,
        has_left: false,
        left: 0,
        has_right: false,
        right: 0,
    };
    match unsafe { citra_map_lane_info(map, lane, &mut out) } {
        citra_status::Ok => Ok(out),
        s => Err(s),
    }
}

#[test]
fn c_lane_queries() {
    let map = c_load("lanes.json");
    let mut n = 0usize;
    assert_eq!(unsafe { citra_map_lane_count(map, &mut n) }, citra_status::Ok);
    assert_eq!(n, 4);
    let id = CString::new("left_a").unwrap();
    let mut left_a = 99usize;
    assert_eq!(unsafe { citra_map_lane_find(map, id.as_ptr(), &mut left_a) }, citra_status::Ok);
    assert_eq!(left_a, 2);
    let i = info(map, left_a).unwrap();
    assert_eq!((i.point_count, i.successor_count, i.predecessor_count, i.has_left, i.has_right, i.right), (3, 1, 0, false, true, 0));
    assert!((i.length - 50.0).abs() < 1e-12 && i.width == 3.5 && i.speed_limit.is_nan());
    assert_eq!(info(map, 0).unwrap().speed_limit, 13.9);
    assert_eq!(info(map, 4).unwrap_err(), citra_status::InvalidArgument);
    assert!(last_error().contains("lane index 4 >= 4"));
    // A size smaller than the struct (no older layout exists yet) is refused; out untouched.
    let mut small = citra_lane_info { size: 8, ..info(map, 0).unwrap() };
    small.width = -1.0;
    assert_eq!(unsafe { citra_map_lane_info(map, 0, &mut small) }, citra_status::InvalidArgument);
    assert_eq!(small.width, -1.0);

    // Points: ask for the count, too small, then enough.
    let mut len = 0usize;
    assert_eq!(unsafe { citra_map_lane_points(map, left_a, null_mut(), 0, &mut len) }, citra_status::BufferTooSmall);
    assert_eq!(len, 3);
    let mut pts = vec![citra_point { x: 0.0, y: 0.0 }; 3];
    assert_eq!(unsafe { citra_map_lane_points(map, left_a, pts.as_mut_ptr(), 2, &mut len) }, citra_status::BufferTooSmall);
    assert_eq!(pts[0].x, 0.0);
    assert_eq!(unsafe { citra_map_lane_points(map, left_a, pts.as_mut_ptr(), 3, &mut len) }, citra_status::Ok);
    assert_eq!((pts[1].x, pts[1].y), (25.0, 5.25));
    assert_eq!(unsafe { citra_map_lane_points(map, left_a, null_mut(), 3, &mut len) }, citra_status::NullPointer);
    let mut succ = [0usize; 4];
    assert_eq!(unsafe { citra_map_lane_successors(map, left_a, succ.as_mut_ptr(), 4, &mut len) }, citra_status::Ok);
    assert_eq!((len, succ[0]), (1, 3));
    assert_eq!(unsafe { citra_map_lane_predecessors(map, 3, succ.as_mut_ptr(), 4, &mut len) }, citra_status::Ok);
    assert_eq!((len, succ[0]), (1, 2));
    let mut buf = [0 as std::ffi::c_char; 16];
    assert_eq!(unsafe { citra_map_lane_id(map, 1, buf.as_mut_ptr(), buf.len(), &mut len) }, citra_status::Ok);
    assert_eq!(unsafe { CStr::from_ptr(buf.as_ptr()) }.to_str().unwrap(), "right_b");
    let nope = CString::new("nope").unwrap();
    assert_eq!(unsafe { citra_map_lane_find(map, nope.as_ptr(), &mut left_a) }, citra_status::NotFound);
    assert_eq!(left_a, 2, "unchanged on error");

    // Nearest lane and pose at s.
    let pose = citra_pose { x: 30.0, y: 4.75, heading: 0.1 };
    let mut pos = citra_lane_position { lane: 99, s: 0.0, lateral_offset: 0.0, heading_difference: 0.0 };
    assert_eq!(unsafe { citra_map_nearest_lane(map, &pose, FRAC_PI_2, &mut pos) }, citra_status::Ok);
    assert_eq!(pos.lane, 2);
    assert!((pos.s - 30.0).abs() < 1e-12 && (pos.lateral_offset + 0.5).abs() < 1e-12 && (pos.heading_difference - 0.1).abs() < 1e-12);
    let west = citra_pose { heading: PI, ..pose };
    assert_eq!(unsafe { citra_map_nearest_lane(map, &west, FRAC_PI_2, &mut pos) }, citra_status::NotFound);
    assert_eq!(pos.lane, 2, "unchanged on error");
    let nan = citra_pose { x: f64::NAN, ..pose };
    assert_eq!(unsafe { citra_map_nearest_lane(map, &nan, PI, &mut pos) }, citra_status::InvalidArgument);
    assert_eq!(unsafe { citra_map_nearest_lane(map, &pose, -1.0, &mut pos) }, citra_status::InvalidArgument);
    assert_eq!(unsafe { citra_map_nearest_lane(map, null(), PI, &mut pos) }, citra_status::NullPointer);
    let mut at = citra_pose { x: 0.0, y: 0.0, heading: 0.0 };
    assert_eq!(unsafe { citra_map_lane_pose_at(map, 2, 37.5, &mut at) }, citra_status::Ok);
    assert_eq!((at.x, at.y, at.heading), (37.5, 5.25, 0.0));
    assert_eq!(unsafe { citra_map_lane_pose_at(map, 2, f64::INFINITY, &mut at) }, citra_status::InvalidArgument);

    // Lights.
    let mut lines = [citra_light_stop_line { a: citra_point { x: 0.0, y: 0.0 }, b: citra_point { x: 0.0, y: 0.0 }, direction: citra_point { x: 0.0, y: 0.0 } }; 2];
    assert_eq!(unsafe { citra_map_light_stop_lines(map, 0, lines.as_mut_ptr(), 2, &mut len) }, citra_status::Ok);
    assert_eq!((len, lines[1].b.y, lines[1].direction.x), (2, 7.0, 1.0));
    assert_eq!(unsafe { citra_map_light_stop_lines(map, 1, lines.as_mut_ptr(), 2, &mut len) }, citra_status::InvalidArgument);
    let mut p = citra_point { x: 0.0, y: 0.0 };
    assert_eq!(unsafe { citra_map_light_position(map, 0, &mut p) }, citra_status::Ok);
    assert_eq!((p.x, p.y), (48.0, 3.5));
    assert_eq!(unsafe { citra_map_free(map) }, citra_status::Ok);
    assert_eq!(unsafe { citra_map_lane_count(map, &mut n) }, citra_status::InvalidHandle);
}

#[test]
fn c_queries_on_a_map_without_lanes() {
    let pts = [citra_point { x: 0.0, y: 0.0 }, citra_point { x: 10.0, y: 0.0 }, citra_point { x: 10.0, y: 10.0 }];
    let polys = [citra_polygon { points: pts.as_ptr(), len: 3 }];
    let g = citra_map_geometry { size: std::mem::size_of::<citra_map_geometry>(), polygons: polys.as_ptr(), polygon_count: 1, triangles: null(), triangle_count: 0, boundaries: null(), boundary_count: 0, stop_lines: null(), stop_line_count: 0, ..Default::default() };
    let mut map = null_mut();
    assert_eq!(unsafe { citra_map_from_geometry(&g, null(), &mut map) }, citra_status::Ok);
    let mut n = 7usize;
    assert_eq!(unsafe { citra_map_lane_count(map, &mut n) }, citra_status::Ok);
    assert_eq!(n, 0);
    let mut pos = citra_lane_position { lane: 0, s: 0.0, lateral_offset: 0.0, heading_difference: 0.0 };
    assert_eq!(unsafe { citra_map_nearest_lane(map, &citra_pose { x: 1.0, y: 1.0, heading: 0.0 }, PI, &mut pos) }, citra_status::NotFound);
    assert!(last_error().contains("no lanes"));
    assert_eq!(info(map, 0).unwrap_err(), citra_status::InvalidArgument);
    let mut on = false;
    assert_eq!(unsafe { citra_map_point_on_road(map, 8.0, 2.0, &mut on) }, citra_status::Ok);
    assert!(on);
    assert_eq!(unsafe { citra_map_point_on_road(map, 10.3, -0.3, &mut on) }, citra_status::Ok);
    assert!(on, "0.5 m of tolerance, as the step has");
    assert_eq!(unsafe { citra_map_point_on_road(map, 10.6, 0.0, &mut on) }, citra_status::Ok);
    assert!(!on);
    assert_eq!(unsafe { citra_map_point_on_road(map, f64::NAN, 0.0, &mut on) }, citra_status::InvalidArgument);
    let bad = citra_box { x: 5.0, y: 2.0, heading: 0.0, length: 0.0, width: 1.0 };
    assert_eq!(unsafe { citra_map_box_on_road(map, &bad, &mut on) }, citra_status::InvalidArgument);
    assert_eq!(unsafe { citra_map_free(map) }, citra_status::Ok);
}

/// Host geometry with lanes and a give-way line is the map JSON gives:
/// lanes.json (and one yield line) handed over through
/// citra_map_from_geometry saves to the same JSON text, so routes, lane
/// queries and the planes that read lanes (lane_centres, oncoming_lanes,
/// yield_lines) see the same map whichever way it came.
#[test]
fn c_geometry_with_lanes_is_the_map_json_gives() {
    let text = std::fs::read_to_string(fixture("lanes.json")).unwrap().replacen(
        "\"lanes\":",
        "\"yield_lines\": [{\"a\": [60, 0], \"b\": [60, 3.5], \"direction\": [2, 0], \"share\": 0.5}],\n  \"lanes\":",
        1,
    );
    let from_json = json::parse_str(&text, "lanes.json + a yield line", &LoadOptions::default()).unwrap();
    let p = |x: f64, y: f64| citra_point { x, y };
    let area = [p(0.0, 0.0), p(100.0, 0.0), p(100.0, 7.0), p(0.0, 7.0)];
    let dashes = [p(0.0, 3.5), p(100.0, 3.5)];
    let east = CString::new("east").unwrap();
    let stop = |y0: f64, y1: f64| citra_stop_line { a: p(48.0, y0), b: p(48.0, y1), direction: p(1.0, 0.0), light_id: east.as_ptr() };
    let centres = [[p(0.0, 1.75), p(50.0, 1.75)].to_vec(), [p(50.0, 1.75), p(100.0, 1.75)].to_vec(),
                   [p(0.0, 5.25), p(25.0, 5.25), p(50.0, 5.25)].to_vec(), [p(50.0, 5.25), p(100.0, 5.25)].to_vec()];
    let ids = ["right_a", "right_b", "left_a", "left_b"].map(|s| CString::new(s).unwrap());
    let (to_right_b, to_left_b) = ([1usize], [3usize]);
    let lane = |k: usize, limit: f64, succ: &[usize], left: i64, right: i64| citra_lane {
        id: ids[k].as_ptr(), points: centres[k].as_ptr(), len: centres[k].len(), width: 3.5, speed_limit: limit,
        successors: if succ.is_empty() { null() } else { succ.as_ptr() }, successor_count: succ.len(), left, right,
    };
    let lanes = [lane(0, 13.9, &to_right_b, 2, -1), lane(1, 0.0, &[], 3, -1), lane(2, 0.0, &to_left_b, -1, 0), lane(3, 0.0, &[], -1, 1)];
    let yields = [citra_yield_line { a: p(60.0, 0.0), b: p(60.0, 3.5), direction: p(2.0, 0.0), share: 0.5 }];
    let polys = [citra_polygon { points: area.as_ptr(), len: 4 }];
    let lines = [citra_polyline { points: dashes.as_ptr(), len: 2, kind: citra_boundary_kind::Dashed as u32 }];
    let stops = [stop(0.0, 3.5), stop(3.5, 7.0)];
    let g = citra_map_geometry {
        polygons: polys.as_ptr(), polygon_count: 1, boundaries: lines.as_ptr(), boundary_count: 1,
        stop_lines: stops.as_ptr(), stop_line_count: 2, lanes: lanes.as_ptr(), lane_count: 4,
        yield_lines: yields.as_ptr(), yield_line_count: 1, ..Default::default()
    };
    let mut map = null_mut();
    assert_eq!(unsafe { citra_map_from_geometry(&g, null(), &mut map) }, citra_status::Ok, "{}", last_error());
    let out = std::env::temp_dir().join(format!("citra_geometry_lanes_{}.json", std::process::id()));
    let path = CString::new(out.to_string_lossy().into_owned()).unwrap();
    assert_eq!(unsafe { citra_map_save_json(map, path.as_ptr()) }, citra_status::Ok, "{}", last_error());
    let saved = std::fs::read_to_string(&out).unwrap();
    std::fs::remove_file(&out).ok();
    assert_eq!(saved, json::to_string(&from_json));
    let mut n = 0usize;
    assert_eq!(unsafe { citra_map_lane_count(map, &mut n) }, citra_status::Ok);
    assert_eq!(n, 4);
    // An older host's struct (no lanes fields) still loads: no lanes.
    let old = citra_map_geometry { size: std::mem::offset_of!(citra_map_geometry, lanes), ..g };
    let mut old_map = null_mut();
    assert_eq!(unsafe { citra_map_from_geometry(&old, null(), &mut old_map) }, citra_status::Ok, "{}", last_error());
    assert_eq!(unsafe { citra_map_lane_count(old_map, &mut n) }, citra_status::Ok);
    assert_eq!(n, 0);
    unsafe {
        citra_map_free(map);
        citra_map_free(old_map);
    }

    // Errors name the lane or line: the map's own checks (Map::new) give
    // CITRA_STATUS_MAP_FORMAT, those of the C structs INVALID_ARGUMENT.
    let refused_as = |status: citra_status, g: &citra_map_geometry, needle: &str| {
        let mut m = null_mut();
        assert_eq!(unsafe { citra_map_from_geometry(g, null(), &mut m) }, status, "{needle}");
        assert!(m.is_null());
        assert!(last_error().contains(needle), "{} lacks {needle}", last_error());
    };
    let refused = |g: &citra_map_geometry, needle: &str| refused_as(citra_status::InvalidArgument, g, needle);
    let malformed = |g: &citra_map_geometry, needle: &str| refused_as(citra_status::MapFormat, g, needle);
    let with = |k: usize, l: citra_lane| {
        let mut v = lanes;
        v[k] = l;
        v
    };
    let bad = with(1, citra_lane { successors: [7usize].as_ptr(), successor_count: 1, ..lanes[1] });
    malformed(&citra_map_geometry { lanes: bad.as_ptr(), ..g }, "lane 1 ('right_b') refers to lane 7 of 4");
    let bad = with(2, citra_lane { left: -2, ..lanes[2] });
    refused(&citra_map_geometry { lanes: bad.as_ptr(), ..g }, "lane 2 left is -2");
    let bad = with(0, citra_lane { width: f64::NAN, ..lanes[0] });
    malformed(&citra_map_geometry { lanes: bad.as_ptr(), ..g }, "lane 0 ('right_a') has width NaN");
    let bad = with(0, citra_lane { speed_limit: -3.0, ..lanes[0] });
    refused(&citra_map_geometry { lanes: bad.as_ptr(), ..g }, "lane 0 speed_limit is -3");
    let bad = with(3, citra_lane { len: 1, ..lanes[3] });
    malformed(&citra_map_geometry { lanes: bad.as_ptr(), ..g }, "fewer than 2 distinct points");
    let bad = with(3, citra_lane { id: ids[0].as_ptr(), ..lanes[3] });
    malformed(&citra_map_geometry { lanes: bad.as_ptr(), ..g }, "lane id 'right_a' appears twice");
    let bad = with(1, citra_lane { points: null(), ..lanes[1] });
    let mut m = null_mut();
    assert_eq!(unsafe { citra_map_from_geometry(&citra_map_geometry { lanes: bad.as_ptr(), ..g }, null(), &mut m) }, citra_status::NullPointer);
    let share = [citra_yield_line { share: 1.5, ..yields[0] }];
    refused(&citra_map_geometry { yield_lines: share.as_ptr(), ..g }, "yield line 0 share is 1.5");
    let still = [citra_yield_line { direction: p(0.0, 0.0), ..yields[0] }];
    refused(&citra_map_geometry { yield_lines: still.as_ptr(), ..g }, "yield line 0 direction");
    // A lane without an id is named by its index.
    let unnamed = with(1, citra_lane { id: null(), ..lanes[1] });
    let mut m = null_mut();
    assert_eq!(unsafe { citra_map_from_geometry(&citra_map_geometry { lanes: unnamed.as_ptr(), ..g }, null(), &mut m) }, citra_status::Ok);
    let mut buf = [0 as std::ffi::c_char; 16];
    assert_eq!(unsafe { citra_map_lane_id(m, 1, buf.as_mut_ptr(), buf.len(), &mut n) }, citra_status::Ok);
    assert_eq!(unsafe { CStr::from_ptr(buf.as_ptr()) }.to_str().unwrap(), "1");
    unsafe { citra_map_free(m) };
}

/// citra_map_box_on_road gives what a step reports: host agents placed
/// around the lanes of Town01, some on, some off the road.
#[test]
fn box_on_road_is_the_steps_test() {
    let map = Arc::new(load("carla_Town01.net.xml", false));
    let c = c_load("carla_Town01.net.xml");
    let raster = RasterSpec::new(16, 16, 1.0, 8.0, 8.0, &["drivable_area".to_string()]).unwrap();
    let mut scene = Scene::without_model(map.clone(), raster, SceneConfig::default());
    let body = AgentConfig::default();
    let mut expected = Vec::new();
    let mut seed = 99u64;
    let mut rnd = move || {
        seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    for k in 0..400 {
        let lane = k % map.lanes.len();
        let (p, h) = map.lane_pose_at(lane, rnd() * map.lane_length(lane)).unwrap();
        // Up to 4 m sideways and any heading: many boxes straddle the road's edge.
        let q = p + Vec2::from_angle(h).perp() * ((rnd() * 2.0 - 1.0) * 4.0);
        let heading = h + (rnd() * 2.0 - 1.0) * PI;
        // Far apart in time, not space: one agent per step, so collisions do not matter.
        let id = scene.add_agent(body, State { x: q.x, y: q.y, heading, speed: 0.0 }, ControlMode::Host).unwrap();
        scene.step().unwrap();
        let off = scene.agent(id).unwrap().infractions.off_road;
        scene.remove_agent(id).unwrap();
        let b = citra_box { x: q.x, y: q.y, heading, length: body.length, width: body.width };
        let mut on = false;
        assert_eq!(unsafe { citra_map_box_on_road(c, &b, &mut on) }, citra_status::Ok);
        assert_eq!(on, !off, "box {b:?}");
        let ob = OrientedBox { center: q, heading, length: body.length, width: body.width };
        assert_eq!(map.is_off_road(&ob, OFF_ROAD_TOLERANCE), off);
        expected.push(off);
    }
    let offs = expected.iter().filter(|&&o| o).count();
    assert!(offs > 40 && offs < 360, "a mix of on and off road: {offs} of 400 off");
    assert_eq!(unsafe { citra_map_free(c) }, citra_status::Ok);
}

/// The fast on-road paths (interior cells, early exits) answer exactly as
/// the plain test over every polygon: inside one, or within the tolerance
/// of one's boundary.
#[test]
fn on_road_test_matches_brute_force() {
    use citra::geometry::{distance_to_polygon_boundary, point_in_polygon};
    for name in ["carla_Town01.net.xml", "tiny.net.xml", "lanes.osm", "tiny.json"] {
        let map = load(name, false);
        let b = map.bounds;
        let mut seed = 4242u64;
        let mut rnd = move || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut off = 0;
        for k in 0..20_000 {
            // Half the points near lane borders (where the fast paths give way), half anywhere.
            let p = if k % 2 == 0 && !map.lanes.is_empty() {
                let lane = k / 2 % map.lanes.len();
                let (c, h) = map.lane_pose_at(lane, rnd() * map.lane_length(lane)).unwrap();
                c + Vec2::from_angle(h).perp() * ((rnd() * 2.0 - 1.0) * 3.0)
            } else {
                Vec2::new(b.min.x + rnd() * (b.max.x - b.min.x), b.min.y + rnd() * (b.max.y - b.min.y))
            };
            let inside = map.drivable.iter().any(|poly| point_in_polygon(p, poly));
            assert_eq!(map.is_drivable(p), inside, "{name}: {p:?}");
            let distance = map.drivable.iter().map(|poly| distance_to_polygon_boundary(p, poly)).fold(f64::INFINITY, f64::min);
            let want_off = !inside && distance > OFF_ROAD_TOLERANCE;
            assert_eq!(map.is_point_off_road(p, OFF_ROAD_TOLERANCE), want_off, "{name}: {p:?} at {distance}");
            assert_eq!(map.distance_to_drivable(p, OFF_ROAD_TOLERANCE + 1.0) > OFF_ROAD_TOLERANCE, want_off);
            off += want_off as usize;
        }
        assert!(off > 1000 && off < 19_000, "{name}: {off} of 20000 off road");
    }
}

#[test]
fn fixtures_exist() {
    // A test that cannot find its input fails (see load); this names them all.
    for name in WITH_LANES {
        assert!(Path::new(&fixture(name)).is_file(), "{name}");
    }
}
